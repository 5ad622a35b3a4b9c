"""Monte-Carlo campaign: one Q of joint 3 against many robots drawn over pose, payload, friction, delay.

For each sample s of the robot's uncertain numbers (:class:`CampaignRanges`):

- the sample's plant is joint 3 of the robot linearized at rest at the sample's pose with its
  payload and friction (:func:`qsynth.robot.batch.linearized_joint`:
  ``Kt / (J s² + B s + K)``, ``K`` the gravity stiffness), behind the sample's plant delay;
- its R is :func:`qsynth.models.plant_deviation` of that plant against the sampled factors of the
  commissioned joint (400 µs, z⁻¹ ZOH, exact fractional delay: the route of
  ``identify(..., sampled=True)`` and of the tests' ``exact_sampled_r``), and the certificate
  is the exact ‖R_s Q‖∞ on the unit circle (SLICOT); a plant that the PID itself does not
  stabilize has no R (``rs_norm`` = inf, ``note`` says why);
- two nonlinear runs on the robot (:class:`qsynth.robot.batch.BatchLoop`, the same CasADi
  closed loop as :class:`~qsynth.robot.sampled_loop.ClosedLoop` with the sample's numbers as
  inputs; joints 2 and 3 controlled, joint 3 by the 2-DOF controller of the design, joint 2 by
  its PID): a step disturbance torque on joint 3, and a step command on joint 3. Metrics: IAE
  and peak of the deviation (disturbance), IAE and overshoot of the tracking error (command),
  over the window after the step; ``stable`` is False when a run diverged (non-finite, a joint
  more than 2π from its start or beyond twice its rated speed) or ended in a saturated limit
  cycle (:data:`qsynth.jobs.experiments.LIMIT_CYCLE_FRACTION`).

The samples are drawn up front from ``numpy.random.default_rng(seed)``, so every engine
evaluates the same list; each task evaluates a fixed-size chunk of samples, and the rows are
ordered by sample index, so the CSV does not depend on the engine or on the order in which
tasks finish. With ``redesign=True`` the worst sample's R joins the design's model set and Q
is designed again (``DesignProblem(factors, R=[R1, R2, ...])``: every synthesizer keeps
‖R_k Q‖∞ ≤ bound for every k), at most ``max_rounds`` times.

A run can keep its rows as they finish (``record``, :class:`CampaignRecord`; the command
line always does): each finished task's rows are appended to the round's row file, and a
resumed run evaluates only the samples that file lacks; the files and their contract are
described in :mod:`qsynth.jobs.campaign_files`.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Callable

import control as ct
import numpy as np

from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import CampaignError, DesignError, QsynthError, SolverFailure
from qsynth.core.lti import hinf_norm
from qsynth.jobs import campaign_files as files
from qsynth.jobs.engines import ProcessEngine, WorkerLoss, thread_env
from qsynth.jobs.experiments import (
    HANGING,
    LIMIT_CYCLE_FRACTION,
    LIMIT_CYCLE_WINDOW,
    RobotSetup,
)
from qsynth.models.plant_deviation import PerturbedPlant, deviation
from qsynth.robot.batch import BatchLoop, linearized_joint
from qsynth.robot.params import paper_robot
from qsynth.synth import Design, DesignProblem, synthesize

__all__ = ['JOINT', 'CampaignError', 'CampaignRanges', 'CampaignSettings', 'Sample', 'corner_samples', 'draw_samples', 'sample_plant', 'sample_deviation', 'Row', 'COLUMNS', 'evaluate_chunk', 'CampaignRound', 'CampaignResult', 'run_campaign', 'write_csv', 'read_csv', 'result_dict', 'run_parameters', 'CampaignRecord']


#: The joint whose Q the campaign tests (the paper's joint 3).
JOINT = 3



def _check_range(name: str, lo_hi, lo_min: float | None = None, hi_max: float | None = None,
                 hi_open: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in lo_hi)
    except (TypeError, ValueError):
        raise CampaignError(f"{name} = {lo_hi!r} must be a pair (low, high) of numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise CampaignError(f"{name} = {lo_hi!r} must be finite with low ≤ high")
    if lo_min is not None and lo < lo_min:
        raise CampaignError(f"{name} = {lo_hi!r} must not go below {lo_min:g}")
    if hi_max is not None and (hi >= hi_max if hi_open else hi > hi_max):
        raise CampaignError(f"{name} = {lo_hi!r} must stay {'below' if hi_open else 'at most'} {hi_max:g}")
    return lo, hi


@dataclass(frozen=True)
class CampaignRanges:
    """Ranges of the uniform draws (defaults printed by ``qsynth campaign``).

    q2 : rad, joint 2 (link 2) about hanging straight down (−π/2), ± 0.3 rad.
    q3 : rad, joint 3 relative to link 2, ± 1.2 rad: with q2 this keeps link 3 below the
        horizontal (|q2 + q3 + π/2| ≤ 1.5 rad < π/2), where gravity is a restoring stiffness.
    payload : kg at the tool (tip of link 3), 0–3 kg: the paper's violation case is a 3 kg tool.
    friction : scale of the viscous and Coulomb friction of every joint, 0.5–1.5 (bearing and
        drive losses drift with temperature and wear; neither is published).
    delay : s, plant delay on top of the sample of computation delay, 0–360 µs (< Ts = 400 µs:
        an amplifier's current loop and the encoder's read-out).
    """

    q2: tuple[float, float] = (-math.pi / 2 - 0.3, -math.pi / 2 + 0.3)
    q3: tuple[float, float] = (-1.2, 1.2)
    payload: tuple[float, float] = (0.0, 3.0)
    friction: tuple[float, float] = (0.5, 1.5)
    delay: tuple[float, float] = (0.0, 360e-6)

    def __post_init__(self):
        for name in ("q2", "q3"):
            object.__setattr__(self, name, _check_range(name, getattr(self, name)))
        object.__setattr__(self, "payload", _check_range("payload", self.payload, lo_min=0.0))
        object.__setattr__(self, "friction", _check_range("friction", self.friction, lo_min=0.0))
        object.__setattr__(self, "delay", _check_range("delay", self.delay, lo_min=0.0, hi_max=400e-6, hi_open=True))

    def describe(self) -> str:
        return (f"q2 {self.q2[0]:.4f}…{self.q2[1]:.4f} rad, q3 {self.q3[0]:.4f}…{self.q3[1]:.4f} rad, "
                f"payload {self.payload[0]:g}…{self.payload[1]:g} kg, friction ×{self.friction[0]:g}…{self.friction[1]:g}, "
                f"plant delay {self.delay[0] * 1e6:g}…{self.delay[1] * 1e6:g} µs (+ 1 sample of computation)")


@dataclass(frozen=True)
class CampaignSettings:
    """The two runs of every sample and how they are batched.

    Step disturbance of ``torque`` Nm on joint 3 and step command of ``amplitude`` rad on
    joint 3 (the paper's Fig. 9 and Fig. 8 sizes), both at ``t_step`` s, each simulated for
    ``t_step + window`` s; the metrics cover the ``window`` after the step. 1.5 s holds the
    designs' transients (the paper's Q settles within 2 % in about 1.5 s on the nominal robot,
    README), and the limit-cycle test looks at its last 0.5 s. ``chunk`` samples make one
    task (each sample's two runs are one call of the compiled graph, ``Function.map`` over 2).

    ``commissioned_payload`` [kg]: the tool the drives were commissioned with (their Kt, and so
    the per-unit plant every design uses, :attr:`RobotParams.calibration_payload`). 1.5 kg, the
    middle of the payload range: a sampled robot is up to 1.5 kg lighter or heavier than its
    nominal plant. (Heavier is the benign side for the observer; a lighter robot than the
    commissioned one is the paper's violation case, Fig. 10–13.)
    """

    torque: float = 0.5
    amplitude: float = 0.5
    t_step: float = 0.1
    window: float = 1.5
    chunk: int = 8
    commissioned_payload: float = 1.5

    def __post_init__(self):
        for name in ("torque", "amplitude", "t_step", "window"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 or (name == "t_step" and v >= 0))):
                raise CampaignError(f"{name} = {v!r} must be a positive finite number")
        if self.window < LIMIT_CYCLE_WINDOW:
            raise CampaignError(f"window = {self.window!r} s must be at least the limit-cycle window "
                                f"{LIMIT_CYCLE_WINDOW:g} s")
        if isinstance(self.chunk, bool) or int(self.chunk) != self.chunk or self.chunk < 1:
            raise CampaignError(f"chunk = {self.chunk!r} must be a positive integer")
        cp = self.commissioned_payload
        if not (isinstance(cp, (int, float)) and math.isfinite(cp) and cp >= 0):
            raise CampaignError(f"commissioned_payload = {cp!r} kg must be a non-negative finite mass")

    def setup(self) -> RobotSetup:
        """The robot (drives commissioned with :attr:`commissioned_payload`) at the hanging pose."""
        return RobotSetup(params=replace(paper_robot(), calibration_payload=float(self.commissioned_payload)))

    def nominal(self) -> "Sample":
        """The robot the first design is for: hanging pose, the commissioned payload, friction ×1,
        no plant delay (index −1)."""
        return Sample(-1, HANGING[1], HANGING[2], float(self.commissioned_payload), 1.0, 0.0)

    def n_samples(self, Ts: float) -> int:
        return int(round((self.t_step + self.window) / Ts))


@dataclass(frozen=True)
class Sample:
    """One robot: its pose, payload, friction scale and plant delay (``index`` in the draw)."""

    index: int
    q2: float
    q3: float
    payload: float
    friction: float
    delay: float

    @property
    def config(self) -> tuple[float, float, float]:
        return (0.0, self.q2, self.q3)


def corner_samples(ranges: CampaignRanges = CampaignRanges()) -> tuple[Sample, ...]:
    """The corners of the payload and q3 ranges at the largest plant delay (q2 at its middle,
    friction ×1), indices −2 … −5: the model set of a multi-model design (``models="corners"``)."""
    q2 = 0.5 * (ranges.q2[0] + ranges.q2[1])
    out = []
    for i, (m, q3) in enumerate((m, q3) for m in ranges.payload for q3 in ranges.q3):
        out.append(Sample(-2 - i, q2, q3, float(m), 1.0, float(ranges.delay[1])))
    return tuple(out)


def draw_samples(n: int, seed: int = 0, ranges: CampaignRanges = CampaignRanges()) -> tuple[Sample, ...]:
    """``n`` samples, uniform in ``ranges``: one ``(n, 5)`` draw of ``default_rng(seed)``,
    columns q2, q3, payload, friction, delay."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise CampaignError(f"n = {n!r} must be a positive integer number of samples")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise CampaignError(f"seed = {seed!r} must be a non-negative integer")
    u = np.random.default_rng(int(seed)).uniform(size=(int(n), 5))
    lo = np.array([r[0] for r in (ranges.q2, ranges.q3, ranges.payload, ranges.friction, ranges.delay)])
    hi = np.array([r[1] for r in (ranges.q2, ranges.q3, ranges.payload, ranges.friction, ranges.delay)])
    v = lo + u * (hi - lo)
    return tuple(Sample(i, *map(float, v[i])) for i in range(int(n)))


def sample_plant(setup: RobotSetup, sample: Sample) -> PerturbedPlant:
    """Joint 3 of the sample's robot linearized at its pose, behind its plant delay."""
    kt, J, B, K = linearized_joint(setup.params, JOINT, sample.config, sample.payload, sample.friction)
    return PerturbedPlant(ct.tf([kt], [J, B, K]), sample.delay, f"sample {sample.index}")


def sample_deviation(setup: RobotSetup, sample: Sample) -> ct.StateSpace:
    """The sample's R in z against the commissioned joint's sampled factors (exact delay)."""
    return deviation(setup.sampled_factors(JOINT), sample_plant(setup, sample))


# ----------------------------------------------------------------------------- one task
@dataclass(frozen=True)
class Row:
    """One CSV row: the sample, its certificate and its two runs (see the module docstring).

    ``rs_norm``: exact ‖R Q‖∞ (inf when R does not exist), ``rs_peak_rad_s`` where it peaks;
    ``j_ratio``: the sample's joint-3 inertia over the commissioned one; ``dist_iae`` [rad·s]
    and ``dist_peak`` [rad] of the deviation after the disturbance step; ``cmd_iae`` [rad·s]
    of the tracking error and ``cmd_overshoot`` (fraction of the step) after the command step;
    metrics of an unstable run are inf.
    """

    index: int
    q2: float
    q3: float
    payload: float
    friction: float
    delay: float
    j_ratio: float
    gravity_stiffness: float
    rs_norm: float
    rs_peak_rad_s: float
    stable: bool
    dist_stable: bool
    cmd_stable: bool
    dist_iae: float
    dist_peak: float
    cmd_iae: float
    cmd_overshoot: float
    note: str


#: The CSV's columns: :class:`Row`'s fields, in order.
COLUMNS = tuple(f.name for f in fields(Row))


_PARSE = {"int": int, "float": float, "bool": lambda c: {"1": True, "0": False}[c], "str": str}


def _cell(v) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)  # round-trips exactly: rows of two engines compare as text
    return str(v)


def _cells(row: Row) -> list[str]:
    return [_cell(getattr(row, n)) for n in COLUMNS]


def _row_from_cells(cells) -> Row:
    """A :class:`Row` from its CSV cells (the inverse of :func:`_cells`: floats are exact reprs)."""
    return Row(*(_PARSE[f.type](c) for f, c in zip(fields(Row), cells)))


@dataclass(frozen=True)
class _Context:
    """What a worker needs, picklable: Q's matrices and the settings (the robot is rebuilt)."""

    Q: tuple  # (A, B, C, D, dt) as nested lists
    settings: CampaignSettings

    def q(self) -> ct.StateSpace:
        A, B, C, D, dt = self.Q
        return ct.ss(np.array(A, float).reshape(len(A), -1), np.array(B, float).reshape(len(A), -1),
                     np.array(C, float).reshape(-1, len(A)), np.array(D, float), dt)

    @property
    def key(self):
        return (repr(self.Q), self.settings)


_WORKER: dict = {}  # per process: context key -> (setup, BatchLoop, Q)


def _worker_state(ctx: _Context):
    if ctx.key not in _WORKER:
        _WORKER.clear()  # a new design (redesign round): the old graph is no longer needed
        setup = ctx.settings.setup()
        Q = ctx.q()
        inner = {2: TwoDOFController.from_factors(setup.sampled_factors(2), None),
                 JOINT: TwoDOFController.from_factors(setup.sampled_factors(JOINT), Q)}
        n = ctx.settings.n_samples(setup.Ts)
        # One call of the graph is one sample's two runs (Function.map over 2). Measured on this
        # 2-core machine, one BLAS thread (benchmarks/campaign.py): 32 runs of 4000 samples took
        # 17.3 ms a run one by one, 17.8 with map(4), 19.2 with map(16), 19.0 with map(32), and a
        # larger map costs a longer compile (1.8 s at 1, 2.2 s at 32): batching more runs in one
        # map is not faster here, the compiled mapaccum already runs at native speed.
        loop = BatchLoop(setup.params, inner, n, batch=2)
        _WORKER[ctx.key] = (setup, loop, Q)
    return _WORKER[ctx.key]


def _inputs(setup: RobotSetup, samples, settings: CampaignSettings, n: int):
    """Parameters, references and torques of the runs of ``samples``: disturbance, command, …"""
    k0 = int(round(settings.t_step / setup.Ts))
    P, R, TD = [], [], []
    for s in samples:
        p = [s.payload, s.friction, s.delay, s.q2, s.q3]
        hold = np.tile([s.q2, s.q3], (n, 1))
        td = np.zeros((n, 3))
        td[k0:, JOINT - 1] = settings.torque
        step = hold.copy()
        step[k0:, 1] += settings.amplitude
        P += [p, p]
        R += [hold, step]
        TD += [td, np.zeros((n, 3))]
    return np.array(P), np.array(R), np.array(TD), k0


def _limit_cycle(torque: np.ndarray, Ts: float, tau_max: float) -> bool:
    tail = torque[-int(round(LIMIT_CYCLE_WINDOW / Ts)):]
    return float(np.mean(np.abs(tail) >= 0.999 * tau_max)) > LIMIT_CYCLE_FRACTION


def _rs(setup: RobotSetup, sample: Sample, Q) -> tuple[float, float, str]:
    try:
        R = sample_deviation(setup, sample)
    except QsynthError as exc:  # the PID itself does not stabilize this plant: no R
        return math.inf, math.nan, str(exc).splitlines()[0]
    h = hinf_norm(R * Q)
    return float(h.value), float(h.peak_frequency), ""


def evaluate_chunk(task) -> tuple[list[Row], dict]:
    """One task: ``(context, samples)`` → the samples' rows and this worker's thread variables."""
    ctx, samples = task
    setup, loop, Q = _worker_state(ctx)
    s = ctx.settings
    tau_max = setup.params.tau_max[JOINT - 1]
    j_nom = setup.plant(JOINT).J
    rows = []
    for smp in samples:
        P, R, TD, k0 = _inputs(setup, [smp], s, loop.n_samples)
        runs = loop.run(P, R, TD)  # [0]: disturbance, [1]: command
        rs, w_peak, note = _rs(setup, smp, Q)
        kt, J, B, K = linearized_joint(setup.params, JOINT, smp.config, smp.payload, smp.friction)
        ok = []
        for b in (0, 1):
            ok.append(bool(runs.stable[b]) and not _limit_cycle(runs.torque[b, :, 1], setup.Ts, tau_max))
        d_ok, c_ok = ok
        e_d = runs.q[0, k0:, 1] - smp.q3
        e_c = runs.q[1, k0:, 1] - (smp.q3 + s.amplitude)
        d_iae, d_peak = (float(np.sum(np.abs(e_d)) * setup.Ts), float(np.max(np.abs(e_d)))) if d_ok else (math.inf,) * 2
        c_iae = float(np.sum(np.abs(e_c)) * setup.Ts) if c_ok else math.inf
        c_over = float(max(0.0, np.max(e_c)) / s.amplitude) if c_ok else math.inf
        rows.append(Row(smp.index, smp.q2, smp.q3, smp.payload, smp.friction, smp.delay, J / j_nom, K, rs, w_peak,
                        d_ok and c_ok, d_ok, c_ok, d_iae, d_peak, c_iae, c_over, note))
    return rows, thread_env()


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class CampaignRound:
    """One design and its evaluation on every sample.

    ``models``: the samples whose R the design used ("nominal": :meth:`CampaignSettings.nominal`);
    ``design``: the synthesizer's
    result; ``rows``: one :class:`Row` per sample, by index.
    """

    round: int
    models: tuple[str, ...]
    design: Design
    rows: tuple[Row, ...]
    elapsed: float

    @property
    def violation_share(self) -> float:
        """Share of samples whose ‖R Q‖∞ is not below 1 (or whose R does not exist)."""
        return float(np.mean([not r.rs_norm < 1 for r in self.rows]))

    @property
    def unstable_share(self) -> float:
        return float(np.mean([not r.stable for r in self.rows]))

    @property
    def worst(self) -> Row:
        """The sample with the largest finite ‖R Q‖∞ (ties: the lowest index)."""
        finite = [r for r in self.rows if math.isfinite(r.rs_norm)] or list(self.rows)
        return max(finite, key=lambda r: (r.rs_norm, -r.index))

    def median(self, metric: str) -> float:
        """Median of a :class:`Row` metric over the samples (inf for an unstable run counts)."""
        return float(np.median([getattr(r, metric) for r in self.rows]))

    def summary(self) -> str:
        w = self.worst
        return (f"round {self.round}: models {', '.join(self.models)}; Q order {self.design.order} "
                f"({self.design.status}, ‖R_k Q‖∞ ≤ {self.design.rs_norm:.4f} on the models); "
                f"‖RQ‖∞ ≥ 1 on {self.violation_share:.1%} of {len(self.rows)} samples, unstable on the robot "
                f"{self.unstable_share:.1%}; median disturbance IAE {self.median('dist_iae'):.4g} rad·s, "
                f"command IAE {self.median('cmd_iae'):.4g} rad·s; worst sample {w.index} ‖RQ‖∞ {w.rs_norm:.4f} "
                f"(payload {w.payload:.2f} kg, q3 {w.q3:.3f} rad, friction ×{w.friction:.2f}, delay {w.delay * 1e6:.0f} µs)")


@dataclass(frozen=True)
class CampaignResult:
    """A whole campaign: the samples, every round (the last is the final design), the engine.

    ``worker_losses``: ``(round, loss, sample indices)`` for each time the process pool lost a
    worker and ran the unfinished tasks (those samples) again (:class:`qsynth.jobs.engines.WorkerLoss`);
    ``recorded_rows``: rows a resumed run read from its files instead of evaluating them.
    """

    samples: tuple[Sample, ...]
    ranges: CampaignRanges
    settings: CampaignSettings
    seed: int
    method: str
    rounds: tuple[CampaignRound, ...]
    engine: str
    workers: int
    worker_thread_env: tuple[tuple[str, str | None], ...]
    elapsed: float
    worker_losses: tuple[tuple[int, WorkerLoss, tuple[int, ...]], ...] = ()
    recorded_rows: int = 0

    @property
    def final(self) -> CampaignRound:
        return self.rounds[-1]


# ----------------------------------------------------------------------------- driver
def _design(setup: RobotSetup, models: list, method: str, options: dict) -> Design:
    factors = setup.sampled_factors(JOINT)
    try:
        problem = DesignProblem(factors, models[0] if len(models) == 1 else list(models))
    except (TypeError, DesignError) as exc:
        if len(models) > 1:
            raise CampaignError(f"a design against {len(models)} models needs multi-model DesignProblem(factors, "
                                f"R=[...]) in qsynth.synth ({exc})") from exc
        raise
    return synthesize(problem, method, **options)


def _q_matrices(Q) -> tuple:
    Q = ct.ss(Q)
    return tuple(np.asarray(getattr(Q, k), float).tolist() for k in "ABCD") + (float(Q.dt),)


def _evaluate(engine, ctx: _Context, samples, progress: Callable[[str], None] | None, label: str,
              known: dict | None = None, on_rows: Callable | None = None, on_loss: Callable | None = None):
    """Every sample's row: ``known`` ones (index → :class:`Row`) as they are, the others
    evaluated in tasks of ``chunk`` samples; ``on_rows(rows)`` gets each finished task's rows,
    ``on_loss(loss, sample_indices)`` each :class:`~qsynth.jobs.engines.WorkerLoss`."""
    chunk = ctx.settings.chunk
    known = dict(known or {})
    todo = [s for s in samples if s.index not in known]
    tasks = [(ctx, tuple(todo[i:i + chunk])) for i in range(0, len(todo), chunk)]
    rows: list[Row | None] = [None] * len(samples)
    for i, r in known.items():
        rows[i] = r
    envs = {}
    state = {"done": 0, "last": -1.0}
    t0 = time.perf_counter()
    if known and progress:
        progress(f"{label}: {len(known)}/{len(samples)} samples recorded by the stopped run, {len(todo)} to evaluate")

    def on_result(i, result):
        task_rows, env = result
        for r in task_rows:
            rows[r.index] = r
        if on_rows is not None:
            on_rows(task_rows)
        envs[tuple(sorted(env.items(), key=lambda kv: kv[0]))] = True
        state["done"] += len(task_rows)
        now = time.perf_counter() - t0
        if progress and (now - state["last"] >= 2.0 or state["done"] == len(todo)):
            state["last"] = now
            progress(f"{label}: {state['done'] + len(known)}/{len(samples)} samples, {state['done'] / now:.1f} "
                     f"samples/s, {now:.1f} s")

    def lost(loss: WorkerLoss):
        if on_loss is not None:
            on_loss(loss, tuple(s.index for t in loss.tasks for s in tasks[t][1]))

    engine.run_tasks(evaluate_chunk, tasks, on_result, lost)
    return tuple(rows), time.perf_counter() - t0, envs


def run_campaign(n: int, seed: int = 0, *, ranges: CampaignRanges = CampaignRanges(),
                 settings: CampaignSettings = CampaignSettings(), method: str = "paper",
                 options: dict | None = None, redesign: bool = False, max_rounds: int = 3,
                 engine=None, progress: Callable[[str], None] | None = None, models: str = "nominal",
                 record: "CampaignRecord | None" = None, notify: Callable[[str], None] | None = None) -> CampaignResult:
    """Draw ``n`` samples, design Q of joint 3, evaluate it on every sample (module docstring).

    Parameters
    ----------
    n, seed : the draw (:func:`draw_samples`).
    ranges, settings : :class:`CampaignRanges`, :class:`CampaignSettings`.
    method, options : the synthesizer and its options (:func:`qsynth.synthesize`); the first
        design's model set is the nominal robot's R (:data:`NOMINAL`).
    models : "nominal" (the first design is for the nominal robot's R alone) or "corners" (also the
        R of each corner of the payload and q3 ranges at the largest delay, :func:`corner_samples`).
    redesign : add the worst sample's R to the model set and design again, at most
        ``max_rounds`` times (stops early when no sample violates ‖RQ‖∞ < 1 and none is unstable).
    engine : :mod:`qsynth.jobs.engines` engine (default: a process pool of 2 workers).
    progress : called with one line of progress at most every 2 s (e.g. ``print``).
    record : keeps the rows as tasks finish and gives a resumed run the rows already known
        (:class:`CampaignRecord`); default: nothing is kept.
    notify : called with one line when the engine lost a worker and runs its tasks again.
    """
    samples = draw_samples(n, seed, ranges)
    if not isinstance(redesign, bool):
        raise CampaignError(f"redesign = {redesign!r} must be True or False")
    if isinstance(max_rounds, bool) or int(max_rounds) != max_rounds or not 1 <= max_rounds <= 3:
        raise CampaignError(f"max_rounds = {max_rounds!r} must be 1, 2 or 3")
    options = dict(options or {})
    engine = ProcessEngine(2) if engine is None else engine
    setup = settings.setup()
    if models not in ("nominal", "corners"):
        raise CampaignError(f"models = {models!r} must be 'nominal' or 'corners'")
    model_set = models
    models, labels = [sample_deviation(setup, settings.nominal())], ["nominal"]
    if model_set == "corners":
        for c in corner_samples(ranges):
            models.append(sample_deviation(setup, c))
            labels.append(f"corner {c.payload:g} kg, q3 {c.q3:+.2f} rad, delay {c.delay * 1e6:g} µs")
    rounds, envs, losses, recorded = [], {}, [], 0
    t0 = time.perf_counter()
    with engine:
        for k in range(1 + (int(max_rounds) if redesign else 0)):
            design = _design(setup, models, method, options)
            if not design.accepted:  # exit status 1 on the command line, as a design that is not usable
                raise SolverFailure(f"the {method} design against {', '.join(labels)} is not usable "
                                    f"(status {design.status}): {design.message}")
            ctx = _Context(_q_matrices(design.Q), settings)
            known = record.start_round(k, labels, ctx.Q, samples) if record is not None else {}
            recorded += len(known)

            def lost(loss, indices, k=k):
                losses.append((k, loss, indices))
                if record is not None:
                    record.loss(k, loss, indices)
                if notify:
                    notify(f"round {k}: {loss.describe()}")

            rows, dt, e = _evaluate(engine, ctx, samples, progress, f"round {k}", known,
                                    (lambda rows, k=k: record.add(k, rows)) if record is not None else None, lost)
            envs.update(e)
            rnd = CampaignRound(k, tuple(labels), design, rows, dt)
            rounds.append(rnd)
            if progress:
                progress(rnd.summary())
            if not redesign or (rnd.violation_share == 0 and rnd.unstable_share == 0):
                break
            w = rnd.worst
            if f"sample {w.index}" in labels:
                break  # the design already holds the worst model: another round would repeat it
            models.append(sample_deviation(setup, samples[w.index]))
            labels.append(f"sample {w.index}")
    env = tuple(sorted({kv for key in envs for kv in key}, key=lambda kv: (kv[0], str(kv[1]))))
    return CampaignResult(samples, ranges, settings, int(seed), method, tuple(rounds), engine.name,
                          int(getattr(engine, "workers", 1)), env, time.perf_counter() - t0, tuple(losses), recorded)


# ----------------------------------------------------------------------------- output
def write_csv(path, rows) -> Path:
    """``rows`` (:class:`Row`) as CSV, one row a sample, floats as their shortest exact repr
    (replaced whole, through a temporary file)."""
    return files.write_rows(path, COLUMNS, [_cells(r) for r in rows])


def read_csv(path) -> list[dict]:
    """The rows of a campaign CSV as dicts of strings."""
    import csv

    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _loss_entry(k: int, loss: WorkerLoss, indices) -> dict:
    return {"round": int(k), "workers": [{"pid": pid, "exit_code": code} for pid, code in loss.workers],
            "retry": loss.retry, "retries": loss.retries, "samples_run_again": list(indices)}


def result_dict(result: CampaignResult, worker_losses: list | None = None) -> dict:
    """A JSON-ready summary of ``result`` (the rows are the CSV's); ``worker_losses``: the
    entries to report (default: this call's, from ``result``)."""
    if worker_losses is None:
        worker_losses = [_loss_entry(*w) for w in result.worker_losses]
    return {
        "n": len(result.samples), "seed": result.seed, "method": result.method, "engine": result.engine,
        "workers": result.workers, "elapsed_s": result.elapsed, "ranges": asdict(result.ranges),
        "settings": asdict(result.settings), "worker_thread_env": dict(result.worker_thread_env),
        "rounds": [{"round": r.round, "models": list(r.models), "Q": r.design.zpk, "order": r.design.order,
                    "status": r.design.status, "design_rs_norm": r.design.rs_norm,
                    "violation_share": r.violation_share, "unstable_share": r.unstable_share,
                    "worst_index": r.worst.index, "worst_rs_norm": r.worst.rs_norm, "elapsed_s": r.elapsed}
                   for r in result.rounds],
        "recorded_rows": result.recorded_rows, "worker_losses": list(worker_losses),
    }


def run_parameters(n: int, seed: int, *, ranges: CampaignRanges, settings: CampaignSettings, method: str,
                   options: dict, redesign: bool, models: str, max_rounds: int = 3) -> dict:
    """What decides a run's rows, as recorded in its spec (a resumed run must give the same)."""
    return {"n": int(n), "seed": int(seed), "method": method, "options": dict(sorted(options.items())),
            "models": models, "redesign": bool(redesign), "max_rounds": int(max_rounds), "ranges": asdict(ranges),
            "settings": asdict(settings), "columns": list(COLUMNS)}


class CampaignRecord:
    """A run's rows kept in its output folder as they finish (:mod:`qsynth.jobs.campaign_files`).

    :meth:`start` begins a run (writes ``campaign_spec.json``), :meth:`resume` continues one
    (its parameters must be the recorded ones). :func:`run_campaign` calls :meth:`start_round`
    when a round's design is known (it records, or on resume checks, the fingerprint of Q and
    returns the rows the round's file already holds), :meth:`add` for each finished task and
    :meth:`loss` for a lost worker; :meth:`finish` writes the final files ordered by sample index.
    """

    def __init__(self, out, spec: dict):
        self.out = Path(out)
        self.spec = spec
        self._file = None
        self._cells: dict[int, dict[int, list[str]]] = {}

    @classmethod
    def start(cls, out, parameters: dict) -> "CampaignRecord":
        spec = {"parameters": parameters, "rounds": [], "worker_losses": []}
        files.write_spec(out, spec)
        return cls(out, spec)

    @classmethod
    def resume(cls, out, parameters: dict) -> "CampaignRecord":
        spec = files.read_spec(out)
        diffs = files.spec_differences(spec["parameters"], parameters)
        if diffs:
            raise CampaignError(f"--resume: the run in {str(out)!r} was started with other parameters "
                                f"({'; '.join(diffs)}); give its options again, or --force to start over")
        spec.setdefault("rounds", [])
        spec.setdefault("worker_losses", [])
        return cls(out, spec)

    @property
    def redesign(self) -> bool:
        return bool(self.spec["parameters"].get("redesign"))

    def row_file(self, k: int) -> Path:
        """Where round ``k``'s rows go while the run lasts."""
        return self.out / (files.round_csv(k) if self.redesign else files.CSV)

    def _known(self, path: Path, samples) -> dict[int, list[str]]:
        cells = {}
        for c in files.read_rows(path, COLUMNS):
            try:
                i = int(c[0])
                s = samples[i] if 0 <= i < len(samples) else None
                _row_from_cells(c)
            except (ValueError, KeyError) as exc:
                raise CampaignError(f"--resume: {str(path)!r} holds a row that is not a campaign row ({exc}); "
                                    "--force starts over") from None
            if s is None or c[1:6] != [_cell(v) for v in (s.q2, s.q3, s.payload, s.friction, s.delay)]:
                raise CampaignError(f"--resume: the row of sample {c[0]} in {str(path)!r} is not that sample of "
                                    "this draw; --force starts over")
            if cells.get(i, c) != c:
                raise CampaignError(f"--resume: {str(path)!r} holds two different rows of sample {i}; "
                                    "--force starts over")
            cells[i] = c
        return cells

    def start_round(self, k: int, labels, q, samples) -> dict[int, Row]:
        """Begin round ``k`` (``labels``: its models, ``q``: its Q's matrices): the rows known."""
        self.close()
        entry = {"round": int(k), "models": list(labels), "q_sha256": hashlib.sha256(repr(q).encode()).hexdigest()}
        rounds = self.spec["rounds"]
        path = self.row_file(k)
        cells = {}
        if k < len(rounds):
            if rounds[k] != entry:
                raise CampaignError(f"--resume: round {k}'s design (models {', '.join(labels)}) is not the one its "
                                    f"recorded rows were evaluated with (another Q than in {files.SPEC}); "
                                    "--force starts over")
            if path.is_file():
                cells = self._known(path, samples)
        else:
            rounds.append(entry)
            files.write_spec(self.out, self.spec)
        self._file = files.RowFile(path, COLUMNS, [cells[i] for i in sorted(cells)])
        self._cells[k] = cells
        return {i: _row_from_cells(c) for i, c in cells.items()}

    def add(self, k: int, rows) -> None:
        """Append a finished task's rows to round ``k``'s file (one write, flushed, fsync'd)."""
        cells = [_cells(r) for r in rows]
        self._file.append(cells)
        self._cells[k].update((r.index, c) for r, c in zip(rows, cells))

    def loss(self, k: int, loss: WorkerLoss, indices) -> None:
        self.spec["worker_losses"].append(_loss_entry(k, loss, indices))
        files.write_spec(self.out, self.spec)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def _ordered(self, rnd: CampaignRound) -> list[list[str]]:
        known = self._cells.get(rnd.round, {})
        return [known.get(r.index) or _cells(r) for r in rnd.rows]

    def finish(self, result: CampaignResult) -> Path:
        """The final files: each round's (a run of several rounds) and ``campaign.csv`` (the
        final round), ordered by sample index; a one-round ``redesign`` run keeps no round file."""
        self.close()
        if self.redesign and len(result.rounds) > 1:
            for rnd in result.rounds:
                files.write_rows(self.out / files.round_csv(rnd.round), COLUMNS, self._ordered(rnd))
        path = files.write_rows(self.out / files.CSV, COLUMNS, self._ordered(result.final))
        if self.redesign and len(result.rounds) == 1:
            (self.out / files.round_csv(0)).unlink(missing_ok=True)
        return path
