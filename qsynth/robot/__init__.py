"""The simulated 3-DOF direct-drive arm of the paper (Table 1) and its closed loop.

- :mod:`.params`: every physical number (:class:`RobotParams`, :func:`paper_robot`).
- :mod:`.model`: Lagrangian dynamics in CasADi (:class:`RobotModel`), derived drive
  constants and the nominal per-joint plant (:func:`nominal_joint_plant`).
- :mod:`.simulate`: the sampled-data closed loop as one CasADi graph (:class:`ClosedLoop`,
  :func:`simulate`) with Python-loop and solve_ivp references.
- :mod:`.batch`: the same closed loop with the robot's uncertain parameters (payload,
  friction, plant delay, working configuration) as inputs of one compiled graph, mapped over
  many runs (:class:`BatchLoop`; the Monte-Carlo campaign of :mod:`qsynth.campaign`).
- :mod:`.timing`: the controller's sampling period and its validator (standard library only).

The package is a foundation: it imports nothing from qsynth outside ``qsynth.robot``
(tests/test_layers.py checks it). The paper's experiments on this robot, which need the
factorizations, the controller and the synthesizers, are :mod:`qsynth.experiments`.

The names below are imported on first use (PEP 562), so that ``qsynth.robot.timing`` (which
the command line reads) costs no CasADi import.
"""

import sys as _sys
from importlib import import_module as _import_module
from types import ModuleType as _ModuleType

#: public name → submodule that defines it
_LAZY = {
    "GRAVITY": ".params", "NOMINAL_CONFIG": ".params", "Component": ".params", "JointParams": ".params",
    "RobotParams": ".params", "paper_robot": ".params",
    "ModelError": ".model", "RobotModel": ".model", "drive_constants": ".model",
    "nominal_joint_plant": ".model", "quantize": ".model", "robot_model": ".model",
    "N_SAMPLES": ".simulate", "TS": ".simulate", "ClosedLoop": ".simulate", "DiscretePID": ".simulate",
    "SimulationError": ".simulate", "SimulationResult": ".simulate", "StabilityBounds": ".simulate",
    "simulate": ".simulate",
    "BatchLoop": ".batch", "BatchRuns": ".batch", "linearized_joint": ".batch",
    "DEFAULT_TS": ".timing", "sampling_period": ".timing",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    try:
        module = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'qsynth.robot' has no attribute {name!r}") from None
    mod = _import_module(module, __name__)
    value = getattr(mod, name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


#: names that are both a submodule and the public function it defines
_SHADOWED = {"simulate"}


class _Package(_ModuleType):
    """``qsynth.robot.simulate`` is the function, as the eager ``from .simulate import simulate``
    made it: importing the submodule of the same name (which sets the package attribute to the
    module) must not replace it."""

    def __setattr__(self, name, value):
        if name in _SHADOWED and isinstance(value, _ModuleType):
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package
