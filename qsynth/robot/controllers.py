"""The per-joint controllers of the closed loop, and their step with the coefficients as an input.

Controller contract (implemented by :class:`qsynth.controller.twodof.TwoDOFController`,
:class:`DiscretePID` and :class:`ParametricController`): ``.nx: int``, ``.Ts: float``,
``.initial_state() -> ndarray (nx,)``, ``.casadi_function() -> Function (x[nx], r, q) ->
(x_next[nx], u, xi, beta)``, ``.step(x, r, q) -> (x_next, u, xi, beta)``.

The closed-loop graph runs every controller as a :class:`JointStep`: ``(x, r, q, p) -> (x_next, u,
xi, beta)`` with its coefficients p an input of the graph, so that one compiled graph serves every
controller of the same structure. :func:`joint_step` makes it

- from a controller with a ``joint_step()`` method that returns one (a :class:`ParametricController`:
  a step whose coefficients are an input already, the controller package's ``parametric_step``,
  ``(x, r, q, p) -> (dx, u, xi, beta)``);
- from any other controller: its ``casadi_function()`` with every numeric constant lifted into p.
  The lifted function performs the same operations on the same numbers, so it gives the same
  results bit for bit (checked when it is made); controllers whose functions differ only in their
  numbers have the same lifted function.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np

from qsynth.core.defaults import DEFAULT_TS, sampling_period
from qsynth.core.errors import SimulationError

__all__ = ["Controller", "DiscretePID", "ParametricController", "JointStep", "joint_step"]

_OUTPUTS = ["x_next", "u", "xi", "beta"]


class Controller(Protocol):
    """The per-joint controller contract (see module docstring)."""

    nx: int
    Ts: float

    def initial_state(self) -> np.ndarray: ...

    def casadi_function(self) -> ca.Function: ...

    def step(self, x, r, q): ...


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


class DiscretePID:
    """Minimal discrete PID implementing the controller contract (tests, benchmarks).

    ``u[k] = Kp e[k] + Ki I[k] + d[k]``, ``e = r − q``, ``I[k+1] = I[k] + Ts e[k]``,
    ``d[k] = (τ_d d[k−1] + Kv (e[k] − e[k−1])) / (τ_d + Ts)``: backward-Euler
    ``Kp + Ki/s + Kv s/(1 + τ_d s)``. State ``x = [I, d, e_prev]``; ξ = β = 0 (a PID has no
    2-DOF internal signals). One definition: :meth:`step` evaluates :meth:`casadi_function`.
    """

    nx = 3

    def __init__(self, Kp: float, Ki: float = 0.0, Kv: float = 0.0, tau_d: float = 1e-3,
                 Ts: float = DEFAULT_TS):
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
                              ["x", "r", "q"], _OUTPUTS)
        self._fast = _FastCall(self._f)

    def initial_state(self) -> np.ndarray:
        return np.zeros(3)

    def casadi_function(self) -> ca.Function:
        return self._f

    def step(self, x, r, q):
        xn, u, xi, beta = self._fast(x, r, q)
        return xn, float(u[0]), float(xi[0]), float(beta[0])


@dataclass(frozen=True, eq=False)
class JointStep:
    """One controller as the closed-loop graph runs it.

    ``function``: ``(x[nx], r, q, p[n_p]) -> (x_next[nx], u, xi, beta)``; ``coefficients``: p, shape
    (n_p,); ``key``: identifies the function's structure (equal keys, same function up to p);
    ``offset``: the angle the controller reads as zero (it is given ``r − offset`` and ``q − offset``).
    """

    function: ca.Function
    coefficients: np.ndarray
    nx: int
    key: object
    offset: float = 0.0


class ParametricController:
    """A controller given by its step with the coefficients as an input (controller contract).

    Parameters
    ----------
    step : casadi.Function
        ``(x[nx], r, q, p[n_p]) -> (dx[nx], u, xi, beta)``: the next state is ``x + dx``
        (the form of ``qsynth.controller.coefficients.parametric_step``).
    coefficients : array_like (n_p,)
        The controller's p (``qsynth.controller.coefficients.coefficient_vector``).
    Ts : float
        Sampling period [s].
    initial_state : array_like (nx,), optional
        Default zeros.
    offset : float
        The angle the controller reads as zero [rad]: it runs on ``r − offset`` and ``q − offset``
        (an encoder zeroed there).
    """

    def __init__(self, step: ca.Function, coefficients, Ts: float, initial_state=None, offset: float = 0.0):
        if not isinstance(step, ca.Function) or step.n_in() != 4 or step.n_out() != 4:
            raise SimulationError(f"step = {step!r} must be a casadi Function (x, r, q, p) -> (dx, u, xi, beta)")
        self.nx = int(step.nnz_in(0))
        p = np.asarray(coefficients, dtype=float).ravel()
        if p.shape != (step.nnz_in(3),) or not np.all(np.isfinite(p)):
            raise SimulationError(f"coefficients of shape {p.shape} must be {step.nnz_in(3)} finite numbers")
        x0 = np.zeros(self.nx) if initial_state is None else np.asarray(initial_state, dtype=float).ravel()
        if x0.shape != (self.nx,):
            raise SimulationError(f"initial_state of shape {x0.shape} must have nx = {self.nx} entries")
        if not math.isfinite(float(offset)):
            raise SimulationError(f"offset = {offset!r} must be a finite angle in rad")
        self.Ts = sampling_period(Ts, SimulationError)
        self.coefficients, self._x0, self.offset = p, x0, float(offset)
        self._step = _next_state_form(step)
        x, r, q = ca.SX.sym("x", self.nx), ca.SX.sym("r"), ca.SX.sym("q")
        self._baked = ca.Function("ctrl", [x, r, q], self._step(x, r - self.offset, q - self.offset, ca.DM(p)),
                                  ["x", "r", "q"], _OUTPUTS)
        self._fast = _FastCall(self._step)

    def initial_state(self) -> np.ndarray:
        return self._x0.copy()

    def casadi_function(self) -> ca.Function:
        return self._baked

    def step(self, x, r, q):
        xn, u, xi, beta = self._fast(x, r - self.offset, q - self.offset, self.coefficients)
        return xn, float(u[0]), float(xi[0]), float(beta[0])

    def joint_step(self) -> JointStep:
        return JointStep(self._step, self.coefficients, self.nx, ("parametric", self._step.serialize()), self.offset)


def _next_state_form(step: ca.Function) -> ca.Function:
    """``(x, r, q, p) -> (x + dx, u, xi, beta)`` of a step ``(x, r, q, p) -> (dx, u, xi, beta)``."""
    sym = ca.SX if step.is_a("SXFunction") else ca.MX
    ins = [sym.sym(n, step.sparsity_in(i)) for i, n in enumerate(["x", "r", "q", "p"])]
    dx, u, xi, beta = step(*ins)
    return ca.Function("ctrl_p", ins, [ins[0] + dx, u, xi, beta], ["x", "r", "q", "p"], _OUTPUTS)


def _lift_constants(f: ca.Function):
    """``(g, constants)`` with ``g(x, r, q, p)`` doing ``f``'s operations with its constants read
    from p, or None when ``f`` is not an SX function of plain scalar operations."""
    if not f.is_a("SXFunction") or f.n_in() != 3 or f.n_out() != 4:
        return None
    ins = [ca.SX.sym(n, f.sparsity_in(i)) for i, n in enumerate(["x", "r", "q"])]
    n_const = sum(f.instruction_id(k) == ca.OP_CONST for k in range(f.n_instructions()))
    p = ca.SX.sym("p", n_const)
    work, consts = {}, []
    outs = [[None] * f.nnz_out(i) for i in range(f.n_out())]
    for k in range(f.n_instructions()):
        op, a, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = ins[a[0]].nz[a[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = work[a[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = p[len(consts)]
            consts.append(f.instruction_constant(k))
        elif len(o) == 1 and len(a) in (1, 2) and op not in (ca.OP_CALL, ca.OP_PARAMETER):
            args = [work[i] for i in a]
            work[o[0]] = ca.SX.unary(op, *args) if len(a) == 1 else ca.SX.binary(op, *args)
        else:
            return None
    if any(v is None for nz in outs for v in nz):
        return None
    res = [ca.SX(f.sparsity_out(i), ca.vertcat(*nz)) if nz else ca.SX(f.sparsity_out(i)) for i, nz in enumerate(outs)]
    g = ca.Function("ctrl_p", [*ins, p], res, ["x", "r", "q", "p"], _OUTPUTS)
    return g, np.array(consts, dtype=float)


def _same_results(f: ca.Function, g: ca.Function, p: np.ndarray, nx: int) -> bool:
    rng = np.random.default_rng(0)
    args = [rng.standard_normal(nx), rng.standard_normal(), rng.standard_normal()]
    return all(np.array_equal(np.array(a), np.array(b)) for a, b in zip(f(*args), g(*args, p)))


#: JointSteps made from controllers, by controller (a controller does not change once made).
_STEPS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def joint_step(controller: Controller) -> JointStep:
    """The controller's :class:`JointStep` (module docstring), made once per controller object."""
    try:
        return _STEPS[controller]
    except (KeyError, TypeError):  # not made yet, or a controller that cannot be a weak key
        pass
    step = _joint_step(controller)
    try:
        _STEPS[controller] = step
    except TypeError:
        pass
    return step


def _joint_step(controller: Controller) -> JointStep:
    own = getattr(controller, "joint_step", None)
    step = own() if callable(own) else None
    if step is not None:
        return step
    f = controller.casadi_function()
    nx = int(controller.nx)
    lifted = _lift_constants(f)
    if lifted is not None and _same_results(f, *lifted, nx):
        g, p = lifted
        return JointStep(g, p, nx, ("lifted", g.serialize()))
    # not liftable (e.g. an MX function): the function with its numbers, p empty
    sym = ca.SX if f.is_a("SXFunction") else ca.MX
    ins = [sym.sym(n, f.sparsity_in(i)) for i, n in enumerate(["x", "r", "q"])] + [sym.sym("p", 0)]
    g = ca.Function("ctrl_p", ins, f(*ins[:3]), ["x", "r", "q", "p"], _OUTPUTS)
    return JointStep(g, np.zeros(0), nx, ("fixed", _fn_key(f)))


def _fn_key(f: ca.Function):
    try:
        return f.serialize()
    except Exception:  # an external/jitted function cannot be serialized: key by identity
        return ("id", id(f))
