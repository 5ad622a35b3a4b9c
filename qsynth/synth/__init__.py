"""Synthesizers of the free parameter Q, all on one :class:`DesignProblem`, all returning a
:class:`Design`. Pick one with :func:`synthesize`."""

from __future__ import annotations

from importlib import import_module

from ..errors import DesignError
from .design import Design, Status, check_q, make_design
from .problem import DesignProblem, RSNorm, default_weight

__all__ = ["synthesize", "verify", "METHODS", "DesignProblem", "Design", "Status", "default_weight", "check_q", "make_design", "RSNorm"]

#: method name → (module, function). Modules are imported on first use so that the paper
#: algorithm does not pay for cvxpy or CasADi.
METHODS = {
    "paper": ("qsynth.synth.paper", "synthesize_paper"),
    "convex": ("qsynth.synth.convex", "synthesize_convex"),
    "fixed-order": ("qsynth.synth.fixed_order", "synthesize_fixed_order"),
}


def synthesize(problem: DesignProblem, method: str = "paper", **options) -> Design:
    """Design Q for ``problem`` with ``method`` ∈ {"paper", "convex", "fixed-order"}.

    ``options`` go to the synthesizer (e.g. ``cutoff=``/``gain=`` for "paper", ``order=`` for
    the others).
    """
    if method not in METHODS:
        raise DesignError(f"unknown synthesis method {method!r}; choose one of {', '.join(METHODS)}")
    mod, fn = METHODS[method]
    return getattr(import_module(mod), fn)(problem, **options)


def verify(problem: DesignProblem, Q, method: str = "user") -> Design:
    """Evaluate a Q of your own on ``problem``: objective, verified ‖R Q‖∞, status.

    Raises :class:`~qsynth.errors.UnstableError` / :class:`~qsynth.errors.ImproperError` when
    Q is not in RH∞. The status is FEASIBLE when the constraint holds, else VIOLATED.
    """
    import time

    from .records import GivenSteps

    return make_design(problem, Q, method, Status.FEASIBLE, time.perf_counter(), GivenSteps("given"))
