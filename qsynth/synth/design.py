"""The result every synthesizer returns: Q with its proof."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..errors import DesignError, ImproperError, UnstableError
from ..lti import as_ss, is_stable, minreal, relative_degree, zpk_string
from .problem import DesignProblem
from .records import GivenSteps

__all__ = ["Design", "Status", "make_design", "check_q"]


class Status:
    """Status strings of a :class:`Design`."""

    OPTIMAL = "optimal"  #: solver converged, constraint verified
    FEASIBLE = "feasible"  #: a verified design, not claimed optimal (e.g. the paper's algorithm)
    TRIVIAL = "trivial"  #: only Q ≈ 0 satisfies the constraint
    VIOLATED = "violated"  #: the returned Q breaks ‖RQ‖∞ ≤ bound (e.g. a user-fixed gain)
    INFEASIBLE = "infeasible"  #: the requested structure cannot meet the constraint
    INACCURATE = "inaccurate"  #: solver stopped "almost solved": not a design
    SOLVER_ERROR = "solver_error"  #: numerical failure of the backend: not a design

    ACCEPTED = frozenset({OPTIMAL, FEASIBLE, TRIVIAL})


def check_q(Q, name: str = "Q") -> ct.StateSpace:
    """Q as state space, or a named error if it is not stable and proper (Q ∈ RH∞)."""
    if isinstance(Q, ct.TransferFunction):
        rd = relative_degree(Q)
        if rd < 0:
            raise ImproperError(f"{name} has relative degree {rd}; it must be proper (Q in RH∞)")
    Qs = as_ss(Q)
    if Qs.nstates and not is_stable(Qs):
        p = np.linalg.eigvals(Qs.A)
        worst = p[np.argmax(p.real)]
        raise UnstableError(f"{name} has a pole at {worst:.6g}; it must be stable (Q in RH∞)")
    return Qs


@dataclass(frozen=True, eq=False)
class Design:
    """A designed free parameter Q and what proves it.

    Attributes
    ----------
    method : str
    Q : control.StateSpace
        Stable, proper (strictly proper where a roll-off was asked).
    order : int
        McMillan degree of Q (minimal realization).
    objective : float
        Exact ‖W S(Q)‖₂ (Gramian); ``objective_grid`` is the same on the design grid.
    rs_norm : float
        Verified ‖R Q‖∞: exact when ``rs_exact``, else on R's data 10× denser.
    rs_norm_grid : float
        ‖R Q‖∞ on the constraint grid the synthesizer used.
    bound : float
        1 − margin.
    status : str
        One of :class:`Status`.
    solve_time : float
        Wall time of the synthesis [s].
    steps : record
        What the synthesizer did, a frozen record with fixed fields (:mod:`qsynth.synth.records`:
        ``PaperSteps``, ``ConvexSteps``, ``FixedOrderSteps``, ``GivenSteps``).
    """

    method: str
    Q: ct.StateSpace
    order: int
    objective: float
    objective_grid: float
    rs_norm: float
    rs_norm_grid: float
    rs_peak_frequency: float
    rs_exact: bool
    bound: float
    status: str
    solve_time: float
    weight_band: str
    steps: object = field(default_factory=GivenSteps)
    message: str = ""

    @property
    def accepted(self) -> bool:
        """A usable design: an accepted status and the verified constraint holding."""
        return self.status in Status.ACCEPTED and self.rs_norm <= self.bound * (1 + 1e-9)

    @property
    def zpk(self) -> str:
        return zpk_string(self.Q)

    def summary(self) -> str:
        how = "exact" if self.rs_exact else "dense grid"
        return (
            f"{self.method:<14} order {self.order:>3}  ‖WS‖₂ = {self.objective:.6g}  "
            f"‖RQ‖∞ = {self.rs_norm:.4f} ({how}, bound {self.bound:.3g})  {self.status}  {self.solve_time:.3g} s"
        )


def _on_time_base(Q: ct.StateSpace, Ts) -> ct.StateSpace:
    """Q on the problem's time base: a static gain takes it; a dynamic Q must already have it."""
    q_ts = Q.dt if (Q.dt not in (0, None) and Q.dt is not True) else None
    if Q.nstates == 0:
        return ct.ss([], [], [], Q.D, 0 if Ts is None else Ts)
    if q_ts != Ts:
        q_txt = "continuous" if q_ts is None else f"discrete with dt = {q_ts:g} s"
        p_txt = "continuous" if Ts is None else f"discrete with Ts = {Ts:g} s"
        raise DesignError(f"Q is {q_txt} but the problem is {p_txt}; Q must have the problem's time base")
    return Q


def make_design(problem: DesignProblem, Q, method: str, status: str, started: float, steps=None, message: str = "") -> Design:
    """Evaluate ``Q`` on ``problem`` and wrap it as a :class:`Design` (``started`` = perf_counter at start)."""
    Qs = _on_time_base(check_q(Q), problem.Ts)
    Qm = minreal(Qs, tol=1e-9) if Qs.nstates else Qs
    rs = problem.rs_verified(Qm)
    elapsed = time.perf_counter() - started
    if status in Status.ACCEPTED and not rs.value <= problem.bound * (1 + 1e-9):
        message = (message + "; " if message else "") + (
            f"verified ‖RQ‖∞ = {rs.value:.4f} exceeds the bound {problem.bound:.4f}"
        )
        status = Status.VIOLATED
    return Design(
        method=method,
        Q=Qm,
        order=int(Qm.nstates),
        objective=problem.objective_exact(Qm),
        objective_grid=problem.objective_grid(Qm),
        rs_norm=rs.value,
        rs_norm_grid=rs.grid_value,
        rs_peak_frequency=rs.peak_frequency,
        rs_exact=rs.exact,
        bound=problem.bound,
        status=status,
        solve_time=elapsed,
        weight_band=problem.band,
        steps=GivenSteps() if steps is None else steps,
        message=message,
    )
