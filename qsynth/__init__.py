"""qsynth — design the free parameter Q of a PID-extended two-degrees-of-freedom compensator
with robust stability ‖R Q‖∞ < 1 (Shin, Fujiune, Suzuki, Okuma, Yamada).

Typical use::

    import qsynth as qs
    plant, gains = qs.presets.paper_case1()
    factors = qs.factorize(plant, gains, tau=2e-3, tau_d=1e-3)          # continuous
    sampled = qs.factorize(plant, gains, tau=2e-3, Ts=qs.lti.DEFAULT_TS)  # discrete, dt = Ts
    R = qs.deviation(factors, qs.perturbed_plant(plant, inertia=1.6, damping=1.2), pade_order=None)
    problem = qs.DesignProblem(factors, R)
    design = qs.synthesize(problem, method="paper")
    design.Q, design.order, design.rs_norm, design.objective, design.status
"""

from . import lti, presets, robot
from .deviation import PerturbedPlant, deviation, deviation_response, perturbed_plant
from .errors import (
    DataError,
    DesignError,
    FactorizationError,
    GainsError,
    ImproperError,
    QsynthError,
    SolverFailure,
    UnstableError,
)
from .factorization import CoprimeFactors, factorize, factorize_general
from .controller import TwoDOFController
from .frequency_data import FrequencyData
from .identification import RationalFit, estimate_deviation, estimate_deviation_step, fit_rational, multisine, prbs
from .lti import h2_norm, hinf_norm, log_grid
from .loop import ClosedLoop, closed_loop
from .plant import JointPlant, PIDGains
from .sampled import sample_plant
from .synth import METHODS, Design, DesignProblem, Status, default_weight, synthesize, verify

__version__ = "0.1.0"

__all__ = [
    "lti", "presets", "robot",
    "JointPlant", "PIDGains", "CoprimeFactors", "factorize", "factorize_general", "sample_plant",
    "PerturbedPlant", "perturbed_plant", "deviation", "deviation_response", "FrequencyData",
    "ClosedLoop", "closed_loop", "TwoDOFController",
    "estimate_deviation", "estimate_deviation_step", "fit_rational", "RationalFit", "multisine", "prbs", "DesignProblem", "Design", "Status", "default_weight",
    "synthesize", "verify", "METHODS", "hinf_norm", "h2_norm", "log_grid",
    "QsynthError", "GainsError", "FactorizationError", "UnstableError", "ImproperError",
    "DataError", "DesignError", "SolverFailure",
]
