"""Same bits under every NumPy dispatch level this CPU can emulate, and under Numba's generic CPU.

NumPy picks SIMD kernels (sorts, reductions, transcendentals) by the CPU's features; setting
``NPY_DISABLE_CPU_FEATURES`` makes a process behave as on a CPU without them.  Each level runs
in its own subprocess: the set-up data (built-in scenes and animations, lights, tables) in the
fast tier, the golden digests of tests/golden/digests.json in the slow tier.
"""
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
GOLDEN = json.loads((HERE.parent / "golden" / "digests.json").read_text())

try:
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
except ImportError:  # pragma: no cover - NumPy < 2
    from numpy.core._multiarray_umath import __cpu_dispatch__, __cpu_features__

#: x86-64 levels, lowest first; emulating one disables every dispatch target above it
X86_LEVELS = ["X86_V2", "X86_V3", "X86_V4"]


def dispatch_env(level):
    """The environment that makes NumPy dispatch as on a CPU of ``level`` (X86_V2 = baseline)."""
    above = {"X86_V2": ["X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR"],
             "X86_V3": ["X86_V4", "AVX512_ICL", "AVX512_SPR"], "X86_V4": ["AVX512_ICL", "AVX512_SPR"]}[level]
    disable = [f for f in above if f in __cpu_dispatch__ and __cpu_features__.get(f)]
    return {"NPY_DISABLE_CPU_FEATURES": " ".join(disable)} if disable else {}


def level_params():
    params = []
    for level in X86_LEVELS:
        if platform.machine().lower() not in ("x86_64", "amd64"):
            reason = f"NumPy's X86_* dispatch levels exist only on x86-64, not on {platform.machine()}"
        elif level != "X86_V2" and not __cpu_features__.get(level):
            reason = f"this CPU lacks {level}, so it cannot be emulated here"
        else:
            reason = None
        params.append(pytest.param(level, id=level, marks=[pytest.mark.skip(reason=reason)] if reason else []))
    return params


SETUP_SCRIPT = """
import hashlib, json, numpy as np
from hybridocc.scenes import BUILTIN_SCENES
from hybridocc.animation.builtin import BUILTIN_ANIMATIONS
from hybridocc.model.probe import default_probe
from hybridocc.stages.sampling import sample_probe
from hybridocc.stages.shading import noise_texture
from hybridocc.stages.ssao import ssao_kernel, dither_rotations
def d(a):
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()
out = {}
for name, build in BUILTIN_SCENES.items():
    s = build()
    out.update({f"{name}.{f}": d(getattr(s, f)) for f in ("vertices", "faces", "normals", "albedo")})
for name, build in BUILTIN_ANIMATIONS.items():
    s = build().frame(3)
    out.update({f"{name}@3.{f}": d(getattr(s, f)) for f in ("vertices", "faces", "normals", "albedo")})
lights = sample_probe(default_probe(), 128)
out.update({"lights.directions": d(lights.directions), "lights.irradiance": d(lights.irradiance),
            "noise": d(noise_texture(seed=3)), "ssao": d(ssao_kernel(16, seed=3)), "dither": d(dither_rotations(seed=3))})
from hybridocc.colour import srgb8_to_linear
from hybridocc.model.probe import Probe, lookup
rays = np.random.default_rng(3).standard_normal((100000, 3))  # the background layer's lookups
grid = Probe(np.arange(512 * 1024 * 3, dtype=np.float32).reshape(512, 1024, 3))
disc = Probe(np.arange(301 * 301 * 3, dtype=np.float32).reshape(301, 301, 3), "angular")
out.update({"lookup.latlong": d(lookup(grid.rotated(33.0), rays)), "lookup.angular": d(lookup(disc.rotated(33.0), rays)),
            "srgb8": d(srgb8_to_linear(np.arange(256, dtype=np.uint8)))})
print(json.dumps(out))
"""

GOLDEN_SCRIPT = """
import json, sys
sys.path.insert(0, sys.argv[1])
from configs import CONFIGS, compute
print(json.dumps({name: compute(name) for name, c in CONFIGS.items() if not c["slow"]}))
"""


def run_json(script, env_overrides, *args, timeout):
    env = {k: v for k, v in os.environ.items() if k not in ("NPY_DISABLE_CPU_FEATURES", "NUMBA_CPU_NAME")}
    env.update(env_overrides)
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=env,
                         timeout=timeout)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def setup_reference():
    """The set-up digests with every feature of this CPU enabled."""
    return run_json(SETUP_SCRIPT, {}, timeout=600)


@pytest.mark.parametrize("level", level_params())
def test_set_up_data_has_the_same_bits_at_every_dispatch_level(level, setup_reference):
    got = run_json(SETUP_SCRIPT, dispatch_env(level), timeout=600)
    assert sorted(k for k in setup_reference if got.get(k) != setup_reference[k]) == []


def test_the_baseline_emulation_really_changes_numpy_ties():
    """Guard against a no-op environment: trimesh's own crease grouping (an unstable argsort)
    orders a 40-section cylinder's faces differently under X86_V2 alone -- the dependency that
    hybridocc/model/crease.py removes."""
    if platform.machine().lower() not in ("x86_64", "amd64") or not __cpu_features__.get("X86_V3"):
        pytest.skip("needs an x86-64 CPU with X86_V3 to emulate a lower level")
    script = ("import json, numpy as np, trimesh; m = trimesh.creation.cylinder(radius=0.05, height=0.6, sections=40); "
              "s = trimesh.graph.smooth_shade(m, angle=np.radians(30), facet_minarea=None); "
              "from numpy._core._multiarray_umath import __cpu_features__ as f; "
              "print(json.dumps([f['X86_V3'], [list(map(int, c)) for c in s.metadata['original_components']]]))")
    base, full = run_json(script, dispatch_env("X86_V2"), timeout=120), run_json(script, {}, timeout=120)
    assert base[0] is False and full[0] is True
    assert base[1] != full[1] and sorted(map(sorted, base[1])) == sorted(map(sorted, full[1]))


def golden_env_params():
    params = [pytest.param(dispatch_env(level.values[0]), id=f"numpy-{level.values[0]}", marks=level.marks)
              for level in level_params()]
    params.append(pytest.param({"NUMBA_CPU_NAME": "generic"}, id="numba-generic"))
    return params


@pytest.mark.slow
@pytest.mark.parametrize("env", golden_env_params())
def test_golden_digests_hold_under_other_dispatch(env, tmp_path):
    env = dict(env, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache")) if "NUMBA_CPU_NAME" in env else env
    env = dict(env, HYBRIDOCC_CACHE_DIR=str(tmp_path / "scenes"))  # build the built-in scenes under this dispatch
    got = run_json(GOLDEN_SCRIPT, env, str(HERE.parent / "golden"), timeout=1800)
    for name, digests in got.items():
        expected = GOLDEN["configs"][name]["digests"]
        changed = sorted(k for k in expected if digests.get(k) != expected[k])
        assert not changed, f"{name}: {changed} differ under {env}"
