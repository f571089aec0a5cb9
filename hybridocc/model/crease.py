"""Crease splitting with an order that does not depend on the CPU.

:func:`crease_split` disconnects a mesh's faces along edges sharper than an angle, so flat
parts (box sides, cylinder caps) get their own vertices and flat normals.  It builds what
``trimesh.graph.smooth_shade(mesh, angle, facet_minarea=None)`` builds -- the same groups of
faces, in the same order, each with its own copy of its vertices in increasing index order --
but every step is defined without a tie-breaking choice of NumPy's:

* two faces are adjacent when they share an undirected edge that exactly two faces use
  (integer keys, stable sort);
* an adjacent pair is smooth when the cosine between the faces' unit normals, computed with
  ``+ - * / sqrt`` in a fixed order, exceeds ``cos(angle)`` (libm through ``math.cos``);
* groups are the connected components of the smooth pairs with at least two faces, ordered by
  their smallest face index, then every remaining face alone, in increasing index order.

Only the order of the faces *inside* a group is left open by that definition: trimesh takes it
from an unstable ``argsort`` whose ties NumPy resolves differently on different CPUs (X86_V2
against X86_V3/X86_V4 dispatch; AArch64 uses yet other kernels).  Here a group's faces always
come in increasing index order.  (Up to output format 6 a table kept, for the group layouts
of trimesh 5.2.5's boxes and 32- and 40-section cylinders, the order trimesh gave them on an
X86_V3/X86_V4 machine, so that the built-in scenes kept their digests; since format 7 the
built-in scenes are made of hybridocc's own primitives, no built-in split has such a layout,
and the table is gone.)
"""
import math

import numpy as np

from .._validate import check_real

__all__ = ["crease_split"]


def _unit_face_normals(vertices, faces):
    tri = vertices[faces]
    a = tri[:, 1] - tri[:, 0]
    b = tri[:, 2] - tri[:, 0]
    n = np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                  a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)
    length = np.sqrt((n[:, 0] * n[:, 0] + n[:, 1] * n[:, 1]) + n[:, 2] * n[:, 2])
    return np.where(length[:, None] > 0, n / np.where(length > 0, length, 1.0)[:, None], 0.0)


def face_adjacency(faces, vertex_count):
    """(P, 2) int64 pairs ``i < j`` of faces sharing an edge used by exactly two faces, sorted."""
    f = np.asarray(faces, np.int64)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    owner = np.tile(np.arange(len(f), dtype=np.int64), 3)
    key = np.minimum(edges[:, 0], edges[:, 1]) * np.int64(vertex_count) + np.maximum(edges[:, 0], edges[:, 1])
    order = np.argsort(key, kind="stable")
    key, owner = key[order], owner[order]
    starts = np.flatnonzero(np.concatenate([[True], key[1:] != key[:-1]]))
    counts = np.diff(np.concatenate([starts, [len(key)]]))
    two = starts[counts == 2]
    pairs = np.stack([owner[two], owner[two + 1]], axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    pairs = np.sort(pairs, axis=1)  # two columns: no ties to break
    if len(pairs) == 0:
        return pairs.reshape(0, 2)
    pair_key = pairs[:, 0] * np.int64(len(f)) + pairs[:, 1]
    return pairs[np.argsort(pair_key, kind="stable")]


def groups(vertices, faces, angle_degrees):
    """The face groups of the module docstring: a list of (k,) int64 arrays, faces ascending."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    pairs = face_adjacency(f, len(v))
    if len(pairs) == 0:
        return None
    normals = _unit_face_normals(v, f)
    a, b = normals[pairs[:, 0]], normals[pairs[:, 1]]
    cosine = (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]) + a[:, 2] * b[:, 2]
    smooth = pairs[cosine > math.cos(math.radians(angle_degrees))]
    linked = np.unique(smooth)  # integers: sorted, no ties
    if len(linked) == 0:
        return None
    from scipy.sparse import coo_matrix  # lazy, like trimesh: only a crease split needs it
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(smooth)), (smooth[:, 0], smooth[:, 1])), shape=(len(f), len(f)))
    _, labels = connected_components(graph, directed=False)
    # relabel by smallest face index (scipy's numbering is that already; this makes it explicit)
    first = np.full(len(f), len(f), np.int64)
    np.minimum.at(first, labels[linked], linked)
    out = [linked[labels[linked] == labels[m]] for m in np.unique(first[labels[linked]])]
    loose = np.setdiff1d(np.arange(len(f), dtype=np.int64), linked)
    return out + [np.array([k], np.int64) for k in loose]


def crease_split(mesh, angle_degrees, *, return_source=False):
    """``(vertices (V', 3) float64, faces (F, 3) int64)`` of ``mesh`` split at creases.

    Parameters
    ----------
    mesh : anything with ``vertices`` (V, 3) and ``faces`` (F, 3) (a
        :class:`hybridocc.scenes.primitives.Mesh`, a ``trimesh.Trimesh``); only those are read
    angle_degrees : float
        In (0, 180): adjacent faces whose normals differ by less stay connected.
    return_source : bool
        Also return ``source`` (V',) int64, the original vertex of each new one (so per-vertex
        data such as albedo follows: ``albedo[source]``).
    """
    check_real("crease angle (degrees)", angle_degrees, 0.0, 180.0, lo_open=True, hi_open=True)
    vertices = np.asarray(mesh.vertices, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    parts = groups(vertices, faces, float(angle_degrees))
    if parts is None:
        out = vertices.copy(), faces.copy()
        return out + (np.arange(len(vertices), dtype=np.int64),) if return_source else out
    out_v, out_f, out_s, offset = [], [], [], 0
    remap = np.empty(len(vertices), np.int64)
    for members in parts:
        current = faces[members]
        used = np.unique(current)
        remap[used] = np.arange(len(used)) + offset
        out_f.append(remap[current])
        out_v.append(vertices[used])
        out_s.append(used)
        offset += len(used)
    out = np.concatenate(out_v), np.concatenate(out_f)
    return out + (np.concatenate(out_s),) if return_source else out
