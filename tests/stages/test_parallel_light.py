"""A light exactly along a surface's normal: the slope bias must not turn the shadow off.

With the light direction d equal to the receiver's float32 normal n (normalised in float64),
``c = n . d`` is |n| in float64, which for a float32 unit vector can exceed 1 by rounding;
``sqrt(1 - c^2)`` was then NaN, the depth comparison false, and every such pixel lit (a
box's shadow vanished).  The spec clamps the cosine to 1 for the bias (docs/spec.md, "Global
pass", step 3).  Expected shadow, derived from the geometry alone: a receiver point is
shadowed when the ray from it towards the light (along the normal) hits the box.
"""
import numpy as np

import hybridocc as ho


def _normal_rounding_above_one():
    """A plane normal whose float32 unit vector has float64 length > 1 (first on a fixed grid)."""
    for a in np.linspace(0.05, 0.6, 56):
        for b in np.linspace(0.05, 0.6, 56):
            n = np.array([a, 1.0, b])
            n32 = (n / np.linalg.norm(n)).astype(np.float32)
            if float(np.dot(n32.astype(np.float64), n32.astype(np.float64))) > 1.0:
                return n32
    raise AssertionError("no such normal on the grid")


def _frame(n):
    """Orthonormal (e1, e2) spanning the plane with normal n (float64)."""
    e1 = np.cross(n, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(n, e1)


def _scene(n32):
    n = n32.astype(np.float64)
    e1, e2 = _frame(n)
    verts, faces, normals = [], [], []

    def quad(corners, normal):
        base = len(verts)
        verts.extend(corners)
        normals.extend([normal] * 4)
        faces.extend([(base, base + 1, base + 2), (base, base + 2, base + 3)])

    s = 3.0  # the receiver: a square of side 6 through the origin
    quad([(-s * e1 - s * e2), (s * e1 - s * e2), (s * e1 + s * e2), (-s * e1 + s * e2)], n32)
    # the occluder: a cube of side 1 centred 1.5 above the plane's centre, faces along (e1, e2, n)
    axes = (e1, e2, n)
    centre = 1.5 * n
    for k in range(3):
        u, v = axes[(k + 1) % 3], axes[(k + 2) % 3]
        for sign in (-1.0, 1.0):
            c = centre + sign * 0.5 * axes[k]
            quad([c - 0.5 * u - 0.5 * v, c + 0.5 * u - 0.5 * v, c + 0.5 * u + 0.5 * v, c - 0.5 * u + 0.5 * v],
                 (sign * axes[k]).astype(np.float32))
    v = np.asarray(verts, np.float32)
    return ho.Scene(v, np.asarray(faces, np.int32), np.asarray(normals, np.float32),
                    np.full_like(v, 0.8), "parallel-light-box")


def test_shadow_of_a_box_lit_along_the_receivers_normal_does_not_vanish():
    n32 = _normal_rounding_above_one()
    scene = _scene(n32)
    camera = ho.frame_bounds(scene.bounds, 160, 120)
    gbuf = ho.rasterize(scene, camera)
    d = n32.astype(np.float64) / np.linalg.norm(n32.astype(np.float64))
    lights = ho.Lights(d[None, :], np.array([[1.0, 1.0, 1.0]]))
    result = ho.shade_global(scene, gbuf, camera, lights, shadow_resolution=256)
    on_plane = (gbuf.triangle_id >= 0) & (gbuf.triangle_id < 2)  # the receiver is triangles 0 and 1
    normal = gbuf.normal.astype(np.float64)
    cosine = normal @ d
    assert (on_plane & (cosine > 1.0)).sum() > 100, "the set-up must produce cosines above 1"
    assert np.isfinite(result.visibility).all()
    # geometric shadow: the receiver point's coordinates (e1, e2) inside the cube's [-0.5, 0.5]^2,
    # kept 0.1 (about 2.5 texels of the map, more than bias and noise move it) from the edges
    e1, e2 = _frame(n32.astype(np.float64))
    p = result.position.astype(np.float64)
    u, v = p @ e1, p @ e2
    inside = on_plane & (np.abs(u) < 0.4) & (np.abs(v) < 0.4)
    outside = on_plane & ((np.abs(u) > 0.6) | (np.abs(v) > 0.6))
    assert inside.sum() > 50
    assert (result.visibility[inside] == 0).all(), f"{(result.visibility[inside] != 0).sum()} of {inside.sum()} lit"
    assert (result.visibility[outside] == 1).all()
