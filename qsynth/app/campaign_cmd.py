"""``qsynth campaign``: run, write and draw the Monte-Carlo campaign."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from qsynth.app.options import CampaignOptions
from qsynth.jobs import campaign_files as files
from qsynth.jobs.campaign import run_campaign
from qsynth.jobs.campaign_record import CampaignRecord, run_parameters
from qsynth.jobs.campaign_results import CampaignResult, CampaignRound, result_dict
from qsynth.jobs.campaign_samples import CampaignRanges, CampaignSettings, sample_deviation
from qsynth.jobs.campaign_worker import WorkerContext, q_matrices, run_inputs, worker_state

__all__ = ['plot_worst', 'campaign_command']


def plot_worst(path, result: CampaignResult, k: int = 5, rnd: CampaignRound | None = None) -> Path:
    """Figure of the ``k`` samples with the largest ‖RQ‖∞ of round ``rnd`` (default the final):
    their disturbance and command responses (simulated again here), |R Q| on the unit circle, and
    every sample's ‖RQ‖∞ against its payload."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from qsynth.core.lti import freqresp, log_grid

    rnd = result.final if rnd is None else rnd
    order = sorted(rnd.rows, key=lambda r: (-(r.rs_norm if math.isfinite(r.rs_norm) else 1e300), r.index))[:k]
    picked = [result.samples[r.index] for r in order]
    ctx = WorkerContext(q_matrices(rnd.design.Q), result.settings)
    setup, loop, Q = worker_state(ctx)
    runs = [loop.run(*run_inputs(setup, [s], ctx.settings, loop.n_samples)[:3]) for s in picked]
    t = np.arange(loop.n_samples) * setup.Ts
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    w = log_grid(1.0, Ts=setup.Ts, n=600)
    for i, (row, s) in enumerate(zip(order, picked)):
        lab = f"#{s.index}: {s.payload:.2f} kg, q3 {s.q3:.2f}, ×{s.friction:.2f}, {s.delay * 1e6:.0f} µs"
        for b, a in ((0, ax[0, 0]), (1, ax[0, 1])):
            n_ok = int(runs[i].first_bad[b])
            a.plot(t[:n_ok], runs[i].q[b, :n_ok, 1] - s.q3, label=lab)
        if math.isfinite(row.rs_norm):
            rq = np.abs(freqresp(sample_deviation(setup, s), w) * freqresp(Q, w))
            ax[1, 0].semilogx(w, rq, label=f"#{s.index}: ‖RQ‖∞ {row.rs_norm:.3f}")
    ax[0, 0].set(title=f"step disturbance {result.settings.torque:g} Nm on joint 3", xlabel="t [s]",
                 ylabel="q3 − q3(0) [rad]")
    ax[0, 1].set(title=f"step command {result.settings.amplitude:g} rad on joint 3", xlabel="t [s]",
                 ylabel="q3 − q3(0) [rad]")
    ax[1, 0].axhline(1.0, color="k", lw=0.8, ls="--")
    ax[1, 0].set(title="|R Q| on the unit circle (worst samples)", xlabel="ω [rad/s]", ylabel="|R Q|")
    pay = np.array([r.payload for r in rnd.rows])
    rs = np.array([min(r.rs_norm, 10.0) for r in rnd.rows])
    st = np.array([r.stable for r in rnd.rows])
    ax[1, 1].scatter(pay[st], rs[st], s=8, label="stable on the robot")
    ax[1, 1].scatter(pay[~st], rs[~st], s=14, marker="x", color="r", label="unstable on the robot")
    ax[1, 1].axhline(1.0, color="k", lw=0.8, ls="--")
    ax[1, 1].set(title=f"round {rnd.round}: every sample", xlabel="payload [kg]", ylabel="‖R Q‖∞ (capped at 10)")
    for a in ax.flat:
        a.grid(True, alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    fig.suptitle(f"campaign: {len(rnd.rows)} samples (seed {result.seed}), design {result.method}, "
                 f"models {', '.join(rnd.models)}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def campaign_command(opts: CampaignOptions, engine) -> CampaignResult:
    """Run ``qsynth campaign`` (options parsed and checked by :mod:`qsynth.app.cli`) on ``engine``.

    Without ``--resume`` the run starts afresh (``--force`` first removes an earlier campaign's
    files from ``--out``); with it, the stopped run in ``--out`` continues.
    """
    import json

    ranges, settings = CampaignRanges(), CampaignSettings()
    options = opts.synth_options
    models, resume, force = opts.models, opts.resume, opts.force
    params = run_parameters(opts.n, opts.seed, ranges=ranges, settings=settings, method=opts.method,
                            options=options, redesign=opts.redesign, models=models)
    out = Path(opts.out)
    files.check_out(out, resume=resume, force=force)
    print(f"campaign      {opts.n} samples, seed {opts.seed}, engine {engine.name} ({engine.workers} workers), "
          f"design {opts.method}{' ' + str(options) if options else ''} for the {models} "
          f"model set{', --redesign' if opts.redesign else ''}{', resumed' if resume else ''}")
    print(f"ranges        {ranges.describe()}")
    print(f"runs          step disturbance {settings.torque:g} Nm and step command {settings.amplitude:g} rad on "
          f"joint 3 at {settings.t_step:g} s, metrics over the {settings.window:g} s after the step; "
          f"{settings.chunk} samples a task; drives commissioned with a {settings.commissioned_payload:g} kg tool")
    out.mkdir(exist_ok=True)
    if resume:
        record = CampaignRecord.resume(out, params)
    else:
        removed = files.clear(out) if force else []
        if removed:
            print(f"cleared       {len(removed)} file(s) of the earlier campaign in {out}: "
                  f"{', '.join(p.name for p in removed)}")
        record = CampaignRecord.start(out, params)
    print(f"rows          appended to {out / ('campaign_roundK.csv' if opts.redesign else files.CSV)} "
          "as tasks finish; ordered by sample index when the run ends (--resume continues a stopped run)",
          flush=True)

    def note(line):
        print(f"qsynth: note: {line}", file=sys.stderr, flush=True)

    try:
        res = run_campaign(opts.n, opts.seed, ranges=ranges, settings=settings, method=opts.method, options=options,
                           redesign=opts.redesign, engine=engine, progress=lambda line: print(line, flush=True),
                           models=models, record=record, notify=note)
    finally:
        record.close()
    csv_path = record.finish(res)
    fig = plot_worst(out / files.FIGURE, res)
    files.write_text(out / files.JSON, json.dumps(result_dict(res, record.spec["worker_losses"]), indent=1,
                                                  default=str))
    n = len(res.samples)
    evaluated = n * len(res.rounds) - res.recorded_rows
    earlier = f" ({res.recorded_rows} rows recorded by the stopped run)" if res.recorded_rows else ""
    threads = dict(res.worker_thread_env).get("OPENBLAS_NUM_THREADS")
    print(f"time          {res.elapsed:.1f} s for {evaluated} evaluations{earlier} in "
          f"{len(res.rounds)} round(s): {evaluated / res.elapsed:.2f} evaluations/s"
          + (f" (worker threads: {threads} BLAS thread)" if res.worker_thread_env else ""))
    print(f"wrote         {csv_path}, {fig}, {out / files.JSON}")
    return res
