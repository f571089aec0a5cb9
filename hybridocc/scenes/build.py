"""Building blocks of the built-in scenes: a tessellated grid (and, from
:mod:`~hybridocc.scenes.primitives`, a translated copy of a mesh)."""
import numpy as np

from .primitives import Mesh, translated

__all__ = ["grid", "translated"]


def grid(nx, nz, size_x, size_z, height=None):
    """A (nx x nz)-cell grid in the XZ plane centred at the origin; optional height field.

    Vertex ``r (nx + 1) + c`` is at x = ``linspace(-size_x/2, size_x/2, nx + 1)[c]``,
    z = ``linspace(-size_z/2, size_z/2, nz + 1)[r]``, y = ``height(x, z)`` (0 without one).
    Faces: first the (a, c, b) triangle of every cell in row-major order, then the (b, c, d)
    one (a, b the cell's corners at row r, c, d at row r + 1), counter-clockwise seen from +Y.

    Returns
    -------
    Mesh
        ``(nx + 1)(nz + 1)`` vertices (float64), ``2 nx nz`` faces (int64); open.
    """
    xs = np.linspace(-size_x / 2, size_x / 2, nx + 1)
    zs = np.linspace(-size_z / 2, size_z / 2, nz + 1)
    gx, gz = np.meshgrid(xs, zs, indexing="xy")
    gy = np.zeros_like(gx) if height is None else height(gx, gz)
    vertices = np.stack([gx, gy, gz], axis=-1).reshape(-1, 3)
    i = np.arange(nz)[:, None] * (nx + 1) + np.arange(nx)[None, :]
    a, b, c, d = i, i + 1, i + nx + 1, i + nx + 2
    # counter-clockwise seen from +Y, so face normals point up
    faces = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    return Mesh(np.asarray(vertices, np.float64), faces.astype(np.int64))
