"""A campaign's task in a worker: its context, the per-process cache of the compiled robot
loop, and the evaluation of a chunk of samples (:func:`evaluate_chunk`).

For each sample, the certificate is the exact ‖R_s Q‖∞ of the sample's R on the unit circle
(SLICOT; a plant that the PID itself does not stabilize has no R: ``rs_norm`` = inf, ``note``
says why), and two nonlinear runs on the robot (:class:`qsynth.robot.batch.BatchLoop`, the same
CasADi closed loop as :class:`~qsynth.robot.sampled_loop.ClosedLoop` with the sample's numbers as
inputs; joints 2 and 3 controlled, joint 3 by the 2-DOF controller of the design, joint 2 by its
PID) give its metrics: a step disturbance torque on joint 3, and a step command on joint 3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np

from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import QsynthError
from qsynth.core.lti import hinf_norm
from qsynth.jobs.campaign_rows import Row
from qsynth.jobs.campaign_samples import JOINT, CampaignSettings, Sample, sample_deviation
from qsynth.jobs.engines import thread_env
from qsynth.jobs.experiments import LIMIT_CYCLE_FRACTION, LIMIT_CYCLE_WINDOW, RobotSetup
from qsynth.robot.batch import BatchLoop, linearized_joint

__all__ = ["WorkerContext", "q_matrices", "worker_state", "run_inputs", "sample_rs_norm", "evaluate_chunk"]


@dataclass(frozen=True)
class WorkerContext:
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


def worker_state(ctx: WorkerContext):
    """``(setup, loop, Q)`` of ``ctx`` in this process: the robot, its compiled loop and Q, built
    once per design and kept while the tasks of that design arrive."""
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


def run_inputs(setup: RobotSetup, samples, settings: CampaignSettings, n: int):
    """Parameters, references and torques of the runs of ``samples`` (for each sample its
    disturbance run, then its command run), and the index of the step."""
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


def sample_rs_norm(setup: RobotSetup, sample: Sample, Q) -> tuple[float, float, str]:
    """The sample's exact ‖R Q‖∞, where it peaks, and a note (inf, nan and why when R does not exist)."""
    try:
        R = sample_deviation(setup, sample)
    except QsynthError as exc:  # the PID itself does not stabilize this plant: no R
        return math.inf, math.nan, str(exc).splitlines()[0]
    h = hinf_norm(R * Q)
    return float(h.value), float(h.peak_frequency), ""


def evaluate_chunk(task) -> tuple[list[Row], dict]:
    """One task: ``(context, samples)`` → the samples' rows and this worker's thread variables."""
    ctx, samples = task
    setup, loop, Q = worker_state(ctx)
    s = ctx.settings
    tau_max = setup.params.tau_max[JOINT - 1]
    j_nom = setup.plant(JOINT).J
    rows = []
    for smp in samples:
        P, R, TD, k0 = run_inputs(setup, [smp], s, loop.n_samples)
        runs = loop.run(P, R, TD)  # [0]: disturbance, [1]: command
        rs, w_peak, note = sample_rs_norm(setup, smp, Q)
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



def q_matrices(Q) -> tuple:
    """``(A, B, C, D, dt)`` of Q as nested lists: the picklable Q of a :class:`WorkerContext`."""
    Q = ct.ss(Q)
    return tuple(np.asarray(getattr(Q, k), float).tolist() for k in "ABCD") + (float(Q.dt),)
