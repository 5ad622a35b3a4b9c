"""What a synthesizer did, as frozen records with fixed fields (``Design.steps``).

Every field exists whatever branch the synthesizer took, so code that reads a record (tests,
reports, the command line) reads attributes, never dictionary keys that may be missing. A
field that does not apply holds its documented empty value (``None``, ``()``, ``0``).
:meth:`as_dict` gives the plain nested dict for JSON.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields

__all__ = ["RefinementStep", "RefinementRecord", "StartRecord", "PaperSteps", "ConvexSteps", "FixedOrderSteps",
           "GivenSteps", "NO_REFINEMENT"]


def _plain(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    return v


class _Record:
    def as_dict(self) -> dict:
        """The record as a plain nested dict (tuples as lists, non-finite floats as None/"inf")."""
        return _plain(asdict(self))

    def field_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in fields(self))


@dataclass(frozen=True)
class RefinementStep(_Record):
    """One solve of the refinement loop.

    Attributes
    ----------
    iteration : int
        0 for the first solve.
    constraint_points : int
        Constraint frequencies of that solve.
    rs_grid, rs_verified : float
        ‖RQ‖∞ on the constraint grid and verified (exact or dense grid).
    peak_frequency : float
        Where the verified peak is [rad/s].
    kept_start : bool
        The solver's point was worse than the feasible-scaled start of this step (or failed),
        and the start was kept (fixed-order only).
    hf_peak, hf_peak_frequency : float or None
        sup |Q| above the noise corner, exact, and where (None: no noise bound).
    """

    iteration: int
    constraint_points: int
    rs_grid: float
    rs_verified: float
    peak_frequency: float
    kept_start: bool = False
    hf_peak: float | None = None
    hf_peak_frequency: float | None = None


@dataclass(frozen=True)
class RefinementRecord(_Record):
    """The refinement loop of :func:`qsynth.synth.refine.refine`.

    Attributes
    ----------
    refinements : int
        Re-solves after frequencies were added (0: the first solve verified).
    converged : bool
        The last solve met the bound (up to the polish tolerance) before the limit.
    frequencies : tuple of float
        Every constraint frequency added beyond the base grid [rad/s].
    history : tuple of RefinementStep
    first_rs_grid, first_rs_verified : float or None
        ‖RQ‖∞ of the first solve on its grid and verified; None when nothing was solved.
    scale : float
        Gain applied to the last Q to meet the bound (1.0 when none was needed).
    """

    refinements: int = 0
    converged: bool = False
    frequencies: tuple = ()
    history: tuple = ()
    first_rs_grid: float | None = None
    first_rs_verified: float | None = None
    scale: float = 1.0


#: The record of a design that ran no refinement loop.
NO_REFINEMENT = RefinementRecord()


@dataclass(frozen=True)
class StartRecord(_Record):
    """One start of the fixed-order synthesizer.

    Attributes
    ----------
    label : str
        Where it came from ("order 2 optimum", "paper", "convex 16 reduced", "random 0", …).
    objective_start : float
        ‖WS‖₂ on the grid at the start point (numerator fitted, scaled to the grid constraint);
        ``inf`` when the start could not be made.
    objective_screened : float
        ‖WS‖₂ on the grid after the screening solve (``inf`` if it failed).
    screen_status : str
        IPOPT's return status of the screening solve ("" when not screened).
    rank_objective : float
        min(objective_start, objective_screened): what screening ranks by.
    polished : bool
        The start went on to the full solve and refinement.
    objective_final : float or None
        ‖WS‖₂ on the grid of its verified final Q (None when not polished or failed).
    final_status : str
        IPOPT's return status of the last full solve ("" when not polished).
    iterations : int
        IPOPT iterations of all its full solves.
    refinements : int
    verified_as_given : bool
        The start Q itself meets the verified constraint at this order (a candidate as is).
    objective_as_given : float or None
        ‖WS‖₂ on the grid of the start Q as given, when it is a candidate (else None).
    objective_stopped : float or None
        ‖WS‖₂ on the grid of the converged refinement step at which its polish stopped, above the
        best verified candidate of the order at the time (None when it did not stop so).
    failure : str
        Why it produced no candidate ("" when it did).
    """

    label: str
    objective_start: float = math.inf
    objective_screened: float = math.inf
    screen_status: str = ""
    rank_objective: float = math.inf
    polished: bool = False
    objective_final: float | None = None
    final_status: str = ""
    iterations: int = 0
    refinements: int = 0
    verified_as_given: bool = False
    objective_as_given: float | None = None
    objective_stopped: float | None = None
    failure: str = ""


@dataclass(frozen=True)
class FixedOrderSteps(_Record):
    """Record of :func:`qsynth.synth.fixed_order.synthesize_fixed_order`.

    Attributes
    ----------
    order : int
        Requested order n.
    starts : tuple of StartRecord
    best_start : str
        Label of the start whose candidate was returned ("" when none).
    best_is_start_as_given : bool
        The returned Q is a start as given (no solve improved on it).
    ipopt_status : str
        IPOPT's return status of the returned Q's last solve ("" for a start as given).
    ipopt_success : bool
        IPOPT reported success on that solve.
    ipopt_iterations : int
    solves : int
        IPOPT solves in all (screening included).
    refinement : RefinementRecord
        Of the returned Q (:data:`NO_REFINEMENT` for a start as given).
    lower_orders : tuple of float
        ‖WS‖₂ on the grid of the results of orders 1 … n−1 used as starts (the ladder).
    pole_ceiling : float
        Largest pole magnitude allowed [rad/s] (the top of the problem's band).
    min_damping : float
        Smallest damping ratio allowed for a complex pole pair of Q.
    slow_mode_tau, slow_mode_residual : float or None
        With ``slow_mode``: the time constant of the loop's slowest pole p [s] and
        |1 − Q(p)/Q_min(p)| of the returned Q (None without it).
    """

    order: int
    starts: tuple = ()
    best_start: str = ""
    best_is_start_as_given: bool = False
    ipopt_status: str = ""
    ipopt_success: bool = False
    ipopt_iterations: int = 0
    solves: int = 0
    refinement: RefinementRecord = field(default=NO_REFINEMENT)
    lower_orders: tuple = ()
    pole_ceiling: float = math.nan
    min_damping: float = math.nan
    slow_mode_tau: float | None = None  #: τ of the loop pole the slow-mode condition is at [s] (None: off)
    slow_mode_residual: float | None = None  #: |1 − Q(p)/Q_min(p)| of the returned Q there


@dataclass(frozen=True)
class ConvexSteps(_Record):
    """Record of :func:`qsynth.synth.convex.synthesize_convex`.

    Attributes
    ----------
    order : int
    basis : str
        The basis' name (with its pole), "" when nothing was solved (a trivial problem).
    pole : float or None
        Laguerre pole [rad/s] (None for the "poles" basis).
    rank : int
        Directions kept after the SVD of the weighted basis matrix.
    solves : int
    solver : str
    solver_status : str
        cvxpy's status of the last solve.
    refinement : RefinementRecord
    slow_mode_tau, slow_mode_residual : float or None
        With ``slow_mode``: the time constant of the loop's slowest pole p [s] and
        |1 − Q(p)/Q_min(p)| of the returned Q (None without it).
    """

    order: int
    basis: str = ""
    pole: float | None = None
    rank: int = 0
    solves: int = 0
    solver: str = ""
    solver_status: str = ""
    refinement: RefinementRecord = field(default=NO_REFINEMENT)
    slow_mode_tau: float | None = None  #: τ of the loop pole the slow-mode condition is at [s] (None: off)
    slow_mode_residual: float | None = None  #: |1 − Q(p)/Q_min(p)| of the returned Q there


@dataclass(frozen=True)
class PaperSteps(_Record):
    """Record of :func:`qsynth.synth.paper.synthesize_paper` (steps 2a–2e).

    Attributes
    ----------
    filter_order : int
    cutoff : float
        Filter corner ω_c [rad/s].
    cutoff_rule : str
        How ω_c was chosen.
    extra_poles : tuple of float
        The filter's poles beyond the corner [rad/s].
    rs_qmin_band : float
        The paper's band check max_{ω ≤ ω_c} |R Q_min| (2b).
    rs_unit_gain : float
        ‖R Q_min Q_filter‖∞ at g = 1.
    step_2b_ok : bool
        2b holds at g = 1.
    gain : float
        Gain factor g of step 2c (1 when 2b holds).
    gain_rule : str
    """

    filter_order: int
    cutoff: float = math.nan
    cutoff_rule: str = ""
    extra_poles: tuple = ()
    rs_qmin_band: float = math.nan
    rs_unit_gain: float = math.nan
    step_2b_ok: bool = False
    gain: float = math.nan
    gain_rule: str = ""


@dataclass(frozen=True)
class GivenSteps(_Record):
    """Record of a Q evaluated by :func:`qsynth.synth.verify` (no synthesis)."""

    source: str = "given"
