"""Responses of joint 3 on the robot: the step command (Fig. 8) and the step disturbance
(Fig. 9), their error metrics, and the disturbance runs repeated in longer windows until
their metrics no longer depend on the window."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from qsynth.core.errors import DataError
from qsynth.core.plant import PIDGains
from qsynth.jobs.robot_setup import RobotSetup
from qsynth.robot.native_loop import threads
from qsynth.robot.sampled_loop import SimulationResult

__all__ = ["LIMIT_CYCLE_FRACTION", "LIMIT_CYCLE_WINDOW", "ResponseMetrics", "ResponseRatio", "response_metrics",
           "controllers_for", "run_side_by_side", "step_command", "step_disturbance", "DIST_WINDOWS", "SETTLE_BAND", "IAE_STEADY",
           "SettledMetrics", "settled_metrics", "settled_disturbance"]

#: A run whose joint torque sits at its limit for more than this fraction of the last
#: :data:`LIMIT_CYCLE_WINDOW` seconds is oscillating, not stable: a loop that would diverge
#: is held at a bounded amplitude by the torque limit (a saturated limit cycle), which the
#: simulator's angle and speed bounds do not catch.
LIMIT_CYCLE_FRACTION = 0.05
LIMIT_CYCLE_WINDOW = 0.5


@dataclass(frozen=True)
class ResponseMetrics:
    """Error e = q − r of one joint after ``t_from`` [s]: IAE [rad·s], peak |e| [rad], final e.

    ``stable`` is False when the simulator detected divergence or when the torque was held
    at its limit (a saturated limit cycle, see :data:`LIMIT_CYCLE_FRACTION`).
    """

    iae: float
    peak: float
    final: float
    stable: bool
    unstable_at: float | None
    saturated_fraction: float
    verdict: str

    def ratio_to(self, other: "ResponseMetrics") -> "ResponseRatio":
        """IAE and peak of this response as ratios to ``other``'s."""
        return ResponseRatio(self.iae / other.iae, self.peak / other.peak)


@dataclass(frozen=True)
class ResponseRatio:
    """IAE and peak of one response divided by another's (:meth:`ResponseMetrics.ratio_to`)."""

    iae: float
    peak: float


def response_metrics(run: SimulationResult, joint: int, t_from: float = 0.0, tau_max: float | None = None) -> ResponseMetrics:
    """Metrics of one joint of a run (``tau_max`` [Nm] enables the limit-cycle test)."""
    e = run.q[:, joint - 1] - run.r[:, joint - 1]
    keep = run.t >= t_from
    e = e[keep]
    sat_frac, verdict, stable, when = 0.0, run.message, run.stable, run.unstable_at
    if tau_max is not None and run.stable and len(run.t):
        tail = run.t >= run.t[-1] - LIMIT_CYCLE_WINDOW
        at_limit = np.abs(run.torque[:, joint - 1]) >= 0.999 * tau_max
        sat_frac = float(np.mean(at_limit[tail]))
        if sat_frac > LIMIT_CYCLE_FRACTION:
            stable = False
            when = float(run.t[np.argmax(at_limit)])
            verdict = (f"saturated limit cycle: torque at ±{tau_max:g} Nm for {sat_frac:.0%} of the last "
                       f"{LIMIT_CYCLE_WINDOW:g} s, first at {when:.4f} s")
    return ResponseMetrics(float(np.sum(np.abs(e)) * run.Ts), float(np.max(np.abs(e))) if e.size else np.nan,
                           float(e[-1]) if e.size else np.nan, stable, when, sat_frac, verdict)


def run_side_by_side(setup: RobotSetup, jobs: dict, n_samples: int) -> dict:
    """``jobs`` {label: (controllers, keyword arguments of RobotLoop.run)} -> {label: run}, in order.

    The loops are built one after the other here; their runs go to up to
    :func:`qsynth.robot.native_loop.threads` threads when every loop runs in the compiled C loop
    (which runs without holding the interpreter lock). Each run is computed alone on its thread,
    so its numbers are the same whatever runs beside it."""
    loops = {label: setup.loop(controllers, n_samples) for label, (controllers, _) in jobs.items()}
    workers = min(len(loops), threads())
    if workers < 2 or not all(loop.native for loop in loops.values()):
        return {label: loops[label].run(**kwargs) for label, (_, kwargs) in jobs.items()}
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {label: pool.submit(loops[label].run, **kwargs) for label, (_, kwargs) in jobs.items()}
        return {label: f.result() for label, f in futures.items()}


def controllers_for(setup: RobotSetup, Q3, gains3: PIDGains | None) -> dict:
    """Joint 2 on its PID, joint 3 on the 2-DOF controller of ``Q3`` (None: the PID alone)."""
    return {2: setup.controller(2), 3: setup.controller(3, Q3, gains3)}


def step_command(setup: RobotSetup, designs: dict, amplitude: float = 0.5, t_step: float = 0.1,
                 n_samples: int = 5000) -> dict:
    """Fig. 8: step of ``amplitude`` rad on joint 3 at ``t_step``; joint 2 holds with its PID.

    ``designs`` maps a label to ``(Q, gains)`` for joint 3 (Q = None with the PID-baseline
    gains for the paper's PID-only curve). Returns label → (run, metrics).
    """
    k0 = int(round(t_step / setup.Ts))
    r3 = np.full(n_samples, setup.config[2])
    r3[k0:] += amplitude
    jobs = {label: (controllers_for(setup, Q, gains), dict(r={2: setup.config[1], 3: r3}, x0=setup.x0()))
            for label, (Q, gains) in designs.items()}
    runs = run_side_by_side(setup, jobs, n_samples)
    return {label: (run, response_metrics(run, 3, t_step, setup.params.tau_max[2])) for label, run in runs.items()}


def step_disturbance(setup: RobotSetup, designs: dict, torque: float = 0.5, t_step: float = 0.1,
                     n_samples: int = 5000) -> dict:
    """Fig. 9: command 0 (hold the start), a step torque of ``torque`` Nm on joint 3 at ``t_step``."""
    k0 = int(round(t_step / setup.Ts))
    d3 = np.zeros(n_samples)
    d3[k0:] = torque
    jobs = {label: (controllers_for(setup, Q, gains),
                    dict(r={2: setup.config[1], 3: setup.config[2]}, tau_d={3: d3}, x0=setup.x0()))
            for label, (Q, gains) in designs.items()}
    runs = run_side_by_side(setup, jobs, n_samples)
    return {label: (run, response_metrics(run, 3, t_step, setup.params.tau_max[2])) for label, run in runs.items()}

#: Windows [s] of the step-disturbance runs: every run starts with the first; a run that has
#: not settled in it (see :func:`settled_metrics`) is repeated with the next. The PID baseline
#: (Ki = 0.1) has a closed-loop mode of about 8 s and needs the 80 s window.
DIST_WINDOWS = (5.0, 80.0)
#: Settling band: a fraction of the peak deviation about the final value.
SETTLE_BAND = 0.02
#: The settling band is never narrower than this many encoder quanta (2 × 9.6 µrad on joint 3).
SETTLE_QUANTA = 2.0
#: A settled run whose IAE grows by this fraction or more over the second half of its window is
#: run again in the next window (its IAE would depend on the window).
IAE_STEADY = 0.01
#: The fixed IAE window [s after the onset] every design is compared on: ∫₀^2s |e| dt.
IAE_WINDOW = 2.0


@dataclass(frozen=True)
class SettledMetrics:
    """Step-disturbance metrics that do not depend on the window once ``settled``.

    Deviation e(t) after the onset ``t_step``: ``peak`` max |e| [rad] at ``t_peak`` [s];
    ``final`` e at the end of the record [rad]; ``settling_time`` [s after the onset]: the
    last time |e − final| exceeds ``band``·peak; ``settled``: that time lies in the first half
    of the record after the onset (the second half stays within the band). ``iae``
    ∫|e| dt [rad·s] over the record when e returns to zero (|final| within the band), else
    inf (a steady offset makes the IAE grow with the window; ``final`` is then the number
    to read). ``iae_transient`` ∫|e − final| dt [rad·s]: window-independent either way. ``iae_half_change``: relative change of the IAE between half the window and
    the whole window (the size of what a longer window could still add). ``window`` [s].
    ``iae_fixed``: ∫|e| dt over the first :data:`IAE_WINDOW` s after the onset, the same window for
    every design (finite for any run that lasts that long).
    """

    iae: float
    iae_transient: float
    peak: float
    t_peak: float
    final: float
    settling_time: float
    settled: bool
    returns_to_zero: bool
    iae_half_change: float
    window: float
    band: float
    stable: bool
    verdict: str
    iae_fixed: float = math.nan


def settled_metrics(t, e, t_step: float = 0.0, band: float = SETTLE_BAND, stable: bool = True,
                    verdict: str = "stable", floor: float = 0.0) -> SettledMetrics:
    """:class:`SettledMetrics` of a deviation record ``e`` sampled at ``t`` (uniform). The settling
    band is ``band`` × the peak, and never narrower than ``floor`` [rad] (what the encoder can
    resolve: below it a drive cannot tell a settled joint from a moving one)."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    keep = t >= t_step
    t, e = t[keep], e[keep]
    if t.size < 4:
        raise DataError("a settled-metrics record needs at least 4 samples after the onset")
    dt = float(t[1] - t[0])
    a = np.abs(e)
    k = int(np.argmax(a))
    peak, final = float(a[k]), float(e[-1])
    out = np.flatnonzero(np.abs(e - final) > max(band * peak, floor))
    t_set = float(t[out[-1]] - t_step) if out.size else 0.0
    span = float(t[-1] - t_step)
    settled = t_set <= 0.5 * span
    back = abs(final) <= max(band * peak, floor)  # within what the encoder resolves: back at zero
    iae_full = float(np.sum(a) * dt)
    half = t <= t_step + 0.5 * span
    iae_half = float(np.sum(a[half]) * dt)
    iae_tr = float(np.sum(np.abs(e - final)) * dt)
    fixed = t < t_step + IAE_WINDOW
    iae_fixed = float(np.sum(a[fixed]) * dt) if span >= IAE_WINDOW - dt else math.nan
    return SettledMetrics(iae_full if back else math.inf, iae_tr, peak, float(t[k] - t_step), final, t_set, bool(settled),
                          bool(back), (iae_full - iae_half) / iae_full if iae_full > 0 else 0.0, float(t[-1] + dt),
                          float(band), bool(stable), verdict, iae_fixed)


def settled_disturbance(setup: RobotSetup, designs: dict, torque: float = 0.5, t_step: float = 0.1,
                        windows=DIST_WINDOWS, band: float = SETTLE_BAND) -> dict:
    """Fig. 9 with window-independent metrics: :func:`step_disturbance` for every design in
    the first of ``windows`` [s]; each design that has not settled, or whose IAE still grows by
    :data:`IAE_STEADY` or more over the window's second half (a slow tail), is run again in the next.
    A run whose IAE still grows that much in the longest window gets IAE = inf (not given: it
    would depend on the window); its transient and peak are still given.
    Returns label → (run, :class:`SettledMetrics`)."""
    out, todo = {}, dict(designs)
    for i, w in enumerate(windows):
        n = int(round(w / setup.Ts))
        res = step_disturbance(setup, todo, torque=torque, t_step=t_step, n_samples=n)
        nxt = {}
        for label, (run, m) in res.items():
            sm = settled_metrics(run.t, run.q[:, 2] - setup.config[2], t_step, band, m.stable, m.verdict,
                                 floor=SETTLE_QUANTA * setup.params.quantum[2])
            out[label] = (run, sm)
            moving = sm.returns_to_zero and abs(sm.iae_half_change) >= IAE_STEADY  # a slow tail still adds IAE
            if (not sm.settled or moving) and m.stable and i + 1 < len(windows):
                nxt[label] = todo[label]
        todo = nxt
        if not todo:
            break
    for label, (run, sm) in out.items():  # not settled, or still moving, in the longest window: no IAE
        if (not sm.settled or abs(sm.iae_half_change) >= IAE_STEADY) and math.isfinite(sm.iae):
            out[label] = (run, replace(sm, iae=math.inf))
    return {k: out[k] for k in designs}
