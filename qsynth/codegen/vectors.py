"""The test vectors of an export: the Python controller on a closed loop, written as the CSV the
test driver reads (``k, r, q, u, xi, beta``, 17 significant digits).
"""

from __future__ import annotations

from pathlib import Path

import control as ct
import numpy as np

from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import ExportError
from qsynth.core.lti import as_ss

__all__ = ["DEFAULT_VECTORS", "make_test_vectors", "write_vectors"]


#: Samples in the test-vector CSV that :func:`qsynth.codegen.c_export.export_c` writes by default (4 s at 400 µs).
DEFAULT_VECTORS = 10_000


def make_test_vectors(controller: TwoDOFController, n: int = DEFAULT_VECTORS, seed: int = 0) -> dict:
    """Inputs and outputs of :meth:`TwoDOFController.step` on a closed loop, ``n`` samples.

    The loop: the controller's nominal plant ``N D⁻¹`` (sampled by ZOH if continuous) with 20 % less gain
    (a deviation, so that β and Q act), a multisine reference (8 random-phase tones
    0.3–30 Hz, 0.1 rad each; no steps: through the PID's filtered derivative a step kicks the
    command ~100× above its running level, which a drive's trajectory generator avoids), a
    disturbance at the plant input (square wave between 0 and 0.2 in units of u, period 3 s) and
    the angle quantized to an encoder of 655 360 pulses/rev (the paper's joints 2 and 3). Every
    signal is bounded, so the vectors exercise the arithmetic the way a drive would.

    Returns
    -------
    dict
        ``{"r", "q", "u", "xi", "beta"}``, arrays of length n.

    Raises
    ------
    ExportError
        ``n`` < 1, or the loop diverges (|q| > 1e6).
    """
    n = int(n)
    if n < 1:
        raise ExportError(f"the number of test vectors {n} must be at least 1")
    Ts = controller.Ts
    P = as_ss(controller.factors.plant)
    if P.dt in (0, None):  # continuous factors: the plant through a ZOH; discrete factors: as given
        P = ct.sample_system(P, Ts, method="zoh")
    Ad, Bd = np.asarray(P.A, float), np.asarray(P.B, float)
    Cd = np.asarray(P.C, float).reshape(-1)
    Bd = 0.8 * Bd
    rng = np.random.default_rng(seed)
    t = np.arange(n) * Ts
    freqs = np.geomspace(0.3, 30.0, 8)
    r = 0.1 * np.sin(2 * np.pi * freqs[None, :] * t[:, None] + rng.uniform(0, 2 * np.pi, 8)).sum(axis=1)
    dist = 0.2 * np.where((t // 1.5) % 2 == 0, 0.0, 1.0)
    quantum = 2 * np.pi / 655360
    xp = np.zeros(Ad.shape[0])
    xc = controller.initial_state()
    out = {k: np.empty(n) for k in ("r", "q", "u", "xi", "beta")}
    out["r"][:] = r
    for k in range(n):
        qk = quantum * np.round(float(Cd @ xp) / quantum)
        if not abs(qk) < 1e6:
            raise ExportError(f"the test-vector loop diverged at sample {k} (q = {qk:.3g}); the controller does "
                              "not stabilize its own plant with 20 % less gain")
        xc, u, xi, beta = controller.step(xc, r[k], qk)
        out["q"][k], out["u"][k], out["xi"][k], out["beta"][k] = qk, u, xi, beta
        xp = Ad @ xp + Bd[:, 0] * (u + dist[k])
    return out


def write_vectors(path: Path, vec: dict) -> None:
    """Write the vectors of :func:`make_test_vectors` as CSV with the header ``k,r,q,u,xi,beta``."""
    n = vec["r"].size
    data = np.column_stack([np.arange(n), vec["r"], vec["q"], vec["u"], vec["xi"], vec["beta"]])
    np.savetxt(path, data, delimiter=",", header="k,r,q,u,xi,beta", comments="", fmt=["%d"] + ["%.17g"] * 5)
