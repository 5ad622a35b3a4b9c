"""The sampled-data closed loop of the arm as one compiled CasADi graph, built once per structure.

Timing (paper §5.2: Ts = 400 µs, one sample of computation)::

    t_k = k Ts        controller j reads q_meas,j(t_k) − q0_j, q_meas = round(q/Δ)·Δ, and r_j[k] − q0_j,
                      computes u_j[k] (and ξ_j[k], β_j[k]);
    [t_k, t_k + d)    (only with ``delay``) the drive still applies sat(Kt u[k−2]);
    [t_k + d, t_k+1)  the drive applies τ_m = sat(Kt u[k−1]) (zero-order hold, u[−1] = u[−2] = 0),
                      with the injected disturbance τ_d[k] throughout;
                      the plant (:func:`qsynth.robot.dynamics.arm_ode`) moves by ``substeps``
                      classical RK4 steps over each part.

The plant delay d (0 ≤ d < Ts) comes on top of the sample of computation; its graph integrates
two parts per sample, so it is a switch of the structure. Joints without a controller are locked
(q̈ = 0, velocity 0).

Inputs of one run: the state ``s = [q; q̇; controller states; u[k−1]; (u[k−2])]`` at t = 0, the
numbers ``θ = [payload, friction scale, d, q0 of each controlled joint, p_1, …]`` (p_i the
coefficients of controller i, :class:`qsynth.robot.controllers.JointStep`), the references r (n,
controlled) and the injected torques τ_d (n, 3). One sample is ``(s_k, θ, r_k, τ_d[k]) -> (s_k+1, θ,
y_k)`` with ``y_k = [q; q_meas; q̇; u (controlled); τ_m; ξ; β (controlled)]`` at t_k;
``Function.mapaccum`` chains n of them and ``Function.map`` evaluates ``batch`` runs in one call.
So the graph depends on the structure only (:class:`LoopStructure`: the robot without its payload,
the controlled joints, the controllers' structure, n, the switches), and is compiled once for it.

With a C compiler the samples do not run through that graph but through a C loop over the same
sample function (:mod:`qsynth.robot.native_loop`): it serves every n and batch size of a
structure and is kept in the cache folder across processes; the graph (built on first use) runs
without a compiler, with ``jit=False`` and for controllers that need MX.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from qsynth.core.cache import jit_options
from qsynth.robot.dynamics import arm_ode, rk4
from qsynth.robot.model import drive_constants
from qsynth.robot.native_loop import NativeLoop, compiler
from qsynth.robot.params import RobotParams

__all__ = ["LoopStructure", "LoopGraph", "loop_graph", "JIT_FLAGS", "have_compiler"]

#: Flags of the just-in-time compilation: no contraction of a·b + c into one rounding (fused
#: multiply-add), so that the compiled graph rounds every operation as the CasADi VM does.
JIT_FLAGS = ("-O3", "-ffp-contract=off")
#: Leading entries of θ (then q0 of each controlled joint, then the coefficients).
THETA = ("payload", "friction", "delay")


def have_compiler() -> bool:
    """A C compiler for the just-in-time compilation is on the PATH."""
    return compiler() is not None


@dataclass(frozen=True)
class LoopStructure:
    """What the compiled graph depends on (its cache key); numbers that vary between runs are inputs.

    ``params`` with ``payload_mass`` 0 (the payload is an input); ``steps``: the controllers'
    :attr:`JointStep.key`; ``nx``/``n_p``: their state and coefficient sizes, per controlled joint.
    """

    params: RobotParams
    controlled: tuple[int, ...]
    steps: tuple
    nx: tuple[int, ...]
    n_p: tuple[int, ...]
    n_samples: int
    Ts: float
    quantize: bool
    saturate: bool
    substeps: int
    delay: bool
    batch: int
    jit: bool

    @classmethod
    def of(cls, params: RobotParams, steps: dict, n_samples: int, Ts: float, *, quantize: bool, saturate: bool,
           substeps: int, delay: bool, batch: int, jit: bool) -> "LoopStructure":
        """The structure of the loop of ``steps`` ({joint: JointStep}) on ``params``."""
        joints = tuple(sorted(steps))
        return cls(replace(params, payload_mass=0.0), joints, tuple(steps[j].key for j in joints),
                   tuple(steps[j].nx for j in joints), tuple(len(steps[j].coefficients) for j in joints),
                   int(n_samples), float(Ts), bool(quantize), bool(saturate), int(substeps), bool(delay),
                   int(batch), bool(jit))

    @property
    def locked(self) -> tuple[int, ...]:
        return tuple(j for j in (1, 2, 3) if j not in self.controlled)

    @property
    def n_state(self) -> int:
        """Entries of s: q, q̇, the controllers' states, one (two with the delay) past commands each."""
        return 6 + sum(self.nx) + len(self.controlled) * (2 if self.delay else 1)

    @property
    def n_theta(self) -> int:
        return len(THETA) + len(self.controlled) + sum(self.n_p)

    @property
    def n_out(self) -> int:
        """Entries of y: q, q_meas, q̇ (3 each), u, τ_m (3), ξ, β."""
        return 12 + 3 * len(self.controlled)


def _actuator(params: RobotParams, u, saturate: bool):
    """``sat(Kt u)`` of three commands (SX/MX)."""
    tau = ca.DM(drive_constants(params)[0]) * u
    if saturate:
        tmax = ca.DM(params.tau_max)
        tau = ca.fmin(ca.fmax(tau, -tmax), tmax)
    return tau


def _controllers(st: LoopStructure, steps: list, s, th, r, q_meas):
    """Next states, commands, ξ and β of every controller in one sample (lists, one entry each)."""
    nc = len(st.controlled)
    q0 = th[len(THETA):len(THETA) + nc]
    xs, us, xis, betas = [], [], [], []
    off_x, off_p = 6, len(THETA) + nc
    for i, (j, step) in enumerate(zip(st.controlled, steps)):
        xc, p = s[off_x:off_x + step.nx], th[off_p:off_p + len(step.coefficients)]
        off_x, off_p = off_x + step.nx, off_p + len(step.coefficients)
        xn, u, xi, beta = step.function(xc, r[i] - q0[i], q_meas[j - 1] - q0[i], p)
        xs.append(xn)
        us.append(u)
        xis.append(xi)
        betas.append(beta)
    return xs, us, xis, betas


def _sample_function(st: LoopStructure, steps: list, sym) -> ca.Function:
    nc, nxc = len(st.controlled), sum(st.nx)
    s, th = sym.sym("s", st.n_state), sym.sym("theta", st.n_theta)
    r, taud = sym.sym("r", nc), sym.sym("tau_d", 3)
    x, q = s[:6], s[:3]
    if st.quantize:
        d = ca.DM(st.params.quantum)
        q_meas = ca.floor(q / d + 0.5) * d  # ties up, as robot.model.quantize
    else:
        q_meas = q
    xs, us, xis, betas = _controllers(st, steps, s, th, r, q_meas)

    def full(block):  # three commands, 0 for the locked joints
        out = [0, 0, 0]
        for i, j in enumerate(st.controlled):
            out[j - 1] = block[i]
        return ca.vertcat(*out)

    u1 = s[6 + nxc:6 + nxc + nc]
    tau = _actuator(st.params, full(u1), st.saturate)
    f = arm_ode(st.params, st.locked)
    if st.delay:
        tau_old = _actuator(st.params, full(s[6 + nxc + nc:]), st.saturate)
        x = rk4(f, x, (tau_old, taud, th[0], th[1]), th[2], st.substeps)
        x_next = rk4(f, x, (tau, taud, th[0], th[1]), st.Ts - th[2], st.substeps)
        s_next = ca.vertcat(x_next, *xs, *us, u1)
    else:
        x_next = rk4(f, x, (tau, taud, th[0], th[1]), st.Ts, st.substeps)
        s_next = ca.vertcat(x_next, *xs, *us)
    y = ca.vertcat(q, q_meas, s[3:6], *us, tau, *xis, *betas)
    return ca.Function("sample", [s, th, r, taud], [s_next, th, y], ["s", "theta", "r", "tau_d"],
                       ["s_next", "theta_next", "y"])


#: Samples per level of the tower that chains them (:func:`_chain`).
CHAIN_WIDTH = 10


def _chain(sample: ca.Function, n: int, width: int = CHAIN_WIDTH) -> ca.Function:
    """``(s0, θ, r[·×n], τ_d[·×n]) -> (s_n, y[·×n])``: ``n`` samples one after the other.

    A tower: level k runs ``width``^k samples as ``width`` calls of level k − 1 (one
    ``mapaccum``, unrolled), and returns θ and the state after its last sample once, not stacked
    per sample (stacked, θ makes the graph slow to build, and the states are never needed);
    n is split into its digits in base ``width``, d_k calls of level k, highest first.
    """
    towers = [sample]
    while width ** len(towers) <= n:
        acc = towers[-1].mapaccum(f"run{width ** len(towers)}", width, [0, 1], [0, 1], {"base": -1})
        ins = [ca.MX.sym(name, acc.sparsity_in(i)) for i, name in enumerate(acc.name_in())]
        s, _, y = acc.call(ins)
        towers.append(ca.Function(acc.name(), ins, [s[:, -1], ins[1], y], acc.name_in(), acc.name_out()))
    s0, th = ca.MX.sym("s0", sample.sparsity_in(0)), ca.MX.sym("theta", sample.sparsity_in(1))
    r, d = ca.MX.sym("r", sample.size1_in(2), n), ca.MX.sym("tau_d", sample.size1_in(3), n)
    s, outputs, k = s0, [], 0
    for level in range(len(towers) - 1, -1, -1):
        size = width ** level
        for _ in range((n // size) % width if level < len(towers) - 1 else n // size):
            s, _, y = towers[level](s, th, r[:, k:k + size], d[:, k:k + size])
            outputs.append(y)
            k += size
    return ca.Function("run", [s0, th, r, d], [s, th, ca.horzcat(*outputs)], ["s0", "theta", "r", "tau_d"],
                       ["s", "theta_next", "y"])


def _sample(st: LoopStructure, steps: list) -> ca.Function:
    """One sample as an SX function (one pass of common-subexpression elimination), or in MX when a
    controller function cannot be evaluated on SX (e.g. it embeds an MX-only node)."""
    try:
        sample = _sample_function(st, steps, ca.SX)
        return ca.Function("sample", sample.sx_in(), sample.call(sample.sx_in()), sample.name_in(),
                           sample.name_out(), {"cse": True})
    except RuntimeError:
        return _sample_function(st, steps, ca.MX)  # mapaccum and JIT accept both


def _build(st: LoopStructure, sample: ca.Function) -> ca.Function:
    run = _chain(sample, st.n_samples)
    many = run.map(st.batch) if st.batch > 1 else run
    ins = [ca.MX.sym(n, many.sparsity_in(i)) for i, n in enumerate(many.name_in())]
    final, _, outputs = many.call(ins)
    opts = jit_options(JIT_FLAGS) if st.jit else {}  # in qsynth's cache folder, not the working directory
    return ca.Function("robot_loop", ins, [final, outputs], ["s0", "theta", "r", "tau_d"], ["s_n", "y"], opts)


#: The compiled C loops (:class:`~qsynth.robot.native_loop.NativeLoop`) by structure, whatever the
#: number of samples and the batch size.
_NATIVE: dict = {}


def _stable(st: LoopStructure) -> bool:
    """The repr of ``st`` names the same sample in every process (no controller keyed by identity)."""
    return all(isinstance(k, tuple) and k and k[0] in ("lifted", "parametric") for k in st.steps)


def _native(st: LoopStructure, steps: list):
    """The compiled C loop of ``st`` (shared by every n and batch), or None when the sample is not an
    SX function (then the CasADi graph runs it)."""
    key = replace(st, n_samples=0, batch=0)
    if key not in _NATIVE:
        sizes = (st.n_state, st.n_theta, len(st.controlled), st.n_out)
        native = NativeLoop.indexed(repr(key), sizes, JIT_FLAGS) if _stable(key) else None
        if native is None:
            sample = _sample(st, steps)
            native = NativeLoop(sample, JIT_FLAGS, repr(key) if _stable(key) else None) \
                if sample.is_a("SXFunction") else sample
        _NATIVE[key] = native
    native = _NATIVE[key]
    return native if isinstance(native, NativeLoop) else None


class LoopGraph:
    """The compiled closed loop of one :class:`LoopStructure` (build it with :func:`loop_graph`).

    With ``jit`` and a C compiler the sample runs in a C loop compiled once per structure and kept
    across processes (:mod:`qsynth.robot.native_loop`; the same operations, so the same numbers bit
    for bit); otherwise, or when a controller needs MX, the CasADi graph below runs it.

    Attributes
    ----------
    structure : LoopStructure
    function : casadi.Function
        ``(s0[ns×B], θ[nθ×B], r[nc×nB], τ_d[3×nB]) -> (s_n[ns×B], y[ny×nB])``, runs side by side
        (built on first use when the C loop runs the samples).
    build_time : float
        Seconds spent building and compiling it (0 for a structure whose C loop was built before in
        this process; loading a library compiled by another process counts).
    """

    def __init__(self, structure: LoopStructure, steps: list):
        t0 = time.perf_counter()
        self.structure = structure
        self._steps = steps
        self._function = None
        self.native = _native(structure, steps) if structure.jit and have_compiler() else None
        if self.native is None:
            self._function = _build(structure, _sample(structure, steps))
        self.build_time = time.perf_counter() - t0

    @property
    def function(self) -> ca.Function:
        if self._function is None:
            self._function = _build(self.structure, _sample(self.structure, self._steps))
        return self._function

    def evaluate(self, s0: np.ndarray, theta: np.ndarray, r: np.ndarray, tau_d: np.ndarray):
        """``batch`` runs: ``s0`` (B, ns), ``theta`` (B, nθ), ``r`` (B, n, nc), ``tau_d`` (B, n, 3) ->
        the state after the last sample (B, ns) and the outputs (B, n, ny); the arrays go to the
        compiled code through buffers (no conversion), row-major (B, n, ·) being column-major (·, nB)."""
        if self.native is not None:
            return self.native.evaluate(s0, theta, r, tau_d)
        st = self.structure
        B, n = st.batch, st.n_samples
        args = [np.ascontiguousarray(a, dtype=float) for a in (s0, theta, r, tau_d)]
        states = np.empty((B, st.n_state))
        outputs = np.empty((B, n, st.n_out))
        buf, trigger = self.function.buffer()
        for i, a in enumerate(args):
            buf.set_arg(i, memoryview(a.reshape(-1)))
        buf.set_res(0, memoryview(states.reshape(-1)))
        buf.set_res(1, memoryview(outputs.reshape(-1)))
        trigger()
        return states, outputs


_GRAPHS: dict = {}


def loop_graph(structure: LoopStructure, steps: list) -> LoopGraph:
    """The :class:`LoopGraph` of ``structure`` (``steps``: the JointSteps in joint order), compiled
    on first use and kept for the process."""
    if structure not in _GRAPHS:
        _GRAPHS[structure] = LoopGraph(structure, steps)
    return _GRAPHS[structure]
