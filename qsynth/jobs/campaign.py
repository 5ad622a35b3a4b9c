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

A run can keep its rows as they finish (``record``,
:class:`~qsynth.jobs.campaign_record.CampaignRecord`; the command line always does): each
finished task's rows are appended to the round's row file, and a resumed run evaluates only the
samples that file lacks; the files and their contract are described in
:mod:`qsynth.jobs.campaign_files`.

The pieces: the draws and each sample's plant and R (:mod:`qsynth.jobs.campaign_samples`), the
rows (:mod:`qsynth.jobs.campaign_rows`), the evaluation in a worker
(:mod:`qsynth.jobs.campaign_worker`), the results (:mod:`qsynth.jobs.campaign_results`) and the
record (:mod:`qsynth.jobs.campaign_record`); this module runs the rounds (:func:`run_campaign`).
"""

from __future__ import annotations

import time
from typing import Callable

from qsynth.core.errors import CampaignError, DesignError, SolverFailure
from qsynth.jobs.campaign_record import CampaignRecord
from qsynth.jobs.campaign_results import CampaignResult, CampaignRound
from qsynth.jobs.campaign_rows import Row
from qsynth.jobs.campaign_samples import (
    JOINT,
    CampaignRanges,
    CampaignSettings,
    corner_samples,
    draw_samples,
    sample_deviation,
)
from qsynth.jobs.campaign_worker import WorkerContext, evaluate_chunk, q_matrices
from qsynth.jobs.engines import ProcessEngine, WorkerLoss
from qsynth.jobs.experiments import RobotSetup
from qsynth.synth import Design, DesignProblem, synthesize

__all__ = ["run_campaign", "CampaignRanges", "CampaignSettings", "CampaignResult", "CampaignRound", "corner_samples",
           "draw_samples"]


def _design(setup: RobotSetup, models: list, method: str, options: dict) -> Design:
    factors = setup.sampled_factors(JOINT)
    try:
        # the paper's problem: robust stability and the objective, no noise bound (the campaign
        # studies the paper's violation case)
        problem = DesignProblem(factors, models[0] if len(models) == 1 else list(models), noise_factor=None)
    except (TypeError, DesignError) as exc:
        if len(models) > 1:
            raise CampaignError(f"a design against {len(models)} models needs multi-model DesignProblem(factors, "
                                f"R=[...]) in qsynth.synth ({exc})") from exc
        raise
    return synthesize(problem, method, **options)



def _evaluate(engine, ctx: WorkerContext, samples, progress: Callable[[str], None] | None, label: str,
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


def _first_models(setup: RobotSetup, settings: CampaignSettings, ranges: CampaignRanges, models: str):
    """The first design's models and their labels: the nominal robot's R, and with
    ``models="corners"`` the R of each corner sample."""
    if models not in ("nominal", "corners"):
        raise CampaignError(f"models = {models!r} must be 'nominal' or 'corners'")
    out, labels = [sample_deviation(setup, settings.nominal())], ["nominal"]
    if models == "corners":
        for c in corner_samples(ranges):
            out.append(sample_deviation(setup, c))
            labels.append(f"corner {c.payload:g} kg, q3 {c.q3:+.2f} rad, delay {c.delay * 1e6:g} µs")
    return out, labels


def run_campaign(n: int, seed: int = 0, *, ranges: CampaignRanges = CampaignRanges(),
                 settings: CampaignSettings = CampaignSettings(), method: str = "paper",
                 options: dict | None = None, redesign: bool = False, max_rounds: int = 3,
                 engine=None, progress: Callable[[str], None] | None = None, models: str = "nominal",
                 record: CampaignRecord | None = None, notify: Callable[[str], None] | None = None) -> CampaignResult:
    """Draw ``n`` samples, design Q of joint 3, evaluate it on every sample (module docstring).

    Parameters
    ----------
    n, seed : the draw (:func:`draw_samples`).
    ranges, settings : :class:`CampaignRanges`, :class:`CampaignSettings`.
    method, options : the synthesizer and its options (:func:`qsynth.synthesize`); the first
        design's model set is the nominal robot's R (:meth:`CampaignSettings.nominal`).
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
    models, labels = _first_models(setup, settings, ranges, models)
    rounds, envs, losses, recorded = [], {}, [], 0
    t0 = time.perf_counter()
    with engine:
        for k in range(1 + (int(max_rounds) if redesign else 0)):
            design = _design(setup, models, method, options)
            if not design.accepted:  # exit status 1 on the command line, as a design that is not usable
                raise SolverFailure(f"the {method} design against {', '.join(labels)} is not usable "
                                    f"(status {design.status}): {design.message}")
            ctx = WorkerContext(q_matrices(design.Q), settings)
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
