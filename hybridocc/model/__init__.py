"""What a render is made of: the camera, the scene (arrays, and loading with trimesh), the light
probe, and the lights sampled from it."""
