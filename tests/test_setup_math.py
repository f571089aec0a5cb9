"""The libm functions behind every transcendental that defines output bits: the Numba loops for
large arrays give Python's ``math`` bits exactly, special values included (C's NaN and inf where
Python raises), and no NumPy transcendental is on the background or sRGB paths."""
import math

import numpy as np
import pytest

import hybridocc as ho
from hybridocc import _setup_math as smath


def same(a, b):
    """Bitwise equal, or both NaN (libm may return either sign of NaN)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return a.shape == b.shape and bool(np.all((a.view(np.int64) == b.view(np.int64)) | (np.isnan(a) & np.isnan(b))))


def arguments(n=20000, seed=0):
    rng = np.random.default_rng(seed)
    special = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1.0, -1.0, math.pi, 1e300, -1e300, math.inf,
                        -math.inf, math.nan, 0.5, 2.0, 3.0, 710.0])
    return np.concatenate([rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n), special])


@pytest.mark.parametrize("name", ["sin", "cos", "tan"])
def test_the_large_array_loop_gives_the_bits_of_pythons_math(name, monkeypatch):
    x = arguments()
    fast = getattr(smath, name)(x)  # above LARGE: the Numba loop
    monkeypatch.setattr(smath, "LARGE", 10**12)
    slow = getattr(smath, name)(x)  # Python's math, element by element
    assert same(fast, slow)
    f = getattr(math, name)
    assert all(same(fast[i], f(v)) for i, v in enumerate(x) if not math.isinf(v))


@pytest.mark.parametrize("name", ["arctan2", "power"])
def test_the_large_array_loop_gives_the_bits_of_pythons_math_for_two_arguments(name, monkeypatch):
    a, b = arguments(seed=1), np.roll(arguments(seed=2), 7)
    if name == "power":
        a = np.abs(a)  # and the negative bases below
        a[:50] = -a[:50]
    fast = getattr(smath, name)(a, b)
    monkeypatch.setattr(smath, "LARGE", 10**12)
    slow = getattr(smath, name)(a, b)
    assert same(fast, slow)
    if name == "power":
        assert np.isnan(fast[:50][b[:50] != np.round(b[:50])]).all()  # C: a negative base's non-integer power
        assert smath.power(np.array([10.0]), np.array([400.0]))[0] == math.inf  # overflow: inf, not an exception


def test_no_numpy_transcendental_is_on_the_background_or_srgb_paths(monkeypatch):
    """The guard the CPU-dispatch digests cannot give (NumPy's SIMD atan2 picks the same texels
    here): with NumPy's arctan2 and power made to raise, a background render and a texture
    decode still run."""
    def refuse(*args, **kwargs):
        raise AssertionError("a NumPy transcendental defines output bits")

    from hybridocc.colour import _srgb8_table
    from hybridocc.model.texture import texture_from_srgb8

    _srgb8_table.cache_clear()
    monkeypatch.setattr(np, "arctan2", refuse)
    monkeypatch.setattr(np, "power", refuse)
    result = ho.render("sphere", width=32, height=24, lights=4, shadow_resolution=32, ssao_samples=4, background=True)
    assert (result["background"].sum(axis=-1) > 0).any()
    texture_from_srgb8(np.full((2, 2, 3), 128, np.uint8))
    _srgb8_table.cache_clear()
