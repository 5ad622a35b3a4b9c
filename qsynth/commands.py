"""The ``design`` and ``identify`` subcommands (argument parsing lives in :mod:`qsynth.cli`)."""

from __future__ import annotations

import json
from pathlib import Path

import control as ct
import numpy as np

from .deviation import PerturbedPlant, deviation
from .errors import DataError
from .factorization import factorize, factorize_general
from .frequency_data import FrequencyData
from .io import read_frequency_data, read_model, read_record, write_frequency_data, write_model
from .lti import freqresp, log_grid, zpk_string
from .loop import closed_loop
from .plant import JointPlant, PIDGains
from .synth import DesignProblem, synthesize

__all__ = ["design_command", "identify_command", "discrete_coefficients"]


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


def discrete_coefficients(Q, Ts: float) -> dict:
    """Q(z) by Tustin at ``Ts``: coefficients of b(z⁻¹)/a(z⁻¹) with a₀ = 1."""
    Qd = ct.sample_system(ct.tf(Q), Ts, method="tustin")
    num = np.asarray(Qd.num[0][0], float)
    den = np.asarray(Qd.den[0][0], float)
    num = np.concatenate([np.zeros(den.size - num.size), num])
    return {"Ts": Ts, "method": "tustin", "b": (num / den[0]).tolist(), "a": (den / den[0]).tolist()}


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


def design_command(args) -> dict:
    gains = PIDGains(Kp=args.kp, Ki=args.ki, Kv=args.kv, tau_d=args.tau_d)
    if args.plant_tf:
        P = _parse_tf(args.plant_tf)
        f = factorize_general(P, gains.tf, tau=args.tau)
        nominal = P
    else:
        plant = JointPlant(args.kt, args.J, args.B)
        f = factorize(plant, gains, tau=args.tau)
        nominal = plant.tf
    if args.r_data and args.r_model:
        raise DataError("give R as --r-data or --r-model, not both")
    true_plant = None
    if args.r_data:
        R = read_frequency_data(args.r_data)
        source = f"frequency data {args.r_data}"
    elif args.r_model:
        R = read_model(args.r_model)
        source = f"model {args.r_model}"
    else:
        if args.plant_tf:
            if args.inertia is not None or args.damping is not None:
                raise DataError("--inertia/--damping scale J and B; with --plant-tf give R by --delay, --r-data or --r-model")
            inertia, damping = 1.0, 1.0
            pert = PerturbedPlant(nominal, args.delay, "")
        else:
            inertia = 1.6 if args.inertia is None else args.inertia
            damping = 1.2 if args.damping is None else args.damping
            pert = PerturbedPlant(JointPlant(args.kt, args.J * inertia, args.B * damping).tf, args.delay)
        R = deviation(f, pert, pade_order=args.pade if args.delay > 0 else None)
        true_plant = pert.rational(args.pade if args.delay > 0 else None)
        source = f"perturbed plant (J×{inertia:g}, B×{damping:g}, delay {args.delay * 1e3:g} ms, Padé {args.pade})"
    problem = DesignProblem(f, R, margin=args.margin)
    opts = {}
    if args.method == "paper":
        if args.order is not None:
            raise DataError("--order applies to the convex and fixed-order methods; the paper's algorithm picks its own")
        opts = {k: v for k, v in (("cutoff", args.cutoff), ("gain", args.gain)) if v is not None}
    else:
        if args.cutoff is not None or args.gain is not None:
            raise DataError(f"--cutoff/--gain apply to the paper's method, not {args.method!r}")
        if args.order is not None:
            opts["order"] = args.order
    d = synthesize(problem, args.method, **opts)
    loop_stable = None
    if true_plant is not None and d.accepted:
        loop_stable = closed_loop(f, d.Q, true_plant).stable
    lower = problem.pointwise_bound()
    out = {
        "method": d.method,
        "status": d.status,
        "accepted": d.accepted,
        "order": d.order,
        "Q_zpk": d.zpk,
        "Q_discrete": discrete_coefficients(d.Q, args.ts),
        "rs_norm": d.rs_norm,
        "rs_norm_exact": d.rs_exact,
        "rs_peak_frequency_rad_s": d.rs_peak_frequency,
        "bound": d.bound,
        "weighted_h2": d.objective,
        "weighted_h2_q0": problem.objective_exact(0.0),
        "pointwise_bound": lower,
        "ratio_to_pointwise_bound": d.objective / lower if lower > 0 else None,
        "weight": f"W = 10/(s + 10), band {problem.band}",
        "R_source": source,
        "closed_loop_stable_with_true_plant": loop_stable,
        "solve_time_s": d.solve_time,
        "steps": {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.steps.items()},
        "message": d.message,
        "controller": _controller_fields(args, gains, d.Q),
    }
    if args.bode:
        from .plots import gain_plot

        w = problem.omega
        Rw, Qw = problem.R_response(w), freqresp(d.Q, w)
        gain_plot(args.bode, w, {"R": Rw, "Q": Qw, "RQ": Rw * Qw}, bound=d.bound, title=f"{d.method}: |R|, |Q|, |RQ|")
        out["bode"] = str(args.bode)
    if args.json:
        print(json.dumps(out, indent=1, default=float))
    else:
        how = "exact (Hamiltonian)" if d.rs_exact else "dense grid (10× the data)"
        print(f"method        {d.method}   status {d.status}{'' if d.accepted else '  (NOT a usable design)'}")
        print(f"R             {source}")
        print(f"Q             order {d.order}: {d.zpk}")
        qd = out["Q_discrete"]
        print(f"Q(z), Ts={args.ts:g} s (Tustin): b = {np.array2string(np.array(qd['b']), precision=6)}")
        print(f"                               a = {np.array2string(np.array(qd['a']), precision=6)}")
        print(f"‖RQ‖∞         {d.rs_norm:.4f} at {d.rs_peak_frequency:.4g} rad/s, {how}; bound {d.bound:.3g}")
        print(f"‖W S‖₂        {d.objective:.5g}  (Q = 0: {out['weighted_h2_q0']:.5g}; pointwise bound {lower:.4g})")
        if loop_stable is not None:
            print(f"closed loop   with the true plant: {'stable' if loop_stable else 'UNSTABLE'} (poles computed)")
        if d.message:
            print(f"note          {d.message}")
        if args.bode:
            print(f"figure        {args.bode}")
    return out


def identify_command(args) -> dict:
    from .identification import estimate_deviation, estimate_deviation_step, fit_rational

    xi, beta = read_record(args.record)
    if args.excitation == "step":
        fd = estimate_deviation_step(xi, beta, args.ts)
    else:
        fd = estimate_deviation(xi, beta, args.ts, nperseg=args.nperseg)
    if not 0 <= args.min_coherence < 1:
        raise DataError(f"--min-coherence = {args.min_coherence!r} must lie in [0, 1)")
    out_dir = Path(args.out)
    csv_path = write_frequency_data(out_dir / "R.csv", fd)
    fit = fit_rational(fd, args.fit_order, min_coherence=args.min_coherence)
    model_path = write_model(out_dir / "R_model.json", fit.model, order=fit.order, rel_error=fit.rel_error,
                             band_rad_s=list(fit.band), source=str(args.record))
    coh = "none (single record)" if fd.coherence is None else f"median {np.median(fd.coherence):.3f}"
    print(f"record        {args.record}: {xi.size} samples at Ts = {args.ts:g} s ({xi.size * args.ts:g} s)")
    print(f"estimate      {len(fd)} frequencies {fd.omega[0]:.4g}–{fd.omega[-1]:.4g} rad/s, coherence {coh}")
    print(f"fit           order {fit.order}, max relative error {fit.rel_error:.3g} on {fit.band[0]:.4g}–{fit.band[1]:.4g} rad/s")
    print(f"              {zpk_string(fit.model)}")
    print(f"wrote         {csv_path} and {model_path} (use with 'qsynth design --r-data' or '--r-model')")
    return {"frequency_data": str(csv_path), "model": str(model_path), "fit_rel_error": fit.rel_error}
