"""Tests of hybridocc.lights: Fibonacci directions, texel assignment, energy, validation."""
import sys

import numba
import numpy as np
import pytest

from hybridocc import Lights, Probe, default_probe, fibonacci_directions, probe_integral, sample_probe, uniform_probe
from hybridocc.errors import ParameterError, ProbeError
from hybridocc.model.lights import MAX_LIGHTS
from hybridocc.model.probe import sun_direction, texel_directions, texel_solid_angles
from hybridocc.stages.sampling import texel_owners

#: the module that defines sample_probe: its texel-owner cache (_owner_cache) and its limits
L = sys.modules[sample_probe.__module__]


def brute_force_owners(probe, directions):
    t = texel_directions(probe).reshape(-1, 1, 3)
    lights = np.asarray(directions)[None]
    dots = (t[..., 0] * lights[..., 0] + t[..., 1] * lights[..., 1]) + t[..., 2] * lights[..., 2]
    owners = np.argmax(dots, axis=1)  # first maximum = lowest index on ties
    owners[texel_solid_angles(probe).ravel() == 0] = -1
    return owners.reshape(probe.shape)


def random_probe(layout, seed=0):
    rng = np.random.default_rng(seed)
    shape = (24, 48, 3) if layout == "latlong" else (31, 31, 3)
    return Probe(rng.random(shape) * rng.choice([0.0, 1.0, 30.0], size=shape), layout)


PROBES = {
    "default": lambda: default_probe(128),
    "uniform": lambda: uniform_probe((0.3, 1.0, 2.5), width=64),
    "random-latlong": lambda: random_probe("latlong"),
    "random-angular": lambda: random_probe("angular"),
    "uniform-angular": lambda: Probe(np.ones((40, 40, 3)), "angular"),
}


# ---------------------------------------------------------------------------------------------
# Fibonacci lattice

@pytest.mark.parametrize("n", [1, 2, 7, 128, 1000, 4096])
def test_fibonacci_directions_are_unit_distinct_deterministic(n):
    d = fibonacci_directions(n)
    assert d.shape == (n, 3) and d.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
    assert len(np.unique(d, axis=0)) == n
    np.testing.assert_array_equal(d, fibonacci_directions(n))
    i = np.arange(n)
    np.testing.assert_allclose(d[:, 1], 1 - (2 * i + 1) / n, atol=1e-15)   # equal-area bands


@pytest.mark.parametrize("n", [100, 512, 4096])
def test_fibonacci_directions_are_uniform(n):
    d = fibonacci_directions(n)
    assert np.all(np.abs(d.mean(axis=0)) < 1.0 / n)
    # every octant gets its share
    octant = (d[:, 0] > 0) * 4 + (d[:, 1] > 0) * 2 + (d[:, 2] > 0)
    counts = np.bincount(octant, minlength=8)
    assert np.all(np.abs(counts - n / 8) < 2 * np.sqrt(n) + 2)


def test_fibonacci_golden_angle_and_single_direction():
    np.testing.assert_array_equal(fibonacci_directions(1), [[0.0, 0.0, -1.0]])
    d = fibonacci_directions(64)
    phi = np.arctan2(d[:, 0], -d[:, 2])
    step = np.mod(np.diff(phi), 2 * np.pi)
    golden = (1 + np.sqrt(5)) / 2
    np.testing.assert_allclose(step, 2 * np.pi * (2 - golden), atol=1e-12)


@pytest.mark.parametrize("n", [0, -1, MAX_LIGHTS + 1, 2.5, 3.0, True, "8", None])
def test_bad_light_counts(n):
    with pytest.raises(ParameterError):
        fibonacci_directions(n)
    with pytest.raises(ParameterError):
        sample_probe(uniform_probe(width=8), n)


def test_numpy_integer_count_is_fine():
    assert len(sample_probe(uniform_probe(width=8), np.int64(5))) == 5


# ---------------------------------------------------------------------------------------------
# Lights

def test_lights_validation():
    good = fibonacci_directions(3)
    lights = Lights(good, np.ones((3, 3)))
    assert len(lights) == 3 and lights.directions.dtype == np.float64
    with pytest.raises(ValueError):
        lights.irradiance[0, 0] = 5.0  # read-only
    for directions, irradiance, word in [
        (good[:, :2], np.ones((3, 2)), "shape"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "number of lights"),
        (fibonacci_directions(MAX_LIGHTS).repeat(2, axis=0)[:MAX_LIGHTS + 1], np.ones((MAX_LIGHTS + 1, 3)),
         "number of lights"),
        (good * 1.001, np.ones((3, 3)), "unit"),
        (np.where(np.eye(3, dtype=bool), np.nan, 0.0), np.ones((3, 3)), "finite"),
        (good, np.ones((3, 1)), "shape"),
        (good, -np.ones((3, 3)), ">= 0"),
        (good, np.full((3, 3), np.inf), "finite"),
    ]:
        with pytest.raises(ParameterError, match=word):
            Lights(directions, irradiance)


def test_unit_tolerance_is_1e9():
    d = np.array([[0.0, 1.0 + 5e-10, 0.0]])
    Lights(d, np.ones((1, 3)))
    with pytest.raises(ParameterError, match="unit"):
        Lights(np.array([[0.0, 1.0 + 2e-9, 0.0]]), np.ones((1, 3)))


def test_single_light():
    light = Lights.single((0, 2, 0), 3.0)
    assert len(light) == 1
    np.testing.assert_array_equal(light.directions, [[0.0, 1.0, 0.0]])
    np.testing.assert_array_equal(light.irradiance, [[3.0, 3.0, 3.0]])
    np.testing.assert_array_equal(Lights.single((1, 0, 0), (1, 2, 3)).irradiance, [[1.0, 2.0, 3.0]])
    for direction, irradiance in [((0, 0, 0), 1.0), ((1, 0), 1.0), ((np.nan, 1, 0), 1.0),
                                  ((0, 1, 0), -1.0), ((0, 1, 0), (1, 2))]:
        with pytest.raises(ParameterError):
            Lights.single(direction, irradiance)


# ---------------------------------------------------------------------------------------------
# assignment

@pytest.mark.parametrize("name", ["default", "random-angular"])
@pytest.mark.parametrize("n", [1, 2, 7, 128, 1000])
def test_owners_are_the_largest_dot_product(name, n):
    probe = PROBES[name]()
    directions = fibonacci_directions(n)
    np.testing.assert_array_equal(texel_owners(probe, directions), brute_force_owners(probe, directions))


def test_owners_for_arbitrary_directions():
    rng = np.random.default_rng(11)
    probe = uniform_probe(width=64)
    for n in (3, 50, 600):
        d = rng.normal(size=(n, 3))
        d /= np.linalg.norm(d, axis=1)[:, None]
        d[: n // 3, 1] = d[0, 1]                      # many lights sharing one y
        d /= np.linalg.norm(d, axis=1)[:, None]
        np.testing.assert_array_equal(texel_owners(probe, d), brute_force_owners(probe, d))


def test_ties_go_to_the_lowest_light_index():
    probe = Probe(np.ones((5, 5, 3)), "angular")     # centre texel is exactly (0, 0, -1)
    for lights in ([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]], [[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]],
                   [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]):
        assert texel_owners(probe, np.array(lights))[2, 2] == 0
    duplicated = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    owners = texel_owners(probe, duplicated)
    assert 2 not in owners                                # an exact duplicate never wins


def test_texels_outside_the_angular_disc_have_no_owner():
    probe = Probe(np.ones((6, 6, 3)), "angular")
    owners = texel_owners(probe, fibonacci_directions(5))
    np.testing.assert_array_equal(owners == -1, texel_solid_angles(probe) == 0)


def test_assignment_does_not_depend_on_thread_count():
    """Every thread count runs the nearest-light kernel itself -- the owner cache is emptied
    before each sampling and must hold one entry after it, and ``texel_owners`` never uses it --
    and all give the same owners and irradiance bits.  (Sampling the same probe twice without
    emptying the cache would answer the second call from it: no kernel, nothing compared.)"""
    available = numba.config.NUMBA_NUM_THREADS
    counts = sorted({1, 2, 3, available} & set(range(1, available + 1)))
    if len(counts) < 2:
        pytest.skip("Numba has a single thread here: no second thread count to compare")
    cases = [(default_probe(128), 300), (random_probe("angular").rotated(21.0), 97)]
    before = numba.get_num_threads()
    results = {}
    try:
        for threads in counts:
            numba.set_num_threads(threads)
            for index, (probe, n) in enumerate(cases):
                L._owner_cache.clear()
                lights = sample_probe(probe, n)
                assert len(L._owner_cache) == 1, "the sampling did not compute the owners itself"
                owners = texel_owners(probe, fibonacci_directions(n))
                results[threads, index] = (lights.irradiance.tobytes(), lights.directions.tobytes(), owners)
    finally:
        numba.set_num_threads(before)
        L._owner_cache.clear()
    for index, (probe, n) in enumerate(cases):
        irradiance, directions, owners = results[counts[0], index]
        assert 0 < len(np.unique(owners[owners >= 0])) <= n  # a real assignment, not a constant
        for threads in counts[1:]:
            other = results[threads, index]
            np.testing.assert_array_equal(other[2], owners, err_msg=f"owners, {threads} threads vs {counts[0]}")
            assert other[0] == irradiance, f"irradiance bits, {threads} threads vs {counts[0]}"
            assert other[1] == directions


# ---------------------------------------------------------------------------------------------
# energy

@pytest.mark.parametrize("name", sorted(PROBES))
@pytest.mark.parametrize("n", [1, 7, 128, 4096])
def test_lights_conserve_the_probe_integral(name, n):
    probe = PROBES[name]()
    lights = sample_probe(probe, n)
    assert len(lights) == n and np.all(lights.irradiance >= 0)
    total = probe_integral(probe)
    np.testing.assert_allclose(lights.irradiance.sum(axis=0), total, rtol=1e-13, atol=0)
    if n == 1:
        np.testing.assert_array_equal(lights.irradiance[0], total)  # the very same sum


def test_each_light_gets_its_cell():
    probe = PROBES["random-latlong"]()
    lights = sample_probe(probe, 50)
    owners = texel_owners(probe, lights.directions)
    weights = probe.radiance.astype(np.float64) * texel_solid_angles(probe)[..., None]
    for j in (0, 17, 49):
        np.testing.assert_allclose(lights.irradiance[j], weights[owners == j].sum(axis=0), rtol=1e-13)


@pytest.mark.parametrize("n", [256, 1024])
def test_uniform_probe_cosine_integral_is_pi_l(n):
    radiance = 1.7
    lights = sample_probe(uniform_probe(radiance, width=256), n)
    rng = np.random.default_rng(4)
    normals = np.vstack([[0.0, 1.0, 0.0], rng.normal(size=(5, 3))])
    normals /= np.linalg.norm(normals, axis=1)[:, None]
    for normal in normals:
        e = (lights.irradiance[:, 0] * np.maximum(0.0, lights.directions @ normal)).sum()
        assert abs(e / (np.pi * radiance) - 1.0) < 0.01


def test_more_lights_than_texels():
    probe = uniform_probe(width=4)                      # 8 texels
    lights = sample_probe(probe, 64)
    assert np.count_nonzero(lights.irradiance[:, 0]) <= 8
    np.testing.assert_allclose(lights.irradiance.sum(axis=0), probe_integral(probe), rtol=1e-14)


@pytest.mark.parametrize("n", [4, 16, 128])
def test_sun_goes_to_the_light_nearest_the_sun(n):
    # for these n the 2.5 deg sun disc lies inside the cell of the light nearest to the sun
    probe = default_probe(256)
    lights = sample_probe(probe, n)
    nearest = int(np.argmax(lights.directions @ sun_direction()))
    sun = probe.radiance[..., 0] > 50
    assert np.all(texel_owners(probe, lights.directions)[sun] == nearest)
    assert int(np.argmax(lights.irradiance[:, 0])) == nearest


@pytest.mark.parametrize("n", [512, 4096])
def test_sun_split_between_the_lights_nearest_the_sun(n):
    # with small cells the sun straddles a few: they are the lights nearest to the sun, and
    # the brightest light is one of them
    probe = default_probe(256)
    lights = sample_probe(probe, n)
    sun = probe.radiance[..., 0] > 50
    owners = np.unique(texel_owners(probe, lights.directions)[sun])
    by_distance = np.argsort(-(lights.directions @ sun_direction()))
    assert set(owners) <= set(by_distance[:6]) and by_distance[0] in owners
    assert int(np.argmax(lights.irradiance[:, 0])) in owners


def test_sample_probe_wants_a_probe():
    with pytest.raises(ProbeError):
        sample_probe(np.ones((4, 8, 3)), 4)
    with pytest.raises(ParameterError):
        texel_owners(uniform_probe(width=8), np.ones((2, 2)))


def _cold_sample(probe, n):
    """sample_probe with the owner cache emptied first (what a fresh process computes)."""
    L._owner_cache.clear()
    return sample_probe(probe, n)


def test_a_second_sampling_reuses_the_owners_and_gives_the_same_bits():
    probe = default_probe(width=128)
    cold = _cold_sample(probe, 37)
    warm = sample_probe(probe, 37)
    assert warm.irradiance.tobytes() == cold.irradiance.tobytes()
    assert warm.directions.tobytes() == cold.directions.tobytes()


def test_owners_are_shared_by_geometry_never_by_radiance_or_rotation():
    """Two probes of one layout and size share owners, yet each keeps its own energy (the
    lights sum to the probe's integral); a turned probe or another light count gets its own."""
    sky = default_probe(width=128)
    rng = np.random.default_rng(3)
    other = Probe(rng.random(sky.radiance.shape).astype(np.float32), "latlong")
    _cold_sample(sky, 16)
    for probe in (other, sky):
        lights = sample_probe(probe, 16)
        assert len(L._owner_cache) == 1  # the second and third samplings were hits
        assert np.allclose(lights.irradiance.sum(axis=0), probe_integral(probe), rtol=1e-12)
    for probe, n in ((sky.rotated(30.0), 16), (sky, 17)):
        assert sample_probe(probe, n).irradiance.tobytes() == _cold_sample(probe, n).irradiance.tobytes()


def test_the_owner_cache_is_bounded():
    L._owner_cache.clear()
    probe = default_probe(width=64)
    for n in range(1, L.OWNER_CACHE_ENTRIES + 3):
        sample_probe(probe, n)
    assert len(L._owner_cache) == L.OWNER_CACHE_ENTRIES
    big = Probe(np.zeros((1025, 1026, 3), np.float32), "latlong")  # over OWNER_CACHE_TEXELS: not kept
    sample_probe(big, 4)
    assert all(key[1:3] != (1025, 1026) for key in L._owner_cache)


@pytest.mark.parametrize("name", ["random-latlong", "random-angular", "default"])
@pytest.mark.parametrize("band_texels", [1, 47, 4 * 48, 10**9])
def test_the_band_size_changes_no_bit(monkeypatch, name, band_texels):
    """A probe too large for the owner cache is assigned and summed a band of rows at a time:
    bands of one row, of rows that do not divide the height, or the whole probe give the same
    owners and irradiance bits as the cached path's single pass, and keep the probe's energy."""
    probe = PROBES[name]().rotated(17.0)
    directions = fibonacci_directions(23)
    L._owner_cache.clear()
    whole = sample_probe(probe, 23)  # cached path: one pass over every texel
    owners = brute_force_owners(probe, directions)
    monkeypatch.setattr(L, "OWNER_CACHE_TEXELS", 0)  # every probe is "large"
    monkeypatch.setattr(L, "OWNER_BAND_TEXELS", band_texels)
    L._owner_cache.clear()
    banded = sample_probe(probe, 23)
    assert banded.irradiance.tobytes() == whole.irradiance.tobytes()
    np.testing.assert_array_equal(texel_owners(probe, directions), owners)
    assert np.allclose(banded.irradiance.sum(axis=0), probe_integral(probe), rtol=1e-12)
    assert not L._owner_cache  # a large probe's owners are not kept


@pytest.mark.parametrize("layout", ["latlong", "angular"])
def test_rows_of_texel_directions_and_solid_angles_are_those_rows_of_the_whole(layout):
    probe = random_probe(layout).rotated(33.0)
    height = probe.shape[0]
    for start, stop in [(0, height), (0, 1), (5, 12), (height - 1, height), (7, 7)]:
        assert texel_directions(probe, rows=(start, stop)).tobytes() == \
            texel_directions(probe)[start:stop].tobytes()
        assert texel_solid_angles(probe, rows=(start, stop)).tobytes() == \
            texel_solid_angles(probe)[start:stop].tobytes()
    for bad in [(3, 2), (-1, 4), (0, height + 1), (0.5, 2), "ab", 3, (False, True)]:
        with pytest.raises(ParameterError, match="rows"):
            texel_directions(probe, rows=bad)
