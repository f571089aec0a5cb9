"""The bounded position-tolerance search gives what the full search of every offset gives."""
import numpy as np
import pytest

import hybridocc as ho
from hybridocc.oracle.compare import compare


def brute_force(a, b, thr, d):
    """Every offset, every pixel, in plain loops: reference p matched by candidate q (forward),
    candidate p by reference q (backward), all channels at the same q."""
    h, w = a.shape[:2]
    fwd = np.zeros((h, w), bool)
    bwd = np.zeros((h, w), bool)
    for r in range(h):
        for c in range(w):
            for dy in range(-d, d + 1):
                for dx in range(-d, d + 1):
                    q = (r + dy, c + dx)
                    if 0 <= q[0] < h and 0 <= q[1] < w:
                        fwd[r, c] |= bool(np.all(np.abs(b[q] - a[r, c]) <= thr[r, c]))
                        bwd[r, c] |= bool(np.all(np.abs(b[r, c] - a[q]) <= thr[q]))
    return ~(fwd & bwd)


@pytest.mark.parametrize("seed, d, channels", [(0, 1, 1), (1, 2, 3), (2, 3, 1), (3, 5, 3), (4, 11, 2)])
def test_failing_pixels_equal_the_full_search(seed, d, channels):
    rng = np.random.default_rng(seed)
    a = rng.random((13, 17, channels)).astype(np.float32)
    b = np.roll(a, (1, -2), axis=(0, 1)) + rng.normal(0, 0.05, a.shape).astype(np.float32)
    b[rng.random(b.shape[:2]) < 0.2] = 5.0  # outliers no window can match
    result = compare(a, b, max_abs=0.06, position_tolerance=d, max_failing_fraction=1.0)
    expected = brute_force(a.astype(np.float64), b.astype(np.float64), np.full(a.shape, 0.06), d)
    assert np.array_equal(result.failing_mask, expected)


def test_a_tolerance_beyond_the_image_is_refused():
    a = np.zeros((6, 9), np.float32)
    with pytest.raises(ho.ParameterError, match="at most 8"):
        compare(a, a, max_abs=0.0, position_tolerance=100000)
    assert compare(a, a, max_abs=0.0, position_tolerance=8)
