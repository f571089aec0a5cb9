"""Comparing a candidate image (a GPU implementation's buffer) with the reference.

Contract (docs/oracle.md, "Comparing"):

* :func:`compare(image_true, image_test, ...) <compare>` takes two (H, W) or (H, W, C) arrays
  of the same shape and dtype (float32 for every float layer hybridocc writes; float16/32/64
  only; integer and bool layers are compared as numbers, in float64, so integers beyond 2**53
  in magnitude are refused), ``image_true`` being the reference, and returns
  a :class:`Comparison`: pass/fail and the figures -- max and mean absolute error, RMSE and
  relative RMSE, PSNR and SSIM (scikit-image, with the data range stated), the largest ULP
  distance, the fraction of pixels over the threshold, and the fraction that still fails
  after the position-tolerant test.
* **Element test**: element i of a pixel matches when
  ``|test_i - true_i| <= max_abs + max_rel * |true_i|`` (float64), or, if ``max_ulp`` is
  given, when their ULP distance is at most ``max_ulp``.  A **pixel** matches when all its
  channels do.
* **Position tolerance** d (as dEQP's ``intThresholdPositionDeviationCompare``): a pixel p
  passes when some pixel q of the candidate with ``|q - p| <= d`` (each axis, inside the image)
  matches the reference at p, **and** some pixel q of the reference within d matches the
  candidate at p.  Both directions are needed: one alone lets a spurious bright pixel in the
  candidate, or a missing thin line, pass.  The threshold always scales with the reference
  value.  d = 0 is the plain per-pixel test.
* **Alignment test** (on unless ``shift_test=False``), so that the position tolerance forgives
  raster ties on edges but not a whole image moved by one pixel: with R = max(d, 1), count the
  pixels over the threshold when the candidate is read at every offset o, ``|o| <= R`` (each
  axis): ``n(0)`` over the pixels at least 2R from the borders, ``n(o)`` over those at least R
  from them (:mod:`hybridocc.oracle._alignment`).  The candidate **looks shifted by o** when
  the smallest ``n(o)``, o != 0, is less than half ``n(0)`` and ``n(0) - n(o)`` exceeds the
  failing allowance ``max_failing_fraction * H * W``: another offset explains it at least
  twice as well as the identity, and explains more pixels than the allowance forgives (on a
  smooth image an offset may hide a few wrong pixels).  Skipped below 4R + 1 pixels in either
  direction.
* **Over-threshold cap** ``max_over_threshold_fraction`` (None: none): at most this fraction of
  the pixels may be over the threshold *before* the position tolerance, which bounds what it
  may forgive (a sub-pixel displacement that no single offset explains, such as a scale).
* The image **passes** when the fraction of failing pixels is at most
  ``max_failing_fraction``, the candidate holds no NaN or Inf, it does not look shifted, and
  the over-threshold fraction is within its cap.
* **Depth in view depth**: a tolerance with ``view_depth=True`` (the ``depth`` default) needs
  ``layer="depth"`` and ``near_far=(n, f)`` (the reference camera's planes), else
  ParameterError; both NDC depths d are compared as view depth ``z = n f / (f - d (f - n))``
  (docs/spec.md; d is taken as at most 1, so z <= f), the threshold is ``max_abs + max_rel z +
  NDC_STEPS dz`` (``dz = 2**-24 z**2 (f - n) / (n f)``, one NDC step: :mod:`._view_depth`),
  and whether a pixel is background (d == 1), beyond the far plane (d > 1) or neither must be
  the same in both (a second, exact channel of the test, which no ULP tolerance rescues).  A
  NaN or Inf candidate fails.  The figures are then in view-depth units; ULP distances stay
  those of the NDC values.  Only the bare default without ``near_far`` falls back to NDC, with
  :data:`NDC_DEPTH_TOLERANCE`, and the summary says so; a tolerance without ``view_depth`` is
  applied to the NDC values (``near_far`` is then unused, as for other layers, where it is
  only validated).
* **Uninformative reference**: ``Comparison.uninformative`` is a sentence (None otherwise) when
  the image holding the reference's most common pixel value everywhere would be over the
  threshold on fewer than :data:`UNINFORMATIVE_FRACTION` (1 %) of the pixels: such a reference
  cannot tell a right implementation from a wrong one.
* **ULP distance** (float16/32/64): the bit patterns are mapped to integers that are ordered
  like the values (sign-magnitude to two's complement), so -0.0 and +0.0 are 0 apart, the
  smallest positive and negative denormals 2 apart, and the largest finite value 1 from Inf.
  NaN has no distance: it is counted separately.
* **Data range** of PSNR and SSIM: by default the reference's ``max - min`` (1.0 if the
  reference is constant); a number; or ``"pQ"``: the Q-th percentile of the reference minus
  its minimum, for HDR images with a few very bright pixels.  The rule used is stated in
  every summary.  SSIM uses the Wang et al. (2004) settings (Gaussian window, sigma 1.5,
  population covariance) with ``channel_axis`` for multi-channel images; it is None for images
  smaller than the 11 x 11 window.
* **Non-finite candidates**: by default a NaN or Inf in the candidate raises
  :class:`NonFiniteError` (a ParameterError) giving the counts and the first positions;
  with ``nonfinite="fail"`` such pixels fail instead, the error figures are taken over the
  finite elements only, PSNR and SSIM are None, and the summary leads with the count.  Bad
  input -- shapes or dtypes that differ, non-numeric arrays, a non-finite reference --
  raises :class:`~hybridocc.errors.ParameterError`.

:func:`diff_image` draws the heat map: per pixel, the largest channel's ``|error| /
threshold`` through a viridis ramp from 0 (dark blue) to 1 (yellow); pixels over the
threshold that the position tolerance lets pass are orange, failing pixels red, non-finite
ones magenta.  Per-layer default tolerances are :data:`DEFAULT_TOLERANCES`
(:func:`default_tolerance`); docs/oracle.md explains them.
"""
import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._validate import check_bool, check_int, check_optional_int, check_optional_real, check_real
from ..errors import NonFiniteError, ParameterError
from ._alignment import alignment_counts, looks_shifted
from ._ulp import FLOAT_SIGNED, key_distance, ordered_keys, ulp_distance
from ._view_depth import NDC_STEPS, check_near_far, depth_test_arrays, view_depth
from ._window_match import window_matches
from .pictures import heat_map

__all__ = ["Tolerance", "DEFAULT_TOLERANCES", "NDC_DEPTH_TOLERANCE", "NDC_STEPS", "UNINFORMATIVE_FRACTION", "default_tolerance",
           "Comparison", "NonFiniteError", "compare", "ulp_distance", "view_depth", "diff_image"]

#: SSIM settings of Wang et al. 2004 (scikit-image's recommendation to match the paper)
SSIM_OPTIONS = dict(gaussian_weights=True, sigma=1.5, use_sample_covariance=False)
SSIM_WINDOW = 11  # the Gaussian window side scikit-image uses for sigma 1.5
#: how many failing / non-finite positions a result lists
MAX_POSITIONS = 10


# --------------------------------------------------------------------------------------------
# Tolerances
# --------------------------------------------------------------------------------------------


def _parse_data_range(value):
    """(kind, number): ("auto", None), ("value", v) or ("percentile", q)."""
    if value is None:
        return "auto", None
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("p"):
            try:
                q = float(text[1:])
            except ValueError:
                q = float("nan")
            if 0.0 < q <= 100.0:
                return "percentile", q
            raise ParameterError(f"data_range {value!r}: a percentile must be 'pQ' with 0 < Q <= 100")
        try:
            value = float(text)
        except ValueError:
            raise ParameterError(f"data_range must be a number > 0 or 'pQ' (a percentile), got {value!r}") from None
    return "value", check_real("data_range (a number or 'pQ')", value, 0.0, lo_open=True)


def _data_range(reference, spec):
    """(range, rule text) for PSNR and SSIM."""
    kind, number = _parse_data_range(spec)
    lo = float(reference.min())
    if kind == "value":
        return number, f"{number:g} (given)"
    if kind == "percentile":
        value = float(np.percentile(reference, number)) - lo
        rule = f"reference p{number:g} - min"
    else:
        value = float(reference.max()) - lo
        rule = "reference max - min"
    if not value > 0:
        return 1.0, f"1 (the reference is constant; {rule} = 0)"
    return value, f"{value:.6g} = {rule}"


@dataclass(frozen=True)
class Tolerance:
    """When a candidate matches the reference (see the module docstring).

    Attributes
    ----------
    max_abs : float >= 0
        Absolute part of the per-element threshold.
    max_rel : float >= 0
        Relative part: the threshold is ``max_abs + max_rel * |reference|``.
    max_ulp : int >= 0 or None
        If given, an element also matches when its ULP distance is at most this.
    position_tolerance : int >= 0
        d: a pixel may match a pixel up to d rows and columns away, in both directions.
    max_failing_fraction : float in [0, 1]
        The image passes when at most this fraction of its pixels fail.
    data_range : None, float > 0 or str "pQ"
        Data range for PSNR and SSIM; None = reference max - min.
    max_over_threshold_fraction : float in [0, 1] or None
        At most this fraction of the pixels may be over the threshold before the position
        tolerance; None = no cap.
    shift_test : bool
        Run the alignment test (fail a candidate that looks shifted).
    view_depth : bool
        The threshold is in view depth (the ``depth`` layer with ``near_far``; a resolution term
        is added, :data:`NDC_STEPS`); :func:`compare` refuses it
        without ``near_far`` or for another layer.  False: in the values as stored.
    """

    max_abs: float = 0.0
    max_rel: float = 0.0
    max_ulp: int | None = None
    position_tolerance: int = 0
    max_failing_fraction: float = 0.0
    data_range: float | str | None = None
    max_over_threshold_fraction: float | None = None
    shift_test: bool = True
    view_depth: bool = False

    def __post_init__(self):
        for name in ("max_abs", "max_rel"):
            value = getattr(self, name)
            object.__setattr__(self, name, check_real(name, value, 0.0))
        object.__setattr__(self, "max_ulp", check_optional_int("max_ulp", self.max_ulp, 0))
        object.__setattr__(self, "position_tolerance", check_int("position_tolerance", self.position_tolerance, 0))
        object.__setattr__(self, "max_failing_fraction",
                           check_real("max_failing_fraction", self.max_failing_fraction, 0.0, 1.0))
        _parse_data_range(self.data_range)
        object.__setattr__(self, "max_over_threshold_fraction", check_optional_real(
            "max_over_threshold_fraction", self.max_over_threshold_fraction, 0.0, 1.0))
        object.__setattr__(self, "shift_test", check_bool("shift_test", self.shift_test))
        object.__setattr__(self, "view_depth", check_bool("view_depth", self.view_depth))

    def replace(self, **changes):
        """A copy with some fields changed (None values are ignored)."""
        return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})

    def describe(self):
        """One line: the threshold, ULP, position tolerance and allowed fraction."""
        text = f"|error| <= {self.max_abs:g}"
        if self.max_rel:
            text += f" + {self.max_rel:g} |reference|"
        if self.view_depth:
            text += f" + {NDC_STEPS} NDC steps, in view depth"
        if self.max_ulp is not None:
            text += f" or <= {self.max_ulp} ULP"
        text += f", position tolerance {self.position_tolerance}"
        text += f", at most {_percent(self.max_failing_fraction)} of pixels failing"
        if self.max_over_threshold_fraction is not None:
            text += f" and {_percent(self.max_over_threshold_fraction)} over the threshold"
        text += ", alignment test" if self.shift_test else ", no alignment test"
        return text


#: Per-layer default tolerances for a GPU implementation fed with the exported inputs
#: (docs/oracle.md, "Default tolerances", says where each number comes from).
_EDGES = dict(position_tolerance=1, max_failing_fraction=0.001, max_over_threshold_fraction=0.01)
DEFAULT_TOLERANCES = {
    "depth": Tolerance(max_rel=1e-3, view_depth=True, **_EDGES),  # compare(..., near_far=(near, far))
    "triangle_id": Tolerance(**_EDGES),
    "normal": Tolerance(max_abs=0.02, **_EDGES),
    "albedo": Tolerance(max_abs=1e-3, **_EDGES),
    "position": Tolerance(max_abs=1e-3, max_rel=1e-3, **_EDGES),
    "visibility": Tolerance(max_abs=0.02, **_EDGES),
    "global": Tolerance(max_abs=1e-4, max_rel=0.01, **_EDGES),
    "ao_raw": Tolerance(max_abs=2.0 / 16, max_failing_fraction=0.001),
    "ao": Tolerance(max_abs=0.02, max_failing_fraction=0.001),
    "final": Tolerance(max_abs=1e-4, max_rel=0.02, **_EDGES),
}
#: the ``depth`` layer's tolerance in NDC, used when compare() is given no ``near_far``
NDC_DEPTH_TOLERANCE = Tolerance(max_abs=5e-4, **_EDGES)
#: a reference is uninformative when a constant image is over the threshold on fewer pixels
UNINFORMATIVE_FRACTION = 0.01


def default_tolerance(layer=None, *, ssao_samples=None):
    """The default :class:`Tolerance` of a layer.

    Parameters
    ----------
    layer : str or None
        A name of :data:`hybridocc.pipeline.LAYERS`; None or an unknown name gives the exact
        test (``Tolerance()``: equal values, -0.0 == +0.0, alignment test on).  ``"depth"``
        gives the view-depth tolerance (:func:`compare` with ``near_far``; without it compare
        uses :data:`NDC_DEPTH_TOLERANCE`).
    ssao_samples : int, optional, keyword-only
        K of the reference: the ``ao_raw`` threshold is one flipped sample, 2 / K (default K = 16).
    """
    tolerance = DEFAULT_TOLERANCES.get(layer, Tolerance())
    if layer == "ao_raw" and ssao_samples is not None:
        tolerance = tolerance.replace(max_abs=2.0 / check_int("ssao_samples", ssao_samples, 1))
    return tolerance


# --------------------------------------------------------------------------------------------
# The comparison
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Comparison:
    """The result of :func:`compare`; true when the candidate passed.

    Figures (floats are over the finite elements of the candidate, all channels):
    ``max_abs_error``, ``mean_abs_error``, ``rmse``, ``relative_rmse`` (RMSE / RMS of the
    reference; 0 or inf when that is 0), ``psnr`` (dB, inf when equal), ``ssim`` (None when
    the image is smaller than the window or the candidate is non-finite), ``data_range``
    and ``data_range_rule``, ``max_ulp`` (float layers; None otherwise), ``over_threshold``
    pixels (the plain per-pixel test) and ``failing`` pixels (after the position tolerance),
    each also as a fraction of ``pixels``; ``worst`` = (row, col) of the largest absolute
    error, ``worst_values`` = (reference, candidate) channel values there;
    ``failing_positions`` = the first (row, col) that fail, in row-major order;
    ``nonfinite`` = {"nan", "inf", "pixels", "positions"}; ``alignment`` = {"radius",
    "identity", "best_offset", "best", "counts"} of the alignment test (None when it is off or
    the image too small), ``shifted`` = the (drow, dcol) the candidate looks shifted by, or None;
    ``over_threshold_capped`` = whether the over-threshold fraction exceeds its cap;
    ``depth_space`` = "view" or "ndc" for the depth layer (None otherwise), ``near_far`` the
    planes used; ``uninformative`` = why the reference cannot tell right from wrong, or None.

    Arrays (H, W): ``failing_mask``, ``over_threshold_mask``, ``nonfinite_mask`` (bool),
    ``error_ratio`` (float64,
    largest channel's |error| / threshold; inf for non-finite pixels).
    """

    passed: bool
    layer: str | None
    shape: tuple
    dtype: str
    tolerance: Tolerance
    pixels: int
    failing: int
    over_threshold: int
    max_abs_error: float
    mean_abs_error: float
    rmse: float
    relative_rmse: float
    psnr: float | None
    ssim: float | None
    data_range: float
    data_range_rule: str
    max_ulp: int | None
    worst: tuple | None
    worst_values: tuple | None
    failing_positions: list
    nonfinite: dict
    alignment: dict | None
    shifted: tuple | None
    over_threshold_capped: bool
    depth_space: str | None
    near_far: tuple | None
    uninformative: str | None
    failing_mask: np.ndarray = field(repr=False)
    over_threshold_mask: np.ndarray = field(repr=False)
    nonfinite_mask: np.ndarray = field(repr=False)
    error_ratio: np.ndarray = field(repr=False)

    def __bool__(self):
        return bool(self.passed)

    @property
    def failing_fraction(self):
        return self.failing / self.pixels

    @property
    def over_threshold_fraction(self):
        return self.over_threshold / self.pixels

    def summary(self):
        """The figures as a few lines of text (what ``hybridocc compare`` prints)."""
        name = f"layer {self.layer!r}" if self.layer else "image"
        verdict = "PASS" if self.passed else "FAIL"
        lines = [f"{verdict}: {name} {self.shape} {self.dtype}: {self.failing} of {self.pixels} pixels fail "
                 f"({_percent(self.failing_fraction)}; test: {self.tolerance.describe()})"]
        nf = self.nonfinite
        if nf["pixels"]:
            lines.append(f"  candidate holds {nf['nan']} NaN and {nf['inf']} Inf values in {nf['pixels']} pixels, "
                         f"first at {_positions(nf['positions'])}; figures below are over the finite values")
        lines.append(f"  max abs error {self.max_abs_error:.6g}" + (
            f" at (row {self.worst[0]}, col {self.worst[1]}): reference {_values(self.worst_values[0])}, "
            f"candidate {_values(self.worst_values[1])}" if self.worst is not None and self.max_abs_error > 0
            else ""))
        lines.append(f"  mean abs error {self.mean_abs_error:.6g}, RMSE {self.rmse:.6g}, "
                     f"relative RMSE {self.relative_rmse:.6g}")
        psnr = "n/a" if self.psnr is None else ("inf" if math.isinf(self.psnr) else f"{self.psnr:.2f} dB")
        ssim = "n/a" if self.ssim is None else f"{self.ssim:.6f}"
        lines.append(f"  PSNR {psnr}, SSIM {ssim} (data range {self.data_range_rule})")
        ulp = "n/a" if self.max_ulp is None else str(self.max_ulp)
        lines.append(f"  max ULP distance {ulp}; over threshold {self.over_threshold} pixels "
                     f"({_percent(self.over_threshold_fraction)}) before the position tolerance, "
                     f"{self.failing} after")
        if self.failing_positions:
            more = " ..." if self.failing > len(self.failing_positions) else ""
            lines.append(f"  failing pixels: {_positions(self.failing_positions)}{more}")
        lines.extend(_bound_lines(self))
        if self.uninformative:
            lines.append(f"  WARNING: uninformative reference: {self.uninformative}")
        return "\n".join(lines)

    def __str__(self):
        return self.summary()

    def to_dict(self):
        """The figures as a JSON-ready dict (inf becomes the string "inf")."""
        def clean(value):
            if isinstance(value, float) and not math.isfinite(value):
                return str(value)
            return value

        out = {
            "passed": bool(self.passed), "layer": self.layer, "shape": list(self.shape), "dtype": self.dtype,
            "tolerance": dataclasses.asdict(self.tolerance), "pixels": self.pixels, "failing": self.failing,
            "failing_fraction": self.failing_fraction, "over_threshold": self.over_threshold,
            "over_threshold_fraction": self.over_threshold_fraction, "data_range_rule": self.data_range_rule,
            "max_ulp": self.max_ulp, "worst": None if self.worst is None else list(self.worst),
            "failing_positions": [list(p) for p in self.failing_positions],
            "nonfinite": {**self.nonfinite, "positions": [list(p) for p in self.nonfinite["positions"]]},
            "alignment": None if self.alignment is None else {
                **{k: self.alignment[k] for k in ("radius", "identity", "best")},
                "best_offset": list(self.alignment["best_offset"]),
                "counts": [[dy, dx, n] for (dy, dx), n in self.alignment["counts"].items()]},
            "shifted": None if self.shifted is None else list(self.shifted),
            "over_threshold_capped": self.over_threshold_capped, "depth_space": self.depth_space,
            "near_far": None if self.near_far is None else list(self.near_far), "uninformative": self.uninformative,
        }
        for name in ("max_abs_error", "mean_abs_error", "rmse", "relative_rmse", "psnr", "ssim", "data_range"):
            value = getattr(self, name)
            out[name] = None if value is None else clean(float(value))
        return out

    def diff_image(self):
        """The heat map, (H, W, 3) uint8 (see :func:`diff_image`)."""
        return diff_image(self)


def _bound_lines(result):
    """Summary lines of the alignment test, the over-threshold cap and the depth space."""
    lines = []
    al = result.alignment
    if al is not None:
        lines.append(f"  alignment: {al['identity']} pixels over the threshold at the identity, {al['best']} at the "
                     f"best other offset {tuple(al['best_offset'])} (offsets up to {al['radius']})")
    if result.shifted is not None:
        lines.append(f"  the candidate looks shifted by {result.shifted} (rows, cols): the position tolerance must "
                     f"not forgive a shifted image")
    if result.over_threshold_capped:
        lines.append(f"  {_percent(result.over_threshold_fraction)} of pixels are over the threshold before the "
                     f"position tolerance, more than the {_percent(result.tolerance.max_over_threshold_fraction)} "
                     f"it may forgive")
    if result.depth_space == "view":
        near, far = result.near_far
        lines.append(f"  depth compared in view depth z = n f / (f - d (f - n)), n = {near:.7g}, f = {far:.7g}; "
                     f"background (d = 1) exactly; errors in view-depth units")
    elif result.depth_space == "ndc":
        lines.append("  depth compared in NDC: no near_far given (pass near_far=(near, far) of the reference's "
                     "camera for the view-depth test)")
    return lines


def _percent(fraction):
    return f"{100.0 * fraction:.3g}%"


def _positions(positions):
    return ", ".join(f"({r}, {c})" for r, c in positions)


def _values(values):
    if len(values) == 1:
        return f"{values[0]:.7g}"
    return "(" + ", ".join(f"{v:.7g}" for v in values) + ")"


def _check_pair(image_true, image_test):
    arrays = []
    for what, image in (("reference", image_true), ("candidate", image_test)):
        if not isinstance(image, np.ndarray):
            try:
                image = np.asarray(image)
            except Exception as exc:  # noqa: BLE001 - anything numpy cannot convert
                raise ParameterError(f"{what} is not an array ({exc})") from None
        if image.dtype.kind not in "biuf":
            raise ParameterError(f"{what} must be a real numeric array, got dtype {image.dtype}")
        if image.dtype.kind == "f" and image.dtype.itemsize not in FLOAT_SIGNED:
            raise ParameterError(f"{what} has dtype {image.dtype}: float16, float32 or float64 only")
        if image.ndim not in (2, 3) or image.shape[0] < 1 or image.shape[1] < 1 or (
                image.ndim == 3 and image.shape[2] < 1):
            raise ParameterError(f"{what} must be a non-empty (H, W) or (H, W, C) array, got shape {image.shape}")
        arrays.append(image)
    a, b = arrays
    if a.shape != b.shape:
        raise ParameterError(f"shapes differ: reference {a.shape}, candidate {b.shape}")
    if a.dtype != b.dtype:
        raise ParameterError(f"dtypes differ: reference {a.dtype}, candidate {b.dtype} "
                             f"(convert explicitly, e.g. .astype(np.{a.dtype.name}))")
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        bad = ~np.isfinite(a)
        first = [tuple(int(v) for v in p[:2]) for p in np.argwhere(bad)[:MAX_POSITIONS]]
        raise ParameterError(f"the reference holds {int(bad.sum())} NaN or Inf values (first at {_positions(first)})")
    for what, image in (("reference", a), ("candidate", b)):  # integers are compared through float64
        if image.dtype.kind in "iu" and image.dtype.itemsize == 8 and image.size and (
                int(image.max()) > 2**53 or int(image.min()) < -2**53):
            raise ParameterError(f"the {what} holds integers beyond 2**53 in magnitude, which float64 (the "
                                 f"comparison's arithmetic) cannot hold exactly")
    return a, b


def _nonfinite_report(b3):
    """Counts and first pixel positions of NaN / Inf in the (H, W, C) candidate."""
    if b3.dtype.kind != "f":
        return {"nan": 0, "inf": 0, "pixels": 0, "positions": []}, np.zeros(b3.shape[:2], bool)
    nan, inf = np.isnan(b3), np.isinf(b3)
    pixel = (nan | inf).any(axis=2)
    positions = [(int(r), int(c)) for r, c in np.argwhere(pixel)[:MAX_POSITIONS]]
    return {"nan": int(nan.sum()), "inf": int(inf.sum()), "pixels": int(pixel.sum()), "positions": positions}, pixel


def _test_space(a3, b3, tol, near_far):
    """(fa, fb, threshold, keys, channels): the arrays the test runs on, float64 (H, W, C'),
    ULP keys to match, and the channels the figures are taken over."""
    keys = (ordered_keys(a3), ordered_keys(b3)) if a3.dtype.kind == "f" else None
    if near_far is None:
        fa, fb = a3.astype(np.float64), b3.astype(np.float64)
        return fa, fb, tol.max_abs + tol.max_rel * np.abs(fa), keys, slice(None)
    fa, fb, threshold, keys = depth_test_arrays(a3, b3, tol.max_abs, tol.max_rel, *near_far, keys=keys)
    return fa, fb, threshold, keys, slice(0, 1)


def _uninformative(fa, threshold, pixels):
    """Why the reference cannot tell a right candidate from a wrong one, or None (module docstring)."""
    flat = fa.reshape(pixels, -1)
    values, inverse, counts = np.unique(flat, axis=0, return_inverse=True, return_counts=True)
    mode = values[int(np.argmax(counts))]
    text = _values(tuple(float(v) for v in mode))
    if len(values) == 1:
        return f"it takes the single value {text}: a candidate that outputs {text} everywhere passes, right or wrong"
    over = int((np.abs(flat - mode) > threshold.reshape(pixels, -1)).any(axis=1).sum())
    if over >= UNINFORMATIVE_FRACTION * pixels:
        return None
    return (f"an image of its most common value {text} would be over the threshold on only {over} of {pixels} "
            f"pixels ({_percent(over / pixels)}, under {_percent(UNINFORMATIVE_FRACTION)}): a candidate that "
            f"outputs {text} everywhere could pass")


def compare(image_true, image_test, *, layer=None, tolerance=None, max_abs=None, max_rel=None, max_ulp=None,
            position_tolerance=None, max_failing_fraction=None, data_range=None, max_over_threshold_fraction=None,
            shift_test=None, ssao_samples=None, near_far=None, nonfinite="error"):
    """Compare a candidate image with the reference.

    Parameters
    ----------
    image_true : numpy.ndarray, (H, W) or (H, W, C)
        The reference (hybridocc's buffer), finite.
    image_test : numpy.ndarray, same shape and dtype
        The candidate (e.g. a GPU implementation's buffer).
    layer : str, optional, keyword-only
        Name of the layer (:data:`hybridocc.pipeline.LAYERS`); picks the default tolerance
        (:func:`default_tolerance`) and labels the result.
    tolerance : Tolerance, optional
        Replaces the layer's default; the following keywords then override single fields.
    max_abs, max_rel, max_ulp, position_tolerance, max_failing_fraction, data_range, \
max_over_threshold_fraction, shift_test
        See :class:`Tolerance`.
    ssao_samples : int, optional
        K of the reference, for the default ``ao_raw`` threshold 2 / K.
    near_far : (float, float), optional
        The reference camera's near and far planes, 0 < near < far: with ``layer="depth"``
        the depths are compared in view depth (module docstring); validated, then unused, for
        other layers.
    nonfinite : {"error", "fail"}
        What a NaN or Inf in the candidate does: raise :class:`NonFiniteError` (default), or
        fail those pixels.

    Returns
    -------
    Comparison

    Raises
    ------
    ParameterError
        Different shapes or dtypes, non-numeric or empty arrays, a non-finite reference, bad
        tolerance values or planes; NonFiniteError (a ParameterError) for a non-finite
        candidate when ``nonfinite="error"``.
    """
    if nonfinite not in ("error", "fail"):
        raise ParameterError(f"nonfinite must be 'error' or 'fail', got {nonfinite!r}")
    if tolerance is not None and not isinstance(tolerance, Tolerance):
        raise ParameterError(f"tolerance must be a hybridocc.oracle.compare.Tolerance, got {type(tolerance).__name__}")
    planes = None if near_far is None else check_near_far(near_far)
    if tolerance is not None:
        base = tolerance
    elif layer == "depth" and planes is None:
        base = NDC_DEPTH_TOLERANCE  # the documented fallback: no planes, no view depth
    else:
        base = default_tolerance(layer, ssao_samples=ssao_samples)
    tol = base.replace(max_abs=max_abs, max_rel=max_rel, max_ulp=max_ulp, position_tolerance=position_tolerance,
                       max_failing_fraction=max_failing_fraction, data_range=data_range,
                       max_over_threshold_fraction=max_over_threshold_fraction, shift_test=shift_test)
    if tol.view_depth and (layer != "depth" or planes is None):
        raise ParameterError(f"the tolerance is in view depth (view_depth=True): it needs layer='depth' and "
                             f"near_far=(near, far) of the reference's camera, got layer={layer!r}, "
                             f"near_far={near_far!r} (an NDC test: NDC_DEPTH_TOLERANCE)")
    depth_space = None if layer != "depth" else ("view" if tol.view_depth else "ndc")
    a, b = _check_pair(image_true, image_test)
    shape = a.shape
    a3 = a.reshape(shape[0], shape[1], -1)
    b3 = b.reshape(shape[0], shape[1], -1)
    nf, nonfinite_pixel = _nonfinite_report(b3)
    label = f"layer {layer!r}" if layer else "the candidate"
    if nf["pixels"] and nonfinite == "error":
        raise NonFiniteError(f"{label} holds {nf['nan']} NaN and {nf['inf']} Inf values in {nf['pixels']} of "
                             f"{shape[0] * shape[1]} pixels, first at (row, col) {_positions(nf['positions'])}",
                             counts={k: nf[k] for k in ("nan", "inf", "pixels")}, positions=nf["positions"])
    d = tol.position_tolerance
    if d > max(shape[0], shape[1]) - 1 and d > 0:
        raise ParameterError(f"position_tolerance {d} reaches beyond the {shape[0]} x {shape[1]} image "
                             f"(at most {max(shape[0], shape[1]) - 1})")

    fa, fb, threshold, keys, channels = _test_space(a3, b3, tol, planes if depth_space == "view" else None)
    use_ulp = tol.max_ulp is not None and keys is not None

    def element_ok(ref, cand, thr, key_ref=None, key_cand=None):
        with np.errstate(invalid="ignore"):
            ok = np.abs(cand - ref) <= thr  # NaN and Inf candidates compare False
        if use_ulp:
            ok |= (key_distance(key_ref, key_cand) <= tol.max_ulp) & np.isfinite(cand)
        return ok.all(axis=2)

    pixel_ok = element_ok(fa, fb, threshold, *(keys or ()))
    forward = backward = pixel_ok  # reference pixel p matched near p; candidate pixel p matched near p
    if d > 0:
        def rows_ok(ref, cand, thr, key_ref=None, key_cand=None):  # (N, C) rows -> (N,)
            expand = (lambda x: None if x is None else x[:, None, :])
            return element_ok(ref[:, None, :], cand[:, None, :], thr[:, None, :], expand(key_ref),
                              expand(key_cand))[:, 0]

        forward, backward = window_matches(pixel_ok, fa, fb, threshold, keys, d, rows_ok, prune=not use_ulp)
    failing_mask = ~(forward & backward)
    over_mask = ~pixel_ok
    pixels = shape[0] * shape[1]
    failing = int(failing_mask.sum())
    over = int(over_mask.sum())
    alignment = alignment_counts(fa, fb, threshold, max(d, 1), element_ok, keys if use_ulp else None) \
        if tol.shift_test else None
    shifted = None
    if alignment is not None and looks_shifted(alignment, tol.max_failing_fraction * pixels):
        shifted = alignment["best_offset"]
    capped = tol.max_over_threshold_fraction is not None and over > tol.max_over_threshold_fraction * pixels
    passed = failing <= tol.max_failing_fraction * pixels and nf["pixels"] == 0 and shifted is None and not capped

    ga, gb = fa[..., channels], fb[..., channels]
    finite = np.isfinite(gb)
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.where(finite, np.abs(gb - ga), np.inf)
        test_err = np.where(np.isfinite(fb), np.abs(fb - fa), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(test_err == 0, 0.0, test_err / threshold)
    ratio = np.where(np.isfinite(fb), ratio, np.inf).max(axis=2)

    finite_err = err[finite]
    if finite_err.size:
        max_abs_error = float(finite_err.max())
        mean_abs_error = float(finite_err.mean())
        rmse = float(np.sqrt(np.mean(finite_err * finite_err)))
        rms_ref = float(np.sqrt(np.mean(ga[finite] * ga[finite])))
    else:
        max_abs_error = mean_abs_error = rmse = float("nan")
        rms_ref = 0.0
    relative_rmse = rmse / rms_ref if rms_ref > 0 else (0.0 if rmse == 0 else float("inf"))
    worst = worst_values = None
    pixel_err = np.where(finite, err, -1.0).max(axis=2)
    if (pixel_err >= 0).any():
        r, c = divmod(int(np.argmax(pixel_err)), shape[1])
        worst = (r, c)
        worst_values = (tuple(float(v) for v in ga[r, c]), tuple(float(v) for v in gb[r, c]))

    data_range_value, data_range_rule = _data_range(ga, tol.data_range)
    psnr = ssim = None
    if nf["pixels"] == 0:
        figure_shape = shape if depth_space != "view" else ga.shape[:2]
        psnr, ssim = _psnr_ssim(ga.reshape(figure_shape), gb.reshape(figure_shape), data_range_value)
    max_ulp_value = None
    if keys is not None:
        distances = key_distance(keys[0][..., channels], keys[1][..., channels])[finite]
        max_ulp_value = int(distances.max()) if distances.size else None
    positions = [(int(r), int(c)) for r, c in np.argwhere(failing_mask)[:MAX_POSITIONS]]
    return Comparison(
        passed=bool(passed), layer=layer, shape=tuple(int(n) for n in shape), dtype=a.dtype.name, tolerance=tol,
        pixels=pixels, failing=failing, over_threshold=over, max_abs_error=max_abs_error,
        mean_abs_error=mean_abs_error, rmse=rmse, relative_rmse=relative_rmse, psnr=psnr, ssim=ssim,
        data_range=data_range_value, data_range_rule=data_range_rule, max_ulp=max_ulp_value, worst=worst,
        worst_values=worst_values, failing_positions=positions, nonfinite=nf, alignment=alignment, shifted=shifted,
        over_threshold_capped=bool(capped), depth_space=depth_space,
        near_far=planes if depth_space == "view" else None, uninformative=_uninformative(fa, threshold, pixels),
        failing_mask=failing_mask, over_threshold_mask=over_mask, nonfinite_mask=nonfinite_pixel, error_ratio=ratio)


def _psnr_ssim(fa, fb, data_range):
    """scikit-image's PSNR and SSIM (Wang et al. settings) of float64 images."""
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    with np.errstate(divide="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        psnr = float(peak_signal_noise_ratio(fa, fb, data_range=data_range))
    ssim = None
    if min(fa.shape[0], fa.shape[1]) >= SSIM_WINDOW:
        channel_axis = -1 if fa.ndim == 3 else None
        ssim = float(structural_similarity(fa, fb, data_range=data_range, channel_axis=channel_axis, **SSIM_OPTIONS))
    return psnr, ssim


def diff_image(comparison):
    """Heat map of a :class:`Comparison`: (H, W, 3) uint8 sRGB
    (:func:`hybridocc.oracle.pictures.heat_map` of its masks and error ratio)."""
    if not isinstance(comparison, Comparison):
        raise ParameterError(f"diff_image needs a Comparison, got {type(comparison).__name__}")
    return heat_map(comparison.error_ratio, comparison.over_threshold_mask, comparison.failing_mask,
                    comparison.nonfinite_mask)
