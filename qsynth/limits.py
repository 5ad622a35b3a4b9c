"""Documented ranges of the user-facing options, in one place and without heavy imports (the
command line checks them before loading python-control, SciPy, cvxpy or CasADi).

* Q order, convex program: 0–64 basis functions, the range the benchmarks verify (order 64
  takes about 10 s on two cores). Order 128 ran for a minute and then failed inside the
  numerics (non-finite values), and 10 000 ran for minutes.
* Q order, fixed-order NLP: 1–8. Each order costs several IPOPT solves from several starts;
  the benchmarks go to 6.
* Sampling period Ts: 1 µs – 0.1 s, a range of controller periods. The design command also
  rejects a Ts whose Nyquist frequency π/Ts lies below the nominal loop's bandwidth.
* Padé order of a plant delay: 1–12. Measured on the paper's case 1 (inertia ×1.6, damping
  ×1.2, delay 0.6 ms), the largest relative error of the rational R against the exact-delay R
  on 1e-2 … 1e4 rad/s falls to 3e-6 at order 8 (the Padé model's own error there is 2e-6),
  then rises with order although the Padé model is exact to rounding from order 13 on: 2e-4
  at 10, 1.5e-3 at 12, 2.4e-2 at 16, 0.21 at 25, 0.39 at 30; at 50 the coefficients of
  ``control.pade`` span 1e248 and overflow. Beyond 12 the model of R is numerical noise more
  than it is a better model.
* Rational fit of identified R: a max relative error above 0.25 against the coherent data is
  refused unless asked for (``qsynth identify --accept-fit``). The small-gain certificate is
  |R Q| ≤ 1 − margin on the model; a model 25 % off at a point is as wrong there as five
  default margins (0.05).
"""

from __future__ import annotations

import numbers

# The sampling period and its validator are defined in the robot package (a foundation that
# imports nothing else from qsynth); its timing module imports only the standard library.
from .robot.timing import DEFAULT_TS
from .robot.timing import sampling_period as _sampling_period

__all__ = ["ORDER_RANGES", "TS_RANGE", "DEFAULT_TS", "PADE_MAX", "FIT_ERROR_MAX", "check_order", "sampling_period"]

#: method → (lowest, highest) order of Q accepted.
ORDER_RANGES = {"convex": (0, 64), "fixed-order": (1, 8)}

#: (shortest, longest) sampling period [s] accepted for the controller coefficients and records.
TS_RANGE = (1e-6, 0.1)

#: Highest Padé order of a plant delay accepted (see the module docstring).
PADE_MAX = 12

#: Largest max relative error of a rational fit of R that ``qsynth identify`` writes without --accept-fit.
FIT_ERROR_MAX = 0.25


def check_order(method: str, order, error=ValueError) -> int:
    """``order`` as an int when it lies in the documented range of ``method``, else ``error``."""
    lo, hi = ORDER_RANGES[method]
    if isinstance(order, bool) or not isinstance(order, numbers.Integral):
        raise error(f"{method} order = {order!r} must be an integer from {lo} to {hi}")
    n = int(order)
    if not lo <= n <= hi:
        raise error(f"{method} order = {n} is outside the supported range {lo}–{hi}")
    return n


def sampling_period(Ts, error=None) -> float:
    """``Ts`` as a positive finite float [s], or ``error`` (default :class:`qsynth.errors.DataError`)
    naming the value: :func:`qsynth.robot.timing.sampling_period`, the one validator, with
    qsynth's default error."""
    if error is None:
        from .errors import DataError as error
    return _sampling_period(Ts, error)
