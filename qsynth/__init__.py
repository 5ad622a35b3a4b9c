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

import sys as _sys
from importlib import import_module as _import_module
from types import ModuleType as _ModuleType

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

__version__ = "0.1.0"

#: public name → module that defines it (a submodule itself when the name is the module's).
_LAZY = {
    "lti": ".lti", "presets": ".presets", "robot": ".robot",
    "PerturbedPlant": ".deviation", "deviation": ".deviation", "deviation_response": ".deviation",
    "perturbed_plant": ".deviation",
    "CoprimeFactors": ".factorization", "factorize": ".factorization", "factorize_general": ".factorization",
    "TwoDOFController": ".controller", "export_c": ".export", "sample_plant": ".sampled",
    "FrequencyData": ".frequency_data",
    "RationalFit": ".identification", "estimate_deviation": ".identification",
    "estimate_deviation_step": ".identification", "fit_rational": ".identification",
    "multisine": ".identification", "prbs": ".identification",
    "h2_norm": ".lti", "hinf_norm": ".lti", "log_grid": ".lti",
    "ClosedLoop": ".loop", "closed_loop": ".loop",
    "JointPlant": ".plant", "PIDGains": ".plant",
    "METHODS": ".synth", "Design": ".synth", "DesignProblem": ".synth", "Status": ".synth",
    "default_weight": ".synth", "synthesize": ".synth", "verify": ".synth",
    # submodules reachable as attributes, as when the package imported them eagerly
    "controller": ".controller", "export": ".export", "factorization": ".factorization", "frequency_data": ".frequency_data",
    "identification": ".identification", "loop": ".loop", "plant": ".plant", "synth": ".synth",
    "experiments": ".experiments", "campaign": ".campaign", "engines": ".engines",
}

#: names that are both a submodule and the public function it defines
_SHADOWED = {"deviation"}

__all__ = [
    "lti", "presets", "robot",
    "JointPlant", "PIDGains", "CoprimeFactors", "factorize", "factorize_general", "sample_plant",
    "PerturbedPlant", "perturbed_plant", "deviation", "deviation_response", "FrequencyData",
    "ClosedLoop", "closed_loop", "TwoDOFController", "export_c",
    "estimate_deviation", "estimate_deviation_step", "fit_rational", "RationalFit", "multisine", "prbs", "DesignProblem", "Design", "Status", "default_weight",
    "synthesize", "verify", "METHODS", "hinf_norm", "h2_norm", "log_grid",
    "QsynthError", "GainsError", "FactorizationError", "UnstableError", "ImproperError",
    "DataError", "DesignError", "SolverFailure",
]


def __getattr__(name: str):
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'qsynth' has no attribute {name!r}") from None
    mod = _import_module(module, __name__)
    value = mod if module == "." + name and name not in _SHADOWED else getattr(mod, name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__():
    names = {n for n in globals() if not n.startswith("_") or n.endswith("__")}
    return sorted((names | set(_LAZY) | set(__all__)) - {"__getattr__", "__dir__"})


class _Package(_ModuleType):
    """``qsynth.deviation`` is the function, as ``from .deviation import deviation`` made it
    when the package imported eagerly; importing the submodule of the same name (which sets
    the package attribute to the module) must not replace it."""

    def __setattr__(self, name, value):
        if name in _SHADOWED and isinstance(value, _ModuleType):
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
