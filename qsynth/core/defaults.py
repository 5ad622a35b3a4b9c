"""The controller's sampling period and the one validator of a sampling period.

This module imports only the standard library: the robot package is a foundation that imports
nothing else from qsynth, and the command line reads these names (through
:mod:`qsynth.core.limits`) before any numerical import. ``qsynth.core.limits``, ``qsynth.core.lti``,
``qsynth.core.presets.TS`` and ``qsynth.robot.sampled_loop.TS`` re-export these same objects.
"""

from __future__ import annotations

import math

__all__ = ["DEFAULT_TS", "sampling_period"]

#: Sampling period of the paper's controller [s] (§5.2): 400 µs, Nyquist π/Ts = 7854 rad/s.
#: The one definition.
DEFAULT_TS = 400e-6


def sampling_period(Ts, error: type[Exception] = ValueError) -> float:
    """``Ts`` as a positive finite float [s], or ``error`` naming the value: the one validator
    of a sampling period (callers pass their own named error class)."""
    try:
        t = float(Ts)
    except (TypeError, ValueError) as exc:
        raise error(f"sampling period Ts = {Ts!r} must be a positive number of seconds") from exc
    if not (math.isfinite(t) and t > 0):
        raise error(f"sampling period Ts = {Ts!r} s must be positive and finite")
    return t
