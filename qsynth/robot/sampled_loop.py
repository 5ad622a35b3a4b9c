"""Sampled-data closed loop: the arm, one discrete controller per joint, one CasADi graph.

Timing (paper §5.2: Ts = 400 µs, one sample of computation)::

    t_k = k Ts        controller j reads q_meas,j(t_k) = round(q_j(t_k)/Δ_j)·Δ_j and r_j[k],
                      computes u_j[k] (and ξ_j[k], β_j[k]);
    [t_k, t_k+1)      the drive applies τ_m = sat(Kt u[k−1])  (zero-order hold, u[−1] = 0)
                      and the injected disturbance τ_d[k];
                      the plant moves by RK4 over Ts (a few fixed substeps).

One sample is a CasADi function ``(s_k, r_k, τ_d[k]) -> (s_k+1, y_k)`` of the state
``s = [q; q̇; controller states; u_prev]``; ``Function.mapaccum`` chains N of them into one
graph, which is JIT-compiled once per structure (robot, controllers, N, switches) and cached.
Two references are kept beside it: a Python loop calling each controller's ``.step`` and the
same RK4 step function, and a ``scipy.integrate.solve_ivp`` loop (DOP853, tight tolerances,
input held constant per sample).

Joints without a controller are *locked* (q̈ = 0, velocity 0): the paper moves only joints 2
and 3 and joint 1's own servo holds it; a rigid lock is the limit of a stiff servo and adds no
fast dynamics that the 400 µs step would have to resolve.

Controller contract (implemented by :class:`qsynth.controller.twodof` and :class:`DiscretePID`):
``.nx: int``, ``.Ts: float``, ``.initial_state() -> ndarray (nx,)``,
``.casadi_function() -> Function (x[nx], r, q) -> (x_next[nx], u, xi, beta)``,
``.step(x, r, q) -> (x_next, u, xi, beta)``.
"""

from __future__ import annotations

import math
import shutil
import time
from dataclasses import dataclass
from typing import Mapping, Protocol

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from qsynth.core.cache import jit_options
from qsynth.core.defaults import DEFAULT_TS, sampling_period
from qsynth.core.errors import SimulationError
from qsynth.robot.model import quantize as quantize_np
from qsynth.robot.model import robot_model
from qsynth.robot.params import RobotParams

__all__ = [
    "SimulationError",
    "Controller",
    "DiscretePID",
    "StabilityBounds",
    "SimulationResult",
    "ClosedLoop",
    "simulate",
    "TS",
    "N_SAMPLES",
]

#: Sampling period of the paper's controller [s] (§5.2); the one definition is robot.timing.DEFAULT_TS.
TS = DEFAULT_TS
#: Samples per run: 12 500 × 400 µs = 5 s, the paper's identification record (§5.2).
N_SAMPLES = 12_500

#: Tolerances of the solve_ivp reference (DOP853). Tight enough that its own error is far
#: below the 1e-6 rad the graph is compared against.
IVP_RTOL = 1e-11
IVP_ATOL = 1e-12



class Controller(Protocol):
    """The per-joint controller contract (see module docstring)."""

    nx: int
    Ts: float

    def initial_state(self) -> np.ndarray: ...

    def casadi_function(self) -> ca.Function: ...

    def step(self, x, r, q): ...


class DiscretePID:
    """Minimal discrete PID implementing the controller contract (tests, benchmarks).

    ``u[k] = Kp e[k] + Ki I[k] + d[k]``, ``e = r − q``, ``I[k+1] = I[k] + Ts e[k]``,
    ``d[k] = (τ_d d[k−1] + Kv (e[k] − e[k−1])) / (τ_d + Ts)``: backward-Euler
    ``Kp + Ki/s + Kv s/(1 + τ_d s)``. State ``x = [I, d, e_prev]``; ξ = β = 0 (a PID has no
    2-DOF internal signals). One definition: :meth:`step` evaluates :meth:`casadi_function`.
    """

    nx = 3

    def __init__(self, Kp: float, Ki: float = 0.0, Kv: float = 0.0, tau_d: float = 1e-3,
                 Ts: float = TS):
        vals = dict(Kp=Kp, Ki=Ki, Kv=Kv, tau_d=tau_d, Ts=Ts)
        for name, v in vals.items():
            if not math.isfinite(float(v)):
                raise SimulationError(f"{name} = {v!r} must be finite")
        Ts = sampling_period(Ts, SimulationError)
        if tau_d < 0:
            raise SimulationError(f"tau_d = {tau_d!r} must be non-negative")
        self.Kp, self.Ki, self.Kv, self.tau_d, self.Ts = (float(Kp), float(Ki), float(Kv),
                                                          float(tau_d), float(Ts))
        x = ca.SX.sym("x", 3)
        r = ca.SX.sym("r")
        q = ca.SX.sym("q")
        e = r - q
        d = (self.tau_d * x[1] + self.Kv * (e - x[2])) / (self.tau_d + self.Ts)
        u = self.Kp * e + self.Ki * x[0] + d
        x_next = ca.vertcat(x[0] + self.Ts * e, d, e)
        self._f = ca.Function("pid", [x, r, q], [x_next, u, ca.SX(0), ca.SX(0)],
                              ["x", "r", "q"], ["x_next", "u", "xi", "beta"])
        self._fast = _FastCall(self._f)

    def initial_state(self) -> np.ndarray:
        return np.zeros(3)

    def casadi_function(self) -> ca.Function:
        return self._f

    def step(self, x, r, q):
        xn, u, xi, beta = self._fast(x, r, q)
        return xn, float(u[0]), float(xi[0]), float(beta[0])


@dataclass(frozen=True)
class StabilityBounds:
    """When a run is declared unstable (first sample where any test fails).

    Parameters
    ----------
    angle : float
        |q_j(t) − q_j(0)| beyond this [rad] (default 2π: a full turn away from the start is
        physically impossible for joints 2 and 3 without hitting the arm itself).
    speed_factor : float
        |q̇_j| beyond ``speed_factor × speed_max_j`` (Table 1) (default 2).
    Non-finite values anywhere in the sample are always unstable.
    """

    angle: float = 2.0 * math.pi
    speed_factor: float = 2.0

    def __post_init__(self):
        if not (self.angle > 0 and self.speed_factor > 0):
            raise SimulationError(f"bounds {self!r} must be positive")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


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
    wall_time : seconds spent in the run itself (building/compiling excluded).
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


class _FastCall:
    """Evaluate a numeric CasADi Function through preallocated buffers.

    ``Function.buffer()`` skips the numpy -> DM conversion of ``f(x, ...)``, which costs
    ~0.2 ms per call here against ~10 µs for the evaluation itself; the Python reference
    loops call their functions 12 500 times per run.
    """

    def __init__(self, f: ca.Function):
        self._args = [np.zeros(f.nnz_in(i)) for i in range(f.n_in())]
        self._outs = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        self._buf, self._trigger = f.buffer()
        for i, a in enumerate(self._args):
            self._buf.set_arg(i, memoryview(a))
        for i, o in enumerate(self._outs):
            self._buf.set_res(i, memoryview(o))

    def __call__(self, *args) -> list[np.ndarray]:
        for dst, src in zip(self._args, args):
            dst[:] = src
        self._trigger()
        return [o.copy() for o in self._outs]


def _have_compiler() -> bool:
    return shutil.which("gcc") is not None or shutil.which("cc") is not None


def _fn_key(f: ca.Function):
    try:
        return f.serialize()
    except Exception:  # an external/jitted function cannot be serialized: key by identity
        return ("id", id(f))


class ClosedLoop:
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
    """

    _cache: dict = {}

    def __init__(self, params: RobotParams, controllers: Mapping[int, Controller], *,
                 n_samples: int = N_SAMPLES, quantize: bool = True, saturate: bool = True,
                 substeps: int = 2, bounds: StabilityBounds = StabilityBounds(),
                 jit: bool | None = None):
        if not isinstance(params, RobotParams):
            raise SimulationError(f"params = {params!r} must be a RobotParams")
        if not isinstance(controllers, Mapping) or not controllers:
            raise SimulationError(
                f"controllers = {controllers!r} must be a non-empty mapping joint -> controller")
        for j in controllers:
            if j not in (1, 2, 3):
                raise SimulationError(f"controller joint {j!r} must be 1, 2 or 3")
        if int(n_samples) != n_samples or n_samples < 1:
            raise SimulationError(f"n_samples = {n_samples!r} must be a positive integer")
        self.params = params
        self.controlled = tuple(sorted(controllers))
        self.controllers = {j: controllers[j] for j in self.controlled}
        self.locked = tuple(j for j in (1, 2, 3) if j not in controllers)
        Ts = {float(c.Ts) for c in self.controllers.values()}
        if len(Ts) != 1:
            raise SimulationError(f"controllers have different sampling periods {sorted(Ts)}")
        self.Ts = sampling_period(Ts.pop(), SimulationError)
        self.nx = {j: int(c.nx) for j, c in self.controllers.items()}
        self.n_samples = int(n_samples)
        self.quantize = bool(quantize)
        self.saturate = bool(saturate)
        self.substeps = int(substeps)
        self.bounds = bounds
        self.jit = _have_compiler() if jit is None else bool(jit)
        self.model = robot_model(params)
        self._plant_step = self.model.step(self.Ts, self.substeps, self.locked)
        self._ode = self.model.ode(self.locked)
        key = (params, tuple((j, _fn_key(self.controllers[j].casadi_function()))
                             for j in self.controlled),
               self.n_samples, self.quantize, self.saturate, self.substeps, self.Ts, self.jit)
        if key not in ClosedLoop._cache:
            ClosedLoop._cache[key] = self._build()
        self._sample, self._graph, self.build_time = ClosedLoop._cache[key]

    # --- graph ---------------------------------------------------------------------------

    def _sample_function(self, sym) -> ca.Function:
        nc = len(self.controlled)
        nxc = sum(self.nx.values())
        s = sym.sym("s", 6 + nxc + nc)
        r = sym.sym("r", nc)
        taud = sym.sym("tau_d", 3)
        x = s[:6]
        q = x[:3]
        q_meas = self.model.quantize(q) if self.quantize else q
        u_prev = s[6 + nxc:]
        u_full_prev = [0, 0, 0]
        xc_next, us, xis, betas = [], [], [], []
        off = 6
        for i, j in enumerate(self.controlled):
            f = self.controllers[j].casadi_function()
            xc = s[off:off + self.nx[j]]
            off += self.nx[j]
            xn, u, xi, beta = f(xc, r[i], q_meas[j - 1])
            xc_next.append(xn)
            us.append(u)
            xis.append(xi)
            betas.append(beta)
            u_full_prev[j - 1] = u_prev[i]
        tau = self.model.actuator(ca.vertcat(*u_full_prev), self.saturate)
        x_next = self._plant_step(x, tau, taud)
        s_next = ca.vertcat(x_next, *xc_next, *us)
        y = ca.vertcat(q, q_meas, x[3:], *us, tau, *xis, *betas)
        return ca.Function("sample", [s, r, taud], [s_next, y], ["s", "r", "tau_d"],
                           ["s_next", "y"])

    def _build(self):
        t0 = time.perf_counter()
        try:
            sample = self._sample_function(ca.SX)
        except Exception:
            # A controller function that cannot be evaluated on SX (e.g. it embeds an
            # MX-only node): build the sample in MX instead; mapaccum and JIT accept both.
            sample = self._sample_function(ca.MX)
        if sample.is_a("SXFunction"):
            sample = ca.Function("sample", sample.sx_in(), sample.call(sample.sx_in()),
                                 sample.name_in(), sample.name_out(), {"cse": True})
        acc = sample.mapaccum("run", self.n_samples)
        opts = {}
        if self.jit:
            opts = jit_options()  # source and library in qsynth's cache folder, not the working directory
        ins = [ca.MX.sym(n, acc.size_in(i)) for i, n in enumerate(acc.name_in())]
        graph = ca.Function("closed_loop", ins, acc.call(ins), acc.name_in(), acc.name_out(),
                            opts)
        return sample, graph, time.perf_counter() - t0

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
                if v.ndim == 0:
                    out[:, j - 1] = v
                elif v.shape == (N,):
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

    def _s0(self, x0: np.ndarray) -> np.ndarray:
        xcs = []
        for j in self.controlled:
            xc = np.asarray(self.controllers[j].initial_state(), dtype=float).ravel()
            if xc.shape != (self.nx[j],):
                raise SimulationError(
                    f"controller {j} initial_state has shape {xc.shape}, nx = {self.nx[j]}")
            xcs.append(xc)
        return np.concatenate([x0, *xcs, np.zeros(len(self.controlled))])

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
        R = self._per_joint(r, "r")
        TD = self._per_joint(tau_d, "tau_d")
        x0 = self._x0(x0)
        if method == "graph":
            t0 = time.perf_counter()
            ci = [j - 1 for j in self.controlled]
            S, Y = self._graph(self._s0(x0), R[:, ci].T, TD.T)
            wall = time.perf_counter() - t0
            Y = np.array(Y).T
            S_last = np.array(S)[:6, -1]
        elif method in ("loop", "solve_ivp"):
            Y, S_last, wall, failure = self._python_loop(R, TD, x0, method)
            if failure:
                return self._result(Y, R, TD, x0, method, wall, S_last, failure)
        else:
            raise SimulationError(f"method = {method!r} must be 'graph', 'loop' or 'solve_ivp'")
        return self._result(Y, R, TD, x0, method, wall, S_last)

    def _bad(self, q, qd, row, q0) -> str | None:
        if not np.all(np.isfinite(row)):
            return "non-finite values"
        dq = np.abs(q - q0)
        if np.any(dq > self.bounds.angle):
            j = int(np.argmax(dq)) + 1
            return f"joint {j} moved {dq[j - 1]:.3g} rad from its start (bound {self.bounds.angle:.3g})"
        vmax = self.bounds.speed_factor * np.asarray(self.params.speed_max)
        if np.any(np.abs(qd) > vmax):
            j = int(np.argmax(np.abs(qd) / vmax)) + 1
            return (f"joint {j} speed {qd[j - 1]:.3g} rad/s beyond "
                    f"{self.bounds.speed_factor:g} x its maximum {vmax[j - 1] / self.bounds.speed_factor:.3g}")
        return None

    def _python_loop(self, R, TD, x0, method):
        nc = len(self.controlled)
        N = self.n_samples
        ny = 12 + 3 * nc
        Y = np.full((N, ny), np.nan)
        x = x0.copy()
        xcs = {j: np.asarray(self.controllers[j].initial_state(), float).ravel()
               for j in self.controlled}
        u_prev = np.zeros(3)
        kt = self.model.kt
        tmax = np.asarray(self.params.tau_max)
        step = _FastCall(self._plant_step)
        ode = _FastCall(self._ode)
        t0 = time.perf_counter()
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
            tau = kt * u_prev
            if self.saturate:
                tau = np.clip(tau, -tmax, tmax)
            Y[k] = np.r_[q, qm, x[3:], us, tau, xis, betas]
            if self._bad(q, x[3:], Y[k], x0[:3]):  # stop stepping an unstable loop
                return Y[:k + 1], x, time.perf_counter() - t0, None
            if method == "loop":
                x = step(x, tau, TD[k])[0]
            else:
                tk = k * self.Ts
                sol = solve_ivp(lambda t, z: ode(z, tau, TD[k])[0],
                                (tk, tk + self.Ts), x, method="DOP853",
                                rtol=IVP_RTOL, atol=IVP_ATOL)
                if not sol.success:
                    return (Y[:k + 1], x, time.perf_counter() - t0,
                            f"solve_ivp failed at t = {tk:.6g} s: {sol.message}")
                x = sol.y[:, -1]
            u_prev = np.zeros(3)
            for i, j in enumerate(self.controlled):
                u_prev[j - 1] = us[i]
        return Y, x, time.perf_counter() - t0, None

    def _result(self, Y, R, TD, x0, method, wall, x_last, failure=None) -> SimulationResult:
        nc = len(self.controlled)
        n = len(Y)
        stop, message = n, "stable"
        for k in range(n):
            msg = self._bad(Y[k, 0:3], Y[k, 6:9], Y[k], x0[:3])
            if msg:
                stop, message = k, msg
                break
        if stop == n and n == self.n_samples and failure is None:
            msg = self._bad(x_last[:3], x_last[3:6], x_last, x0[:3])
            if msg:
                message = msg  # detected in the state after the last sample
        if failure is not None and stop == n:
            stop, message = n - 1, failure
        stable = message == "stable"
        unstable_at = None
        if not stable:
            unstable_at = (stop if stop < n else self.n_samples) * self.Ts
            message = f"unstable at t = {unstable_at:.4f} s: {message}"
        Y = Y[:stop]
        ci = [j - 1 for j in self.controlled]

        def full(block):
            out = np.zeros((stop, 3))
            out[:, ci] = block
            return out

        o = 9
        u = full(Y[:, o:o + nc])
        tau = Y[:, o + nc:o + nc + 3]
        xi = full(Y[:, o + nc + 3:o + 2 * nc + 3])
        beta = full(Y[:, o + 2 * nc + 3:o + 3 * nc + 3])
        return SimulationResult(
            t=_frozen(np.arange(stop) * self.Ts), r=_frozen(R[:stop]), q=_frozen(Y[:, 0:3]),
            q_meas=_frozen(Y[:, 3:6]), qd=_frozen(Y[:, 6:9]), u=_frozen(u),
            torque=_frozen(tau), tau_d=_frozen(TD[:stop]), xi=_frozen(xi), beta=_frozen(beta),
            controlled=self.controlled, stable=stable, unstable_at=unstable_at,
            message=message, method=method, Ts=self.Ts, n_requested=self.n_samples,
            wall_time=wall,
        )


def simulate(params: RobotParams, controllers: Mapping[int, Controller], r=None, tau_d=None,
             x0=None, *, n_samples: int = N_SAMPLES, quantize: bool = True,
             saturate: bool = True, method: str = "graph", **options) -> SimulationResult:
    """One closed-loop run; the compiled graph is cached per structure (see ClosedLoop)."""
    loop = ClosedLoop(params, controllers, n_samples=n_samples, quantize=quantize,
                      saturate=saturate, **options)
    return loop.run(r, tau_d, x0, method)
