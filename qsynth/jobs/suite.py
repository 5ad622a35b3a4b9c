"""Reference design problems: the paper's cases, the robot, resonances, delays, a non-minimum-phase
perturbation, integral action, frequency data, and one with a known optimum.

Each :class:`ReferenceProblem` builds its :class:`DesignProblem` on demand (``build()``), so that
listing the suite costs nothing and the robot problem (an identification run, ~10 s) is made only
when asked for. ``benchmarks/fixed_order_suite.py`` runs every synthesizer on every problem;
the tests use a few of them.

The known optimum (``known-optimum``): factors with Y N⁻¹ ≡ c (a constant), R ≡ r (a constant)
and c > ρ = bound/r. The pointwise (non-causal) optimum is then Q_k = ρ at every grid point, a
constant — causal, stable, and in every synthesizer's search space — so the optimum of the
gridded problem is known in closed form:

    Q* = ρ,     J*² = (c − ρ)² Σ_k |b_k|²   (= the pointwise bound of :meth:`DesignProblem.pointwise_bound`)

with b_k the objective's weights, and J* is also (c − ρ) ‖W N U⁻¹ D‖₂ up to the grid's quadrature.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import control as ct
import numpy as np

from qsynth.core import presets
from qsynth.core.errors import DesignError
from qsynth.core.lti import log_grid, ss_inverse
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.factors.continuous import factorize
from qsynth.factors.coprime import CoprimeFactors
from qsynth.models.plant_deviation import PerturbedPlant, deviation, perturbed_plant, phase_free_bound
from qsynth.synth.problem import DesignProblem

__all__ = ["ReferenceProblem", "reference_problems", "reference_problem", "known_optimum_problem", "KnownOptimum"]

#: Options of every reference problem: the problem of eq. 11–12 as the suite measured it, without
#: the default noise bound of :class:`DesignProblem` (the known optimum's closed form, and the
#: suite's recorded figures, assume none). The DC condition stays at its default.
_REFERENCE = {"noise_factor": None}


@dataclass(frozen=True)
class ReferenceProblem:
    """A named reference problem; ``build()`` makes its DesignProblem."""

    name: str
    description: str
    build: Callable[[], DesignProblem]
    slow: bool = False


@dataclass(frozen=True)
class KnownOptimum:
    """The closed-form optimum of :func:`known_optimum_problem`."""

    problem: DesignProblem
    q_opt: float
    objective_grid: float


def known_optimum_problem(c: float = 2.0, r: float = 1.0, a: float = 20.0, k: float = 5.0, margin: float = 0.05) -> KnownOptimum:
    """Plant 1/s with N = 1/(s + a), D = s/(s + a), Y = c/(s + a), X = k, so that Y N⁻¹ = c and
    U = X N + Y D = (c s + k)/(s + a) is unimodular (c, k, a > 0); R = r. See the module docstring."""
    s = ct.tf("s")
    N, D, Y, X = ct.ss(1 / (s + a)), ct.ss(s / (s + a)), ct.ss(c / (s + a)), ct.ss(ct.tf([float(k)], [1.0]))
    U_tf = (c * s + k) / (s + a)
    U = ct.ss(U_tf)
    f = CoprimeFactors(N=N, D=D, X=X, Y=Y, U=U, Uinv=ss_inverse(U, "U"), plant=1 / s, controller=k * (s + a) / c,
                       Y_over_N=ct.tf([float(c)], [1.0]), info={"construction": "known optimum (Y N⁻¹ = c)"})
    prob = DesignProblem(f, ct.ss([], [], [], [[float(r)]]), margin=margin, **_REFERENCE)
    rho = prob.bound / r
    if not c > rho:
        raise DesignError(f"known optimum needs c = {c} > bound/r = {rho}")
    _, b = prob.objective_terms()
    return KnownOptimum(prob, float(rho), float((c - rho) * np.sqrt(np.sum(np.abs(b) ** 2))))


def _case1():
    plant, gains = presets.paper_case1()
    return plant, gains, factorize(plant, gains)


def _paper_case():
    plant, gains, f = _case1()
    return DesignProblem(f, deviation(f, perturbed_plant(plant, 1.6, 1.2, 0.6e-3), pade_order=3), **_REFERENCE)


def _paper_case2():
    plant, gains = presets.paper_case2()
    f = factorize(plant, gains)
    return DesignProblem(f, deviation(f, perturbed_plant(plant, 1.8, 1.0, 0.6e-3), pade_order=3), **_REFERENCE)


def _resonance_between_points():
    w = log_grid(1e-2, 1e4, 150)
    wr = float(np.sqrt(w[120] * w[121]))
    plant, gains, f = _case1()
    return DesignProblem(f, deviation(f, perturbed_plant(plant, resonance=(wr, 0.005))), omega=w, **_REFERENCE)


def _resonance_in_band():
    plant, gains, f = _case1()
    return DesignProblem(f, deviation(f, perturbed_plant(plant, 1.3, 1.0, resonance=(300.0, 0.02))), **_REFERENCE)


def _delay(inertia, damping, delay, order):
    def build():
        plant, gains, f = _case1()
        return DesignProblem(f, deviation(f, perturbed_plant(plant, inertia, damping, delay), pade_order=order), **_REFERENCE)
    return build


def _non_minimum_phase():
    plant, gains, f = _case1()
    z = 200.0
    tf = plant.scaled(1.2, 1.0).tf * ct.tf([-1 / z, 1.0], [1 / z, 1.0])  # an all-pass zero at +200 rad/s
    return DesignProblem(f, deviation(f, PerturbedPlant(tf, 0.0, "J×1.2, all-pass zero at +200 rad/s")), **_REFERENCE)


def _integral_baseline():
    plant, gains = presets.paper_pid_baseline()
    f = factorize(plant, gains)
    return DesignProblem(f, deviation(f, perturbed_plant(plant, 1.5, 1.0, 0.6e-3), pade_order=3), **_REFERENCE)


def _integral_axis():
    plant = JointPlant(Kt=1.0, J=0.05, B=0.2)
    gains = PIDGains(Kp=2.0, Ki=1.0, Kv=0.3, tau_d=presets.TAU_D)
    f = factorize(plant, gains)
    return DesignProblem(f, deviation(f, perturbed_plant(plant, 1.4, 1.0, 0.8e-3), pade_order=3), **_REFERENCE)


def _outside_bound(f, plant: PerturbedPlant, data, lo: float = 1e-6, hi: float = 1e8, points: int = 4000) -> float:
    """A bound on the true |R| outside the data's band, 5 % up: below the first point (down to
    ``lo`` rad/s) the true |R| itself on a dense grid (the delay's phase is negligible there, and
    |R| tends to a constant); above the last point (to ``hi``) the phase-free bound
    (:func:`~qsynth.models.plant_deviation.phase_free_bound`). Data that stop short of the axis
    certify nothing without such a bound; the suite knows the true plant, so it states one that
    holds."""
    below = np.abs(deviation(f, plant, omega=np.geomspace(lo, float(data.omega[0]), points)).values)
    above = phase_free_bound(f, plant, np.geomspace(float(data.omega[-1]), hi, points))
    return 1.05 * max(float(np.max(below)), above)


def _frequency_data():
    plant, gains, f = _case1()
    true = perturbed_plant(plant, 1.6, 1.2, 0.6e-3)
    R = deviation(f, true)
    return DesignProblem(f, R, r_outside=_outside_bound(f, true, R), **_REFERENCE)


def _frequency_data_resonance():
    plant, gains, f = _case1()
    true = perturbed_plant(plant, 1.2, 1.0, 0.4e-3, resonance=(150.0, 0.05))
    R = deviation(f, true)
    return DesignProblem(f, R, r_outside=_outside_bound(f, true, R), **_REFERENCE)


def _robot():
    from qsynth.jobs.experiments import RobotSetup, identify

    setup = RobotSetup()
    ident = identify(setup)
    return DesignProblem(setup.factors(3), ident.fits[3].model, **_REFERENCE)


def reference_problems(include_slow: bool = True) -> tuple[ReferenceProblem, ...]:
    """The suite (module docstring); ``include_slow=False`` leaves out the robot identification."""
    items = [
        ReferenceProblem("paper-case", "case 1 gains; J×1.6, B×1.2, 0.6 ms delay (Padé 3)", _paper_case),
        ReferenceProblem("paper-case2", "case 2 gains (Kv 0.338); J×1.8, 0.6 ms delay (Padé 3)", _paper_case2),
        ReferenceProblem("resonance-between-points", "case 1; mode at the log-midpoint of two grid points, ζ 0.005",
                         _resonance_between_points),
        ReferenceProblem("resonance-in-band", "case 1; J×1.3, mode 300 rad/s ζ 0.02", _resonance_in_band),
        ReferenceProblem("delay-1.2ms", "case 1; J×0.55, B×2, 1.2 ms delay (Padé 4)", _delay(0.55, 2.0, 1.2e-3, 4)),
        ReferenceProblem("delay-2ms", "case 1; J×0.5, 2 ms delay (Padé 5)", _delay(0.5, 1.0, 2.0e-3, 5)),
        ReferenceProblem("non-minimum-phase", "case 1; J×1.2, all-pass zero at +200 rad/s", _non_minimum_phase),
        ReferenceProblem("integral-baseline", "PID baseline gains (Ki 0.1); J×1.5, 0.6 ms (Padé 3)", _integral_baseline),
        ReferenceProblem("integral-axis", "J/Kt 0.05, B/Kt 0.2, Kp 2 Ki 1 Kv 0.3; J×1.4, 0.8 ms (Padé 3)", _integral_axis),
        ReferenceProblem("frequency-data", "case 1; J×1.6, B×1.2, 0.6 ms exact delay (R as data)", _frequency_data),
        ReferenceProblem("frequency-data-resonance", "case 1; J×1.2, mode 150 rad/s ζ 0.05, 0.4 ms (R as data)",
                         _frequency_data_resonance),
        ReferenceProblem("known-optimum", "Y N⁻¹ ≡ 2, R ≡ 1: optimum Q* = 0.95 in closed form",
                         lambda: known_optimum_problem().problem),
    ]
    if include_slow:
        items.insert(2, ReferenceProblem("robot", "joint 3 of the robot model, R identified (Q = 0) and fitted (order 4)",
                                         _robot, slow=True))
    return tuple(items)


def reference_problem(name: str) -> DesignProblem:
    """Build the reference problem called ``name``."""
    for rp in reference_problems():
        if rp.name == name:
            return rp.build()
    names = ", ".join(r.name for r in reference_problems())
    raise KeyError(f"no reference problem {name!r}; choose one of {names}")
