"""The paper's experiments (§5.2–5.3) on the simulated robot: the job layer above the robot
package (:mod:`qsynth.robot`, which imports nothing else from qsynth) and the synthesizers.

- :func:`identify` — Q = 0, joints 2 and 3 moving together, 12 500 (ξ, β) pairs per joint;
  R estimated as frequency data with coherence and as a stable rational fit (§5.2).
- :func:`step_command` — Fig. 8: a step command on joint 3.
- :func:`step_disturbance` — Fig. 9: command 0, a step torque on joint 3.
- :func:`violation_case` — Fig. 10–13: the robot differs from its commissioned plant so much
  that Q_min·Q_filter breaks ‖RQ‖∞ < 1; the loop goes unstable; step 2c restores it.

The arm works about the hanging configuration q = (0, −π/2, 0) (link 2 down, link 3 in line):
gravity torques are zero there at rest and the equilibrium is stable, so the paper's soft PID
gains can hold it. The drives were commissioned at ``RobotParams.calibration_config`` (link 2
horizontal, link 3 down), so at the working configuration joint 2 is heavier than its nominal
plant, gravity adds a stiffness to both joints and the joints couple: that is the plant
deviation R the experiments identify. Every controller reads angles relative to the start
(an encoder zeroed at power-up), see :class:`OffsetController`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import casadi as ca
import numpy as np

from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import DataError, SimulationError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.lti import is_discrete
from qsynth.core.plant import JointPlant, PIDGains
from qsynth.core.presets import TAU, TS, paper_case1
from qsynth.factors.continuous import factorize
from qsynth.factors.coprime import CoprimeFactors
from qsynth.models.deviation_estimate import estimate_deviation, estimate_deviation_step
from qsynth.models.excitation import multisine_lines
from qsynth.models.rational_fit import RationalFit, fit_rational
from qsynth.robot.model import nominal_joint_plant
from qsynth.robot.params import RobotParams, paper_robot
from qsynth.robot.sampled_loop import N_SAMPLES, ClosedLoop, SimulationResult
from qsynth.synth import Design, DesignProblem, synthesize

__all__ = [
    "HANGING",
    "RobotSetup",
    "OffsetController",
    "IdentificationResult",
    "ResponseMetrics",
    "identify",
    "step_command",
    "step_disturbance",
    "response_metrics",
    "violation_case",
    "ViolationResult",
    "two_payload_case",
    "TwoPayloadResult",
    "SettledMetrics",
    "settled_metrics",
    "settled_disturbance",
    "DIST_WINDOWS",
    "oscillation",
    "violation_diagnosis",
    "step_etfe_diagnosis",
]

#: Working configuration of the experiments [rad]: link 2 hanging down, link 3 in line.
HANGING: tuple[float, float, float] = (0.0, -math.pi / 2, 0.0)
#: The joints the paper moves (§5.2).
JOINTS = (2, 3)


class OffsetController:
    """A controller that reads ``q − q0`` and ``r − q0``: its encoder is zeroed at the start.

    Implements the simulation's controller contract around any inner controller.
    """

    def __init__(self, inner, q0: float):
        self.inner = inner
        self.q0 = float(q0)
        self.nx = inner.nx
        self.Ts = inner.Ts

    def initial_state(self) -> np.ndarray:
        return self.inner.initial_state()

    def step(self, x, r, q):
        return self.inner.step(x, r - self.q0, q - self.q0)

    def casadi_function(self) -> ca.Function:
        f = self.inner.casadi_function()
        x = ca.SX.sym("x", self.nx)
        r = ca.SX.sym("r")
        q = ca.SX.sym("q")
        out = f(x, r - self.q0, q - self.q0)
        return ca.Function("ctrl_offset", [x, r, q], list(out), ["x", "r", "q"], ["x_next", "u", "xi", "beta"])


@dataclass(frozen=True, eq=False)
class RobotSetup:
    """Robot, working configuration and PID gains of joints 2 and 3 (the paper's case 1)."""

    params: RobotParams = field(default_factory=paper_robot)
    config: tuple[float, float, float] = HANGING
    gains: tuple[PIDGains, PIDGains] = field(default_factory=lambda: (paper_case1()[1],) * 2)
    tau: float = TAU
    Ts: float = TS

    def plant(self, joint: int) -> JointPlant:
        """The commissioned (nominal) plant of ``joint``: derived from the model (not typed in)
        at the calibration configuration with the calibration payload, i.e. the plant the
        drives were tuned on — whatever the robot carries now."""
        commissioned = replace(self.params, payload_mass=self.params.calibration_payload)
        return JointPlant(*nominal_joint_plant(commissioned, joint))

    def joint_gains(self, joint: int) -> PIDGains:
        return self.gains[JOINTS.index(joint)]

    @cached_property
    def _factors(self) -> dict:
        return {j: factorize(self.plant(j), self.joint_gains(j), tau=self.tau) for j in JOINTS}

    def factors(self, joint: int) -> CoprimeFactors:
        return self._factors[joint]

    @cached_property
    def _sampled_factors(self) -> dict:
        return {j: factorize(self.plant(j), self.joint_gains(j), tau=self.tau, Ts=self.Ts) for j in JOINTS}

    def sampled_factors(self, joint: int) -> CoprimeFactors:
        """Discrete factors of ``joint`` at ``Ts`` (z⁻¹ ZOH plant, Tustin PID; issue 9)."""
        return self._sampled_factors[joint]

    def controller(self, joint: int, Q=None, gains: PIDGains | None = None, *,
                   sampled: bool = False) -> OffsetController:
        """The discrete 2-DOF controller of ``joint`` (Q = None: the PID alone, ξ = r).

        A discrete Q (dt = Ts), or ``sampled=True``, runs on the sampled factors as designed
        (then β/ξ with Q = 0 is the discrete R of those factors); a continuous Q on the
        continuous factors, discretized as :meth:`TwoDOFController.from_factors` does.
        """
        if sampled or (Q is not None and is_discrete(Q)):
            f = (self.sampled_factors(joint) if gains is None
                 else factorize(self.plant(joint), gains, tau=self.tau, Ts=self.Ts))
            return OffsetController(TwoDOFController.from_factors(f, Q), self.config[joint - 1])
        f = self.factors(joint) if gains is None else factorize(self.plant(joint), gains, tau=self.tau)
        return OffsetController(TwoDOFController.from_factors(f, Q, Ts=self.Ts), self.config[joint - 1])

    def x0(self) -> np.ndarray:
        return np.r_[np.asarray(self.config, float), np.zeros(3)]

    def loop(self, controllers: dict, n_samples: int) -> ClosedLoop:
        return ClosedLoop(self.params, controllers, n_samples=n_samples)


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """R of joints 2 and 3 from one Q = 0 run."""

    excitation: str
    run: SimulationResult
    data: dict[int, FrequencyData]  # joint -> H1 estimate
    fits: dict[int, RationalFit]  # joint -> stable rational fit

    def xi(self, joint: int) -> np.ndarray:
        return self.run.xi[:, joint - 1]

    def beta(self, joint: int) -> np.ndarray:
        return self.run.beta[:, joint - 1]


#: Period of the identification multisine [samples]: 2500 × 400 µs = 1 s, so the 12 500-pair
#: record holds 5 periods; the first (transient) is discarded and the other 4 are averaged.
ID_PERIOD = 2500


def _interleaved_lines(period: int, Ts: float, band_hz, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Log-spaced harmonics of 1/(period Ts) in ``band_hz``, dealt alternately to joints 2, 3."""
    f0 = 1.0 / (period * Ts)
    h = np.unique(np.round(np.logspace(np.log10(band_hz[0] / f0), np.log10(band_hz[1] / f0), count)).astype(int))
    h = h[(h >= 1) & (h < period // 2)]
    return h[0::2], h[1::2]


def identify(
    setup: RobotSetup,
    excitation: str = "multisine",
    amplitude: float = 0.02,
    band_hz: tuple[float, float] = (1.0, 40.0),
    n_samples: int = N_SAMPLES,
    fit_order: int = 4,
    seed: int = 0,
    min_coherence: float = 0.9,
    lines: int = 200,
    realizations: int = 8,
    joints: tuple[int, ...] = JOINTS,
    sampled: bool = False,
) -> IdentificationResult:
    """Identification run (§5.2): Q = 0 on joints 2 and 3, both excited at once.

    With Q = 0 the internal signal ξ equals the command r (relative to the start), so the
    excitation is the command.

    * ``"multisine"`` (default): a periodic random-phase multisine of period 1 s on about
      ``lines`` log-spaced harmonics in ``band_hz``, dealt alternately to joints 2 and 3 so
      that neither joint's excitation lands on the other's lines (the coupling through M(q)
      then shows at the other joint's lines only, not as noise on its own). R = β/ξ by H1
      with one period per segment and a rectangular window (leakage-free for a periodic
      signal), averaged over the periods after the first of ``realizations`` runs of
      12 500 pairs with independent random phases; coherence from the same average.
    * ``"step"``: the paper's step of ``amplitude`` rad at t = 0 on both joints; R from the
      ETFE of the increments (resolution 1/(n Ts)).

    ``sampled=True`` runs the controllers of the sampled factors (:meth:`RobotSetup.sampled_factors`),
    so that β/ξ is the discrete R of those factors (issue 9), and fits it in z (dt = Ts).

    Each R is fitted with a stable rational model of ``fit_order`` on its coherent band.
    ``joints`` may be reduced to ``(3,)`` (joint 2 then locked), which makes joint 3's plant
    linear when gravity and Coulomb friction are switched off — the case with a known R.

    Defaults: peak 0.02 rad on 1–40 Hz, 8 realizations (8 × 12 500 pairs). Larger amplitudes or
    bands drive joint 2's derivative path into the 30 Nm torque limit; a single realization
    leaves the Coulomb friction's distortion as a jagged, fully "coherent" estimate (measured:
    rational fits 38 % off with one realization, 7 % with eight).
    """
    if excitation not in ("multisine", "step"):
        raise DataError(f"excitation = {excitation!r} must be 'multisine' or 'step'")
    joints = tuple(joints)
    if not joints or any(j not in JOINTS for j in joints):
        raise DataError(f"joints = {joints!r} must be a non-empty subset of {JOINTS}")
    controllers = {j: setup.controller(j, sampled=sampled) for j in joints}
    loop = setup.loop(controllers, n_samples)
    n_real = int(realizations) if excitation == "multisine" else 1
    if n_real < 1:
        raise DataError(f"realizations = {realizations!r} must be at least 1")
    runs, xis, betas = [], {j: [] for j in joints}, {j: [] for j in joints}
    skip = ID_PERIOD if (excitation == "multisine" and n_samples >= 3 * ID_PERIOD) else 0
    for m in range(n_real):
        r = {}
        if excitation == "multisine":
            sets = _interleaved_lines(ID_PERIOD, setup.Ts, band_hz, lines)
            reps = int(math.ceil(n_samples / ID_PERIOD))
            for k, j in enumerate(joints):
                one = multisine_lines(ID_PERIOD, sets[k], amplitude=amplitude, seed=seed + 2 * m + k)
                r[j] = setup.config[j - 1] + np.tile(one, reps)[:n_samples]
        else:
            for j in joints:
                r[j] = setup.config[j - 1] + np.full(n_samples, float(amplitude))
        run = loop.run(r=r, x0=setup.x0())
        if not run.stable:
            raise SimulationError(f"the identification run went unstable at {run.unstable_at:.3f} s: {run.message}")
        runs.append(run)
        usable = skip + (n_samples - skip) // ID_PERIOD * ID_PERIOD if excitation == "multisine" else n_samples
        for j in joints:
            xis[j].append(run.xi[skip:usable, j - 1])
            betas[j].append(run.beta[skip:usable, j - 1])
    data, fits = {}, {}
    for j in joints:
        xi, beta = np.concatenate(xis[j]), np.concatenate(betas[j])
        if excitation == "multisine":
            # Segments are whole periods of one realization each: the average over periods and
            # realizations turns the friction's deterministic distortion into noise (lower
            # coherence) instead of a jagged "best linear approximation".
            fd = estimate_deviation(xi, beta, setup.Ts, nperseg=ID_PERIOD, window="boxcar",
                                    noverlap=0, detrend=False, label=f"R joint {j} (H1, multisine)")
        else:
            fd = estimate_deviation_step(xi, beta, setup.Ts, label=f"R joint {j} (step ETFE)")
        data[j] = fd
        fits[j] = fit_rational(fd, fit_order, min_coherence=min_coherence if fd.coherence is not None else 0.0,
                               Ts=setup.Ts if sampled else None)
    run = runs[0]
    return IdentificationResult(excitation, run, data, fits)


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

    def ratio_to(self, other: "ResponseMetrics") -> dict:
        return {"iae": self.iae / other.iae, "peak": self.peak / other.peak}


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


def _controllers_for(setup: RobotSetup, Q3, gains3: PIDGains | None):
    return {2: setup.controller(2), 3: setup.controller(3, Q3, gains3)}


def step_command(setup: RobotSetup, designs: dict, amplitude: float = 0.5, t_step: float = 0.1,
                 n_samples: int = 5000) -> dict:
    """Fig. 8: step of ``amplitude`` rad on joint 3 at ``t_step``; joint 2 holds with its PID.

    ``designs`` maps a label to ``(Q, gains)`` for joint 3 (Q = None with the PID-baseline
    gains for the paper's PID-only curve). Returns label → (run, metrics).
    """
    out = {}
    for label, (Q, gains) in designs.items():
        k0 = int(round(t_step / setup.Ts))
        r3 = np.full(n_samples, setup.config[2])
        r3[k0:] += amplitude
        run = setup.loop(_controllers_for(setup, Q, gains), n_samples).run(r={2: setup.config[1], 3: r3}, x0=setup.x0())
        out[label] = (run, response_metrics(run, 3, t_step, setup.params.tau_max[2]))
    return out


def step_disturbance(setup: RobotSetup, designs: dict, torque: float = 0.5, t_step: float = 0.1,
                     n_samples: int = 5000) -> dict:
    """Fig. 9: command 0 (hold the start), a step torque of ``torque`` Nm on joint 3 at ``t_step``."""
    out = {}
    for label, (Q, gains) in designs.items():
        k0 = int(round(t_step / setup.Ts))
        d3 = np.zeros(n_samples)
        d3[k0:] = torque
        run = setup.loop(_controllers_for(setup, Q, gains), n_samples).run(
            r={2: setup.config[1], 3: setup.config[2]}, tau_d={3: d3}, x0=setup.x0())
        out[label] = (run, response_metrics(run, 3, t_step, setup.params.tau_max[2]))
    return out


@dataclass(frozen=True, eq=False)
class ViolationResult:
    """Fig. 10–13: the condition violated, the loop unstable; step 2c, the loop stable."""

    setup: RobotSetup
    identification: IdentificationResult
    before: Design  # violated
    after: Design  # step 2c
    runs: dict[str, tuple[SimulationResult, "ResponseMetrics"]]  # "before"/"after" -> (run, metrics)


def violation_case(
    tool_mass: float = 3.0,
    cutoff: float = 1000.0,
    torque: float = 0.2,
    n_samples: int = 12_500,
    seed: int = 0,
    realizations: int = 8,
) -> ViolationResult:
    """The stability condition violated by the robot's own physics.

    The drives (and so the nominal plant every design uses) were commissioned with a
    ``tool_mass`` kg tool at the tip; the tool has since been taken off, so joint 3 is
    ``M33(no tool)/M33(tool)`` as heavy as its nominal plant (0.23 for 3 kg). Add the
    sampled controller's delay, and a disturbance observer with a fast corner (``cutoff``
    rad/s; the paper's "100 Hz" read literally is 628 rad/s) breaks ‖RQ‖∞ < 1 with
    Q = Q_min·Q_filter. R is identified on the robot as it is (Q = 0); the designs use that
    frequency data. The step-disturbance run then goes unstable; the paper's step 2c lowers
    the gain of Q_min until the condition holds, and the run is stable again.
    """
    params = replace(paper_robot(), calibration_payload=float(tool_mass), payload_mass=0.0)
    setup = RobotSetup(params=params)
    ident = identify(setup, seed=seed, realizations=realizations)
    problem = DesignProblem(setup.factors(3), ident.data[3])
    before = synthesize(problem, "paper", cutoff=cutoff, gain=1.0)
    after = synthesize(problem, "paper", cutoff=cutoff)
    runs = step_disturbance(setup, {"before": (before.Q, None), "after": (after.Q, None)}, torque=torque,
                            n_samples=n_samples)
    return ViolationResult(setup, ident, before, after, runs)


@dataclass(frozen=True, eq=False)
class TwoPayloadResult:
    """The violation case redone: one Q for the robot with its tool and without it (issue 12)."""

    setups: dict  #: "with tool" / "without tool" -> RobotSetup (drives commissioned with the tool)
    identifications: dict  #: the same keys -> IdentificationResult (Q = 0, each as it is)
    single: Design  #: the paper's algorithm on the with-tool model only (the robot as commissioned)
    designs: dict  #: label -> Design on the model set {with tool, without tool}
    runs: dict  #: (label, setup key) -> (run, metrics) of the step disturbance


def two_payload_case(
    tool_mass: float = 3.0,
    cutoff: float = 1000.0,
    torque: float = 0.2,
    n_samples: int = 12_500,
    seed: int = 0,
    realizations: int = 8,
    methods=(("paper", {"cutoff": 1000.0}), ("convex", {"order": 16})),
) -> TwoPayloadResult:
    """One Q for payloads ``tool_mass`` and 0 kg together: the drives were commissioned with the
    tool (as in :func:`violation_case`); R is identified on the robot with the tool on and with
    it off, and every design keeps ‖R_k Q‖∞ ≤ bound for both (the paper's algorithm: step 2c
    against the worse). Each design, and the paper's design for the with-tool model alone, then
    runs the step disturbance on both robots."""
    base = replace(paper_robot(), calibration_payload=float(tool_mass))
    setups = {"with tool": RobotSetup(params=replace(base, payload_mass=float(tool_mass))),
              "without tool": RobotSetup(params=replace(base, payload_mass=0.0))}
    idents = {k: identify(s, seed=seed, realizations=realizations) for k, s in setups.items()}
    f3 = setups["without tool"].factors(3)  # the nominal plant is the commissioned one: same factors for both
    models = [idents["with tool"].data[3], idents["without tool"].data[3]]
    single = synthesize(DesignProblem(f3, models[0]), "paper", cutoff=cutoff)
    problem = DesignProblem(f3, models)
    designs = {}
    for method, kw in methods:
        kw = dict(kw)
        if method == "paper":
            kw.setdefault("cutoff", cutoff)
        label = f"{method} {kw.get('order', '')}".strip() + " (both payloads)"
        designs[label] = synthesize(problem, method, **kw)
    runs = {}
    for key, setup in setups.items():
        todo = {label: (d.Q, None) for label, d in designs.items() if d.accepted}
        todo["paper, with-tool model only"] = (single.Q, None)
        for label, rm in step_disturbance(setup, todo, torque=torque, n_samples=n_samples).items():
            runs[(label, key)] = rm
    return TwoPayloadResult(setups, idents, single, designs, runs)


# --------------------------------------------------------------------- settled disturbance
#: Windows [s] of the step-disturbance runs: every run starts with the first; a run that has
#: not settled in it (see :func:`settled_metrics`) is repeated with the next. The PID baseline
#: (Ki = 0.1) has a closed-loop mode of about 8 s and needs the 80 s window.
DIST_WINDOWS = (5.0, 80.0)
#: Settling band: a fraction of the peak deviation about the final value.
SETTLE_BAND = 0.02
#: A settled run whose IAE grows by this fraction or more over the second half of its window is
#: run again in the next window (its IAE would depend on the window).
IAE_STEADY = 0.01


@dataclass(frozen=True)
class SettledMetrics:
    """Step-disturbance metrics that do not depend on the window once ``settled``.

    Deviation e(t) after the onset ``t_step``: ``peak`` max |e| [rad] at ``t_peak`` [s];
    ``final`` e at the end of the record [rad]; ``settling_time`` [s after the onset]: the
    last time |e − final| exceeds ``band``·peak; ``settled``: that time lies in the first half
    of the record after the onset (the second half stays within the band). ``iae``
    ∫|e| dt [rad·s] over the record when e returns to zero (|final| ≤ band·peak), else
    inf (a steady offset makes the IAE grow with the window; ``final`` is then the number
    to read). ``iae_transient`` ∫|e − final| dt [rad·s]: window-independent either way. ``iae_half_change``: relative change of the IAE between half the window and
    the whole window (the size of what a longer window could still add). ``window`` [s].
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


def settled_metrics(t, e, t_step: float = 0.0, band: float = SETTLE_BAND, stable: bool = True,
                    verdict: str = "stable") -> SettledMetrics:
    """:class:`SettledMetrics` of a deviation record ``e`` sampled at ``t`` (uniform)."""
    t, e = np.asarray(t, float), np.asarray(e, float)
    keep = t >= t_step
    t, e = t[keep], e[keep]
    if t.size < 4:
        raise DataError("a settled-metrics record needs at least 4 samples after the onset")
    dt = float(t[1] - t[0])
    a = np.abs(e)
    k = int(np.argmax(a))
    peak, final = float(a[k]), float(e[-1])
    out = np.flatnonzero(np.abs(e - final) > band * peak)
    t_set = float(t[out[-1]] - t_step) if out.size else 0.0
    span = float(t[-1] - t_step)
    settled = t_set <= 0.5 * span
    back = abs(final) <= band * peak
    iae_full = float(np.sum(a) * dt)
    half = t <= t_step + 0.5 * span
    iae_half = float(np.sum(a[half]) * dt)
    iae_tr = float(np.sum(np.abs(e - final)) * dt)
    return SettledMetrics(iae_full if back else math.inf, iae_tr, peak, float(t[k] - t_step), final, t_set, bool(settled),
                          bool(back), (iae_full - iae_half) / iae_full if iae_full > 0 else 0.0, float(t[-1] + dt),
                          float(band), bool(stable), verdict)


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
            sm = settled_metrics(run.t, run.q[:, 2] - setup.config[2], t_step, band, m.stable, m.verdict)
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


# ------------------------------------------------------------------------ measured numbers
def oscillation(t, y, t_from: float = 0.0) -> dict:
    """Frequency [Hz and rad/s] and amplitude of a (limit-cycle) oscillation in ``y`` after
    ``t_from``: the peak of the Hann-windowed spectrum of y minus its linear trend, refined by a parabola
    through the three bins about it; amplitude half the peak-to-peak and √2 × RMS."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    keep = t >= t_from
    y = y[keep] - np.polyval(np.polyfit(t[keep] - t_from, y[keep], 1), t[keep] - t_from)
    dt = float(t[1] - t[0])
    F = np.abs(np.fft.rfft(y * np.hanning(y.size)))
    k = int(np.argmax(F[1:-1])) + 1
    a, b, c = np.log(F[k - 1:k + 2] + 1e-300)
    shift = 0.5 * (a - c) / (a - 2 * b + c) if (a - 2 * b + c) != 0 else 0.0
    f = (k + shift) / (y.size * dt)
    return {"freq_hz": float(f), "freq_rad_s": float(2 * np.pi * f), "half_ptp": float(0.5 * np.ptp(y)),
            "rms_amplitude": float(np.sqrt(2) * np.std(y)), "samples_per_period": float(1 / (f * dt))}


def _dist_run(setup: RobotSetup, params: RobotParams, Q, torque: float, n: int, t_step: float = 0.1,
              quantize: bool = True) -> SimulationResult:
    loop = ClosedLoop(params, _controllers_for(setup, Q, None), n_samples=n, quantize=quantize)
    d3 = np.zeros(n)
    d3[int(round(t_step / setup.Ts)):] = torque
    return loop.run(r={2: setup.config[1], 3: setup.config[2]}, tau_d={3: d3}, x0=setup.x0())


def violation_diagnosis(v: ViolationResult, torque: float = 0.2, t_step: float = 0.1) -> dict:
    """The numbers behind Fig. 11 and 13, measured on the robot.

    Fig. 11: frequency and amplitude of the limit cycle (deviation and torque) over the second
    half of the run. Fig. 13: the deviation's settled value, its 2 % settling time and the time
    constant of its approach (log-linear fit of |e − final| between 20 % and 2 % of the
    peak), beside the PID's own offset (Q = 0) and 1 − g of step 2c; the torque chatter (RMS
    and peak-to-peak of τ − mean over the second half) as run, with the encoder quantization
    off and with Coulomb friction off, to show which causes it.
    """
    s = v.setup
    run_b, _ = v.runs["before"]
    run_a, m_a = v.runs["after"]
    n = run_a.t.size
    half = run_b.t[-1] / 2
    lc_e = oscillation(run_b.t, run_b.q[:, 2] - s.config[2], half)
    lc_tau = oscillation(run_b.t, run_b.torque[:, 2], half)
    e = run_a.q[:, 2] - s.config[2]
    sm = settled_metrics(run_a.t, e, t_step)
    r = np.abs(e - sm.final)
    after = run_a.t >= run_a.t[np.argmax((run_a.t > t_step) & (r < 0.2 * sm.peak))]
    sel = after & (r < 0.2 * sm.peak) & (r > 0.02 * sm.peak)
    tau_slow = float(-1.0 / np.polyfit(run_a.t[sel], np.log(r[sel]), 1)[0]) if sel.sum() > 10 else math.nan

    def chatter(run):
        k = run.t >= run.t[-1] / 2
        x = run.torque[k, 2] - np.mean(run.torque[k, 2])
        return {"rms": float(np.std(x)), "ptp": float(np.ptp(x))}

    nofric = replace(s.params, joints=tuple(replace(j, coulomb=0.0) for j in s.params.joints))
    q0 = _dist_run(s, s.params, None, torque, n, t_step)
    return {
        "limit_cycle": {"deviation": lc_e, "torque": lc_tau, "window_s": [float(half), float(run_b.t[-1])]},
        "after": {"final_rad": sm.final, "peak_rad": sm.peak, "settling_time_s": sm.settling_time,
                  "settled": sm.settled, "slow_time_constant_s": tau_slow, "window_s": sm.window,
                  "pid_only_offset_rad": float(q0.q[-1, 2] - s.config[2]),
                  "one_minus_gain": 1.0 - float(v.after.steps.gain),
                  "chatter_nm": chatter(run_a),
                  "chatter_torque": oscillation(run_a.t, run_a.torque[:, 2], run_a.t[-1] - 1.0),
                  "chatter_deviation": oscillation(run_a.t, e, run_a.t[-1] - 1.0),
                  "chatter_no_quantization_nm": chatter(_dist_run(s, s.params, v.after.Q, torque, n, t_step, quantize=False)),
                  "chatter_no_coulomb_nm": chatter(_dist_run(s, nofric, v.after.Q, torque, n, t_step)),
                  "encoder_quantum_rad": float(s.params.quantum[2]), "coulomb_nm": float(s.params.coulomb[2]),
                  "verdict": m_a.verdict},
    }


def step_etfe_diagnosis(setup: RobotSetup, reference: dict, amplitude: float = 0.5, f_max: float = 300.0,
                        controller_options: dict | None = None) -> dict:
    """Why the step ETFE differs from the H1 (multisine) estimate: the median gap [dB] of
    |R̂_step| / |R̂_H1| on the H1 band up to ``f_max`` rad/s, for the paper's step as run, with
    the torque saturation off, with the other joint locked, and for both changes; and the
    number of samples at the torque limit. ``reference``: joint → FrequencyData (H1);
    ``controller_options``: passed to :meth:`RobotSetup.controller` (the identification's)."""
    out = {j: {} for j in reference}
    variants = {"as run": (JOINTS, True), "no saturation": (JOINTS, False)}
    for j in reference:
        variants[f"joint {j} alone"] = ((j,), True)
        variants[f"joint {j} alone, no saturation"] = ((j,), False)
    for name, (joints, sat) in variants.items():
        ctr = {j: setup.controller(j, **(controller_options or {})) for j in joints}
        run = ClosedLoop(setup.params, ctr, n_samples=N_SAMPLES, saturate=sat).run(
            r={j: setup.config[j - 1] + np.full(N_SAMPLES, float(amplitude)) for j in joints}, x0=setup.x0())
        for j in joints:
            if j not in reference or ("alone" in name and f"joint {j}" not in name):
                continue
            fd = estimate_deviation_step(run.xi[:, j - 1], run.beta[:, j - 1], setup.Ts)
            ref = reference[j]
            band = (fd.omega >= ref.omega[0]) & (fd.omega <= min(ref.omega[-1], f_max))
            gap = 20 * np.log10(np.abs(fd.values[band]) / np.interp(fd.omega[band], ref.omega, np.abs(ref.values)))
            key = name.replace(f"joint {j} alone", "alone")
            out[j][key] = float(np.median(gap))
            if name == "as run":
                n_sat = int(np.sum(np.abs(run.torque[:, j - 1]) >= 0.999 * setup.params.tau_max[j - 1]))
                out[j]["saturated_samples"] = n_sat
                out[j]["saturated_ms"] = 1e3 * n_sat * setup.Ts
                out[j]["band_rad_s"] = [float(fd.omega[band][0]), float(fd.omega[band][-1])]
    return out
