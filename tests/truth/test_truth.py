"""The ground truth (hybridocc.truth): exact shadows, energy, convergence, agreement with the global pass.

These tests need embreex (the ``truth`` extra, installed by ``make test``).  Without it they
FAIL -- CI must not pass by skipping them.  Only ``HYBRIDOCC_ALLOW_NO_EMBREE=1`` in the
environment turns the missing package into an explicit skip, for a machine that cannot install
it.
"""
import json
import os
import subprocess
import sys

import numpy as np
from helpers import pixel_area_on_ground, sphere_shadow_setup, top_camera

import hybridocc as ho
import pytest

from hybridocc.cli import main as cli_main

from hybridocc.model.camera import Camera, frame_bounds
from hybridocc.errors import ParameterError
from hybridocc.io import buffer_digest, read_exr
from hybridocc.stages.sampling import sample_probe
from hybridocc.pipeline import LAYERS
from hybridocc.model.probe import default_probe, uniform_probe
from hybridocc.stages.raster import rasterize
from hybridocc.scenes import plane_scene, sphere_scene
from hybridocc.stages.shading import shade_global

try:
    import embreex  # noqa: F401
except ImportError:  # pragma: no cover - exercised only on machines without the extra
    if os.environ.get("HYBRIDOCC_ALLOW_NO_EMBREE") == "1":
        pytest.skip("embreex missing and HYBRIDOCC_ALLOW_NO_EMBREE=1", allow_module_level=True)
    raise ImportError("tests/test_truth.py needs embreex: pip install -e '.[truth]' (make test does); "
                      "set HYBRIDOCC_ALLOW_NO_EMBREE=1 to skip these tests explicitly") from None

from hybridocc import truth  # noqa: E402
from hybridocc.scenes.study import fins_scene  # noqa: E402


def oblique_camera(width=96, height=72):
    return Camera((2.0, 3.0, 4.0), (0.0, 0.5, 0.0), fov_y=45.0, near=1.0, far=10.0, width=width, height=height)


@pytest.mark.parametrize("theta_deg", [45.0, 55.0])
def test_exact_shadow_of_a_sphere_is_the_analytic_ellipse(theta_deg):
    scene, light, cam, g, on_ground, expected = sphere_shadow_setup(theta_deg)
    out = truth.shade_lights_exact(scene, g, cam, light)
    assert set(np.unique(out["visibility"][on_ground])) == {0.0, 1.0}  # exact: no partial shadow
    shadow_area = (1.0 - out["visibility"][on_ground]).sum() * pixel_area_on_ground(cam)
    assert shadow_area == pytest.approx(expected, rel=0.01)


def test_global_pass_approaches_the_exact_visibility_as_the_shadow_maps_grow():
    scene = sphere_scene(ground_cells=16, subdivisions=4)
    cam = oblique_camera(128, 96)
    g = rasterize(scene, cam)
    lights = sample_probe(default_probe(64), 16)
    exact = truth.shade_lights_exact(scene, g, cam, lights)
    errors = []
    for res in (32, 128, 512, 2048):
        approx = shade_global(scene, g, cam, lights, shadow_resolution=res, noise_radius=0.0)
        errors.append(float(np.abs(approx.image - exact["global"]).mean()))
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.25 * errors[0]


def test_lights_level_on_an_unoccluded_plane_is_albedo_times_radiance():
    radiance, albedo = 2.0, 0.8
    scene = plane_scene(size=4.0)
    cam = top_camera(height=4.0, size=64)
    g = rasterize(scene, cam)
    for n in (256, 1024):
        out = truth.shade_lights_exact(scene, g, cam, sample_probe(uniform_probe(radiance, width=256), n))
        assert g.covered.mean() > 0.5
        np.testing.assert_allclose(out["global"][g.covered], albedo * radiance, rtol=0.01)
        assert (out["visibility"][g.covered] == 1.0).all()


def test_probe_level_on_an_unoccluded_plane_is_albedo_times_radiance():
    radiance, albedo = 2.0, 0.8
    scene = plane_scene(size=4.0)
    cam = top_camera(height=4.0, size=32)
    g = rasterize(scene, cam)
    out = truth.shade_probe_exact(scene, g, cam, uniform_probe(radiance, width=128), samples=256)
    np.testing.assert_allclose(out["global"][g.covered].mean(axis=0), albedo * radiance, rtol=0.002)
    np.testing.assert_allclose(out["global"][g.covered], albedo * radiance, rtol=0.03)
    assert (out["visibility"][g.covered] == 1.0).all()
    assert out["relative_stderr"] < 0.01


def test_probe_level_samples_inside_the_texels_of_an_angular_map():
    from hybridocc.model.probe import Probe, lookup

    side = 32
    index = np.arange(side * side, dtype=np.float32).reshape(side, side)
    probe = Probe(np.stack([index + 1, index + 1, index + 1], -1), "angular")
    from hybridocc.truth import _kernels
    from hybridocc.truth.probe_level import _probe_table

    table = _probe_table(probe)
    m = 4096
    directions = np.empty((m, 3), np.float32)
    strata, cosines, counts = np.empty(m, np.int64), np.empty(m), np.empty(1, np.int64)
    _kernels.sample_probe_rays(np.zeros(1, np.int64), np.array([[0.0, 1.0, 0.0]], np.float32), 0, m, 0, table,
                               directions, strata, cosines, counts)
    found = lookup(probe, directions.astype(np.float64))[:, 0].astype(np.int64) - 1
    assert (found == table.texel[strata]).mean() > 0.999  # float32 directions may cross a texel edge
    # and a constant angular probe lights an open plane like albedo x radiance
    scene = plane_scene(size=4.0)
    cam = top_camera(height=4.0, size=24)
    g = rasterize(scene, cam)
    out = truth.shade_probe_exact(scene, g, cam, Probe(np.full((64, 64, 3), 2.0, np.float32), "angular"), samples=256)
    np.testing.assert_allclose(out["global"][g.covered].mean(axis=0), 0.8 * 2.0, rtol=0.002)


def test_truth_and_global_pass_agree_bit_for_bit_on_unoccluded_ground():
    scene = sphere_scene(ground_cells=16, subdivisions=3)
    cam = oblique_camera()
    g = rasterize(scene, cam)
    lights = sample_probe(default_probe(64), 37)
    exact = truth.shade_lights_exact(scene, g, cam, lights)
    approx = shade_global(scene, g, cam, lights, shadow_resolution=256)
    both_lit = g.covered & (exact["visibility"] == 1.0) & (approx.visibility == 1.0)
    assert both_lit.sum() > 0.3 * g.covered.sum()
    assert exact["global"][both_lit].tobytes() == approx.image[both_lit].tobytes()
    assert (exact["global"][~g.covered] == 0).all() and (exact["visibility"][~g.covered] == 1).all()
    # and the unshadowed pass is the global pass wherever nothing is in shadow
    unshadowed = truth.unshadowed_global(g, cam, lights)
    assert unshadowed[both_lit].tobytes() == approx.image[both_lit].tobytes()
    assert exact["unshadowed"].tobytes() == unshadowed.tobytes()
    assert (exact["global"] <= unshadowed).all()


def test_probe_level_converges_and_its_error_estimate_is_honest():
    scene = sphere_scene(ground_cells=16, subdivisions=3)
    cam = oblique_camera(64, 48)
    g = rasterize(scene, cam)
    probe = default_probe(128)
    caster = truth.RayCaster(scene)
    runs = {m: truth.shade_probe_exact(scene, g, cam, probe, samples=m, caster=caster) for m in (32, 64, 128, 256, 512)}
    ms = sorted(runs)
    diffs = [float(np.sqrt(np.mean((runs[b]["global"] - runs[a]["global"]) ** 2))) for a, b in zip(ms, ms[1:])]
    assert all(x > y for x, y in zip(diffs, diffs[1:])), diffs  # the N vs 2N difference shrinks
    errs = [runs[m]["relative_stderr"] for m in ms]
    assert all(x > y for x, y in zip(errs, errs[1:])), errs
    assert errs[-1] < 0.3 * errs[0]  # at least ~1/sqrt(M); stratification does better
    # the estimate predicts the actual error of M = 32 against M = 512 (a proxy for the limit)
    rms = float(np.sqrt(np.mean(runs[512]["global"][g.covered] ** 2)))
    actual = float(np.sqrt(np.mean((runs[32]["global"] - runs[512]["global"])[g.covered] ** 2))) / rms
    assert 0.5 * errs[0] < actual < 2.0 * errs[0]


def test_probe_level_converges_to_the_lights_level_with_many_lights():
    scene = sphere_scene(ground_cells=16, subdivisions=3)
    cam = oblique_camera(48, 36)
    g = rasterize(scene, cam)
    probe = uniform_probe(1.0, width=128)
    caster = truth.RayCaster(scene)
    b = truth.shade_probe_exact(scene, g, cam, probe, samples=1024, caster=caster)
    a = truth.shade_lights_exact(scene, g, cam, sample_probe(probe, 4096), caster=caster)
    rel = np.sqrt(np.mean((a["global"] - b["global"]) ** 2)) / np.sqrt(np.mean(b["global"] ** 2))
    assert rel < 0.01


def test_results_do_not_depend_on_batch_size_or_threads():
    scene = sphere_scene(ground_cells=8, subdivisions=3)
    cam = oblique_camera(40, 30)
    g = rasterize(scene, cam)
    probe = default_probe(64)
    lights = sample_probe(probe, 19)
    ref_a = truth.shade_lights_exact(scene, g, cam, lights)
    ref_b = truth.shade_probe_exact(scene, g, cam, probe, samples=64)
    for batch, threads in ((1024, 1), (5000, 2), (1 << 16, 3)):
        caster = truth.RayCaster(scene, threads=threads)
        a = truth.shade_lights_exact(scene, g, cam, lights, ray_batch=batch, caster=caster)
        b = truth.shade_probe_exact(scene, g, cam, probe, samples=64, ray_batch=batch, caster=caster)
        for key in ("global", "visibility", "unshadowed"):
            assert a[key].tobytes() == ref_a[key].tobytes()
            assert b[key].tobytes() == ref_b[key].tobytes()
        assert b["stderr"].tobytes() == ref_b["stderr"].tobytes()
    other_seed = truth.shade_probe_exact(scene, g, cam, probe, samples=64, seed=1)
    assert other_seed["global"].tobytes() != ref_b["global"].tobytes()


def test_a_pixel_with_more_rays_than_the_batch_still_fits():
    scene = sphere_scene(ground_cells=4, subdivisions=2)
    cam = oblique_camera(8, 6)
    g = rasterize(scene, cam)
    probe = default_probe(32)
    lights = sample_probe(probe, 3000)
    for level, run in (("lights", lambda b: truth.shade_lights_exact(scene, g, cam, lights, ray_batch=b)),
                       ("probe", lambda b: truth.shade_probe_exact(scene, g, cam, probe, samples=3000, ray_batch=b))):
        assert run(1024)["global"].tobytes() == run(1 << 22)["global"].tobytes(), level


def test_tolerance_doubles_the_samples_until_met():
    scene = sphere_scene(ground_cells=8, subdivisions=3)
    cam = oblique_camera(32, 24)
    g = rasterize(scene, cam)
    out = truth.shade_probe_exact(scene, g, cam, default_probe(64), samples=16, tolerance=0.01, max_samples=4096)
    history = out["history"]
    assert [m for m, _ in history] == [16 * 2**k for k in range(len(history))] and len(history) > 1
    assert history[-1][1] <= 0.01 and all(e > 0.01 for _, e in history[:-1])
    assert out["samples"] == history[-1][0]


def test_thin_fins_scene_shows_light_bleeding_at_low_shadow_resolution():
    scene = fins_scene()
    cam = frame_bounds(scene.bounds, 160, 120)
    g = rasterize(scene, cam)
    lights = sample_probe(default_probe(128), 32)
    exact = truth.shade_lights_exact(scene, g, cam, lights)
    bleeding = {}
    for res in (128, 1024):
        approx = shade_global(scene, g, cam, lights, shadow_resolution=res)
        bleeding[res] = int((approx.visibility > exact["visibility"] + 0.1).sum())
    assert bleeding[128] > 50 and bleeding[128] > 3 * bleeding[1024], bleeding


def test_render_truth_writes_the_render_layer_layout(tmp_path):
    result = truth.render_truth("sphere", level="lights", lights=8, width=48, height=36)
    assert set(LAYERS) <= set(result.buffers) and set(truth.EXTRA_LAYERS) <= set(result.buffers)
    np.testing.assert_array_equal(result["final"], result["global"])
    assert (result["ao"] == 1).all()
    manifest = ho.write_truth(result, tmp_path / "t")
    assert sorted(p.name for p in (tmp_path / "t").iterdir()) == ["buffers.exr", "final.png", "manifest.json",
                                                                  "truth_extra.exr"]
    layers = read_exr(tmp_path / "t" / "buffers.exr")
    assert set(layers) == set(LAYERS)
    for name in LAYERS:
        assert manifest["buffers"][name]["sha256"] == buffer_digest(layers[name])
    assert set(read_exr(tmp_path / "t" / "truth_extra.exr")) == set(truth.EXTRA_LAYERS)
    saved = json.loads((tmp_path / "t" / "manifest.json").read_text())
    assert saved["format"] == "hybridocc-truth" and saved["settings"]["level"] == "lights"
    assert saved["truth"]["ray_offset"] > 0 and saved["lights"]["count"] == 8
    # the G-buffer layers are the render's, so `hybridocc compare` lines them up
    from hybridocc.pipeline import render

    r = render("sphere", width=48, height=36, lights=8, shadow_resolution=64, ssao_samples=8)
    for name in ("depth", "normal", "albedo", "position", "triangle_id"):
        assert r[name].tobytes() == result[name].tobytes(), name


def test_cli_truth_and_one_line_errors(tmp_path):
    out = tmp_path / "cli"
    assert cli_main(["truth", "fins", "--level", "probe", "--samples", "16", "--width", "40", "--height", "30",
                       "--quiet", "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["settings"]["samples"] == 16 and manifest["truth"]["samples_per_pixel"] == 32
    assert manifest["inputs"]["scene"]["source"] == "builtin:fins"
    for args, message in ((["--samples", "0"], "samples"), (["--repeats", "1"], "repeats"),
                          (["missing.obj"], "not found"), (["--ray-offset", "-1"], "ray_offset")):
        bad = tmp_path / "never"
        result = subprocess.run([sys.executable, "-m", "hybridocc.cli", "truth", *args, "--width", "8", "--height",
                                 "8", "--quiet", "--out", str(bad)], capture_output=True, text=True, cwd=tmp_path)
        lines = result.stderr.strip().splitlines()
        assert result.returncode == 2 and len(lines) == 1 and message in lines[0], result.stderr
        assert lines[0].startswith("hybridocc: error:") and not bad.exists()


def test_missing_embreex_is_a_clear_hybridocc_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "embreex", None)
    monkeypatch.setitem(sys.modules, "embreex.rtcore_scene", None)
    with pytest.raises(truth.TruthDependencyError, match=r"hybridocc\[truth\]"):
        truth.RayCaster(plane_scene())


def test_error_metrics():
    rng = np.random.default_rng(0)
    ref = rng.uniform(0.5, 1.0, (32, 32, 3))
    m = truth.error_metrics(ref, ref)
    assert m["rel_rmse"] == 0 and m["mae"] == 0 and m["ssim"] == pytest.approx(1.0)
    m = truth.error_metrics(1.1 * ref, ref)
    assert m["rel_rmse"] == pytest.approx(0.1) and m["rel_mae"] == pytest.approx(0.1)
    assert m["mae"] == pytest.approx(0.1 * ref.mean()) and m["ssim"] < 1
    with pytest.raises(ParameterError):
        truth.error_metrics(ref[..., 0], ref[..., 0])
