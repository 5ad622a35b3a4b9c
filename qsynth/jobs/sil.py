"""Software in the loop: the exported C controller run every sample inside the robot simulation.

:func:`software_in_the_loop` exports a joint's controller (:func:`~qsynth.codegen.c_export.export_c`),
compiles both variants (double and float32) as shared libraries
(:func:`~qsynth.codegen.c_library.build_library`) and runs the nonlinear robot three times on the
same loop (the Python reference loop of :class:`~qsynth.robot.sampled_loop.RobotLoop`: the same
RK4 steps, encoder quantization and torque saturation, joint 2 on its PID, joint 1 locked), with
the joint's controller once in Python and once as each C variant. The joint trajectories and
commands of each C run are compared with the Python run's over the whole record.

The scenario (:data:`STEPS`, :data:`PULSE`): steps of the command whose derivative kicks drive the
command into the limit ``u_max`` (the paper's soft PD reaches the robot's 30 Nm in no other way),
and a disturbance pulse at the joint that the observer estimates.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qsynth.codegen.c_export import export_c
from qsynth.codegen.c_library import CController, build_library
from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import SimulationError
from qsynth.jobs.robot_setup import OffsetController, RobotSetup
from qsynth.robot.model import command_limits
from qsynth.robot.sampled_loop import N_SAMPLES, RobotLoop

__all__ = ["SIL_TOLERANCE", "STEPS", "PULSE", "SilVariant", "SilResult", "software_in_the_loop", "robot_limit"]

#: Largest joint-angle deviation [rad] of a C run from the Python run accepted over the record:
#: the double variant evaluates the same expressions in another order (rounding ~1e-16), the float
#: variant rounds every coefficient and operation to float32 (within 1e-4 of each signal's range
#: on the export's vectors).
SIL_TOLERANCE = {"double": 1e-9, "float": 1e-5}
#: The steps of the command, added up: (onset [s], amplitude [rad]) each.
STEPS = ((0.1, 0.5), (1.5, -0.5), (3.0, 0.5))
#: The disturbance pulse at the joint: (onset [s], length [s], torque [Nm]).
PULSE = (4.0, 0.2, 1.0)


@dataclass(frozen=True)
class SilVariant:
    """One C variant against the Python controller in the same loop.

    Attributes
    ----------
    real : str
        ``"double"`` or ``"float"``.
    q_dev : float
        Largest |q_C − q_Python| over the record and the three joints [rad].
    u_dev : float
        Largest |u_C − u_Python| of the joint's command [unit of u].
    tolerance : float
        :data:`SIL_TOLERANCE` of the variant [rad].
    step_time : float
        Wall time per sample of the loop with this variant [s] (the C call through ctypes, the
        other joint's controller, the robot's RK4 step).
    """

    real: str
    q_dev: float
    u_dev: float
    tolerance: float
    step_time: float

    @property
    def within(self) -> bool:
        return bool(self.q_dev <= self.tolerance)


@dataclass(frozen=True)
class SilResult:
    """The software-in-the-loop runs of :func:`software_in_the_loop`.

    Attributes
    ----------
    joint : int
    n_samples : int
    Ts : float
    u_max : float or None
        The controller's actuator limit.
    tau_max : float
        The joint's drive torque limit on the robot [Nm].
    saturated : float
        Time the Python run's command spent at ±u_max [s].
    variants : tuple of SilVariant
        Double, then float.
    python_step_time : float
        Wall time per sample of the loop with the Python controller [s].
    directory : pathlib.Path
        Where the export and the libraries were written.
    """

    joint: int
    n_samples: int
    Ts: float
    u_max: float | None
    tau_max: float
    saturated: float
    variants: tuple
    python_step_time: float
    directory: Path

    @property
    def within(self) -> bool:
        """Every variant within its tolerance."""
        return all(v.within for v in self.variants)


def _inputs(n: int, Ts: float, joint: int, config) -> tuple[dict, dict]:
    """The references and disturbance torques of the scenario (module docstring)."""
    t = np.arange(n) * Ts
    r = {j: np.full(n, float(config[j - 1])) for j in (2, 3)}
    for onset, amplitude in STEPS:
        r[joint] = r[joint] + amplitude * (t >= onset)
    onset, length, torque = PULSE
    return r, {joint: torque * ((t >= onset) & (t < onset + length))}


def _run(setup, controllers, n, r, tau_d, what: str):
    loop = RobotLoop(setup.params, controllers, n_samples=n, graph=False)
    res = loop.run(r=r, tau_d=tau_d, x0=setup.x0(), method="loop")
    if not res.stable:
        raise SimulationError(f"the robot loop with the {what} controller is {res.message}")
    return res, res.wall_time / n


def software_in_the_loop(controller: TwoDOFController, directory, *, design=None, description=None,
                         joint: int = 3, setup: RobotSetup | None = None, n_samples: int = N_SAMPLES,
                         cc: str | None = None) -> SilResult:
    """Export ``controller`` into ``directory``, compile both variants and compare each, run every
    sample in the robot loop as ``joint``'s controller, with the Python controller in the same loop.

    Parameters
    ----------
    controller : TwoDOFController
        The joint's controller (angles relative to the start position, as the robot's controllers
        read them), with or without an actuator limit.
    directory : path-like
        Folder of the export and the two shared libraries (created if missing).
    design, description
        As for :func:`~qsynth.codegen.c_export.export_c` (the design is re-verified there).
    joint : int
        2 or 3; the other of the two runs its PID (the setup's, Python), joint 1 is locked.
    setup : RobotSetup, optional
        The robot and working configuration (default :class:`RobotSetup`).
    n_samples : int
        Samples of each run (default 12 500 = 5 s).
    cc : str, optional
        C compiler (default :func:`~qsynth.codegen.c_library.find_compiler`).

    Raises
    ------
    ExportError
        The export fails, no C compiler, or the libraries cannot be built or loaded.
    SimulationError
        ``joint`` is not 2 or 3, or a run of the loop is unstable (the message says when).
    """
    if joint not in (2, 3):
        raise SimulationError(f"joint = {joint!r} must be 2 or 3 (the joints the robot setup controls)")
    setup = RobotSetup() if setup is None else setup
    out = Path(directory)
    res = export_c(controller, out, design=design, description=description, n_vectors=1000)
    other = 5 - joint
    q0 = float(setup.config[joint - 1])
    r, tau_d = _inputs(n_samples, controller.Ts, joint, setup.config)
    pid = setup.controller(other, None, sampled=True, saturated=True)
    ref, py_time = _run(setup, {other: pid, joint: OffsetController(controller, q0)}, n_samples, r, tau_d, "Python")
    variants = []
    for real, nm in (("double", res.name), ("float", res.name + "_f32")):
        lib = build_library(res, out / f"lib{nm}.so", f32=real == "float", cc=cc)
        c = CController(lib, nm, res.nx, res.n_coeffs, controller.Ts, real)
        run, step_time = _run(setup, {other: pid, joint: OffsetController(c, q0)}, n_samples, r, tau_d,
                              f"C {real}")
        variants.append(SilVariant(real, float(np.max(np.abs(run.q - ref.q))),
                                   float(np.max(np.abs(run.u[:, joint - 1] - ref.u[:, joint - 1]))),
                                   SIL_TOLERANCE[real], step_time))
    u = ref.u[:, joint - 1]
    saturated = 0.0 if controller.u_max is None else \
        float(np.count_nonzero(np.abs(u) >= controller.u_max) * controller.Ts)
    return SilResult(joint, n_samples, controller.Ts, controller.u_max, float(setup.params.tau_max[joint - 1]),
                     saturated, tuple(variants), py_time, out)


def robot_limit(setup: RobotSetup | None = None, joint: int = 3) -> float:
    """The command limit of ``joint``'s drive on the setup's robot (τ_max / Kt)."""
    setup = RobotSetup() if setup is None else setup
    return float(command_limits(setup.params)[joint - 1])

