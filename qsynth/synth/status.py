"""The status of a design: what the synthesizer reports about its solve."""

from __future__ import annotations

from enum import StrEnum

__all__ = ["Status", "DESIGN_STATUSES"]


class Status(StrEnum):
    """How a synthesizer's solve ended. A string enum: ``Status.OPTIMAL == "optimal"``, and it is
    written to JSON and printed as its value."""

    OPTIMAL = "optimal"  #: solver converged, every statement of the certificate verified
    FEASIBLE = "feasible"  #: a verified design, not claimed optimal (e.g. the paper's algorithm)
    TRIVIAL = "trivial"  #: only Q ≈ 0 satisfies the constraint
    VIOLATED = "violated"  #: the returned Q breaks a statement of its certificate (e.g. a user-fixed gain)
    INFEASIBLE = "infeasible"  #: the requested structure cannot meet the constraint
    INACCURATE = "inaccurate"  #: solver stopped "almost solved": not a design
    SOLVER_ERROR = "solver_error"  #: numerical failure of the backend or of the objective: not a design

    @property
    def is_design(self) -> bool:
        """The solve produced a Q offered as a design (its certificate still has to hold)."""
        return self in DESIGN_STATUSES


#: Statuses under which a Q is offered as a design.
DESIGN_STATUSES = frozenset({Status.OPTIMAL, Status.FEASIBLE, Status.TRIVIAL})
