"""The status of a Design."""

from __future__ import annotations

__all__ = ['Status']


class Status:
    """Status strings of a :class:`Design`."""

    OPTIMAL = "optimal"  #: solver converged, constraint verified
    FEASIBLE = "feasible"  #: a verified design, not claimed optimal (e.g. the paper's algorithm)
    TRIVIAL = "trivial"  #: only Q ≈ 0 satisfies the constraint
    VIOLATED = "violated"  #: the returned Q breaks ‖RQ‖∞ ≤ bound (e.g. a user-fixed gain)
    INFEASIBLE = "infeasible"  #: the requested structure cannot meet the constraint
    INACCURATE = "inaccurate"  #: solver stopped "almost solved": not a design
    SOLVER_ERROR = "solver_error"  #: numerical failure of the backend or of the objective: not a design

    ACCEPTED = frozenset({OPTIMAL, FEASIBLE, TRIVIAL})
