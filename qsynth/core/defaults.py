"""Every default of qsynth in one place, and the one validator of a sampling period.

Standard library only: the command line reads these names before any numerical import, and
every layer (the robot included) takes its defaults from here.
"""

from __future__ import annotations

import math

__all__ = ["DEFAULT_TS", "GRID_LOW", "GRID_HIGH", "GRID_POINTS", "DEFAULT_MARGIN", "DEFAULT_WEIGHT_CORNER",
           "DEFAULT_NOISE_FACTOR", "NOISE_CORNER_FRACTION", "NOISE_REPORT_FRACTION", "sampling_period"]

#: Sampling period of the controller [s]: 400 µs, Nyquist π/Ts = 7854 rad/s (the paper's DSP).
DEFAULT_TS = 400e-6

#: Lowest frequency of a design grid [rad/s] (the plant's integrator keeps ω = 0 out).
GRID_LOW = 1e-2
#: Top of a continuous design grid [rad/s]; a discrete grid ends at the Nyquist frequency π/Ts.
GRID_HIGH = 1e4
#: Points of a design grid (log-spaced).
GRID_POINTS = 400

#: Robust-stability margin: the bound on ‖R Q‖∞ is 1 − margin.
DEFAULT_MARGIN = 0.05
#: Corner ω_w [rad/s] of the objective weights W = W_d = ω_w/(s + ω_w).
DEFAULT_WEIGHT_CORNER = 10.0
#: k of the noise bound |u/q| ≤ k |u/q|_PID above the noise corner.
DEFAULT_NOISE_FACTOR = 2.0
#: Noise corner as a fraction of the design grid's top frequency (0.3 π/Ts on the unit circle).
NOISE_CORNER_FRACTION = 0.3
#: Where every Design reports |u/q|: this fraction of the Nyquist frequency π/Ts.
NOISE_REPORT_FRACTION = 0.5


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
