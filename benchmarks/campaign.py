"""Per-sample cost of the campaign (qsynth/jobs/campaign_worker.py): Function.map batching and the certificate.

Times 32 closed-loop runs of the campaign's length (4000 samples, 1.6 s) on one compiled
BatchLoop graph mapped over 1, 4, 16 and 32 runs (best of 3), and the sample's R with its exact
‖RQ‖∞. Run with one BLAS thread, as the campaign's workers are::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 uv run python benchmarks/campaign.py

It prints one line per batch size and one for the certificate.
"""

from __future__ import annotations

import argparse


def _parse_args(argv=None) -> argparse.Namespace:
    """Command-line options; parsed before the heavy imports below, so --help answers at once."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    return ap.parse_args(argv)


if __name__ == "__main__":
    _parse_args()

import time  # noqa: E402

import qsynth as qs  # noqa: E402
from qsynth.jobs.campaign_samples import CampaignSettings, draw_samples, sample_deviation  # noqa: E402
from qsynth.jobs.campaign_worker import run_inputs, sample_rs_norm  # noqa: E402
from qsynth.controller.twodof import TwoDOFController  # noqa: E402
from qsynth.robot import BatchLoop  # noqa: E402


def main() -> None:
    st = CampaignSettings()
    setup = st.setup()
    d = qs.synthesize(qs.DesignProblem(setup.sampled_factors(3), sample_deviation(setup, st.nominal())), "paper")
    inner = {2: TwoDOFController.from_factors(setup.sampled_factors(2), None),
             3: TwoDOFController.from_factors(setup.sampled_factors(3), d.Q)}
    n = st.n_samples(setup.Ts)
    samples = list(draw_samples(16, 1))
    P, R, TD, _ = run_inputs(setup, samples, st, n)  # 32 runs: disturbance and command of 16 samples
    for B in (1, 4, 16, 32):
        t = time.perf_counter()
        loop = BatchLoop(setup.params, inner, n, batch=B)
        build = time.perf_counter() - t
        best = float("inf")
        for _ in range(3):
            t = time.perf_counter()
            for k in range(32 // B):
                idx = [k * B + i for i in range(B)]
                loop.run(P[idx], R[idx], TD[idx])
            best = min(best, time.perf_counter() - t)
        print(f"batch {B}: build {build:.2f} s, 32 runs of {n} samples in {best:.3f} s ({best / 32 * 1e3:.2f} ms/run)")
    t = time.perf_counter()
    for s in samples:
        sample_rs_norm(setup, s, d.Q)
    print(f"R + exact hinf: {(time.perf_counter() - t) / len(samples) * 1e3:.1f} ms/sample")


if __name__ == "__main__":
    main()
