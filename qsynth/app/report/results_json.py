"""The reproduce job as ``results.json``: every number of the run under stable keys."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from qsynth.app.report.rows import design_row, two_payload_row
from qsynth.jobs.reproduce_records import Identification, Joint3Designs, ReproduceResult, Violation

__all__ = ["plain", "results", "write_results"]


def plain(obj):
    """JSON-safe copy (tuples to lists, numpy scalars to floats, non-finite to None)."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def _identification(ident: Identification, setup) -> dict:
    out = {}
    for j in (2, 3):
        fd, fit = ident.multisine.data[j], ident.multisine.fits[j]
        out[f"joint {j}"] = {"points": len(fd), "band_rad_s": [fd.omega[0], fd.omega[-1]],
                             "median_coherence": float(np.median(fd.coherence)), "fit_order": fit.order,
                             "fit_max_rel_error": fit.rel_error, "fit_rms_rel_error": fit.rms_rel_error,
                             "nominal_plant": str(setup.plant(j))}
    out["step_etfe"] = {}
    for j, g in ident.step_gaps.items():
        out["step_etfe"][f"joint {j}"] = {
            "as run": g.as_run, "saturated_samples": g.saturated_samples, "saturated_ms": g.saturated_ms,
            "band_rad_s": list(g.band_rad_s), "no saturation": g.no_saturation, "alone": g.alone,
            "alone, no saturation": g.alone_no_saturation}
    return out


def _designs(dj: Joint3Designs) -> dict:
    return {"weight": "W = 10/(s + 10)", "grid": dj.problem.band, "pointwise_bound": dj.pointwise,
            "bound": dj.problem.bound, "noise_gain_pid": dj.noise_gain_pid,
            "noise_frequency_rad_s": dj.noise_frequency,
            "pid_baseline_disturbance": plain(vars(dj.baseline)),
            "disturbance": {k: plain(vars(m)) for k, (_, m) in dj.disturbance.items()},
            "rows": [design_row(r) for r in dj.rows]}


def _violation(vr: Violation) -> dict:
    v = vr.case
    vw = v.identification.data[3].omega
    return {"tool_mass_kg": vr.tool_mass, "cutoff_rad_s": v.before.steps.cutoff,
            "rs_norm_before": v.before.rs_norm, "status_before": v.before.status,
            "robot_before": v.runs["before"][1].verdict,
            "gain_2c": v.after.steps.gain, "rs_norm_after": v.after.rs_norm, "status_after": v.after.status,
            "robot_after": v.runs["after"][1].verdict, "data_band_rad_s": [vw[0], vw[-1]],
            "window_s": float(v.runs["after"][0].t[-1]), "diagnosis": asdict(vr.diagnosis)}


def _joints(jr) -> dict | None:
    """The every-joint section: per designed joint its data-certified design and its run with the
    other joints' designs, against the PIDs alone; the joints not designed and why."""
    if jr is None:
        return None
    rows = [{"joint": r.joint, "method": r.design.method, "order": r.design.order, "status": r.design.status,
             "certified_on_data": r.certified, "rs_norm_data": r.design.rs_norm, "rs_exact": r.design.rs_exact,
             "bound": r.design.bound, "rs_norm_fit_exact": r.rs_norm_fit,
             "iae_command": r.iae_command, "iae_command_pid": r.iae_command_pid,
             "iae_disturbance": r.iae_disturbance, "iae_disturbance_pid": r.iae_disturbance_pid} for r in jr.rows]
    return {"rows": rows, "not_designed": {str(j): why for j, why in jr.not_designed.items()},
            "robot_together": jr.run.message, "robot_pid": jr.pid_run.message, "saturated": True}


def results(result: ReproduceResult, tables: dict[str, str]) -> dict:
    """The document of ``results.json`` (not yet JSON-safe, see :func:`plain`). ``tables``: the
    rendered ``sampled`` and ``designs`` tables, stored beside the numbers."""
    sc = result.command
    (r_pid, m_pid), (_, m_2dof) = sc.pid, sc.two_dof
    return {
        "units": "angles rad, time s, torque Nm, frequency rad/s; J/Kt and B/Kt per unit of the command u",
        "weight": "W = 10/(s + 10); ‖WS‖₂ exact (Gramian)",
        "paper_cases": [r.as_dict() for r in result.paper_cases.rows],
        "paper_cases_sampled": {"Ts": result.paper_cases.Ts, "rows": [r.as_dict() for r in result.paper_cases.sampled]},
        "identification": _identification(result.identification, result.setup),
        "baseline_gains": str(result.designs.baseline_gains),
        "designs_joint3": _designs(result.designs),
        "step_command": {"amplitude_rad": sc.amplitude, "iae_pid": m_pid.iae, "iae_2dof": m_2dof.iae,
                         "max_abs_difference_rad": sc.max_abs_difference,
                         "final_error_pid": m_pid.final, "final_error_2dof": m_2dof.final, "window_s": sc.window},
        "fig07": [asdict(p) for p in result.designs.peaks],
        "violation": _violation(result.violation),
        "two_payload": {"tool_mass_kg": result.two_payload.tool_mass, "cutoff_rad_s": result.two_payload.cutoff,
                        "rows": [two_payload_row(r) for r in result.two_payload.rows]},
        "joints": _joints(result.joints),
        "paper_cases_sampled_table": tables["sampled"],
        "table": tables["designs"],
    }


def write_results(path: Path, result: ReproduceResult, tables: dict[str, str]) -> Path:
    """Write ``results.json`` to ``path``."""
    path = Path(path)
    path.write_text(json.dumps(plain(results(result, tables)), indent=1))
    return path
