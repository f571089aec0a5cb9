"""Directions below a pixel's own triangle plane are blocked, whatever the ray offset lets pass."""
import numpy as np
import pytest

import hybridocc as ho

pytest.importorskip("embreex", reason="the truth needs embreex (the `truth` extra)")

from hybridocc.stages.raster import rasterize  # noqa: E402
from hybridocc.truth.lights_level import shade_lights_exact  # noqa: E402
from hybridocc.truth.probe_level import shade_probe_exact  # noqa: E402


def tilted_quad():
    """A flat quad at y = 0 whose smooth normals lean towards +X: the shading normal faces
    directions a little below the geometric plane, and nothing else is in the scene."""
    v = [[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]]
    n = np.tile(np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0), (4, 1))
    return ho.Scene(v, [[0, 2, 1], [0, 3, 2]], n, [[0.5, 0.5, 0.5]] * 4, "tilted")


def camera():
    return ho.Camera((0.0, 1.5, 0.3), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40.0, 0.5, 10.0, 24, 18)


def test_a_light_below_the_plane_is_blocked_even_with_no_occluder():
    scene, cam = tilted_quad(), camera()
    gbuffer = rasterize(scene, cam)
    assert gbuffer.covered.all()
    d = np.array([1.0, -0.2, 0.0]) / np.sqrt(1.04)  # n.d > 0 (faces the shading normal), g.d < 0
    above = np.array([1.0, 0.2, 0.0]) / np.sqrt(1.04)
    # an offset of 0.5 lifts each origin so far that the ray passes over the quad's far edge (it
    # meets y = 0 again 2.5 away): the situation of a pixel next to a convex edge, everywhere
    below = shade_lights_exact(scene, gbuffer, cam, ho.Lights.single(d), ray_offset=0.5)
    lit = shade_lights_exact(scene, gbuffer, cam, ho.Lights.single(above), ray_offset=0.5)
    assert below["rays"] == gbuffer.covered.sum()  # a ray was cast for every pixel ...
    assert np.all(below["visibility"][gbuffer.covered] == 0.0)  # ... and each is blocked
    assert np.all(below["unshadowed"][gbuffer.covered] > 0)
    assert np.all(lit["visibility"][gbuffer.covered] == 1.0)


def test_the_probe_level_blocks_the_lower_half_of_the_tilted_hemisphere():
    scene, cam = tilted_quad(), camera()
    gbuffer = rasterize(scene, cam)
    out = shade_probe_exact(scene, gbuffer, cam, ho.uniform_probe(1.0, 32), samples=256, repeats=2, tolerance=None,
                            ray_offset=0.5)
    vis = out["visibility"][gbuffer.covered]
    # the cosine-weighted share of the shading normal's hemisphere above the plane y = 0, for a
    # normal 45 deg from the plane's normal: projected onto Nusselt's disk, a half disk plus half
    # an ellipse of semi-axes 1 and cos 45 deg, so (1 + cos 45 deg) / 2 = 0.8536; 512 samples
    # per pixel give a standard error of about 0.016 per pixel
    assert abs(vis.mean() - (1 + np.sqrt(0.5)) / 2) < 0.01, vis.mean()
    assert np.all(np.abs(vis - (1 + np.sqrt(0.5)) / 2) < 0.09), (vis.min(), vis.max())
