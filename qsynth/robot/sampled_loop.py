"""One closed-loop run of the arm with one discrete controller per joint: the graph and its references.

:class:`RobotLoop` is a view of the compiled closed loop of :mod:`qsynth.robot.loop_graph` (its
timing is documented there): the robot's own payload, friction scale 1, no plant delay, and the
controllers' coefficients are the graph's inputs of the run, so every loop of the same structure
(robot, number and sizes of the controllers, samples, switches) shares one compiled graph. Two
references are kept beside it: a Python loop calling each controller's ``.step`` and the RK4 step
of :meth:`qsynth.robot.model.RobotModel.step` (the world-frame model), and a
``scipy.integrate.solve_ivp`` loop (DOP853, tight tolerances, input held constant per sample).

Joints without a controller are *locked* (q̈ = 0, velocity 0): the paper moves only joints 2
and 3 and joint 1's own servo holds it; a rigid lock is the limit of a stiff servo and adds no
fast dynamics that the 400 µs step would have to resolve.

The controller contract is the one of :mod:`qsynth.robot.controllers`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Mapping

import numpy as np
from scipy.integrate import solve_ivp

from qsynth.core.defaults import DEFAULT_TS, sampling_period
from qsynth.core.errors import SimulationError
from qsynth.robot.bounds import StabilityBounds, first_violation, violation
from qsynth.robot.controllers import Controller, DiscretePID, _FastCall, joint_step
from qsynth.robot.loop_graph import LoopStructure, have_compiler, loop_graph
from qsynth.robot.model import quantize as quantize_np
from qsynth.robot.model import robot_model
from qsynth.robot.params import RobotParams

__all__ = [
    "SimulationError",
    "Controller",
    "DiscretePID",
    "StabilityBounds",
    "SimulationResult",
    "RobotLoop",
    "ClosedLoop",
    "simulate",
    "TS",
    "N_SAMPLES",
]

#: Sampling period of the paper's controller [s] (§5.2); the one definition is core.defaults.DEFAULT_TS.
TS = DEFAULT_TS
#: Samples per run: 12 500 × 400 µs = 5 s, the paper's identification record (§5.2).
N_SAMPLES = 12_500

#: Tolerances of the solve_ivp reference (DOP853). Tight enough that its own error is far
#: below the 1e-6 rad the graph is compared against.
IVP_RTOL = 1e-11
IVP_ATOL = 1e-12


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (a float array this module made and no one else holds), which is
    made read-only too, so that the view cannot be made writeable again."""
    a.setflags(write=False)
    return a.view()


@dataclass(frozen=True)
class SimulationResult:
    """One closed-loop run; arrays are read-only, one row per sample, columns joints 1..3.

    Attributes
    ----------
    t : (n,)  sample times t_k = k Ts [s].
    r : (n, 3)  references [rad].
    q, q_meas : (n, 3)  true and encoder angles at t_k [rad].
    qd : (n, 3)  joint speeds at t_k [rad/s].
    u : (n, 3)  controller command computed at t_k (0 for locked joints) [unit].
    torque : (n, 3)  motor torque applied during [t_k, t_k+1) = sat(Kt u[k−1]) [Nm].
    tau_d : (n, 3)  injected disturbance torque during [t_k, t_k+1) [Nm].
    xi, beta : (n, 3)  the controllers' internal signals ξ, β (paper eq. 7–8; 0 if none).
    controlled : joints that had a controller (others locked).
    stable : False if an instability was detected; the arrays then stop before it.
    unstable_at : time of detection [s] or None.
    message : what was detected, or "stable".
    method : "graph", "loop" or "solve_ivp".
    n_requested : samples asked for (n < n_requested after an instability).
    wall_time : seconds spent in the run (inputs, simulation, checks; building/compiling excluded).
    """

    t: np.ndarray
    r: np.ndarray
    q: np.ndarray
    q_meas: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    torque: np.ndarray
    tau_d: np.ndarray
    xi: np.ndarray
    beta: np.ndarray
    controlled: tuple[int, ...]
    stable: bool
    unstable_at: float | None
    message: str
    method: str
    Ts: float
    n_requested: int
    wall_time: float

    @property
    def duration(self) -> float:
        """Simulated time covered by the returned samples [s]."""
        return len(self.t) * self.Ts


def _joints(controllers) -> tuple[int, ...]:
    if not isinstance(controllers, Mapping) or not controllers:
        raise SimulationError(f"controllers = {controllers!r} must be a non-empty mapping joint -> controller")
    for j in controllers:
        if j not in (1, 2, 3):
            raise SimulationError(f"controller joint {j!r} must be 1, 2 or 3")
    return tuple(sorted(controllers))


def common_period(controllers) -> float:
    """The one sampling period of ``controllers`` (a mapping), checked."""
    Ts = {float(c.Ts) for c in controllers.values()}
    if len(Ts) != 1:
        raise SimulationError(f"controllers have different sampling periods {sorted(Ts)}")
    return sampling_period(Ts.pop(), SimulationError)


class RobotLoop:
    """A closed-loop structure, compiled once; :meth:`run` it on new data many times.

    Parameters
    ----------
    params : RobotParams
    controllers : mapping {joint (1..3): controller}
        One controller per controlled joint; the other joints are locked.
    n_samples : int
        Samples per run (default 12 500 = 5 s at 400 µs).
    quantize : bool
        Encoder quantization of the angles the controllers read.
    saturate : bool
        Torque saturation at τ_max (Table 1).
    substeps : int
        RK4 steps per sample (default 2, i.e. 200 µs).
    bounds : StabilityBounds
    jit : bool or None
        JIT-compile the graph with the system C compiler (default: if one is found).
    graph : bool
        Build the graph now (default). False: build it on the first ``method="graph"`` run, so that
        a loop of controllers that only implement ``step`` (no CasADi function) runs the Python
        references.
    """

    def __init__(self, params: RobotParams, controllers: Mapping[int, Controller], *,
                 n_samples: int = N_SAMPLES, quantize: bool = True, saturate: bool = True,
                 substeps: int = 2, bounds: StabilityBounds = StabilityBounds(),
                 jit: bool | None = None, graph: bool = True):
        if not isinstance(params, RobotParams):
            raise SimulationError(f"params = {params!r} must be a RobotParams")
        self.controlled = _joints(controllers)
        for name, v in (("n_samples", n_samples), ("substeps", substeps)):
            if int(v) != v or v < 1:
                raise SimulationError(f"{name} = {v!r} must be a positive integer")
        self.params = params
        self.controllers = {j: controllers[j] for j in self.controlled}
        self.locked = tuple(j for j in (1, 2, 3) if j not in controllers)
        self.Ts = common_period(self.controllers)
        self.nx = {j: int(c.nx) for j, c in self.controllers.items()}
        self.n_samples, self.substeps = int(n_samples), int(substeps)
        self.quantize, self.saturate, self.bounds = bool(quantize), bool(saturate), bounds
        self.jit = have_compiler() if jit is None else bool(jit)
        self._compiled = None
        if graph:
            self._build_graph()

    def _build_graph(self):
        """The compiled graph of this structure and the run's coefficient vector θ (built once)."""
        if self._compiled is None:
            steps = [joint_step(self.controllers[j]) for j in self.controlled]
            structure = LoopStructure.of(self.params, dict(zip(self.controlled, steps)), self.n_samples, self.Ts,
                                         quantize=self.quantize, saturate=self.saturate, substeps=self.substeps,
                                         delay=False, batch=1, jit=self.jit)
            theta = np.concatenate([[self.params.payload_mass, 1.0, 0.0], [s.offset for s in steps],
                                    *[s.coefficients for s in steps]])
            self._compiled = (loop_graph(structure, steps), theta)
        return self._compiled

    @property
    def _graph(self):
        return self._build_graph()[0]

    @property
    def _theta(self):
        return self._build_graph()[1]

    @property
    def native(self) -> bool:
        """Its graph runs in the compiled C loop (:mod:`qsynth.robot.native_loop`), which releases
        the interpreter lock while it runs (built here if it was not yet)."""
        return self._graph.native is not None

    @property
    def build_time(self) -> float:
        """Seconds spent building and compiling the graph (built here if it was not yet)."""
        return self._graph.build_time

    @property
    def model(self):
        """The world-frame :class:`~qsynth.robot.model.RobotModel` the references integrate."""
        return robot_model(self.params)

    # --- inputs --------------------------------------------------------------------------

    def _per_joint(self, value, name: str) -> np.ndarray:
        N = self.n_samples
        if value is None:
            return np.zeros((N, 3))
        if isinstance(value, Mapping):
            out = np.zeros((N, 3))
            for j, v in value.items():
                if j not in (1, 2, 3):
                    raise SimulationError(f"{name} joint {j!r} must be 1, 2 or 3")
                v = np.asarray(v, dtype=float)
                if v.ndim == 0 or v.shape == (N,):
                    out[:, j - 1] = v
                else:
                    raise SimulationError(
                        f"{name}[{j}] has shape {v.shape}; expected a scalar or ({N},)")
        else:
            a = np.asarray(value, dtype=float)
            if a.ndim == 0:
                out = np.full((N, 3), float(a))
            elif a.shape == (3,):
                out = np.tile(a, (N, 1))
            elif a.shape == (N, 3):
                out = a.copy()
            else:
                raise SimulationError(
                    f"{name} has shape {a.shape}; expected (), (3,), ({N}, 3) or a dict")
        if not np.all(np.isfinite(out)):
            raise SimulationError(f"{name} contains non-finite values")
        return out

    def _x0(self, x0) -> np.ndarray:
        if x0 is None:
            return np.r_[np.asarray(self.params.calibration_config, float), np.zeros(3)]
        x = np.asarray(x0, dtype=float).ravel()
        if x.shape != (6,) or not np.all(np.isfinite(x)):
            raise SimulationError(f"x0 = {x0!r} must be six finite numbers [q; q̇]")
        for j in self.locked:
            if x[2 + j] != 0.0:
                raise SimulationError(
                    f"x0 gives locked joint {j} the speed {x[2 + j]!r}; it must be 0")
        return x

    def _controller_states(self) -> list[np.ndarray]:
        xcs = []
        for j in self.controlled:
            xc = np.asarray(self.controllers[j].initial_state(), dtype=float).ravel()
            if xc.shape != (self.nx[j],):
                raise SimulationError(
                    f"controller {j} initial_state has shape {xc.shape}, nx = {self.nx[j]}")
            xcs.append(xc)
        return xcs

    # --- runs ----------------------------------------------------------------------------

    def run(self, r=None, tau_d=None, x0=None, method: str = "graph") -> SimulationResult:
        """Simulate ``n_samples`` samples.

        Parameters
        ----------
        r : references [rad]: None (0), scalar, (3,), (N, 3), or {joint: scalar or (N,)}.
            Columns of locked joints are ignored.
        tau_d : injected disturbance torques [Nm], same forms as ``r``.
        x0 : (6,) initial [q; q̇]; default the calibration configuration at rest.
        method : "graph" (one CasADi graph), "loop" (Python loop, controllers' ``.step``,
            same RK4) or "solve_ivp" (Python loop, scipy DOP853 per sample).
        """
        t0 = time.perf_counter()
        if method not in ("graph", "loop", "solve_ivp"):
            raise SimulationError(f"method = {method!r} must be 'graph', 'loop' or 'solve_ivp'")
        R = self._per_joint(r, "r")
        TD = self._per_joint(tau_d, "tau_d")
        x0 = self._x0(x0)
        failure = None
        if method == "graph":
            s0 = np.concatenate([x0, *self._controller_states(), np.zeros(len(self.controlled))])
            ci = [j - 1 for j in self.controlled]
            S, Y = self._graph.evaluate(s0[None], self._theta[None], R[None, :, ci], TD[None])
            Y, x_last = Y[0], S[0, :6]
        else:
            Y, x_last, failure = self._python_loop(R, TD, x0, method)
        return self._result(Y, R, TD, x0, method, t0, x_last, failure)

    def _python_loop(self, R, TD, x0, method):
        N, nc = self.n_samples, len(self.controlled)
        Y = np.full((N, 12 + 3 * nc), np.nan)
        x = x0.copy()
        xcs = dict(zip(self.controlled, self._controller_states()))
        u_prev = np.zeros(3)
        model = self.model
        tmax = np.asarray(self.params.tau_max)
        step = _FastCall(model.step(self.Ts, self.substeps, self.locked))
        ode = _FastCall(model.ode(self.locked))
        for k in range(N):
            q = x[:3]
            qm = quantize_np(q, self.params) if self.quantize else q.copy()
            us, xis, betas = [], [], []
            for j in self.controlled:
                xn, u, xi, beta = self.controllers[j].step(xcs[j], R[k, j - 1], qm[j - 1])
                xcs[j] = np.asarray(xn, float).ravel()
                us.append(float(u))
                xis.append(float(xi))
                betas.append(float(beta))
            tau = model.kt * u_prev
            if self.saturate:
                tau = np.clip(tau, -tmax, tmax)
            Y[k] = np.r_[q, qm, x[3:], us, tau, xis, betas]
            if violation(self.bounds, self.params.speed_max, q, x[3:], Y[k], x0[:3]):
                return Y[:k + 1], x, None  # stop stepping an unstable loop
            if method == "loop":
                x = step(x, tau, TD[k])[0]
            else:
                tk = k * self.Ts
                sol = solve_ivp(lambda t, z: ode(z, tau, TD[k])[0], (tk, tk + self.Ts), x, method="DOP853",
                                rtol=IVP_RTOL, atol=IVP_ATOL)
                if not sol.success:
                    return Y[:k + 1], x, f"solve_ivp failed at t = {tk:.6g} s: {sol.message}"
                x = sol.y[:, -1]
            u_prev = np.zeros(3)
            u_prev[[j - 1 for j in self.controlled]] = us
        return Y, x, None

    def _verdict(self, Y, x0, x_last, failure) -> tuple[int, str]:
        """Samples to keep and the message: the first sample out of bounds, else the state after the
        last one, else the reference's failure."""
        n = len(Y)
        q0 = x0[:3]
        stop = int(first_violation(self.bounds, self.params.speed_max, Y[:, 0:3], Y[:, 6:9], Y, q0))
        if stop < n:
            return stop, violation(self.bounds, self.params.speed_max, Y[stop, 0:3], Y[stop, 6:9], Y[stop], q0)
        if n == self.n_samples and failure is None:
            msg = violation(self.bounds, self.params.speed_max, x_last[:3], x_last[3:6], x_last, q0)
            if msg:
                return n, msg  # detected in the state after the last sample
        if failure is not None:
            return n - 1, failure
        return n, "stable"

    def _result(self, Y, R, TD, x0, method, t0, x_last, failure=None) -> SimulationResult:
        nc = len(self.controlled)
        stop, message = self._verdict(Y, x0, x_last, failure)
        stable = message == "stable"
        unstable_at = None
        if not stable:
            unstable_at = (stop if stop < len(Y) else self.n_samples) * self.Ts
            message = f"unstable at t = {unstable_at:.4f} s: {message}"
        Y = _read_only(np.ascontiguousarray(Y[:stop], dtype=float))  # views of it below, not copies
        ci = [j - 1 for j in self.controlled]

        def full(block):
            out = np.zeros((stop, 3))
            out[:, ci] = block
            return _read_only(out)

        o = 9
        return SimulationResult(
            t=_read_only(np.arange(stop) * self.Ts), r=_read_only(R)[:stop], q=Y[:, 0:3],
            q_meas=Y[:, 3:6], qd=Y[:, 6:9], u=full(Y[:, o:o + nc]),
            torque=Y[:, o + nc:o + nc + 3], tau_d=_read_only(TD)[:stop],
            xi=full(Y[:, o + nc + 3:o + 2 * nc + 3]), beta=full(Y[:, o + 2 * nc + 3:o + 3 * nc + 3]),
            controlled=self.controlled, stable=stable, unstable_at=unstable_at,
            message=message, method=method, Ts=self.Ts, n_requested=self.n_samples,
            wall_time=time.perf_counter() - t0,
        )


#: The former name of :class:`RobotLoop` (the robot's nonlinear loop; ``qsynth.ClosedLoop`` is the linear one).
ClosedLoop = RobotLoop


def simulate(params: RobotParams, controllers: Mapping[int, Controller], r=None, tau_d=None,
             x0=None, *, n_samples: int = N_SAMPLES, quantize: bool = True,
             saturate: bool = True, method: str = "graph", **options) -> SimulationResult:
    """One closed-loop run; the compiled graph is shared per structure (see RobotLoop)."""
    loop = RobotLoop(params, controllers, n_samples=n_samples, quantize=quantize,
                     saturate=saturate, **options)
    return loop.run(r, tau_d, x0, method)
