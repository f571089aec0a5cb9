"""Fuzzed file readers: truncations and byte flips of valid EXR, OBJ, PLY and GLB files give a
result or a HybridoccError -- never another exception, never a hang, never a large allocation.

Fast tier: a few examples per format; slow tier: many more.  Each example runs under a
10-second alarm and tracemalloc (which sees NumPy's allocations); the EXR and PLY readers
refuse sizes their headers announce before allocating (docs/errors.md)."""
import signal
import tracemalloc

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
