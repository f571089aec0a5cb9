"""Building blocks of the built-in scenes: a tessellated grid and a translated copy of a mesh."""
import numpy as np

__all__ = ["grid", "translated"]


def grid(nx, nz, size_x, size_z, height=None):
    """A (nx x nz)-cell grid in the XZ plane centred at the origin; optional height field."""
    xs = np.linspace(-size_x / 2, size_x / 2, nx + 1)
    zs = np.linspace(-size_z / 2, size_z / 2, nz + 1)
    gx, gz = np.meshgrid(xs, zs, indexing="xy")
    gy = np.zeros_like(gx) if height is None else height(gx, gz)
    vertices = np.stack([gx, gy, gz], axis=-1).reshape(-1, 3)
    i = np.arange(nz)[:, None] * (nx + 1) + np.arange(nx)[None, :]
    a, b, c, d = i, i + 1, i + nx + 1, i + nx + 2
    # counter-clockwise seen from +Y, so face normals point up
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    import trimesh  # lazy: a built-in scene from the scene cache needs no trimesh (docs/architecture.md)

    return trimesh.Trimesh(vertices, faces, process=False)


def translated(mesh, offset):
    mesh = mesh.copy()
    mesh.apply_translation(offset)
    return mesh
