"""Design time and memory on many frequency-data points.

Writes the R.csv a record of 2n samples gives (n FFT bins up to Nyquist, H1-like noise of
coherence 0.95 over 8 averages, of the exact R of case 1 with J×1.6, B×1.2 and a 0.8 ms delay),
reads it back as ``qsynth design --r-data`` does, and designs with ``--method`` stating a bound on
|R| below the first bin. Prints the time to read, to compile the problem (fit of the bins) and
to synthesize and certify (every point checked), the number of constraint frequencies and the
peak resident memory.

    uv run python benchmarks/frf_large.py --points 65536 --method convex
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=65_536)
    ap.add_argument("--method", choices=["paper", "convex", "fixed-order"], default="convex")
    args = ap.parse_args(argv)
    import numpy as np

    import qsynth as qs
    from qsynth.core.data_files import read_frequency_data, write_frequency_data
    from qsynth.core.lti import DEFAULT_TS, freqresp
    from qsynth.synth import synthesize
    from qsynth.core.band_peak import band_sup

    plant, gains = qs.presets.paper_case1()
    f = qs.factorize(plant, gains, tau=qs.presets.TAU, Ts=DEFAULT_TS)
    R = qs.deviation(f, qs.perturbed_plant(plant, 1.6, 1.2, delay=0.8e-3))
    n = args.points
    w = np.arange(1, n + 1) * np.pi / DEFAULT_TS / n
    eps = np.sqrt(0.05) / (np.sqrt(0.95) * 4.0)
    rng = np.random.default_rng(0)
    v = freqresp(R, w) * (1 + eps * (rng.standard_normal(n) + 1j * rng.standard_normal(n)) / np.sqrt(2))
    with tempfile.TemporaryDirectory() as tmp:
        path = write_frequency_data(Path(tmp) / "R.csv", qs.FrequencyData(w, v, np.full(n, 0.95), "R", 8))
        t0 = time.perf_counter()
        data = read_frequency_data(path)
    t1 = time.perf_counter()
    prob = qs.DesignProblem(f, data, r_outside=band_sup(R, 0.0, float(w[0]))[0])
    t2 = time.perf_counter()
    d = synthesize(prob, args.method, **({"order": 8} if args.method != "paper" else {}))
    t3 = time.perf_counter()
    print(f"{n} points, {args.method}: read {t1 - t0:.1f} s, compile {t2 - t1:.1f} s, design and certificate "
          f"{t3 - t2:.1f} s (total {t3 - t0:.1f} s); {prob.constraint_omega.size} constraint frequencies; "
          f"accepted {d.accepted}, ‖RQ‖∞ ≤ {d.certificate.norm:.4g}; peak memory "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
