"""From a :class:`~qsynth.synth.spec.ProblemSpec` to the
:class:`~qsynth.synth.compiled.CompiledProblem` every synthesizer works on: :func:`compile_problem`,
one pure function.

What it resolves (the defaults in :mod:`qsynth.core.defaults`):

* the model set: each R a :class:`~qsynth.models.deviation_model.DeviationModel` on the factors'
  time base (frequency data get their stable rational fit, coherence radius, out-of-band bound);
* the grid: ``GRID_POINTS`` log-spaced points from ``GRID_LOW`` to ``GRID_HIGH`` (continuous, or the
  top of frequency data above it) or to π/Ts (discrete);
* the weights W, W_d (default ω_w/(s + ω_w); on a discrete problem their Tustin images);
* the DC condition (``dc="auto"``: Q(0) = 0 when the nominal controller integrates);
* the settling constraint (``settle="pid"``: no pole of Q slower than the nominal loop's slowest mode);
* the noise bound |Q| ≤ ρ above its corner (from ``noise_factor``), and the objective terms.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from qsynth.core.axis import Axis
from qsynth.core.defaults import GRID_HIGH, GRID_LOW, GRID_POINTS, NOISE_CORNER_FRACTION
from qsynth.core.errors import DesignError
from qsynth.core.lti import as_ss, freqresp, is_discrete, is_stable, log_grid, quadrature_weights, require_finite, timebase
from qsynth.models.deviation_model import deviation_model
from qsynth.synth.compiled import CompiledProblem
from qsynth.synth.loop_maps import noise_q_bound
from qsynth.synth.loop_maps import dc_gain, default_weight, integrates
from qsynth.synth.modes import nominal_time_constant
from qsynth.synth.spec import SETTLE_PID, ProblemSpec

__all__ = ["compile_problem"]


def compile_problem(spec: ProblemSpec) -> CompiledProblem:
    """The compiled problem of ``spec`` (module docstring)."""
    Ts = spec.Ts
    models = _models(spec)
    omega = _grid(spec, models)
    models = tuple(m if m.data is None else replace(m, floor=float(omega[0])) for m in models)
    weight = _weight(spec.weight, Ts, "the weight W", strictly_proper=True)
    wd = _weight(spec.disturbance_weight, Ts, "the disturbance weight W_d", strictly_proper=False)
    dc_mode = spec.dc if spec.dc != "auto" else ("zero" if integrates(spec.factors) else "free")
    weights = spec.objective_weights()
    a, b = objective_terms(spec.factors, omega, weight, wd, weights)
    q_hf_bound, q_hf_frequency = _noise_bound(spec, omega, models)
    tau0 = nominal_time_constant(spec.factors)
    settle = None if spec.settle is None else (tau0 if spec.settle == SETTLE_PID else float(spec.settle))
    return CompiledProblem(
        spec=spec, factors=spec.factors, Ts=Ts, omega=_frozen(omega), weight=weight, disturbance_weight=wd,
        objective=_objective(spec), objective_weights=weights, models=models, margin=float(spec.margin), rolloff=bool(spec.rolloff),
        dc_mode=dc_mode, dc_target=_dc_target(spec.factors, dc_mode), noise_factor=spec.noise_factor,
        q_hf_bound=q_hf_bound, q_hf_frequency=q_hf_frequency, extra_omega=spec.extra_frequencies(),
        terms=(_frozen(a), _frozen(b)), settle_time=settle, nominal_time_constant=tau0)


def _objective(spec: ProblemSpec):
    obj = spec.objective
    return obj if isinstance(obj, str) else ("sum", float(obj[1]))


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


def _models(spec: ProblemSpec) -> tuple:
    items = spec.model_items()
    return tuple(deviation_model(item, spec.Ts, label=(f"R{k + 1}" if spec.many else "R"), r_outside=spec.r_outside,
                                 unresolved_factor=spec.unresolved_factor)
                 for k, item in enumerate(items))


def _grid(spec: ProblemSpec, models: tuple) -> np.ndarray:
    given = spec.grid()
    if given is not None:
        return given
    Ts = spec.Ts
    top = GRID_HIGH if Ts is None else np.pi / Ts
    his = [m.band[1] for m in models if m.band is not None]
    if Ts is None and his:
        top = max(top, max(his))
    return log_grid(GRID_LOW, top, GRID_POINTS)


def _weight(given, Ts, name: str, strictly_proper: bool):
    W = default_weight() if given is None else as_ss(given)
    if Ts is None:
        if is_discrete(W):
            raise DesignError(f"{name} is discrete (dt = {W.dt}) but the factors are continuous")
        if strictly_proper and not (W.nstates and abs(W.D[0, 0]) == 0):
            raise DesignError(f"{name} must be strictly proper so that ‖W S‖₂ is finite")
    elif not is_discrete(W):
        W = Axis(Ts).realize(W)  # a continuous weight on a discrete problem: its Tustin image
    elif timebase(W) != Ts:
        raise DesignError(f"{name} has dt = {W.dt} but the factors have Ts = {Ts:g} s")
    W = require_finite(W, name)
    if not strictly_proper and W.nstates and not is_stable(W):
        raise DesignError(f"{name} must be stable")
    return W


def _dc_target(factors, dc_mode: str) -> float | None:
    """The value Q(0) must take (0 or Q_min(0) = Y(0)/N(0)), None when free."""
    if dc_mode == "free":
        return None
    if dc_mode == "zero":
        return 0.0
    n0 = dc_gain(factors.N)
    if n0 == 0:
        raise DesignError("dc = 'observer' needs N(0) ≠ 0, but the plant has a zero at s = 0")
    return dc_gain(factors.Y) / n0


def objective_terms(factors, omega, weight, disturbance_weight, weights) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) with J(Q)² ≈ Σ |a_k − b_k Q(jω_k)|² on ``omega``.

    Output term: a = c W Y U⁻¹ D, b = c W N U⁻¹ D; input-disturbance term:
    a = c W_d N Y U⁻¹, b = c W_d N N U⁻¹ (c_k = √(q_k/π)). With both, the rows of one
    frequency combine exactly: b̃ = (|b₁|² + α|b₂|²)^½, ã = b̃ · Σ conj(b_t) a_t / b̃², the
    least-squares ratio, which is Q_min(jω_k).
    """
    w = omega
    f = factors
    c = np.sqrt(quadrature_weights(w) / np.pi)
    uinv, Yw, Nw = freqresp(f.Uinv, w), freqresp(f.Y, w), freqresp(f.N, w)
    ws, wd = weights
    terms = []
    if ws > 0:
        common = np.sqrt(ws) * c * freqresp(weight, w) * uinv * freqresp(f.D, w)
        terms.append((common * Yw, common * Nw))
    if wd > 0:
        common = np.sqrt(wd) * c * freqresp(disturbance_weight, w) * uinv * Nw
        terms.append((common * Yw, common * Nw))
    if len(terms) == 1:
        return terms[0]
    bb = np.sqrt(sum(np.abs(b) ** 2 for _, b in terms))
    ab = sum(np.conj(b) * a for a, b in terms)
    return ab / np.maximum(bb, 1e-300), bb.astype(complex)


def _noise_bound(spec: ProblemSpec, omega: np.ndarray, models: tuple) -> tuple[float | None, float | None]:
    """(q_hf_bound, q_hf_frequency): as given, or derived from ``noise_factor`` (None, None: no bound)."""
    if spec.q_hf_bound is not None:  # a given bound starts at the given corner, else at the grid's top / 10
        w0 = float(omega[-1]) / 10 if spec.q_hf_frequency is None else float(spec.q_hf_frequency)
        return float(spec.q_hf_bound), w0
    k = spec.noise_factor
    if k is None:
        return None, (None if spec.q_hf_frequency is None else float(spec.q_hf_frequency))
    if spec.q_hf_frequency is not None:
        w0 = float(spec.q_hf_frequency)
    else:
        w0 = NOISE_CORNER_FRACTION * float(omega[-1])
        his = [m.band[1] for m in models if m.band is not None]
        if his:  # above measured data only the roll-off holds
            w0 = min(w0, min(his))
    return noise_q_bound(spec.factors, spec.Ts, float(k), w0, float(omega[-1])), w0


