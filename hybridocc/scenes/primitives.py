"""hybridocc's own mesh primitives and rigid transforms: the geometry of every built-in scene.

The built-in scenes and animations are output bits, so what they are made of is specified here
and computed by this module alone -- no third-party generator (``trimesh.creation`` and
``trimesh.transformations`` change their vertex order, tessellation and rounding between
releases; their output is no contract).  Every generator returns a :class:`Mesh` of float64
vertices and int64 faces; the scenes move them in float64 and :class:`~hybridocc.model.scene.Scene`
rounds them to float32 once.

Conventions shared by all primitives:

* triangles are counter-clockwise seen from outside, so ``(b - a) x (c - a)`` points outwards
  and the signed volume ``sum(a . (b x c)) / 6`` is positive;
* every mesh is closed and consistently oriented: each directed edge is used by exactly one
  face, each undirected edge by exactly two;
* arithmetic is ``+ - * /`` and ``sqrt`` (correctly rounded everywhere) in the order written,
  and ``sin``/``cos`` come from libm (:mod:`hybridocc._setup_math`), never NumPy's SIMD kernels,
  so the bits depend on the platform's libm only (docs/reproducibility.md);
* a unit vector is ``v / sqrt((x*x + y*y) + z*z)``.

The rigid transforms (:func:`rotation_matrix`, :func:`translation_matrix`, :func:`compose`,
:func:`apply_affine`) are (4, 4) float64 matrices multiplied and applied in a fixed summation
order (no BLAS).
"""
import math
from typing import NamedTuple

import numpy as np

from .. import _setup_math as smath
from .._validate import check_int, check_real
from ..errors import ParameterError
from ..model.camera import matmul

__all__ = ["Mesh", "icosahedron", "icosphere", "torus", "cylinder", "box", "rotation_matrix",
           "translation_matrix", "compose", "apply_affine", "transformed", "translated"]


class Mesh(NamedTuple):
    """A triangle mesh: ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64 indices into them.

    It has the two attributes :func:`~hybridocc.model.scene.mesh_part` and
    :func:`~hybridocc.model.crease.crease_split` read from a ``trimesh.Trimesh``.
    """
    vertices: np.ndarray
    faces: np.ndarray


def _unit(v):
    """(N, 3) float64 rows divided by ``sqrt((x*x + y*y) + z*z)``."""
    length = np.sqrt((v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1]) + v[:, 2] * v[:, 2])
    return v / length[:, None]


def _angles(n):
    """(n,) float64 ``2 pi k / n`` for k = 0 .. n-1, each as ``(2 pi * k) / n``."""
    return (2.0 * math.pi) * np.arange(n, dtype=np.float64) / float(n)


#: the icosahedron's 20 faces, counter-clockwise from outside, over the vertices of :func:`icosahedron`
_ICOSAHEDRON_FACES = ((0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
                      (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
                      (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
                      (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1))


def icosahedron():
    """The regular icosahedron inscribed in the unit sphere.

    Vertices (12, 3) float64: with ``phi = (1 + sqrt(5)) / 2``, in this order, each made a unit
    vector: (-1, phi, 0), (1, phi, 0), (-1, -phi, 0), (1, -phi, 0), (0, -1, phi), (0, 1, phi),
    (0, -1, -phi), (0, 1, -phi), (phi, 0, -1), (phi, 0, 1), (-phi, 0, -1), (-phi, 0, 1).
    Faces (20, 3) int64: the fixed list ``_ICOSAHEDRON_FACES`` (five around vertex 0, five
    below them, five around vertex 3, five above those), counter-clockwise from outside.
    """
    phi = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array([(-1, phi, 0), (1, phi, 0), (-1, -phi, 0), (1, -phi, 0), (0, -1, phi), (0, 1, phi),
                  (0, -1, -phi), (0, 1, -phi), (phi, 0, -1), (phi, 0, 1), (-phi, 0, -1), (-phi, 0, 1)],
                 np.float64)
    return Mesh(_unit(v), np.array(_ICOSAHEDRON_FACES, np.int64))


def _subdivide(vertices, faces):
    """One loop of :func:`icosphere`: every face split in four, new vertices on the unit sphere."""
    a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
    edges = np.stack([np.stack([a, b], 1), np.stack([b, c], 1), np.stack([c, a], 1)], 1).reshape(-1, 2)
    key = np.minimum(edges[:, 0], edges[:, 1]) * np.int64(len(vertices)) + np.maximum(edges[:, 0], edges[:, 1])
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)  # first: earliest use
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first)] = np.arange(len(first))  # first uses are distinct: no ties
    order = np.sort(first)  # the edges' first uses, in face order
    midpoints = _unit(vertices[edges[order, 0]] + vertices[edges[order, 1]])  # a + b == b + a exactly
    mid = (len(vertices) + rank[inverse.reshape(-1)]).reshape(-1, 3)  # the midpoint of edges ab, bc, ca
    ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
    children = np.stack([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1), np.stack([c, ca, bc], 1),
                         np.stack([ab, bc, ca], 1)], 1).reshape(-1, 3)
    return np.concatenate([vertices, midpoints]), children


def icosphere(subdivisions=3, radius=1.0):
    """A sphere of ``radius`` about the origin: the icosahedron subdivided ``subdivisions`` times.

    Each subdivision works on unit vectors in float64: it splits every face ``(a, b, c)`` at
    the midpoints ``ab``, ``bc``, ``ca`` of its edges into ``(a, ab, ca), (b, bc, ab),
    (c, ca, bc), (ab, bc, ca)`` -- in that order, so face ``k`` becomes faces ``4k .. 4k+3`` --
    and the midpoint of edge ``(p, q)`` is the unit vector of ``v_p + v_q`` (projected to the
    sphere at every level, not once at the end).  The old vertices keep their indices; the new
    ones follow, one per edge, in the order of the edge's first use scanning the faces in order
    and each face's edges ``ab``, ``bc``, ``ca``.  The unit vertices are then multiplied by
    ``radius``.

    Returns
    -------
    Mesh
        ``10 * 4**s + 2`` vertices, all at distance ``radius`` (to rounding), and
        ``20 * 4**s`` faces, counter-clockwise from outside.
    """
    subdivisions = check_int("icosphere subdivisions", subdivisions, 0, 8)
    radius = check_real("icosphere radius", radius, 0.0, lo_open=True)
    vertices, faces = icosahedron()
    for _ in range(subdivisions):
        vertices, faces = _subdivide(vertices, faces)
    return Mesh(vertices * radius, faces)


def torus(major_radius, minor_radius, major_sections=32, minor_sections=16):
    """A ring torus about the +Z axis, centred at the origin.

    With ``M = major_sections``, ``m = minor_sections``, ``theta_i = 2 pi i / M`` and
    ``phi_j = 2 pi j / m`` (:func:`_angles`), vertex ``i * m + j`` is
    ``((R + r cos phi_j) cos theta_i, (R + r cos phi_j) sin theta_i, r sin phi_j)`` -- on the
    tube circle of radius ``r = minor_radius`` about the point at distance ``R = major_radius``
    from the axis, in the XY plane.  Cell ``(i, j)`` with corners ``p = (i, j)``,
    ``q = (i+1, j)``, ``s = (i+1, j+1)``, ``t = (i, j+1)`` (indices mod M and m) gives faces
    ``2 (i m + j)`` = ``(p, q, s)`` and ``2 (i m + j) + 1`` = ``(p, s, t)``: theta grows
    from p to q, phi from p to t, and ``d/dtheta x d/dphi`` points away from the tube's centre
    circle, so they are counter-clockwise from outside.

    Returns
    -------
    Mesh
        ``M m`` vertices, ``2 M m`` faces (closed, genus 1).
    """
    big = check_real("torus major radius", major_radius, 0.0, lo_open=True)
    small = check_real("torus minor radius", minor_radius, 0.0, lo_open=True)
    if not small < big:
        raise ParameterError(f"torus minor radius must be below the major radius ({big:g}), got {small:g}")
    n_major = check_int("torus major sections", major_sections, 3)
    n_minor = check_int("torus minor sections", minor_sections, 3)
    theta, phi = _angles(n_major), _angles(n_minor)
    ring = big + small * smath.cos(phi)  # (m,) distance from the axis
    x = smath.cos(theta)[:, None] * ring[None, :]
    y = smath.sin(theta)[:, None] * ring[None, :]
    z = np.broadcast_to(small * smath.sin(phi), (n_major, n_minor))
    vertices = np.stack([x, y, z], -1).reshape(-1, 3)
    i = np.arange(n_major)[:, None]
    j = np.arange(n_minor)[None, :]
    p, q = i * n_minor + j, (i + 1) % n_major * n_minor + j
    s, t = (i + 1) % n_major * n_minor + (j + 1) % n_minor, i * n_minor + (j + 1) % n_minor
    faces = np.stack([np.stack([p, q, s], -1), np.stack([p, s, t], -1)], 2).reshape(-1, 3)
    return Mesh(vertices, faces.astype(np.int64))


def cylinder(radius, height, sections=32):
    """A closed cylinder about the +Z axis, from ``z = -height/2`` to ``z = +height/2``.

    With ``n = sections`` and ``theta_k = 2 pi k / n``: vertices ``k`` (bottom ring) and
    ``n + k`` (top ring) are ``(radius cos theta_k, radius sin theta_k, -/+ height/2)``, vertex
    ``2n`` the bottom centre, ``2n + 1`` the top centre.  Faces, counter-clockwise from outside
    (``k' = (k + 1) mod n``): ``2k`` = ``(k, k', n + k')`` and ``2k + 1`` = ``(k, n + k', n + k)``
    (the side), ``2n + k`` = ``(2n, k', k)`` (the bottom cap, facing -Z), ``3n + k`` =
    ``(2n + 1, n + k, n + k')`` (the top cap, facing +Z).

    Returns
    -------
    Mesh
        ``2n + 2`` vertices, ``4n`` faces (closed, genus 0).
    """
    radius = check_real("cylinder radius", radius, 0.0, lo_open=True)
    height = check_real("cylinder height", height, 0.0, lo_open=True)
    n = check_int("cylinder sections", sections, 3)
    theta = _angles(n)
    x, y = radius * smath.cos(theta), radius * smath.sin(theta)
    half = np.full(n, 0.5 * height)
    vertices = np.concatenate([np.stack([x, y, -half], 1), np.stack([x, y, half], 1),
                               [[0.0, 0.0, -0.5 * height], [0.0, 0.0, 0.5 * height]]])
    k = np.arange(n)
    k1 = (k + 1) % n
    side = np.stack([np.stack([k, k1, n + k1], 1), np.stack([k, n + k1, n + k], 1)], 1).reshape(-1, 3)
    bottom = np.stack([np.full(n, 2 * n), k1, k], 1)
    top = np.stack([np.full(n, 2 * n + 1), n + k, n + k1], 1)
    return Mesh(vertices, np.concatenate([side, bottom, top]).astype(np.int64))


#: the box's 12 faces over the vertices of :func:`box`: sides -X, +X, -Y, +Y, -Z, +Z, two each
_BOX_FACES = ((0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
              (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3))


def box(extents=(1.0, 1.0, 1.0)):
    """An axis-aligned box of ``extents`` (w, h, d) centred at the origin.

    Vertex ``4 ix + 2 iy + iz`` (ix, iy, iz in {0, 1}) is ``((ix - 1/2) w, (iy - 1/2) h,
    (iz - 1/2) d)``.  Faces: two per side, the sides in the order -X, +X, -Y, +Y, -Z, +Z, each
    counter-clockwise from outside (``_BOX_FACES``).

    Returns
    -------
    Mesh
        8 vertices, 12 faces (closed, genus 0); signed volume ``w h d``.
    """
    values = list(extents) if isinstance(extents, (tuple, list, np.ndarray)) else None
    if values is None or len(values) != 3:
        raise ParameterError(f"box extents must be 3 numbers (w, h, d), got {extents!r}")
    w, h, d = (check_real(f"box extent {axis}", v, 0.0, lo_open=True) for axis, v in zip("xyz", values))
    corner = np.array([[ix, iy, iz] for ix in (0, 1) for iy in (0, 1) for iz in (0, 1)], np.float64) - 0.5
    return Mesh(corner * np.array([w, h, d]), np.array(_BOX_FACES, np.int64))


# --------------------------------------------------------------------------- transforms


def rotation_matrix(axis, angle):
    """(4, 4) float64 rotation by ``angle`` radians about the unit-normalised ``axis`` (Rodrigues,
    written out element by element; libm sin/cos via ``math``), right-handed: counter-clockwise
    seen from the tip of ``axis``."""
    k = np.asarray(axis, np.float64)
    length = float(np.sqrt((k[0] * k[0] + k[1] * k[1]) + k[2] * k[2])) if k.shape == (3,) else math.nan
    if not np.isfinite(length) or length == 0.0:
        raise ParameterError(f"rotation axis must be a finite non-zero 3-vector, got {axis!r}")
    x, y, z = k / length
    c, s = math.cos(angle), math.sin(angle)
    d = 1.0 - c
    m = np.eye(4)
    m[:3, :3] = [[c + x * x * d, x * y * d - z * s, x * z * d + y * s],
                 [y * x * d + z * s, c + y * y * d, y * z * d - x * s],
                 [z * x * d - y * s, z * y * d + x * s, c + z * z * d]]
    return m


def translation_matrix(offset):
    """(4, 4) float64 translation by the 3-vector ``offset``."""
    m = np.eye(4)
    m[:3, 3] = np.asarray(offset, np.float64)
    return m


def compose(*matrices):
    """The product ``matrices[0] @ matrices[1] @ ...`` of (4, 4) matrices (applied right to
    left), summed in a fixed order (:func:`hybridocc.model.camera.matmul`, no BLAS)."""
    out = np.eye(4)
    for m in matrices:
        out = matmul(out, m)
    return out


def apply_affine(matrix, points):
    """``matrix[:3, :3] p + matrix[:3, 3]`` for (V, 3) float64 points, summed left to right (no BLAS)."""
    m = np.asarray(matrix, np.float64)
    p = np.asarray(points, np.float64)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    return np.stack([((m[i, 0] * x + m[i, 1] * y) + m[i, 2] * z) + m[i, 3] for i in range(3)], axis=1)


def transformed(mesh, matrix):
    """``mesh`` with its vertices moved by the affine (4, 4) ``matrix`` (:func:`apply_affine`);
    the faces are kept, so a reflection would turn the mesh inside out."""
    return Mesh(apply_affine(matrix, mesh.vertices), np.asarray(mesh.faces, np.int64))


def translated(mesh, offset):
    """``mesh`` moved by the 3-vector ``offset`` (one float64 addition per coordinate)."""
    vertices = np.asarray(mesh.vertices, np.float64) + np.asarray(offset, np.float64)
    return Mesh(vertices, np.asarray(mesh.faces, np.int64))
