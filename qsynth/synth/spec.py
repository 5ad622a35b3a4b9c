"""What a user asks of a design, as given and validated: :class:`ProblemSpec`.

A spec holds the user's options exactly as given (None where a default applies); it checks them
and changes none. :func:`qsynth.synth.compile.compile_problem` turns a spec into the
:class:`~qsynth.synth.compiled.CompiledProblem` the synthesizers work on (grid, weights, model
set, bounds, objective terms): one pure function, so the same spec always gives the same problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.core.defaults import DEFAULT_MARGIN, DEFAULT_NOISE_FACTOR
from qsynth.core.errors import DataError, DesignError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import FREQUENCY_POINTS_MAX, MODELS_MAX
from qsynth.factors.coprime import CoprimeFactors
from qsynth.models.deviation_model import UNRESOLVED_FACTOR, DeviationModel

__all__ = ["ProblemSpec", "OBJECTIVES", "DC_MODES", "SETTLE_PID", "is_number", "frequencies"]

#: Objective names (``("sum", α)`` combines the first two).
OBJECTIVES = ("output", "input-disturbance", "sum")
#: DC conditions on Q ("auto": keep the nominal controller's integral action).
DC_MODES = ("auto", "zero", "observer", "free")
#: ``settle=`` value that asks for no mode of Q slower than the nominal (Q = 0) loop's slowest.
SETTLE_PID = "pid"


def is_number(x) -> bool:
    """A finite real number (not a bool, not a string)."""
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and bool(np.isfinite(x))


def frequencies(values, what: str, allow_empty: bool = False) -> np.ndarray:
    """``values`` as a float array (at least 1-D) of finite frequencies [rad/s], or :class:`DataError`
    naming the entry."""
    try:
        w = np.atleast_1d(np.array(values, dtype=float))
    except (TypeError, ValueError):
        raise DataError(f"{what} must be numbers in rad/s, got {values!r:.80}") from None
    if w.size == 0 and not allow_empty:
        raise DataError(f"{what} is empty")
    bad = ~np.isfinite(w)
    if bad.any():
        raise DataError(f"{what}: entry {int(np.flatnonzero(bad)[0])} is {float(w[bad][0])}; frequencies must be finite")
    return w


@dataclass(frozen=True, eq=False)
class ProblemSpec:
    """The options of a design problem as the user gave them (see
    :class:`~qsynth.synth.problem.DesignProblem` for their meaning); validated on creation."""

    factors: CoprimeFactors
    R: object
    omega: object = None
    weight: object = None
    margin: float = DEFAULT_MARGIN
    rolloff: bool = False
    q_hf_bound: float | None = None
    q_hf_frequency: float | None = None
    extra_omega: tuple = ()
    objective: object = "output"
    disturbance_weight: object = None
    dc: str = "auto"
    noise_factor: float | None = DEFAULT_NOISE_FACTOR
    r_outside: float | None = None
    unresolved_factor: float = UNRESOLVED_FACTOR
    settle: object = None

    def __post_init__(self):
        if not isinstance(self.factors, CoprimeFactors):
            raise DesignError(f"factors must be CoprimeFactors (qs.factorize), got a {type(self.factors).__name__}")
        m = self.margin
        if not (is_number(m) and 0 <= m < 1):
            raise DesignError(f"robust-stability margin = {m!r} must lie in [0, 1)")
        self.model_items()
        if self.omega is not None:
            self.grid()
        for name in ("q_hf_bound", "q_hf_frequency"):
            v = getattr(self, name)
            if v is not None and not (is_number(v) and v > 0):
                what = "high-frequency bound on |Q|" if name == "q_hf_bound" else "high-frequency bound corner"
                raise DesignError(f"{what} = {v!r}{'' if name == 'q_hf_bound' else ' rad/s'} must be positive")
        self.extra_frequencies()
        self.objective_weights()
        if not isinstance(self.dc, str) or self.dc not in DC_MODES:
            raise DesignError(f"dc = {self.dc!r} must be one of {', '.join(map(repr, DC_MODES))}")
        k = self.noise_factor
        if k is not None and not (is_number(k) and k > 1):
            raise DesignError(f"noise factor = {k!r} must be a number above 1 (|C_Q| ≤ k |C0|), or None for no bound")
        u = self.unresolved_factor
        if not (is_number(u) and u >= 1):
            raise DesignError(f"unresolved-peak factor = {u!r} must be a number ≥ 1")
        r = self.r_outside
        if r is not None and not (is_number(r) and r >= 0):
            raise DesignError(f"r_outside = {r!r} (assumed |R| outside the data's band) must be non-negative")
        t = self.settle
        if not (t is None or t == SETTLE_PID or (is_number(t) and t > 0)):
            raise DesignError(f"settle = {t!r} must be a positive time constant in seconds, {SETTLE_PID!r} (no mode "
                              "slower than the nominal loop's slowest) or None (no settling constraint)")

    @property
    def Ts(self) -> float | None:
        """The factors' sampling period [s] (None: continuous)."""
        return getattr(self.factors, "Ts", None)

    @property
    def many(self) -> bool:
        """R was given as a model set (a list or tuple)."""
        return isinstance(self.R, (list, tuple))

    def model_items(self) -> list:
        """The deviation models as a list, each checked for its type."""
        items = list(self.R) if self.many else [self.R]
        if not items:
            raise DataError("the model set R is empty; give at least one deviation")
        if len(items) > MODELS_MAX:
            raise DataError(f"the model set R has {len(items)} models, above the {MODELS_MAX} a design checks")
        for k, item in enumerate(items):
            if not isinstance(item, (ct.StateSpace, ct.TransferFunction, FrequencyData, DeviationModel)):
                where = f" (model {k + 1} of {len(items)})" if self.many else ""
                raise DataError(f"R must be a control.StateSpace or FrequencyData{where}, got {type(item).__name__}")
        return items

    def grid(self) -> np.ndarray | None:
        """The given design grid, checked (None: the default grid)."""
        if self.omega is None:
            return None
        w = frequencies(self.omega, "the design grid")
        if w.size > FREQUENCY_POINTS_MAX:
            raise DataError(f"the design grid has {w.size} points, above the {FREQUENCY_POINTS_MAX} a design takes")
        if w.ndim != 1 or w.size < 2 or np.any(np.diff(w) <= 0) or w[0] <= 0:
            raise DataError("the design grid must be 1-D, positive and strictly increasing")
        if self.Ts is not None and w[-1] > np.pi / self.Ts * (1 + 1e-12):
            raise DataError(f"the design grid ends at {w[-1]:.6g} rad/s, above the Nyquist frequency π/Ts = "
                            f"{np.pi / self.Ts:.6g} rad/s of the discrete factors")
        return w

    def extra_frequencies(self) -> tuple:
        """The given extra constraint frequencies, checked, sorted."""
        extra = frequencies(self.extra_omega, "the extra constraint frequencies", allow_empty=True).ravel()
        if extra.size and not np.all(extra > 0):
            raise DataError(f"the extra constraint frequency {float(extra[extra <= 0][0])!r} rad/s must be positive")
        if extra.size > FREQUENCY_POINTS_MAX:
            raise DataError(f"{extra.size} extra constraint frequencies are above the {FREQUENCY_POINTS_MAX} a design takes")
        return tuple(sorted(float(x) for x in extra))

    def objective_weights(self) -> tuple[float, float]:
        """(weight of ‖W S‖₂², weight of ‖W_d P S‖₂²) in J², from ``objective``."""
        obj = self.objective
        if isinstance(obj, str):
            if obj == "output":
                return (1.0, 0.0)
            if obj == "input-disturbance":
                return (0.0, 1.0)
        elif isinstance(obj, (tuple, list)) and len(obj) == 2 and obj[0] == "sum":
            alpha = obj[1]
            if not (is_number(alpha) and alpha >= 0):
                raise DesignError(f"the weight alpha of objective ('sum', alpha) = {alpha!r} must be a non-negative number")
            return (1.0, float(alpha))
        raise DesignError(f"objective = {obj!r} must be 'output', 'input-disturbance' or ('sum', alpha)")
