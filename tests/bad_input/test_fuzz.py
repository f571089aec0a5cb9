"""Fuzzed file readers: truncations and byte flips of valid EXR, OBJ, PLY and GLB files give a
result or a HybridoccError -- never another exception, never a hang, never a large allocation;
and fuzzed non-finite and extreme parameters through the public API (render, Camera, Probe,
sample_probe, compute_ssao, filter_ao, shade_global) give a HybridoccError or a finite result,
never a crash (run in a subprocess).

Fast tier: a few examples per format; slow tier: many more.  Each example runs under a
10-second alarm and tracemalloc (which sees NumPy's allocations); the EXR and PLY readers
refuse sizes their headers announce before allocating (docs/errors.md)."""
import json
import math
import os
import signal
import subprocess
import sys
import tracemalloc
from pathlib import Path

import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import hybridocc as ho
from hybridocc.io import read_exr

SECONDS = 10
PEAK_BYTES = 256 * 2**20


def valid_files(folder):
    box = trimesh.creation.box((1.0, 2.0, 0.5))
    files = {}
    for ext in ("obj", "ply", "glb"):
        data = box.export(file_type=ext)
        files[ext] = data.encode() if isinstance(data, str) else bytes(data)
    ho.model.probe.save_probe(folder / "probe.exr", ho.default_probe(32))
    files["exr"] = (folder / "probe.exr").read_bytes()
    return files


@pytest.fixture(scope="module")
def originals(tmp_path_factory):
    return valid_files(tmp_path_factory.mktemp("fuzz"))


def mutations():
    flips = st.lists(st.tuples(st.floats(0.0, 1.0, exclude_max=True), st.integers(0, 255)), min_size=1, max_size=8)
    return st.one_of(st.tuples(st.just("truncate"), st.floats(0.0, 1.0, exclude_max=True)),
                     st.tuples(st.just("flip"), flips))


def mutate(data, mutation):
    kind, arg = mutation
    if kind == "truncate":
        return data[: int(arg * len(data))]
    out = bytearray(data)
    for where, value in arg:
        out[int(where * len(out))] = value
    return bytes(out)


def read(ext, path):
    if ext == "exr":
        ho.load_probe(path)
        read_exr(path)
    else:
        ho.load_scene(path)


class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang(f"a reader took more than {SECONDS} s")


def check_one(ext, data, mutation, folder):
    path = folder / f"fuzzed.{ext}"
    path.write_bytes(mutate(data, mutation))
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(SECONDS)
    tracemalloc.start()
    try:
        read(ext, path)
    except ho.HybridoccError as exc:
        assert "\n" not in str(exc), str(exc)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    assert peak < PEAK_BYTES, f"{ext} {mutation}: peak {peak / 2**20:.0f} MiB"


def fuzz(ext, count):
    @settings(max_examples=count, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(mutation=mutations())
    def run(originals, tmp_path, mutation):
        check_one(ext, originals[ext], mutation, tmp_path)
    return run


@pytest.mark.parametrize("ext", ["exr", "obj", "ply", "glb"])
def test_fuzzed_files_give_a_result_or_a_hybridocc_error(ext, originals, tmp_path):
    fuzz(ext, 12)(originals, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("ext", ["exr", "obj", "ply", "glb"])
def test_many_fuzzed_files_give_a_result_or_a_hybridocc_error(ext, originals, tmp_path):
    fuzz(ext, 500)(originals, tmp_path)


def test_the_originals_read_back(originals, tmp_path):
    for ext, data in originals.items():
        (tmp_path / f"good.{ext}").write_bytes(data)
        read(ext, tmp_path / f"good.{ext}")


# ---------------------------------------------------------------------------------------------
# Non-finite and extreme parameters through the public API (issue 29): each case gives a
# HybridoccError (one line) or a finite result -- never another exception, never a crash.  The
# cases run in one subprocess per batch, so a segfault fails the test instead of killing pytest.

REPO = Path(ho.__file__).resolve().parents[1]
EXTREMES = [math.nan, math.inf, -math.inf, 0.0, -0.0, 5e-324, 1e-300, 1e-30, 1e-6, 0.5, 359.999, 360.0, -1.5,
            1e16, 1e30, 1e300, 1.7976931348623157e308, -1e308]
#: what each parameter name exercises, in the subprocess (x is the value)
PARAMETERS = ["probe_rotation", "noise_radius", "shadow_bias", "ssao_radius", "crease_angle", "eye", "target", "up",
              "fov_y", "near", "far", "probe", "ssao", "ssao_bias", "ssao_depth", "global_bias", "global_noise"]

API_SCRIPT = r'''
import json, math, sys, traceback
import numpy as np
import hybridocc as ho
from hybridocc.model.probe import Probe
from hybridocc.stages.sampling import sample_probe

SMALL = dict(width=4, height=3, lights=2, shadow_resolution=4, ssao_samples=2)
CAM = ho.Camera((0.3, 1.0, 3.0), (0, 0, 0), width=4, height=3)
SCENE = ho.get_scene("plane")
G = ho.rasterize(SCENE, CAM)
LIGHTS = ho.Lights.single((0.0, 1.0, 0.0))

def camera(**change):
    entry = dict(eye=(0.3, 1.0, 3.0), target=(0.0, 0.0, 0.0), width=4, height=3)
    entry.update(change)
    return ho.Camera(**entry)

def run(name, x):
    if name in ("probe_rotation", "noise_radius", "shadow_bias", "ssao_radius", "crease_angle"):
        result = ho.render("plane", **SMALL, **{name: x})
        return [result[k] for k in ("final", "ao", "position")]
    if name in ("eye", "target", "up"):
        value = {"eye": (x, 1.0, 3.0), "target": (0.0, x, 0.0), "up": (x, 1.0, x)}[name]
        return [ho.render("plane", camera=camera(**{name: value}), **SMALL)[k] for k in ("final", "position")]
    if name in ("fov_y", "near", "far"):
        return [ho.render("plane", camera=camera(**{name: x}), **SMALL)[k] for k in ("final", "position", "ao")]
    if name == "probe":
        return [sample_probe(Probe(np.ones((2, 4, 3), np.float32), "latlong", rotation=x), 3).irradiance]
    if name == "ssao":
        return [ho.compute_ssao(G.depth, CAM, radius=x, samples=4)]
    if name == "ssao_bias":
        return [ho.compute_ssao(G.depth, CAM, radius=1.0, bias=x, samples=4)]
    if name == "ssao_depth":
        depth = np.array(G.depth)
        depth[1, 1] = x
        return [ho.compute_ssao(depth, CAM, samples=4), ho.filter_ao(np.ones_like(depth), depth, CAM)]
    if name in ("global_bias", "global_noise"):
        option = {"global_bias": "shadow_bias", "global_noise": "noise_radius"}[name]
        result = ho.shade_global(SCENE, G, CAM, LIGHTS, shadow_resolution=4, **{option: x})
        return [result.image, result.visibility]
    raise AssertionError(name)

for name, text in json.loads(sys.argv[1]):
    x = float(text)
    try:
        arrays = run(name, x)
    except ho.HybridoccError as exc:
        assert "\n" not in str(exc), (name, text, str(exc))
        print("refused", name, text, flush=True)
        continue
    except Exception:
        print("CRASH", name, text, traceback.format_exc().replace("\n", " | "), flush=True)
        sys.exit(1)
    bad = [i for i, a in enumerate(arrays) if not np.isfinite(np.asarray(a, np.float64)).all()]
    print(("NONFINITE " if bad else "ok ") + f"{name} {text} {bad}", flush=True)
'''


def run_api_cases(cases):
    """Run ``cases`` ((parameter, value) pairs) in one subprocess; assert each was refused or
    gave finite arrays, and the process ended normally."""
    payload = json.dumps([(name, repr(float(x))) for name, x in cases])
    done = subprocess.run([sys.executable, "-c", API_SCRIPT, payload], cwd=REPO, capture_output=True, text=True,
                          timeout=600, env=dict(os.environ, PYTHONPATH=str(REPO)))
    lines = done.stdout.splitlines()
    assert done.returncode == 0, (done.returncode, lines[-3:], done.stderr[-3000:])  # -11: a segfault
    assert len(lines) == len(cases), (len(lines), len(cases), done.stderr[-2000:])
    assert all(line.startswith(("ok ", "refused ")) for line in lines), [line for line in lines
                                                                         if not line.startswith(("ok", "refused"))]


def test_extreme_parameters_through_the_api_are_refused_or_finite():
    """Every parameter with every extreme value (NaN, +-inf, subnormal, 1e-300 .. 1.8e308)."""
    run_api_cases([(name, x) for name in PARAMETERS for x in EXTREMES])


def _fuzz_api(count):
    values = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True))

    @settings(max_examples=count, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
    @given(cases=st.lists(st.tuples(st.sampled_from(PARAMETERS), values), min_size=16, max_size=16))
    def run(cases):
        run_api_cases(cases)
    run()


def test_fuzzed_parameters_through_the_api_are_refused_or_finite():
    _fuzz_api(2)


@pytest.mark.slow
def test_many_fuzzed_parameters_through_the_api_are_refused_or_finite():
    _fuzz_api(40)
