"""The design of one axis as ``qsynth design`` reports it (:class:`DesignResult`), and the design
file it writes (:func:`design_record`, the JSON object of ``qsynth design --json``).

The record holds the printed results and what :mod:`qsynth.codegen.design_file` reads back to
re-verify and export the design: ``controller`` (the plant, the PID gains, τ, ``Ts`` and Q as a
state space) and ``R_models`` (the deviation models of the certificate with their origins);
the layout of both is described there.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from qsynth.codegen.design_file import r_models_record
from qsynth.codegen.q_forms import QCoefficients
from qsynth.core.defaults import DEFAULT_WEIGHT_CORNER
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.synth import Design, DesignProblem

__all__ = ["NoiseCheck", "DesignResult", "design_record", "controller_record"]


@dataclass(frozen=True)
class NoiseCheck:
    """|u/q| = |C_Q| at one frequency, with the designed Q and with Q = 0 (the PID alone).

    Attributes
    ----------
    frequency : float
        [rad/s] (half the Nyquist frequency).
    gain, gain_pid : float
    """

    frequency: float
    gain: float
    gain_pid: float


@dataclass(frozen=True)
class DesignResult:
    """A designed Q for one axis, with the checks ``qsynth design`` makes around the certificate.

    Attributes
    ----------
    design : Design
        The synthesizer's result (Q, certificate, steps, time).
    problem : DesignProblem
        The problem it was designed for.
    plant : JointPlant or control.TransferFunction
        The nominal plant as given (``Kt, J, B`` or ``--plant-tf``).
    gains : PIDGains
    tau, Ts : float
        The factor time constant and the controller's sampling period [s].
    discrete : bool
        Q designed in z at ``Ts`` (False: in s, its coefficients the Tustin image).
    margin : float
    R_source : str
        Where R came from, in words.
    origins : tuple of dict
        Per model of the problem, its origin record (:mod:`qsynth.codegen.design_file`).
    coefficients : QCoefficients
        Q(z) at ``Ts`` as second-order sections and as a direct form.
    loop_stable : bool or None
        The closed loop with the true plant is stable (its poles computed); None when no true
        plant is known (R from files) or the design was not accepted.
    bandwidth : float
        Bandwidth of the nominal loop with Q [rad/s].
    objective_q0, output_q0, disturbance_q0 : float
        The objective, ‖W S‖₂ and ‖W_d P S‖₂ with Q = 0.
    pointwise_bound : float
        The frequency-wise lower bound of the objective.
    noise : NoiseCheck
    noise_factor : float or None
        The factor of the noise bound (None: no bound asked).
    notes : tuple of str
        Sentences about the design beyond its certificate.
    bode : Path or None
        The gain plot written, if asked.
    """

    design: Design
    problem: DesignProblem
    plant: JointPlant | ct.TransferFunction
    gains: PIDGains
    tau: float
    Ts: float
    discrete: bool
    margin: float
    R_source: str
    origins: tuple[dict, ...]
    coefficients: QCoefficients
    loop_stable: bool | None
    bandwidth: float
    objective_q0: float
    output_q0: float
    disturbance_q0: float
    pointwise_bound: float
    noise: NoiseCheck
    noise_factor: float | None
    notes: tuple[str, ...]
    bode: Path | None = None

    @property
    def usable(self) -> bool:
        """Accepted, and not unstable with the true plant: what decides the exit status."""
        return bool(self.design.accepted and self.loop_stable is not False)

    @property
    def improves_on_q0(self) -> bool:
        """The objective is below its value with Q = 0."""
        return bool(self.design.objective < self.objective_q0)


def _ss_fields(sys) -> dict:
    return {k: np.asarray(getattr(sys, k), float).tolist() for k in "ABCD"}


def controller_record(result: DesignResult) -> dict:
    """What ``qsynth export --design`` needs to rebuild the discrete controller."""
    Qs = ct.ss(result.design.Q)
    P = result.plant
    if isinstance(P, JointPlant):
        plant = {"plant": {"Kt": P.Kt, "J": P.J, "B": P.B}}
    else:
        plant = {"plant_tf": [np.asarray(P.num[0][0], float).tolist(), np.asarray(P.den[0][0], float).tolist()]}
    g = result.gains
    return {**plant, "gains": {"Kp": g.Kp, "Ki": g.Ki, "Kv": g.Kv, "tau_d": g.tau_d}, "tau": result.tau,
            "Ts": result.Ts, "Q": {"dt": float(Qs.dt or 0.0), **_ss_fields(Qs)}}


def design_record(result: DesignResult) -> dict:
    """The design file of ``result``: the JSON object ``qsynth design --json`` prints."""
    d, problem = result.design, result.problem
    lower = result.pointwise_bound
    out = {
        "method": d.method, "status": d.status, "accepted": d.accepted, "usable": result.usable,
        "order": d.order, "Q_zpk": d.zpk, "Q_discrete": result.coefficients.as_dict(),
        "rs_norm": d.rs_norm, "rs_norm_exact": d.rs_exact, "rs_peak_frequency_rad_s": d.rs_peak_frequency,
        "bound": d.bound,
        "objective": problem.objective_label, "objective_name": d.objective_name, "objective_value": d.objective,
        "objective_value_q0": result.objective_q0, "improves_on_q0": result.improves_on_q0,
        "weighted_h2": d.output_norm, "weighted_h2_q0": result.output_q0,
        "disturbance_h2": d.disturbance_norm, "disturbance_h2_q0": result.disturbance_q0,
        "dc_mode": d.dc_mode, "q_dc": d.q_dc, "dc_disturbance_gain": d.dc_disturbance_gain,
        "noise_gain_half_nyquist": result.noise.gain, "noise_gain_half_nyquist_pid": result.noise.gain_pid,
        "noise_frequency_rad_s": result.noise.frequency, "noise_factor": result.noise_factor,
        "q_hf_bound": problem.q_hf_bound, "q_hf_frequency_rad_s": problem.q_hf_frequency,
        "pointwise_bound": lower, "ratio_to_pointwise_bound": d.objective / lower if lower > 0 else None,
        "weight": f"W = {DEFAULT_WEIGHT_CORNER:g}/(s + {DEFAULT_WEIGHT_CORNER:g}), band {problem.band}",
        "R_source": result.R_source,
        "loop_bandwidth_rad_s": result.bandwidth,
        "closed_loop_stable_with_true_plant": result.loop_stable,
        "solve_time_s": d.solve_time,
        "steps": d.steps.as_dict(),
        "message": d.message,
        "notes": list(result.notes),
        "certificate": d.certificate.as_dict(),
        "controller": controller_record(result),
        "margin": result.margin,
        "R_models": r_models_record(problem, list(result.origins)),  # what 'qsynth export' re-verifies Q against
    }
    if result.bode is not None:
        out["bode"] = str(result.bode)
    return out
