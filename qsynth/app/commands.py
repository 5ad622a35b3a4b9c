"""The ``design`` and ``identify`` subcommands (argument parsing lives in :mod:`qsynth.app.cli`)."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import control as ct
import numpy as np

from qsynth.codegen.design_file import file_origin, perturbed_origin, r_models_record
from qsynth.core.data_files import (
    read_frequency_data,
    read_model,
    read_record,
    write_files,
    write_frequency_data,
    write_model,
)
from qsynth.core.errors import DataError
from qsynth.core.limits import FIT_ERROR_MAX
from qsynth.core.lti import freqresp, is_stable, log_grid, zpk_discrete, zpk_string
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.factors.continuous import factorize, factorize_general
from qsynth.factors.loop import closed_loop
from qsynth.models.plant_deviation import PerturbedPlant, deviation
from qsynth.synth import DesignProblem, synthesize
from qsynth.synth.loop_maps import noise_gain

__all__ = ["design_command", "identify_command", "discrete_coefficients", "discrete_zpk", "second_order_sections",
           "sos_response", "loop_bandwidth"]


def _parse_tf(text: str) -> ct.TransferFunction:
    try:
        num_s, den_s = text.split(";")
        num = [float(x) for x in num_s.split(",")]
        den = [float(x) for x in den_s.split(",")]
    except ValueError:
        raise DataError(f"--plant-tf {text!r} must read 'num;den' with comma-separated coefficients") from None
    if not all(np.isfinite(num + den)) or not any(den):
        raise DataError(f"--plant-tf {text!r} has a non-finite or all-zero coefficient list")
    return ct.tf(num, den)


def _check_discrete(Qd) -> ct.StateSpace:
    if not (isinstance(Qd, ct.StateSpace) and Qd.dt is not None and Qd.dt is not True and Qd.dt > 0):
        raise DataError("a discrete-time Q is needed: a control.StateSpace with a sampling period dt > 0")
    if Qd.ninputs != 1 or Qd.noutputs != 1:
        raise DataError(f"Q must be single-input single-output, not {Qd.noutputs}×{Qd.ninputs}")
    return Qd


def discrete_zpk(Qd) -> tuple[np.ndarray, np.ndarray, float]:
    """Zeros, poles and gain k of a discrete SISO Q(z) = k Π(z − zᵢ) / Π(z − pᵢ)
    (:func:`qsynth.core.lti.zpk_discrete`, which the printed zeros/poles/gain use too)."""
    return zpk_discrete(_check_discrete(Qd))


def _peak_gain(b, a, n_grid: int = 4096) -> float:
    """max over the unit circle of |b(z)/a(z)| for one section (grid plus the pole angles);
    inf for a section with a pole on the unit circle."""
    w = np.linspace(0.0, np.pi, n_grid)
    poles = np.roots(a) if np.any(a[1:]) else np.array([])
    if poles.size and np.any(np.abs(np.abs(poles) - 1.0) <= 1e-12):
        return math.inf
    w = np.concatenate([w, np.abs(np.angle(poles))]) if poles.size else w
    zi = np.exp(-1j * w)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)
    return float(np.max(np.abs(h)))


def _numerator_peak(b, n_grid: int = 4096) -> float:
    """max over the unit circle of |b0 + b1 z⁻¹ + b2 z⁻²|."""
    zi = np.exp(-1j * np.linspace(0.0, np.pi, n_grid))
    return float(np.max(np.abs(np.polyval(b[::-1], zi))))


def _delay_sections(sos: np.ndarray, r: int) -> np.ndarray:
    """Multiply the cascade by z⁻ʳ: shift the numerators of sections whose trailing coefficients
    are exactly zero one place right (b0 + b1 z⁻¹ → b0 z⁻¹ + b1 z⁻²), r shifts in all.

    :func:`scipy.signal.zpk2sos` pads the zeros with r zeros at the origin to make a strictly
    proper Q(z) = k Π(z − zᵢ)/Π(z − pᵢ) (r more poles than zeros) biproper, so its sections hold
    z^r Q(z); each padded zero leaves an exact 0 as a trailing numerator coefficient, which is
    where the shifts go.
    """
    out = np.array(sos, dtype=float, copy=True)
    left = r
    for row in out:
        while left and row[2] == 0.0 and np.any(row[:3]):
            row[:3] = [0.0, row[0], row[1]]
            left -= 1
        if not left:
            break
    if left:  # cannot happen for the padding above; kept so that a wrong cascade is never returned
        raise DataError(f"cannot place the {r} samples of delay of a strictly proper Q in its sections")
    return out


def second_order_sections(Qd) -> dict:
    """Q(z) as a cascade of second-order sections, the DSP convention.

    ``Qd`` is a discrete SISO ``control.StateSpace`` (dt > 0). Returns ``{"gain": g,
    "sos": [[b0, b1, b2, 1, a1, a2], …], "Ts": Ts}`` with Q(z) = g Π_i (b0 + b1 z⁻¹ + b2 z⁻²)/(1 +
    a1 z⁻¹ + a2 z⁻²), exactly Q (a strictly proper Q of relative degree r has r leading zero
    numerator coefficients among its sections: its z⁻ʳ). Sections come from
    :func:`scipy.signal.zpk2sos` (poles paired with their nearest zeros) and each section's
    numerator is normalized so that its peak gain on the unit circle is 1 (the overflow-safe
    scaling of a fixed-point cascade; a section with a pole on the unit circle has no finite peak
    and its numerator's own peak is normalized to 1 instead); the overall gain is ``g``.
    """
    from scipy.signal import zpk2sos

    Qd = _check_discrete(Qd)
    z, p, k = discrete_zpk(Qd)
    if k == 0.0:
        return {"gain": 0.0, "sos": [[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]], "Ts": float(Qd.dt)}
    if not (z.size or p.size):
        sos = np.array([[k, 0, 0, 1, 0, 0]], float)
    else:
        sos = _delay_sections(zpk2sos(z, p, k, pairing="nearest"), p.size - z.size)
    gain = 1.0
    rows = []
    for row in np.atleast_2d(sos):
        b, a = row[:3].astype(float), row[3:].astype(float)
        peak = _peak_gain(b, a)
        if peak == math.inf:
            peak = _numerator_peak(b)
        if not (math.isfinite(peak) and peak > 0):
            raise DataError(f"a second-order section of Q has peak gain {float(peak):g}; cannot normalize it")
        gain *= peak
        rows.append([*(b / peak).tolist(), *a.tolist()])
    return {"gain": float(gain), "sos": rows, "Ts": float(Qd.dt)}


def sos_response(sos: dict, omega) -> np.ndarray:
    """Frequency response of a cascade from :func:`second_order_sections` at ω [rad/s]."""
    zi = np.exp(-1j * np.asarray(omega, float) * sos["Ts"])
    h = np.full(zi.shape, sos["gain"], complex)
    for b0, b1, b2, a0, a1, a2 in sos["sos"]:
        h *= (b0 + b1 * zi + b2 * zi**2) / (a0 + a1 * zi + a2 * zi**2)
    return h


def _ss_response(Qd, omega) -> np.ndarray:
    """Q(e^{jωTs}) of a discrete state-space Q, from its matrices."""
    A, B, C, D = (np.asarray(M, float) for M in (Qd.A, Qd.B, Qd.C, Qd.D))
    z = np.exp(1j * np.asarray(omega, float) * Qd.dt)
    if A.shape[0] == 0:
        return np.full(z.shape, D[0, 0], complex)
    eye = np.eye(A.shape[0])
    return np.array([(C @ np.linalg.solve(zk * eye - A, B))[0, 0] + D[0, 0] for zk in z])


def discrete_coefficients(Q, Ts: float) -> dict:
    """Q(z) at ``Ts``: second-order sections (:func:`second_order_sections`) and the direct
    form b(z⁻¹)/a(z⁻¹) with a₀ = 1, which loses accuracy beyond a few orders.
    ``direct_form_rel_error`` and ``sos_rel_error`` say how much each form is off: max |form −
    Q(z)| / max |Q(z)| on 200 frequencies up to Nyquist, against the state-space Q(z) (sections
    lose digits too when poles cluster within ~1e-5 of z = 1: their coefficients cannot hold
    them closer in double precision). A discrete Q (designed at ``Ts``) is written as designed
    (``method`` "designed"); a continuous one is its Tustin image ("tustin")."""
    Qs = ct.ss(Q)
    if Qs.dt not in (0, None) and Qs.dt is not True:
        if abs(float(Qs.dt) - Ts) > 1e-15 * Ts:
            raise DataError(f"Q is designed at dt = {Qs.dt:g} s, not at Ts = {Ts:g} s")
        Qd, method = Qs, "designed"
    else:
        Qd, method = ct.sample_system(Qs, Ts, method="tustin"), "tustin"
    z, p, k = discrete_zpk(Qd)
    a = np.real(np.poly(p)) if p.size else np.array([1.0])
    b = k * np.real(np.poly(z)) if z.size else np.array([k])
    b = np.concatenate([np.zeros(a.size - b.size), b])
    w = np.logspace(-2, math.log10(math.pi / Ts), 200)
    ref = _ss_response(Qd, w)
    zi = np.exp(-1j * w * Ts)
    sos = second_order_sections(Qd)
    if k != 0.0:
        scale = np.max(np.abs(ref))
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            direct = np.polyval(b[::-1], zi) / np.polyval(a[::-1], zi)
            err = float(np.max(np.abs(direct - ref)) / scale)
            sos_err = float(np.max(np.abs(sos_response(sos, w) - ref)) / scale)
    else:
        err = sos_err = 0.0
    return {"Ts": Ts, "method": method, "b": b.tolist(), "a": a.tolist(),
            "direct_form_rel_error": err, "sos": sos, "sos_rel_error": sos_err}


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


def _complex(z: complex) -> str:
    return f"{z.real:.6g}" if z.imag == 0 else f"{z.real:.6g}{z.imag:+.6g}j"


def _fmt_row(xs, digits: int = 8) -> str:
    return "[" + ", ".join(f"{float(x):.{digits}g}" for x in xs) + "]"


def _controller_fields(args, gains: PIDGains, Q) -> dict:
    """What ``qsynth export --design`` needs to rebuild the discrete controller."""
    Qs = ct.ss(Q)
    if args.plant_tf:
        P = _parse_tf(args.plant_tf)
        plant = {"plant_tf": [np.asarray(P.num[0][0], float).tolist(), np.asarray(P.den[0][0], float).tolist()]}
    else:
        plant = {"plant": {"Kt": args.kt, "J": args.J, "B": args.B}}
    return {**plant, "gains": {"Kp": gains.Kp, "Ki": gains.Ki, "Kv": gains.Kv, "tau_d": gains.tau_d},
            "tau": args.tau, "Ts": args.ts,
            "Q": {"dt": float(Qs.dt or 0.0), **{k: np.asarray(getattr(Qs, k), float).tolist() for k in "ABCD"}}}


def _read_r_model(path, discrete: bool, ts: float):
    """R from a JSON model file, checked: the design's time base, and stable."""
    R = read_model(path)
    if discrete and R.nstates and not (R.dt not in (0, None) and R.dt is not True):
        raise DataError(f"--r-model {str(path)!r} holds a continuous model of R; add --continuous, or fit R "
                        f"in z ('qsynth identify --ts {ts:g}' writes a discrete model)")
    if R.nstates and not is_stable(R):
        eig = np.linalg.eigvals(np.asarray(R.A, float))
        if R.dt not in (0, None) and R.dt is not True:
            worst = complex(eig[np.argmax(np.abs(eig))])
            where = f"z = {_complex(worst)}, on or outside the unit circle"
        else:
            worst = complex(eig[np.argmax(eig.real)])
            where = f"{_complex(worst)}, not in the open left half-plane"
        raise DataError(f"the model of R in {str(path)!r} has a pole at {where}; R must be stable "
                        "(fit it again with 'qsynth identify')")
    return R


def design_command(args) -> dict:
    """Run ``qsynth design``; prints the result and returns it (``usable`` decides the exit status)."""
    gains = PIDGains(Kp=args.kp, Ki=args.ki, Kv=args.kv, tau_d=args.tau_d)
    if args.plant_tf:
        P = _parse_tf(args.plant_tf)
        f = factorize_general(P, gains.tf, tau=args.tau)
        nominal = P
    else:
        plant = JointPlant(args.kt, args.J, args.B)
        f = factorize(plant, gains, tau=args.tau)
        nominal = plant.tf
    notes = []
    _ts_check(args.ts, f)
    discrete = not getattr(args, "continuous", False)
    if discrete:
        if args.plant_tf:
            raise DataError("--plant-tf designs in continuous time only; add --continuous")
        f = factorize(plant, gains, tau=args.tau, Ts=args.ts)
    true_plant = None
    if args.r_data or args.r_model:
        models, sources, origins = [], [], []
        for path in args.r_data or ():
            models.append(read_frequency_data(path))
            sources.append(f"frequency data {path}")
            origins.append(file_origin("frequency data", path))
        for path in args.r_model or ():
            models.append(_read_r_model(path, discrete, args.ts))
            sources.append(f"model {path}")
            origins.append(file_origin("model file", path))
        R = models[0] if len(models) == 1 else models
        source = sources[0] if len(sources) == 1 else f"model set of {len(sources)}: " + "; ".join(sources)
    else:
        if args.plant_tf:
            if args.inertia is not None or args.damping is not None:
                raise DataError("--inertia/--damping scale J and B; with --plant-tf give R by --delay, --r-data or --r-model")
            inertia, damping = 1.0, 1.0
            pert = PerturbedPlant(nominal, args.delay, "")
        else:
            inertia = 1.6 if args.inertia is None else args.inertia
            damping = 1.2 if args.damping is None else args.damping
            pert = PerturbedPlant(JointPlant(args.kt, args.J * inertia, args.B * damping).tf, args.delay,
                                  f"J×{inertia:g}, B×{damping:g}, delay {args.delay:g} s")
        if discrete:
            R = deviation(f, pert)  # exact ZOH sampling with the exact delay
            true_plant = pert
            source = (f"perturbed plant (J×{inertia:g}, B×{damping:g}, delay {args.delay * 1e3:g} ms exact), "
                      f"sampled at Ts = {args.ts:g} s")
            origins = [perturbed_origin(inertia, damping, args.delay, None, args.ts)]
        else:
            R = deviation(f, pert, pade_order=args.pade if args.delay > 0 else None)
            true_plant = pert.rational(args.pade if args.delay > 0 else None)
            source = f"perturbed plant (J×{inertia:g}, B×{damping:g}, delay {args.delay * 1e3:g} ms, Padé {args.pade})"
            origins = [perturbed_origin(inertia, damping, args.delay, args.pade if args.delay > 0 else None, None)]
    problem = DesignProblem(f, R, margin=args.margin, objective=getattr(args, "objective", "output"),
                            dc=getattr(args, "dc", "auto"), noise_factor=getattr(args, "noise_factor", 2.0),
                            q_hf_frequency=getattr(args, "noise_corner", None))
    opts = {}
    if args.method == "paper":
        if args.order is not None:
            raise DataError("--order applies to the convex and fixed-order methods; the paper's algorithm picks its own")
        opts = {k: v for k, v in (("cutoff", args.cutoff), ("gain", args.gain)) if v is not None}
    else:
        if args.cutoff is not None or args.gain is not None:
            raise DataError(f"--cutoff/--gain apply to the paper's method, not '{args.method}'")
        if args.order is not None:
            opts["order"] = args.order
    d = synthesize(problem, args.method, **opts)
    loop_stable = None
    if true_plant is not None and d.accepted:
        loop_stable = closed_loop(f, d.Q, true_plant).stable
    usable = bool(d.accepted and loop_stable is not False)
    bandwidth = loop_bandwidth(f, d.Q)
    note = None if discrete else _ts_note(args.ts, bandwidth)
    if note:
        notes.append(note)
    if d.order and not discrete:
        fastest = float(np.max(np.abs(np.linalg.eigvals(np.asarray(d.Q.A, float)))))
        if fastest > 0.5 * math.pi / args.ts:
            notes.append(f"Q has a pole at {fastest:.4g} rad/s, above half the Nyquist frequency "
                         f"{math.pi / args.ts:.4g} rad/s: Tustin at Ts = {args.ts:g} s warps it")
    lower = problem.pointwise_bound()
    objective_q0 = problem.objective_exact(0.0)
    improves = bool(d.objective < objective_q0)
    if not improves and np.isfinite(d.objective) and d.status != "trivial":
        name = d.objective_name.split(":", 1)[-1].strip()
        notes.append(f"this Q is no better than Q = 0 (the PID loop alone) on its objective: {name} = "
                     f"{d.objective:.5g} against {objective_q0:.5g} with Q = 0; it is a valid, certified Q, but "
                     "leaving Q = 0 does at least as well on what it was designed for")
    coeffs = discrete_coefficients(d.Q, args.ts)
    w_noise = 0.5 * math.pi / args.ts
    ng, ng0 = (float(noise_gain(f, q, [w_noise])[0]) for q in (d.Q, 0.0))
    out = {
        "method": d.method,
        "status": d.status,
        "accepted": d.accepted,
        "usable": usable,
        "order": d.order,
        "Q_zpk": d.zpk,
        "Q_discrete": coeffs,
        "rs_norm": d.rs_norm,
        "rs_norm_exact": d.rs_exact,
        "rs_peak_frequency_rad_s": d.rs_peak_frequency,
        "bound": d.bound,
        "objective": problem.objective_label,
        "objective_name": d.objective_name,
        "objective_value": d.objective,
        "objective_value_q0": objective_q0,
        "improves_on_q0": improves,
        "weighted_h2": d.output_norm,
        "weighted_h2_q0": problem.output_norm(0.0),
        "disturbance_h2": d.disturbance_norm,
        "disturbance_h2_q0": problem.disturbance_norm(0.0),
        "dc_mode": d.dc_mode,
        "q_dc": d.q_dc,
        "dc_disturbance_gain": d.dc_disturbance_gain,
        "noise_gain_half_nyquist": ng,
        "noise_gain_half_nyquist_pid": ng0,
        "noise_frequency_rad_s": w_noise,
        "noise_factor": problem.noise_factor if getattr(args, "noise_factor", 2.0) is not None else None,
        "q_hf_bound": problem.q_hf_bound,
        "q_hf_frequency_rad_s": problem.q_hf_frequency,
        "pointwise_bound": lower,
        "ratio_to_pointwise_bound": d.objective / lower if lower > 0 else None,
        "weight": f"W = 10/(s + 10), band {problem.band}",
        "R_source": source,
        "loop_bandwidth_rad_s": bandwidth,
        "closed_loop_stable_with_true_plant": loop_stable,
        "solve_time_s": d.solve_time,
        "steps": d.steps.as_dict(),
        "message": d.message,
        "notes": notes,
        "certificate": d.certificate.as_dict(),
        "controller": _controller_fields(args, gains, d.Q),
        "margin": args.margin,
        "R_models": r_models_record(problem, origins),  # what 'qsynth export' re-verifies Q against
    }
    if args.bode:
        from qsynth.app.plots import gain_plot

        w = problem.omega
        Rw, Qw = problem.R_response(w), freqresp(d.Q, w)
        gain_plot(args.bode, w, {"R": Rw, "Q": Qw, "RQ": Rw * Qw}, bound=d.bound, title=f"{d.method}: |R|, |Q|, |RQ|")
        out["bode"] = str(args.bode)
    if args.json:
        print(json.dumps(out, indent=1, default=_json_default))
    else:
        how = "exact (Hamiltonian)" if d.rs_exact else "dense grid (10× the data)"
        if d.rs_exact and discrete:
            how = "exact on the unit circle (discrete Hamiltonian)"
        verdict = "" if usable else "  (NOT a usable design)"
        print(f"method        {d.method}   status {d.status}{verdict}")
        print(f"R             {source}")
        print(f"Q             order {d.order}: {d.zpk}")
        sos = coeffs["sos"]
        how_z = "as designed" if coeffs["method"] == "designed" else "Tustin of the continuous design"
        bad_sos = coeffs["sos_rel_error"] > 1e-6
        warn_sos = (f", INACCURATE: relative error {coeffs['sos_rel_error']:.2g} (poles too near z = 1 for these "
                    "coefficients; use the state space of --json)") if bad_sos else ""
        print(f"Q(z), Ts={args.ts:g} s ({how_z}), second-order sections [b0 b1 b2 1 a1 a2], gain {sos['gain']:.8g}"
              f"{warn_sos}:")
        for row in sos["sos"]:
            print(f"              {_fmt_row(row)}")
        bad = coeffs["direct_form_rel_error"] > 1e-6
        use = "" if bad_sos else ", use the sections"
        warn = f", INACCURATE: relative error {coeffs['direct_form_rel_error']:.2g}{use}" if bad else ""
        print(f"Q(z) direct form b(z⁻¹)/a(z⁻¹){warn}:")
        print(f"              b = {_fmt_row(coeffs['b'])}")
        print(f"              a = {_fmt_row(coeffs['a'])}")
        at = f" at {d.rs_peak_frequency:.4g} rad/s" if math.isfinite(d.rs_peak_frequency) else ""
        print(f"‖RQ‖∞         {d.rs_norm:.4f}{at}, {how}; bound {d.bound:.3g}")
        print(f"objective     {d.objective_name} = {d.objective:.5g}  (Q = 0: {out['objective_value_q0']:.5g}; "
              f"pointwise bound {lower:.4g})")
        print(f"‖W S‖₂        {d.output_norm:.5g}  (Q = 0: {out['weighted_h2_q0']:.5g})")
        print(f"‖W_d P S‖₂    {d.disturbance_norm:.5g}  (Q = 0: {out['disturbance_h2_q0']:.5g})")
        print(f"DC            Q(0) = {d.q_dc:.4g} (dc {d.dc_mode}); constant-disturbance gain |P S(0)| = "
              f"{d.dc_disturbance_gain:.3g}")
        hf = (f"; |Q| ≤ {problem.q_hf_bound:.4g} above {problem.q_hf_frequency:.4g} rad/s"
              if problem.q_hf_bound is not None else "; no high-frequency bound")
        print(f"noise         |u/q| at 0.5 × Nyquist ({w_noise:.4g} rad/s) {ng:.4g}, PID {ng0:.4g} "
              f"(ratio {ng / ng0:.3g}){hf}")
        if loop_stable is not None:
            print(f"closed loop   with the true plant: {'stable' if loop_stable else 'UNSTABLE'} (poles computed)")
        print()
        print(textwrap.fill(d.certificate.paragraph(), width=110))
        print()
        if d.message:
            print(f"note          {d.message}")
        for n in notes:
            print(f"note          {n}")
        if args.bode:
            print(f"figure        {args.bode}")
    return out


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def identify_command(args) -> dict:
    from qsynth.models.deviation_estimate import estimate_deviation, estimate_deviation_step
    from qsynth.models.rational_fit import fit_rational

    xi, beta = read_record(args.record)
    if args.excitation == "step":
        fd = estimate_deviation_step(xi, beta, args.ts)
    else:
        fd = estimate_deviation(xi, beta, args.ts, nperseg=args.nperseg)
    if not 0 <= args.min_coherence < 1:
        raise DataError(f"--min-coherence = {float(args.min_coherence):g} must lie in [0, 1)")
    out_dir = Path(args.out)
    # the record is sampled at Ts: R is fitted in z (valid to Nyquist) unless --continuous
    fit_ts = None if getattr(args, "continuous", False) else args.ts
    fit = fit_rational(fd, args.fit_order, min_coherence=args.min_coherence, Ts=fit_ts)
    if fit.rel_error > FIT_ERROR_MAX and not getattr(args, "accept_fit", False):
        raise DataError(f"the rational fit of order {fit.order} has max relative error {fit.rel_error:.3g} against the "
                        f"{fit.n_points} coherent points (rms {fit.rms_rel_error:.3g}), above {FIT_ERROR_MAX:g}; nothing "
                        f"was written: try another --fit-order, or --accept-fit to write it")
    # one consistent set: both files written to temporary files, then renamed over the old ones
    csv_path, model_path = write_files({
        out_dir / "R.csv": lambda p: write_frequency_data(p, fd),
        out_dir / "R_model.json": lambda p: write_model(p, fit.model, order=fit.order, rel_error=fit.rel_error,
                                                        band_rad_s=list(fit.band), source=str(args.record)),
    })
    coh = "none (single record)" if fd.coherence is None else f"median {np.median(fd.coherence):.3f}"
    print(f"record        {args.record}: {xi.size} samples at Ts = {args.ts:g} s ({xi.size * args.ts:g} s)")
    print(f"estimate      {len(fd)} frequencies {fd.omega[0]:.4g}–{fd.omega[-1]:.4g} rad/s, coherence {coh}")
    accepted = "" if fit.rel_error <= FIT_ERROR_MAX else f" (above {FIT_ERROR_MAX:g}: written because of --accept-fit)"
    where = "in s" if fit_ts is None else f"in z (Ts = {fit_ts:g} s)"
    print(f"fit           {where}, order {fit.order}, error against the {fit.n_points} coherent points: max relative "
          f"{fit.rel_error:.3g}, rms {fit.rms_rel_error:.3g}, on {fit.band[0]:.4g}–{fit.band[1]:.4g} rad/s{accepted}")
    print(f"              {zpk_string(fit.model)}")
    print(f"wrote         {csv_path} and {model_path} (use with 'qsynth design --r-data' or '--r-model')")
    return {"frequency_data": str(csv_path), "model": str(model_path), "fit_rel_error": fit.rel_error,
            "fit_rms_rel_error": fit.rms_rel_error, "fit_points": fit.n_points}
