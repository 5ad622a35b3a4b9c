"""``qsynth design``: Q for one axis from :class:`~qsynth.app.options.DesignOptions`.

:func:`run_design` computes the :class:`~qsynth.codegen.design_record.DesignResult` (the
factors of the plant and the PID, R, the design problem, the synthesized Q, its coefficients at
Ts, the loop with the true plant, the notes); :func:`design_command` also writes the gain plot
when asked and prints the result as text or as the JSON design file
(:mod:`qsynth.app.design_render`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import control as ct
import numpy as np

from qsynth.app.deviation_source import deviation_source
from qsynth.app.design_render import design_json, design_text
from qsynth.app.options import DesignOptions
from qsynth.codegen.design_record import DesignResult, NoiseCheck
from qsynth.codegen.q_forms import discrete_coefficients
from qsynth.core.defaults import NOISE_REPORT_FRACTION
from qsynth.core.errors import DataError
from qsynth.core.lti import freqresp, log_grid
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.factors.continuous import factorize, factorize_general
from qsynth.factors.loop import closed_loop
from qsynth.synth import DesignProblem, synthesize
from qsynth.synth.loop_maps import noise_gain

__all__ = ["design_command", "run_design", "loop_bandwidth", "parse_tf"]


def parse_tf(text: str) -> ct.TransferFunction:
    """The plant of ``--plant-tf 'num;den'`` (comma-separated coefficients, highest power first)."""
    try:
        num_s, den_s = text.split(";")
        num = [float(x) for x in num_s.split(",")]
        den = [float(x) for x in den_s.split(",")]
    except ValueError:
        raise DataError(f"--plant-tf {text!r} must read 'num;den' with comma-separated coefficients") from None
    if not all(np.isfinite(num + den)) or not any(den):
        raise DataError(f"--plant-tf {text!r} has a non-finite or all-zero coefficient list")
    return ct.tf(num, den)


def loop_bandwidth(factors, Q=0.0) -> float:
    """Bandwidth [rad/s] of the nominal loop with ``Q`` (default Q = 0, the PID loop): the
    highest frequency where the complementary sensitivity |T(jω)| is at least 1/√2 (up to
    π/Ts for discrete factors)."""
    Ts = getattr(factors, "Ts", None)
    w = log_grid(1e-2, 1e7, 2000) if Ts is None else log_grid(1e-2, Ts=Ts, n=2000)
    T = np.abs(freqresp(factors.complementary(Q), w))
    above = np.flatnonzero(T >= 1 / math.sqrt(2))
    return float(w[above[-1]]) if above.size else float(w[0])


def _ts_check(Ts: float, factors) -> None:
    """Reject a Ts whose Nyquist frequency π/Ts lies below the bandwidth of the PID loop (Q = 0)."""
    bw = loop_bandwidth(factors)
    nyquist = math.pi / Ts
    if nyquist < bw:
        raise DataError(f"--ts {Ts:g} s puts the Nyquist frequency π/Ts = {nyquist:.4g} rad/s below the bandwidth "
                        f"{bw:.4g} rad/s of the PID loop (Q = 0), so a controller sampled this slowly cannot even "
                        f"realize the PID loop; use Ts ≤ {math.pi / (10 * bw):.3g} s")


def _ts_note(Ts: float, bandwidth: float) -> str | None:
    """A sentence when the loop with the designed Q reaches within 10× of the Nyquist frequency."""
    nyquist = math.pi / Ts
    if nyquist >= 10 * bandwidth:
        return None
    where = "above" if bandwidth > nyquist else "within 10× of"
    return (f"the loop with this Q has bandwidth {bandwidth:.4g} rad/s, {where} the Nyquist frequency "
            f"π/Ts = {nyquist:.4g} rad/s: the controller sampled at Ts = {Ts:g} s will not reproduce the "
            f"continuous design there (Ts ≤ {math.pi / (10 * bandwidth):.3g} s would)")


def _factors(opts: DesignOptions, gains: PIDGains):
    """The design's factors (sampled at Ts unless ``continuous``) and the nominal plant as given.

    The sampling period is checked against the continuous PID loop first."""
    if opts.plant_tf:
        plant = parse_tf(opts.plant_tf)
        f = factorize_general(plant, gains.tf, tau=opts.tau)
    else:
        plant = JointPlant(opts.kt, opts.J, opts.B)
        f = factorize(plant, gains, tau=opts.tau)
    _ts_check(opts.ts, f)
    if not opts.continuous:
        if opts.plant_tf:
            raise DataError("--plant-tf designs in continuous time only; add --continuous")
        f = factorize(plant, gains, tau=opts.tau, Ts=opts.ts)
    return f, plant


def _notes(opts: DesignOptions, design, bandwidth: float, objective_q0: float) -> tuple[str, ...]:
    """Sentences on the sampling of a continuous design and on a Q that does not beat Q = 0."""
    notes = []
    if opts.continuous:
        note = _ts_note(opts.ts, bandwidth)
        if note:
            notes.append(note)
        if design.order:
            fastest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(design.Q.A, float)))))
            if fastest > 0.5 * math.pi / opts.ts:
                notes.append(f"Q has a pole at {fastest:.4g} rad/s, above half the Nyquist frequency "
                             f"{math.pi / opts.ts:.4g} rad/s: Tustin at Ts = {opts.ts:g} s warps it")
    if (design.accepted and not design.objective < objective_q0 and np.isfinite(design.objective)
            and design.status != "trivial"):
        name = design.objective_name.split(":", 1)[-1].strip()
        notes.append(f"this Q is no better than Q = 0 (the PID loop alone) on its objective: {name} = "
                     f"{design.objective:.5g} against {objective_q0:.5g} with Q = 0; it is a valid, certified Q, but "
                     "leaving Q = 0 does at least as well on what it was designed for")
    return tuple(notes)


def run_design(opts: DesignOptions) -> DesignResult:
    """Design Q for the axis of ``opts`` and check it (module docstring); prints nothing."""
    gains = PIDGains(Kp=opts.kp, Ki=opts.ki, Kv=opts.kv, tau_d=opts.tau_d)
    f, plant = _factors(opts, gains)
    nominal = plant if opts.plant_tf else plant.tf
    discrete = not opts.continuous
    source = deviation_source(opts, f, nominal, discrete)
    problem = DesignProblem(f, source.R, margin=opts.margin, objective=opts.objective, dc=opts.dc_mode,
                            settle=opts.settle, noise_factor=opts.noise_factor, q_hf_frequency=opts.noise_corner,
                            r_outside=opts.r_outside)
    d = synthesize(problem, opts.method, **opts.synth_options)
    loop_stable = None
    if source.true_plant is not None and d.accepted:
        loop_stable = closed_loop(f, d.Q, source.true_plant).stable
    bandwidth = loop_bandwidth(f, d.Q)
    objective_q0 = problem.objective_exact(0.0)
    w_noise = NOISE_REPORT_FRACTION * math.pi / opts.ts
    ng, ng0 = (float(noise_gain(f, q, [w_noise])[0]) for q in (d.Q, 0.0))
    return DesignResult(
        design=d, problem=problem, plant=plant, gains=gains, tau=opts.tau, Ts=opts.ts, discrete=discrete,
        margin=opts.margin, R_source=source.text, origins=source.origins,
        coefficients=discrete_coefficients(d.Q, opts.ts), loop_stable=loop_stable, bandwidth=bandwidth,
        objective_q0=objective_q0, output_q0=problem.output_norm(0.0), disturbance_q0=problem.disturbance_norm(0.0),
        pointwise_bound=problem.pointwise_bound(), noise=NoiseCheck(w_noise, ng, ng0),
        noise_factor=problem.noise_factor if opts.noise_factor is not None else None,
        notes=_notes(opts, d, bandwidth, objective_q0))


def _write_bode(path, result: DesignResult) -> None:
    from qsynth.app.plots import gain_plot

    d, problem = result.design, result.problem
    w = problem.omega
    Rw, Qw = problem.R_response(w), freqresp(d.Q, w)
    gain_plot(path, w, {"R": Rw, "Q": Qw, "RQ": Rw * Qw}, bound=d.bound, title=f"{d.method}: |R|, |Q|, |RQ|")


def design_command(opts: DesignOptions) -> DesignResult:
    """Run ``qsynth design``: the result, its gain plot when ``opts.bode`` names one, printed as
    text or (``opts.json``) as the design file; ``usable`` decides the exit status."""
    result = run_design(opts)
    if opts.bode:
        _write_bode(opts.bode, result)
        result = replace(result, bode=opts.bode)
    print(design_json(result) if opts.json else design_text(result))
    return result
