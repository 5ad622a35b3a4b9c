"""Documented ranges of the user-facing options, in one place and without heavy imports (the
command line checks them before loading python-control, SciPy, cvxpy or CasADi).

* Q order, convex program: 0–64 basis functions, the range the benchmarks verify (order 64
  takes about 10 s on two cores). Order 128 ran for a minute and then failed inside the
  numerics (non-finite values), and 10 000 ran for minutes.
* Q order, fixed-order NLP: 1–8. Each order costs several IPOPT solves from several starts;
  the benchmarks go to 6.
* Sampling period Ts: 1 µs – 0.1 s, a range of controller periods. The design command also
  rejects a Ts whose Nyquist frequency π/Ts lies below the nominal loop's bandwidth. At 1 µs
  the 10 rad/s weight's pole lies within 1e-5 of z = 1 (python-control's H2 norm returns inf
  there; :func:`qsynth.core.lti.h2_norm` solves the Gramian itself): measured, the default design
  with ``--delay 0`` gives ‖W S‖₂ = 0.666 against 1.908 for Q = 0, as at 400 µs. What a short
  Ts limits is the plant delay it can sample (below).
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

Sizes (every size a user can type or a file can hold is bounded, so that what is accepted
runs in bounded memory and time; beyond these the command line ends with one line and exit 2):

* States of a model of R (a ``--r-model`` file, the sampled R of a perturbed plant): at most
  40. The discrete checks evaluate R on 8 400 frequencies by a per-point linear solve (the
  eigenvectors of a delay chain are defective), O(n³) each: measured on two cores, a design at
  37 states (a 30-sample delay) took 12–55 s by method (paper 48 s, fixed-order 55 s, convex
  12 s), at 67 states the paper's method ran for more than 120 s and a 607-state R (the 0.6 ms
  default delay at Ts = 1 µs) asked for 2.2 GiB in one evaluation.
* Whole samples of plant delay in a sampled R: at most 30, each one a state of R (a shift
  register), so that R of the joint (2 plant states, the hold's fraction, the computation delay
  and 4 states of the factors) stays within 40 states. At the paper's 400 µs that is 12 ms;
  at Ts = 1 µs, 30 µs, so ``design --ts 1e-6`` with the default 0.6 ms delay is refused and
  the message gives the shortest Ts the delay allows. ``design --delay 10`` (25 000 samples:
  a 25 000-state R whose A alone is 5 GB) is refused the same way.
* Plant order of ``--plant-tf``: at most 20 poles (R has the plant's states, the factors' and
  the Padé model's, at most 12, and stays within 40).
* Models in a model set (``--r-data``/``--r-model`` repeated, a list R): at most 20; each adds
  its constraint rows and an exact check per verification (the campaign's redesign uses 8).
* Frequency data: at most 20 000 points per model (a file or an estimate). The convex program
  takes every data point as a constraint row and the check a 10× denser grid: measured, 20 000
  points 17 s and 0.54 GB, 100 000 points 187 s and 1.0 GB.
* Welch segment of ``identify`` (``--nperseg``, and the default n/4 capped to it): at most
  32 768 samples, i.e. 16 385 frequency bins, within the frequency-data bound. The step
  estimate (ETFE) has a bin per two samples, so it takes records of at most 40 000 samples.
* Record length: at most 1 000 000 samples (2 500 s at 400 µs, 80× the paper's 5 s record);
  a CSV file (record or frequency data) at most 256 MiB with lines of at most 64 Ki characters,
  read row by row into arrays.
* JSON files (``--r-model``, ``export --design``): at most 8 MiB (a 40-state model is 40 kB, the
  JSON of a convex design of order 64 96 kB) and nested at most 32 levels (a model needs 4, a
  design 6); deeper nesting would exhaust Python's recursion in the JSON reader.
* Test vectors of ``export --vectors``: at most 1 000 000 samples (the Python controller runs
  them one by one, 49 µs a sample: 49 s, a 120 MB CSV; 10⁸ asked for 7 GB).
"""

from __future__ import annotations

import math
import numbers

# The sampling period and its validator are defined in qsynth.core.defaults (standard library only).
from qsynth.core.defaults import DEFAULT_TS
from qsynth.core.defaults import sampling_period as _sampling_period

__all__ = ["ORDER_RANGES", "TS_RANGE", "DEFAULT_TS", "PADE_MAX", "FIT_ERROR_MAX", "FIT_ORDER_MAX", "R_ORDER_MAX",
           "DELAY_SAMPLES_MAX", "PLANT_ORDER_MAX", "MODELS_MAX", "FREQUENCY_POINTS_MAX", "FREQUENCY_DATA_POINTS_MAX", "NPERSEG_MAX",
           "RECORD_SAMPLES_MAX", "CSV_BYTES_MAX", "CSV_LINE_MAX", "JSON_BYTES_MAX", "JSON_DEPTH_MAX", "VECTORS_MAX",
           "check_order", "sampling_period", "delay_samples", "check_delay_samples"]

#: method → (lowest, highest) order of Q accepted.
ORDER_RANGES = {"convex": (0, 64), "fixed-order": (1, 8)}

#: (shortest, longest) sampling period [s] accepted for the controller coefficients and records.
TS_RANGE = (1e-6, 0.1)

#: Highest Padé order of a plant delay accepted (see the module docstring).
PADE_MAX = 12

#: Largest max relative error of a rational fit of R that ``qsynth identify`` writes without --accept-fit.
FIT_ERROR_MAX = 0.25

#: Highest order of a rational fit of frequency data (``fit_rational``, ``identify --fit-order``).
FIT_ORDER_MAX = 12

#: Most states of one model of R (module docstring, "Sizes").
R_ORDER_MAX = 40

#: Most whole samples of plant delay in a sampled plant or R.
DELAY_SAMPLES_MAX = 30

#: Most poles of a plant given as a transfer function.
PLANT_ORDER_MAX = 20

#: Most models in a model set.
MODELS_MAX = 20

#: Most points of a design grid or of a list of frequencies.
FREQUENCY_POINTS_MAX = 20_000

#: Most points of frequency data of one model (many points are designed from log-spaced bins).
FREQUENCY_DATA_POINTS_MAX = 2_000_000

#: Longest Welch segment [samples].
NPERSEG_MAX = 32_768

#: Most samples of a record.
RECORD_SAMPLES_MAX = 1_000_000

#: Largest CSV file read [bytes].
CSV_BYTES_MAX = 256 * 2**20

#: Longest line of a CSV file read [characters].
CSV_LINE_MAX = 65_536

#: Largest JSON file read [bytes].
JSON_BYTES_MAX = 8 * 2**20

#: Deepest nesting of a JSON file read.
JSON_DEPTH_MAX = 32

#: Most samples of C test vectors.
VECTORS_MAX = 1_000_000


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
    """``Ts`` as a positive finite float [s], or ``error`` (default :class:`qsynth.core.errors.DataError`)
    naming the value: :func:`qsynth.core.defaults.sampling_period`, the one validator, with
    qsynth's default error."""
    if error is None:
        from qsynth.core.errors import DataError as error
    return _sampling_period(Ts, error)


def delay_samples(delay: float, Ts: float) -> int:
    """Whole samples ``l`` of ``delay = l·Ts + m`` (0 ≤ m < Ts; a remainder within 1e-9·Ts of a whole
    sample is rounded to it, as :func:`qsynth.core.sampled.split_delay` does)."""
    ratio = float(delay) / float(Ts)
    if not math.isfinite(ratio):
        return math.inf
    l = math.floor(ratio)
    return l + 1 if ratio - l > 1 - 1e-9 else l


def check_delay_samples(delay: float, Ts: float, error=None, option: str = "plant delay") -> int:
    """``delay_samples(delay, Ts)``, or ``error`` (default :class:`qsynth.core.errors.DataError`) when it
    exceeds :data:`DELAY_SAMPLES_MAX`, naming the delay and the shortest Ts it allows."""
    l = delay_samples(delay, Ts)
    if l > DELAY_SAMPLES_MAX:
        if error is None:
            from qsynth.core.errors import DataError as error
        shortest = float(delay) / (DELAY_SAMPLES_MAX + 1)
        longer = f"Ts above {shortest:.3g} s, " if shortest < TS_RANGE[1] else ""
        raise error(
            f"{option} {float(delay):g} s is {l if math.isfinite(l) else 'infinitely many'} samples at Ts = {float(Ts):g} s, "
            f"above the {DELAY_SAMPLES_MAX} whole samples a sampled R holds (each is a state of R, at most "
            f"{R_ORDER_MAX}); use {longer}a delay of at most {DELAY_SAMPLES_MAX * float(Ts):.3g} s, "
            "or a continuous design with a Padé model of the delay")
    return l
