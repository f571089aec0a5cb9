"""The light list: N directional lights, what sampling the probe makes
(:func:`hybridocc.stages.sampling.sample_probe`) and what the global pass shades with.

Conventions (docs/probe_and_lights.md):

* a light's ``direction`` is a float64 unit vector pointing **towards** the light, in the same
  sense as :func:`hybridocc.model.probe.texel_directions`;
* a light's ``irradiance`` (float64 RGB, >= 0) is the probe radiance integrated over the light's
  cell, ``sum(radiance * solid_angle)`` over the texels assigned to it: the irradiance the
  light delivers to a surface facing it.  A surface with normal n receives
  ``irradiance * max(0, n . direction)`` from it (before shadowing).

Between 1 and ``MAX_LIGHTS`` = 4096 lights.
"""
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

MAX_LIGHTS = 4096
#: tolerance on |direction| - 1
UNIT_TOLERANCE = 1e-9


def check_directions(directions, what="light directions"):
    """(N, 3) float64 C-contiguous copy of unit light ``directions``, 1 <= N <= MAX_LIGHTS, finite,
    |d| - 1 within UNIT_TOLERANCE; anything else is a ParameterError."""
    d = np.asarray(directions)
    if d.dtype.kind not in "fiu":
        raise ParameterError(f"{what} must be a real numeric array, got dtype {d.dtype}")
    d = np.array(d, dtype=np.float64, order="C", copy=True)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ParameterError(f"{what} must have shape (N, 3), got {d.shape}")
    if not (1 <= d.shape[0] <= MAX_LIGHTS):
        raise ParameterError(f"number of lights must be in [1, {MAX_LIGHTS}], got {d.shape[0]}")
    if not np.all(np.isfinite(d)):
        raise ParameterError(f"{what} must be finite")
    norm = np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    worst = int(np.argmax(np.abs(norm - 1.0)))
    if abs(norm[worst] - 1.0) > UNIT_TOLERANCE:
        raise ParameterError(f"{what} must be unit vectors (within {UNIT_TOLERANCE}); "
                             f"direction {worst} has length {norm[worst]!r}")
    return d


@dataclass(frozen=True, eq=False)
class Lights:
    """N directional lights.

    Parameters
    ----------
    directions : (N, 3) array_like
        Unit vectors (|d| - 1 within 1e-9) pointing towards the lights; 1 <= N <= 4096.
    irradiance : (N, 3) array_like
        RGB irradiance each light delivers to a surface facing it, finite, >= 0.

    Both are stored as read-only C-contiguous float64 copies.

    Raises
    ------
    ParameterError
        Wrong shapes, N out of range, non-finite values, non-unit directions, negative
        irradiance.
    """

    directions: np.ndarray
    irradiance: np.ndarray

    def __post_init__(self):
        d = check_directions(self.directions)
        e = np.asarray(self.irradiance)
        if e.dtype.kind not in "fiu":
            raise ParameterError(f"light irradiance must be a real numeric array, got dtype {e.dtype}")
        e = np.array(e, dtype=np.float64, order="C", copy=True)
        if e.shape != d.shape:
            raise ParameterError(f"light irradiance must have shape {d.shape} (like directions), got {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ParameterError("light irradiance must be finite")
        if np.any(e < 0):
            raise ParameterError(f"light irradiance must be >= 0; {int((e < 0).any(axis=1).sum())} lights are negative")
        d.setflags(write=False)
        e.setflags(write=False)
        object.__setattr__(self, "directions", d)
        object.__setattr__(self, "irradiance", e)

    @classmethod
    def single(cls, direction, irradiance=1.0):
        """One light.

        Parameters
        ----------
        direction : 3-sequence of float
            Towards the light; any finite non-zero vector, normalised here.
        irradiance : float or 3-sequence of float
            RGB irradiance (a number means grey), finite, >= 0.

        Returns
        -------
        Lights
            With N = 1.
        """
        d = np.asarray(direction, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)):
            raise ParameterError(f"light direction must be 3 finite numbers, got {direction!r}")
        norm = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if norm == 0.0:
            raise ParameterError("light direction must be a non-zero vector")
        e = np.asarray(irradiance, dtype=np.float64)
        if e.shape not in ((), (3,)):
            raise ParameterError(f"light irradiance must be a number or 3 numbers, got shape {e.shape}")
        return cls((d / norm)[None, :], np.broadcast_to(e, (3,))[None, :])

    def __len__(self):
        return self.directions.shape[0]

    @property
    def total_irradiance(self):
        """``irradiance.sum(axis=0)``, (3,) float64."""
        return self.irradiance.sum(axis=0)

    def __repr__(self):
        return f"Lights(n={len(self)}, total_irradiance={self.total_irradiance.tolist()})"


__all__ = ["Lights", "MAX_LIGHTS", "check_directions"]
