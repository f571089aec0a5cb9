"""Plain helpers shared by test modules (imported as ``helpers``; see conftest.py)."""
import numpy as np

import hybridocc as ho

#: the small configuration most tests render: fast, still covers every stage
SMALL = dict(width=64, height=48, lights=8, shadow_resolution=64, ssao_samples=8)
#: the same as command-line options
SMALL_ARGS = ["--width", "64", "--height", "48", "--lights", "8", "--shadow-res", "64", "--ssao-samples", "8"]


def small_settings(**overrides):
    return ho.RenderSettings(**{**SMALL, **overrides})


def top_camera(height=10.0, fov=40.0, size=256):
    """Straight down: the ground plane maps uniformly onto the image (constant pixel area)."""
    return ho.Camera((0.0, height, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), fov, height - 3.0, height + 1.0, size,
                     size)


def pixel_area_on_ground(cam):
    """World area of one pixel of :func:`top_camera` on the plane y = 0."""
    side = 2.0 * cam.eye[1] * np.tan(np.radians(cam.fov_y) / 2.0)
    return (side / cam.height) ** 2


def window_matrix(width, height):
    """(x_win, y_win, z) -> clip with w = 1: window coordinates exact for power-of-two sizes."""
    return np.array([[2.0 / width, 0, 0, -1], [0, -2.0 / height, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]])


def same_array_bits(a, b):
    """Same dtype, shape and bytes."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def sphere_shadow_setup(theta_deg, radius=0.5, height=1.5):
    """A sphere of ``radius`` floating ``height`` above an 8 x 8-cell ground, one unit light at
    ``theta_deg`` from the vertical, seen straight down: ``(scene, light, camera, gbuffer,
    ground-pixel mask, analytic shadow area pi r^2 / cos theta)``.  Asserts the premise: the
    shadow lies clear of the sphere's silhouette seen from the camera, and inside the view."""
    from hybridocc.scenes import sphere_scene

    scene = sphere_scene(radius=radius, height=height, ground=8.0, ground_cells=8, subdivisions=5)
    theta = np.radians(theta_deg)
    light = ho.Lights.single((np.sin(theta), np.cos(theta), 0.0), 1.0)
    cam = top_camera()
    g = ho.rasterize(scene, cam)
    on_ground = (g.triangle_id >= 0) & (g.triangle_id < 2 * 8 * 8)
    assert height * np.tan(theta) - radius / np.cos(theta) > radius * cam.eye[1] / (cam.eye[1] - height - radius)
    assert height * np.tan(theta) + radius / np.cos(theta) < cam.eye[1] * np.tan(np.radians(cam.fov_y) / 2)
    return scene, light, cam, g, on_ground, np.pi * radius**2 / np.cos(theta)
