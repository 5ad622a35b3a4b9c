"""The paper's plant and gains, as its printed numbers pin them (each function says how).

All in the paper's own units: per unit of the torque constant (Kt = 1), so the plant is
P(s) = 1 / ((0.0375 s + 0.158) s).
"""

from __future__ import annotations

from qsynth.core.lti import DEFAULT_TS
from qsynth.core.plant import JointPlant, PIDGains

__all__ = ["paper_plant", "paper_case1", "paper_case2", "paper_pid_baseline", "TAU", "TAU_D", "TS"]

#: Time constant τ of the factors N, D (eq. 15) [s]; not printed in the paper, chosen at
#: 2 ms so that 1/τ = 500 rad/s lies well above every filter corner of the paper.
TAU = 2e-3
#: Derivative filter τ_d [s]; not printed; 1 ms, the smallest that keeps U unimodular with
#: margin at the 400 µs sampling period.
TAU_D = 1e-3
#: Sampling period of the paper's controller [s] (§5.2); the one definition is qsynth.core.defaults.DEFAULT_TS.
TS = DEFAULT_TS


def paper_plant() -> JointPlant:
    """Nominal joint: J/Kt = 0.0375, B/Kt = 0.158.

    Pinned by the two published Q's: case 1's Q_min = 0.250 = B/Kp at low
    frequency with Kp = 0.632 gives B/Kt = 0.158, and Q3's zero (3.575e-2 s + 1.508e-1)
    is 0.954·(J s + B) with J/B = 0.2373, giving J/Kt = 0.0375.
    """
    return JointPlant(Kt=1.0, J=0.0375, B=0.158)


def paper_case1() -> tuple[JointPlant, PIDGains]:
    """Case 1 (§5.3, Fig. 7–9): Kv = 0.144, Kp = 0.632, Ki = 0, as printed."""
    return paper_plant(), PIDGains(Kp=0.632, Ki=0.0, Kv=0.144, tau_d=TAU_D)


def paper_case2() -> tuple[JointPlant, PIDGains]:
    """Case 2 (§5.3, Fig. 10–13): Kp = 0.3016, Ki = 0, Kv = 0.338.

    The text prints "K_r = 0.0338"; only Kv = 0.338 fits the published Q3, whose
    denominator factor (0.338 s + 0.3016) is Kv s + Kp (a misprint in the text).
    """
    return paper_plant(), PIDGains(Kp=0.3016, Ki=0.0, Kv=0.338, tau_d=TAU_D)


def paper_pid_baseline() -> tuple[JointPlant, PIDGains]:
    """The PID-only comparison of Fig. 8–9: Kp = 0.76, Kv = 0.18, Ki = 0.1.

    Printed "Kp = 0.18, Kv = 0.76, Ki = 0.1"; read with Kp and Kv swapped its step response
    stays within 0.08 of the case-1 2-DOF tracking, as the paper claims (a misprint in the
    text).
    """
    return paper_plant(), PIDGains(Kp=0.76, Ki=0.1, Kv=0.18, tau_d=TAU_D)
