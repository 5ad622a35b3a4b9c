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

``import qsynth`` is cheap: the names below are imported on first use (PEP 562), so that the
command line answers ``--help`` and reports bad input without loading python-control, SciPy,
cvxpy, CasADi or matplotlib.
"""

from importlib import import_module as _import_module

from qsynth.core.errors import (
    DataError,
    DesignError,
    FactorizationError,
    GainsError,
    ImproperError,
    QsynthError,
    SolverFailure,
    UnstableError,
)

__version__ = "0.1.0"

#: public name → module that defines it
_LAZY = {
    "PerturbedPlant": "qsynth.models.plant_deviation", "deviation": "qsynth.models.plant_deviation",
    "deviation_response": "qsynth.models.plant_deviation", "perturbed_plant": "qsynth.models.plant_deviation",
    "CoprimeFactors": "qsynth.factors.coprime", "factorize": "qsynth.factors.continuous",
    "factorize_general": "qsynth.factors.continuous",
    "TwoDOFController": "qsynth.controller.twodof", "export_c": "qsynth.codegen.c_export",
    "sample_plant": "qsynth.core.sampled", "FrequencyData": "qsynth.core.frequency_data",
    "RationalFit": "qsynth.models.rational_fit", "estimate_deviation": "qsynth.models.deviation_estimate",
    "estimate_deviation_step": "qsynth.models.deviation_estimate", "fit_rational": "qsynth.models.rational_fit",
    "multisine": "qsynth.models.excitation", "prbs": "qsynth.models.excitation",
    "h2_norm": "qsynth.core.lti", "hinf_norm": "qsynth.core.lti", "log_grid": "qsynth.core.lti",
    "LinearLoop": "qsynth.factors.loop", "closed_loop": "qsynth.factors.loop",
    "JointPlant": "qsynth.core.plant", "PIDGains": "qsynth.core.plant",
    "METHODS": "qsynth.synth", "Design": "qsynth.synth", "DesignProblem": "qsynth.synth", "Status": "qsynth.synth",
    "default_weight": "qsynth.synth", "synthesize": "qsynth.synth", "verify": "qsynth.synth",
}
#: modules reachable as attributes: ``qs.lti``, ``qs.presets``, ``qs.robot``, ``qs.synth``, ``qs.experiments``
_MODULES = {"lti": "qsynth.core.lti", "presets": "qsynth.core.presets", "robot": "qsynth.robot",
            "synth": "qsynth.synth", "experiments": "qsynth.jobs.experiments"}

__all__ = sorted(set(_LAZY) | set(_MODULES)) + [
    "QsynthError", "GainsError", "FactorizationError", "UnstableError", "ImproperError",
    "DataError", "DesignError", "SolverFailure",
]


def __getattr__(name: str):
    if name in _MODULES:
        value = _import_module(_MODULES[name])
    elif name in _LAZY:
        value = getattr(_import_module(_LAZY[name]), name)
    else:
        raise AttributeError(f"module 'qsynth' has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
