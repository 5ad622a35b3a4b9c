"""How much of a peak the data's interpolation misses between points, and what the bend
allowance leaves (qsynth.core.frequency_data.FrequencyData.magnitude_between).

Samples second-order resonances G = ω_n²/(s² + 2ζω_n s + ω_n²)·(1 + 0.3 s/(s + 3ω_n)) on log
grids (ζ 0.005–0.3, 40–2500 points, a random offset of the grid), evaluates the true |G| at 39
points inside every interval, and prints per number of points in the half-power band 2ζ (in
log ω) the largest relative miss, true/bound − 1, of the plain log-linear interpolation and of
the allowance with the factor c on the data's bend (c = 1, 1.5 and 2; qsynth uses
BEND_FACTOR).

    uv run python benchmarks/frf_between_points.py [--trials 2000] [--seed 1]
"""

from __future__ import annotations

import argparse

import numpy as np

from qsynth.core.frequency_data import BEND_FACTOR, FrequencyData

FACTORS = (1.0, 1.5, 2.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=2000, help="sampled resonances")
    ap.add_argument("--seed", type=int, default=1, help="random seed")
    args = ap.parse_args(argv)
    if args.trials < 1:
        raise SystemExit("frf_between_points.py: error: --trials must be at least 1")
    rng = np.random.default_rng(args.seed)
    worst: dict[int, np.ndarray] = {}
    t = np.linspace(0.0, 1.0, 41)[1:-1]
    for _ in range(args.trials):
        zeta, wn = 10 ** rng.uniform(-2.3, -0.5), 10 ** rng.uniform(0, 3)
        n = int(rng.integers(40, 2500))
        lo, hi = wn / 10 ** rng.uniform(0.5, 2), wn * 10 ** rng.uniform(0.5, 2)
        w = np.geomspace(lo, hi, n) * np.exp(rng.uniform() * np.log(hi / lo) / n)

        def G(s):
            return wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2) * (1 + 0.3 * s / (s + 3 * wn))

        d = FrequencyData(w, G(1j * w))
        lw = np.log(w)
        h = float(lw[1] - lw[0])
        x = (lw[:-1, None] + t[None, :] * np.diff(lw)[:, None]).ravel()
        i = np.repeat(np.arange(n - 1), t.size)
        miss = np.log(np.abs(G(1j * np.exp(x)))) - np.log(np.abs(d.at(np.exp(x))))
        bump = 0.5 * d.bend()[i] * (x - lw[i]) * (lw[i + 1] - x)
        row = np.array([miss.max()] + [(miss - c * bump).max() for c in FACTORS])
        k = min(int(2 * zeta / h), 8)
        worst[k] = np.maximum(worst.get(k, np.full(row.size, -np.inf)), row)
    print(f"largest relative miss of the true |G| above the bound ({args.trials} resonances; "
          f"qsynth's factor c = {BEND_FACTOR:g})")
    print(f"{'points in 2ζ':>13} {'interpolation':>14} " + " ".join(f"{'c = ' + format(c, 'g'):>10}" for c in FACTORS))
    for k in sorted(worst):
        label = f"{k}–{k + 1}" if k < 8 else "≥ 8"
        print(f"{label:>13} " + " ".join(f"{max(np.expm1(v), 0.0):>{14 if j == 0 else 10}.2e}"
                                         for j, v in enumerate(worst[k])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
