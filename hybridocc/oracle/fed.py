"""Fed-stage tolerances: how close a stage fed with the oracle's own inputs must come.

Contract (docs/oracle.md, "Fed stages"):

* A stage is **fed** when its inputs are the export's (the oracle's G-buffer, shadow maps,
  lights, tables; docs/oracle.md, "Reproducing each stage from the files"), so that its
  output differs from the reference only by the stage's own arithmetic.
* :func:`fed_tolerance(layer, **parameters) <fed_tolerance>` is the tolerance of a fed stage's
  output, derived from what the stage computes (u = 2**-24, the float32 unit roundoff;
  ``gamma(n) = n u / (1 - n u)``; a division costs 5 u, GLSL's 2.5 ULP, every other operation u):

  ======================  ==========================================================  ========
  layer                   threshold ``max_abs + max_rel |reference|``                 failing
  ======================  ==========================================================  ========
  ``final``               0 (one float32 product, correctly rounded)                  0
  ``ao``                  0 when K is a power of two (every partial sum exact),       0
                          else ``gamma(n + 5)`` relative, n = (2 (T // 2) + 1)**2
  ``ao_raw``              0 (an integer count and one division)                       0.01 %
  ``global``              ``5 u sum_l E_l / pi`` + ``gamma(N + 9)`` relative          0.01 %
  ``visibility``          ``10 u / rho`` + ``gamma(2 N + 8)`` relative                0.01 %
  ``position``            ``u ((32 + 4 f / n) r + 5 max|eye|)`` + u relative           0
  ======================  ==========================================================  ========

  N lights, K SSAO samples, T the dither tile; ``sum_l E_l`` the largest channel of the summed
  irradiance; rho the smallest share of the lights' summed luminance that reaches a covered
  pixel that any light reaches (``sum_l Y_l max(0, n.d_l) / sum_l Y_l`` over the pixels where it
  is > 0; a pixel that no light reaches has visibility exactly 1, by definition, which the
  threshold holds), floored at :data:`WEIGHT_FLOOR_MIN` so that one grazing pixel does not
  loosen the whole image (docs/oracle.md: beneath it, a pixel's bound exceeds the threshold, and
  it counts against the failing share); n, f the camera planes, r the longest
  view-space vector of the frustum (``f sqrt(1 + 1/P00^2 + 1/P11^2)``).  Position tolerance 0
  everywhere.  The failing share (:data:`FLIP_FRACTION`) is for single tests -- a shadow
  lookup, an SSAO sample -- that float32 rounding moves across a texel edge or a threshold.
  The G-buffer layers (always fed: their inputs are the scene and the camera) keep their
  default tolerance (:func:`hybridocc.oracle.compare.default_tolerance`); so does any other name.
* :func:`fed_parameters(source) <fed_parameters>` reads those parameters from a
  :class:`~hybridocc.oracle.testing.Reference`, an Export or a RenderResult;
  :func:`fed_tolerance_of(source, layer) <fed_tolerance_of>` combines the two.
"""
import math

import numpy as np

from .._validate import check_int, check_real
from ..colour import luminance
from ..errors import ParameterError
from .compare import Tolerance, default_tolerance

__all__ = ["UNIT_ROUNDOFF", "DIVISION_ROUNDINGS", "FLIP_FRACTION", "WEIGHT_FLOOR_MIN", "FED_LAYERS", "gamma",
           "fed_tolerance",
           "fed_parameters", "fed_tolerance_of"]

#: u, the unit roundoff of float32 (round to nearest)
UNIT_ROUNDOFF = 2.0**-24
#: what one float32 division may cost, in u: GLSL and SPIR-V allow 2.5 ULP, and an ULP is at most 2 u
DIVISION_ROUNDINGS = 5
#: share of pixels a fed stage may fail by a single flipped test (docs/oracle.md: measured at most 1.3e-5)
FLIP_FRACTION = 1e-4
#: the smallest rho the visibility bound uses: 10 u / rho is then at most 6e-4 (the default is 0.02)
WEIGHT_FLOOR_MIN = 1e-3
#: the layers with a fed tolerance of their own, and the parameters each needs
FED_LAYERS = {
    "final": (),
    "ao": ("ssao_samples", "ssao_tile"),
    "ao_raw": (),
    "global": ("lights", "irradiance_sum"),
    "visibility": ("lights", "weight_floor"),
    "position": ("near", "far", "view_radius", "eye_max"),
}


def gamma(n):
    """Higham's ``gamma_n = n u / (1 - n u)``: the relative error of n roundings (float32)."""
    n = check_int("n", n, 0)
    if n * UNIT_ROUNDOFF >= 1:
        raise ParameterError(f"gamma({n}) is undefined: n u >= 1")
    return n * UNIT_ROUNDOFF / (1.0 - n * UNIT_ROUNDOFF)


def _needed(layer, values):
    missing = [name for name in FED_LAYERS[layer] if values.get(name) is None]
    if missing:
        raise ParameterError(f"the fed tolerance of {layer!r} needs {', '.join(m + '=' for m in missing)} "
                             "(fed_parameters(reference) reads them from a reference export)")


def fed_tolerance(layer, *, lights=None, irradiance_sum=None, weight_floor=None, ssao_samples=None, ssao_tile=None,
                  near=None, far=None, view_radius=None, eye_max=None):
    """The :class:`~hybridocc.oracle.compare.Tolerance` of a stage fed with the oracle's inputs.

    Parameters (keyword-only; each layer needs only its own, :data:`FED_LAYERS`)
    ----------
    layer : str
        ``final``, ``ao``, ``ao_raw``, ``global``, ``visibility`` or ``position``; any other name
        gives its default tolerance.
    lights : int >= 1
        N, the number of lights.
    irradiance_sum : float >= 0
        The largest channel of ``sum_l E_l``.
    weight_floor : float in (0, 1]
        rho: the smallest ``sum_l Y_l max(0, n.d_l) / sum_l Y_l`` over the covered pixels where it
        is > 0; a smaller rho than :data:`WEIGHT_FLOOR_MIN` is taken as that.
    ssao_samples, ssao_tile : int
        K and T.
    near, far, view_radius, eye_max : float > 0 (eye_max >= 0)
        The camera's planes, the longest view-space vector of its frustum, ``max_k |eye_k|``.
    """
    if layer not in FED_LAYERS:
        return default_tolerance(layer)
    values = dict(lights=lights, irradiance_sum=irradiance_sum, weight_floor=weight_floor, ssao_samples=ssao_samples,
                  ssao_tile=ssao_tile, near=near, far=far, view_radius=view_radius, eye_max=eye_max)
    _needed(layer, values)
    u, div = UNIT_ROUNDOFF, DIVISION_ROUNDINGS
    if layer == "final":
        return Tolerance()
    if layer == "ao_raw":
        return Tolerance(max_failing_fraction=FLIP_FRACTION)
    if layer == "ao":
        k = check_int("ssao_samples", ssao_samples, 2)
        if k & (k - 1) == 0:
            return Tolerance()
        taps = 2 * (check_int("ssao_tile", ssao_tile, 1) // 2) + 1
        return Tolerance(max_rel=gamma(taps * taps - 1 + div + 1))
    if layer == "global":
        n = check_int("lights", lights, 1)
        energy = check_real("irradiance_sum", irradiance_sum, 0.0)
        return Tolerance(max_abs=5 * u * energy / math.pi, max_rel=gamma(n - 1 + 5 + div),
                         max_failing_fraction=FLIP_FRACTION)
    if layer == "visibility":
        n = check_int("lights", lights, 1)
        rho = max(check_real("weight_floor", weight_floor, 0.0, 1.0, lo_open=True), WEIGHT_FLOOR_MIN)
        return Tolerance(max_abs=10 * u / rho, max_rel=gamma(2 * (n + 1) + div + 1),
                         max_failing_fraction=FLIP_FRACTION)
    # position
    n_, f_ = check_real("near", near, 0.0, lo_open=True), check_real("far", far, 0.0, lo_open=True)
    r, e = check_real("view_radius", view_radius, 0.0), check_real("eye_max", eye_max, 0.0)
    return Tolerance(max_abs=u * ((32 + 4 * f_ / n_) * r + 5 * e), max_rel=u)


# --------------------------------------------------------------------------------------------
# The parameters of a reference
# --------------------------------------------------------------------------------------------


def _parts(source):
    """(settings, camera, lights, buffers) of a Reference, Export or RenderResult."""
    inner = getattr(source, "inputs", None)
    if inner is not None and hasattr(inner, "camera") and hasattr(inner, "lights"):
        buffers = source.buffers if hasattr(source, "buffers") else inner.outputs
        return inner.settings, inner.camera, inner.lights, buffers
    if all(hasattr(source, name) for name in ("settings", "camera", "lights")):
        buffers = source.buffers if hasattr(source, "buffers") else source.outputs
        return source.settings, source.camera, source.lights, buffers
    raise ParameterError(f"fed tolerances need a reference export (a Reference, Export or RenderResult with its "
                         f"camera and lights), got {type(source).__name__}")


def _weight_floor(buffers, camera, lights):
    """rho of :func:`fed_tolerance`, in float64 from the reference's normal and position layers, over
    the covered pixels that some light reaches (1 when there are none: every pixel is exact)."""
    covered = buffers["triangle_id"] >= 0
    if not covered.any():
        return 1.0
    normal = buffers["normal"][covered].astype(np.float64)
    position = buffers["position"][covered].astype(np.float64)
    towards = np.asarray(camera.eye, np.float64) - position
    normal = np.where(((normal * towards).sum(axis=1) < 0)[:, None], -normal, normal)
    weights = luminance(np.asarray(lights.irradiance, np.float64))
    reached = np.zeros(len(normal))
    for direction, weight in zip(np.asarray(lights.directions, np.float64), weights):
        reached += weight * np.maximum(normal @ direction, 0.0)
    total = float(weights.sum())
    lit = reached[reached > 0]
    return float(lit.min() / total) if total > 0 and lit.size else 1.0


def fed_parameters(source, layer=None):
    """The keyword arguments of :func:`fed_tolerance` for ``source`` (a Reference, Export or
    RenderResult); with ``layer`` only those that layer needs (rho costs one pass over the
    lights, so it is computed only for ``visibility`` or when ``layer`` is None)."""
    settings, camera, lights, buffers = _parts(source)
    wanted = FED_LAYERS.get(layer, ()) if layer is not None else tuple(n for v in FED_LAYERS.values() for n in v)
    p = camera.projection_matrix
    values = {
        "lights": len(lights.directions),
        "irradiance_sum": float(np.asarray(lights.irradiance, np.float64).sum(axis=0).max()),
        "ssao_samples": int(settings.ssao_samples), "ssao_tile": int(settings.ssao_tile),
        "near": float(camera.near), "far": float(camera.far),
        "view_radius": float(camera.far * math.sqrt(1 + 1 / p[0, 0]**2 + 1 / p[1, 1]**2)),
        "eye_max": float(np.max(np.abs(np.asarray(camera.eye, np.float64)))),
    }
    out = {name: values[name] for name in wanted if name in values}
    if "weight_floor" in wanted:
        out["weight_floor"] = _weight_floor(buffers, camera, lights)
    return out


def fed_tolerance_of(source, layer):
    """:func:`fed_tolerance` of ``layer`` with the parameters of ``source`` (:func:`fed_parameters`)."""
    if layer not in FED_LAYERS:
        return default_tolerance(layer)
    return fed_tolerance(layer, **(fed_parameters(source, layer) if FED_LAYERS[layer] else {}))
