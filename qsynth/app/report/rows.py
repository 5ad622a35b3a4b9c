"""The reproduce job's joint-3 designs and two-payload designs as flat rows (name → value), the
form the printed table and ``results.json`` share."""

from __future__ import annotations

from qsynth.jobs.reproduce_records import Joint3Row, TwoPayloadRow

__all__ = ["design_row", "two_payload_row"]


def design_row(r: Joint3Row) -> dict:
    """One row of the joint-3 table: the design's norms, its ratios to the PID baseline on the
    robot, its certificate and steps (None where a value does not apply)."""
    d, m = r.design, r.disturbance
    return {
        "method": r.label, "order": d.order, "objective_name": d.objective_name,
        "weighted_h2": d.output_norm, "disturbance_h2": d.disturbance_norm,
        "ratio_to_pointwise": r.ratio_to_pointwise, "noise_ratio": r.noise_ratio, "noise_gain": d.noise_gain,
        "command_iae_ratio": r.command_iae_ratio, "q_dc": d.q_dc, "certificate": d.certificate.as_dict(),
        # the design's own verified norm (on the fit, or on the data for the data-certified rows),
        # the exact one on the fitted R (Hamiltonian) and the certificate on the data, for every row
        "rs_norm": d.rs_norm, "rs_norm_fit_exact": r.rs_norm_fit_exact, "rs_norm_data": r.rs_norm_data,
        "iae_ratio": r.iae_ratio, "peak_ratio": r.peak_ratio, "iae_transient_ratio": r.iae_transient_ratio,
        "settling_time": None if m is None else m.settling_time,
        "iae_fixed": None if m is None else m.iae_fixed,
        "closed_loop_time_constant": d.certificate.closed_loop_time_constant,
        "final_deviation": None if m is None else m.final,
        "dist_window": None if m is None else m.window,
        "stable_on_robot": None if m is None else m.stable,
        "status": d.status, "solve_time": d.solve_time, "zpk": d.zpk, "steps": d.steps.as_dict()}


def two_payload_row(r: TwoPayloadRow) -> dict:
    """One design of the two-payload case: its certified norms and, per robot it ran on,
    ``"<robot>: stable"``, ``"<robot>: IAE"`` and ``"<robot>: peak"``."""
    row = {"design": r.design, "accepted": r.accepted, "certified_norms": list(r.certified_norms)}
    if r.norm_without_tool_model is not None:
        row["norm_without_tool_model"] = r.norm_without_tool_model
    for key, m in r.runs.items():
        row[f"{key}: stable"] = m.stable
        row[f"{key}: IAE"] = m.iae
        row[f"{key}: peak"] = m.peak
    return row
