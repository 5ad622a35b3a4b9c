"""The simulated 3-DOF direct-drive arm of the paper (Table 1) and its closed loop.

- :mod:`.params`: every physical number (:class:`RobotParams`, :func:`paper_robot`).
- :mod:`.model`: Lagrangian dynamics in CasADi (:class:`RobotModel`), derived drive
  constants and the nominal per-joint plant (:func:`nominal_joint_plant`).
- :mod:`.dynamics`: the same Lagrangian in link frames with the payload and the friction scale as
  symbols, the equations of motion the closed-loop graph runs.
- :mod:`.controllers`: the per-joint controller contract, :class:`DiscretePID`,
  :class:`ParametricController`, and the step the graph runs with the coefficients as an input.
- :mod:`.loop_graph`: the one builder of the sampled-data closed loop, compiled once per structure
  with the controllers' coefficients, the robot's uncertain numbers, the references, the
  disturbance and the initial state as its inputs.
- :mod:`.sampled_loop`: one run with every signal (:class:`RobotLoop`, :func:`simulate`) and the
  Python-loop and solve_ivp references.
- :mod:`.batch`: many runs with the payload, friction, plant delay and pose of each as inputs
  (:class:`BatchLoop`; the Monte-Carlo campaign of :mod:`qsynth.jobs.campaign`).

The package imports nothing from qsynth outside ``qsynth.robot`` but ``qsynth.core``
(tests/test_layers.py checks it). The paper's experiments on this robot, which need the
factorizations, the controller and the synthesizers, are :mod:`qsynth.jobs.experiments`.

The names below are imported on first use (PEP 562), so that importing the package costs no CasADi import.
"""

from importlib import import_module as _import_module

#: public name → submodule that defines it
_LAZY = {
    "GRAVITY": ".params", "NOMINAL_CONFIG": ".params", "Component": ".params", "JointParams": ".params",
    "RobotParams": ".params", "paper_robot": ".params",
    "ModelError": ".model", "RobotModel": ".model", "drive_constants": ".model",
    "nominal_joint_plant": ".model", "quantize": ".model", "robot_model": ".model",
    "DiscretePID": ".controllers", "ParametricController": ".controllers", "JointStep": ".controllers",
    "joint_step": ".controllers", "StabilityBounds": ".bounds",
    "N_SAMPLES": ".sampled_loop", "TS": ".sampled_loop", "RobotLoop": ".sampled_loop",
    "ClosedLoop": ".sampled_loop", "SimulationError": ".sampled_loop", "SimulationResult": ".sampled_loop",
    "simulate": ".sampled_loop",
    "BatchLoop": ".batch", "BatchRuns": ".batch", "linearized_joint": ".batch",
    "DEFAULT_TS": "qsynth.core.defaults", "sampling_period": "qsynth.core.defaults",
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
