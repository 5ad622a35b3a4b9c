"""A campaign's results: each round's design and rows (:class:`CampaignRound`), the whole run
(:class:`CampaignResult`), and its JSON summary (:func:`result_dict`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from qsynth.jobs.campaign_rows import Row
from qsynth.jobs.campaign_samples import CampaignRanges, CampaignSettings, Sample
from qsynth.jobs.engines import WorkerLoss
from qsynth.synth import Design

__all__ = ["CampaignRound", "CampaignResult", "loss_entry", "result_dict"]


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



def loss_entry(k: int, loss: WorkerLoss, indices) -> dict:
    """The JSON entry of a lost worker in round ``k`` (``indices``: the samples run again)."""
    return {"round": int(k), "workers": [{"pid": pid, "exit_code": code} for pid, code in loss.workers],
            "retry": loss.retry, "retries": loss.retries, "samples_run_again": list(indices)}


def result_dict(result: CampaignResult, worker_losses: list | None = None) -> dict:
    """A JSON-ready summary of ``result`` (the rows are the CSV's); ``worker_losses``: the
    entries to report (default: this call's, from ``result``)."""
    if worker_losses is None:
        worker_losses = [loss_entry(*w) for w in result.worker_losses]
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
