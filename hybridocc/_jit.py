"""The one place that sets Numba flags, the counter-based hash RNG, and the kernels' one binary search.

Flags: ``njit`` (nopython), ``nogil=True, cache=True``, **no fastmath** (so LLVM may not reorder,
contract or approximate floating-point operations) and ``error_model="numpy"`` (division by
zero gives inf/nan instead of raising; kernels never divide by zero on validated input).
``ngjit_distinct`` adds ``noalias`` to the array arguments of a few vectorised loops.

Randomness: every random number in hybridocc is ``hash64(seed, a, b, c)`` for integer
coordinates (a, b, c) -- e.g. (texel, light, sample) -- never a draw from a shared stream, so
results do not depend on execution order, batch size or thread count.  ``hash64`` chains the
SplitMix64 finaliser (Steele et al. 2014) over the four words; ``unit_float`` takes the top 24
bits, giving a float exactly representable in float32, in [0, 1).  See docs/spec.md.
"""
import numba as nb
import numpy as np
from numba.core.compiler import CompilerBase, DefaultPassBuilder

JIT_OPTIONS = dict(nogil=True, cache=True, fastmath=False, error_model="numpy")


class _DistinctArraysCompiler(CompilerBase):
    """Numba's nopython pipeline with every array argument marked ``noalias`` (the flag Numba
    sets itself for the bodies of ``prange`` loops whose arrays it proved distinct).

    Without it LLVM must assume that a store into one argument may change another, and does not
    vectorise a loop that gathers through indices or writes many output rows.  The attribute
    changes no arithmetic (fastmath stays off), only what the optimiser may assume about
    memory, so it is correct exactly when no two array arguments overlap."""

    def define_pipelines(self):
        self.state.flags.noalias = True
        return [DefaultPassBuilder.define_nopython_pipeline(self.state)]


#: decorator for serial kernels and helpers
ngjit = nb.njit(**JIT_OPTIONS)
#: decorator for kernels whose ``prange`` runs over independent outputs (rows, lights)
ngjit_parallel = nb.njit(parallel=True, **JIT_OPTIONS)
#: decorator for serial loops meant to vectorise, whose array arguments never overlap
#: (callers must pass distinct arrays: overlapping ones would give undefined results)
ngjit_distinct = nb.njit(pipeline_class=_DistinctArraysCompiler, **JIT_OPTIONS)


def worker_count(n):
    """How many workers a kernel deals n items (lights, rows) to: one per Numba thread, at most
    n, at least 1.  Passed in from Python (``numba.get_num_threads`` inside a kernel would make
    it uncachable); no bit depends on it."""
    return max(1, min(nb.get_num_threads(), n))


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S40 = np.uint64(40)
_INV24 = 1.0 / 16777216.0


@ngjit
def mix64(x):
    """SplitMix64 finaliser of one uint64 word (all constants uint64: no float promotion)."""
    x = (x + _GOLDEN)
    x = (x ^ (x >> _S30)) * _M1
    x = (x ^ (x >> _S27)) * _M2
    return x ^ (x >> _S31)


@ngjit
def hash64(seed, a, b, c):
    """Hash four non-negative integers to a uint64; used as the only source of randomness."""
    h = mix64(np.uint64(seed))
    h = mix64(h ^ np.uint64(a))
    h = mix64(h ^ np.uint64(b))
    return mix64(h ^ np.uint64(c))


@ngjit
def unit_float(h):
    """Top 24 bits of a hash as a float64 in [0, 1), exactly representable in float32."""
    return np.float64(h >> _S40) * _INV24


@ngjit
def hash_unit(seed, a, b, c):
    """``unit_float(hash64(seed, a, b, c))``."""
    return unit_float(hash64(seed, a, b, c))


@ngjit
def search_sorted(values, x, lo, hi, right):
    """``np.searchsorted(values[lo:hi], x, "right" if right else "left") + lo`` for sorted float
    values: the first k in [lo, hi) with ``values[k] > x`` (right) or ``>= x`` (left), else hi.
    Written out because np.searchsorted in a kernel compiles NumPy's generic sort helpers
    (about 2 s of a cold start)."""
    while lo < hi:
        mid = (lo + hi) // 2
        if (not values[mid] > x) if right else (values[mid] < x):
            lo = mid + 1
        else:
            hi = mid
    return lo
