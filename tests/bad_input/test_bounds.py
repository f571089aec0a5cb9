"""Memory safety: every kernel runs once with Numba's bounds checking on, over the hostile cases.

``NUMBA_BOUNDSCHECK=1`` turns every array access of every kernel into a checked one (an
IndexError instead of a read or write past the end).  The subprocess gets a fresh
``NUMBA_CACHE_DIR`` under tmp_path, so the bounds-checked machine code never enters the
shared cache that every other test and render loads.  Cases: probe rotations far beyond 360
degrees, the smallest and largest accepted camera planes, fields of view and parameters, 1 x 1
images, one light, shadow resolution 1, 4096 lights, 1 x 1 probes, supersampling, textures,
scenes with degenerate triangles, and both truth levels.  Compiling every kernel with bounds
checks costs about a minute, so this is ``slow``."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

import hybridocc as ho

REPO = Path(ho.__file__).resolve().parents[1]

SCRIPT = r'''
import math, sys
import numpy as np
import hybridocc as ho
from hybridocc.model.probe import Probe
from hybridocc.stages.sampling import sample_probe
from hybridocc.truth import render_truth

def finite(result, name):
    for layer in ("final", "global", "visibility", "ao", "ao_raw", "depth", "normal", "position"):
        pixels = np.asarray(result[layer])
        assert np.isfinite(pixels).all(), (name, layer)

def case(name, scene="sphere", **settings):
    base = dict(width=6, height=4, lights=3, shadow_resolution=8, ssao_samples=2)
    base.update(settings)
    finite(ho.render(scene, **base), name)
    print("ok", name, flush=True)

# degenerate triangles beside drawable ones: zero area, collinear, repeated corners, a sliver
v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [3, 0, 0], [4, 0, 0], [0, 0, 1],
              [1, 1e-7, 0], [1e-30, 0, 1e-30]], np.float32)
f = np.array([[0, 1, 2], [3, 4, 5], [6, 6, 6], [0, 0, 1], [0, 1, 7], [0, 8, 2], [0, 2, 6]], np.int32)
odd = ho.Scene(v, f, np.tile([0, 0, 1], (len(v), 1)), np.full((len(v), 3), 0.5), name="odd")
eye = (0.3, 0.6, 3.0)
for r in (1e307, -1e307, 1e300, 720.0, 359.99999999999994):
    case(f"rotation {r}", probe_rotation=r, background=True)
case("1x1, one light, map 1", width=1, height=1, lights=1, shadow_resolution=1)
case("4096 lights", width=2, height=2, lights=4096, shadow_resolution=1)
case("supersample", width=3, height=2, supersample=3, shadow_resolution=4)
case("degenerate triangles", scene=odd, shadow_resolution=16, width=16, height=12)
case("huge parameters", noise_radius=1e300, shadow_bias=1e300, ssao_radius=1e300)
case("tiny parameters", noise_radius=5e-324, shadow_bias=0.0, ssao_radius=5e-324)
case("tall 1 x 4096", width=1, height=4096, shadow_resolution=2, lights=1)
from hybridocc.model.camera import MAX_FAR, MAX_FAR_NEAR_RATIO, MIN_FOV_Y, MIN_NEAR  # the accepted extremes
cameras = {
    "narrowest fov": ho.Camera(eye, (0, 0, 0), fov_y=MIN_FOV_Y, width=5, height=3),
    "widest fov": ho.Camera(eye, (0, 0, 0), fov_y=np.nextafter(179.0, 0.0), width=5, height=3),
    "deepest planes": ho.Camera(eye, (0, 0, 0), near=0.1, far=0.1 * MAX_FAR_NEAR_RATIO, width=5, height=3),
    "farthest planes": ho.Camera(eye, (0, 0, 0), near=MAX_FAR / MAX_FAR_NEAR_RATIO, far=MAX_FAR, width=5, height=3),
    "nearest planes": ho.Camera(eye, (0, 0, 0), near=MIN_NEAR, far=MIN_NEAR * 2, width=5, height=3),
    "distant eye": ho.Camera((1e28, 1e28, -1e28), (0, 0, 0), far=1e30, near=1e29, width=5, height=3),
    "wide image": ho.Camera(eye, (0, 0, 0), fov_y=178.0, width=4096, height=1),
}
for name, camera in cameras.items():
    finite(ho.render("sphere", camera=camera, lights=2, shadow_resolution=4, ssao_samples=2, background=True), name)
    print("ok", name, flush=True)
case("texture", scene=sys.argv[1], shadow_resolution=8)
for layout, shape in (("latlong", (1, 1)), ("angular", (1, 1)), ("latlong", (1, 2)), ("angular", (3, 3))):
    for r in (0.0, 1e307):
        lights = sample_probe(Probe(np.ones(shape + (3,), np.float32), layout, rotation=r), 5)
        assert np.isfinite(lights.irradiance).all()
print("ok probes", flush=True)
for level in ("lights", "probe"):
    for r in (0.0, 1e307):
        truth = render_truth("plane", level=level, lights=2, samples=8, width=3, height=2, probe_rotation=r)
        assert np.isfinite(truth["final"]).all() and truth["final"].max() > 0, (level, r)
    print("ok truth", level, flush=True)
print("done", flush=True)
'''


@pytest.mark.slow
def test_every_kernel_stays_in_bounds_on_hostile_input(tmp_path):
    env = dict(os.environ, NUMBA_BOUNDSCHECK="1", NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"),
               PYTHONPATH=str(REPO), HYBRIDOCC_CACHE_DIR=str(tmp_path / "scene-cache"))
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(REPO / "data" / "tiles.glb")], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=1200)
    tail = (done.stdout[-1500:], done.stderr[-4000:])
    assert "IndexError" not in done.stderr, tail
    assert done.returncode == 0 and done.stdout.rstrip().endswith("done"), tail
