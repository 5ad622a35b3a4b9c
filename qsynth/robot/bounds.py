"""When a closed-loop run is declared unstable: the bounds, and their test over a whole trajectory."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from qsynth.core.errors import SimulationError

__all__ = ["StabilityBounds", "violation", "first_violation"]


@dataclass(frozen=True)
class StabilityBounds:
    """When a run is declared unstable (first sample where any test fails).

    Parameters
    ----------
    angle : float
        |q_j(t) − q_j(0)| beyond this [rad] (default 2π: a full turn away from the start is
        physically impossible for joints 2 and 3 without hitting the arm itself).
    speed_factor : float
        |q̇_j| beyond ``speed_factor × speed_max_j`` (Table 1) (default 2).
    Non-finite values anywhere in the sample are always unstable.
    """

    angle: float = 2.0 * math.pi
    speed_factor: float = 2.0

    def __post_init__(self):
        if not (self.angle > 0 and self.speed_factor > 0):
            raise SimulationError(f"bounds {self!r} must be positive")


def violation(bounds: StabilityBounds, speed_max, q, qd, row, q0) -> str | None:
    """What is wrong with one sample (angles ``q``, speeds ``qd``, all its values ``row``), or None.

    The tests in order: a non-finite value in ``row``; an angle more than ``bounds.angle`` from
    ``q0``; a speed beyond ``bounds.speed_factor × speed_max``.
    """
    if not np.all(np.isfinite(row)):
        return "non-finite values"
    dq = np.abs(q - q0)
    if np.any(dq > bounds.angle):
        j = int(np.argmax(dq)) + 1
        return f"joint {j} moved {dq[j - 1]:.3g} rad from its start (bound {bounds.angle:.3g})"
    vmax = bounds.speed_factor * np.asarray(speed_max)
    if np.any(np.abs(qd) > vmax):
        j = int(np.argmax(np.abs(qd) / vmax)) + 1
        return (f"joint {j} speed {qd[j - 1]:.3g} rad/s beyond "
                f"{bounds.speed_factor:g} x its maximum {vmax[j - 1] / bounds.speed_factor:.3g}")
    return None


def _all_finite(a) -> bool:
    """No NaN and no ±inf in ``a`` (two reductions: NaN carries through max and min)."""
    a = np.asarray(a)
    return a.size == 0 or bool(np.isfinite(a.max()) and np.isfinite(a.min()))


def first_violation(bounds: StabilityBounds, speed_max, q, qd, rows, q0) -> np.ndarray:
    """Index of the first sample that :func:`violation` rejects, per run (the number of samples if none).

    ``q``, ``qd``: (..., n, joints); ``rows``: (..., n, values); ``q0``: broadcast against ``q``.
    The same tests as :func:`violation`, on every sample at once.
    """
    vmax = bounds.speed_factor * np.asarray(speed_max)
    n = np.shape(rows)[-2]
    with np.errstate(invalid="ignore"):
        if _all_finite(rows) and not np.any(np.abs(q - q0) > bounds.angle) and not np.any(np.abs(qd) > vmax):
            return np.full(np.shape(rows)[:-2], n)  # the common case, without a mask per sample
        bad = (~np.all(np.isfinite(rows), axis=-1) | np.any(np.abs(q - q0) > bounds.angle, axis=-1)
               | np.any(np.abs(qd) > vmax, axis=-1))
    return np.where(bad.any(axis=-1), bad.argmax(axis=-1), n)
