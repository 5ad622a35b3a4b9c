"""Figures in the paper's manner: gain plots of R, Q and RQ (Fig. 7, 10, 12) and time responses
(Fig. 8, 9, 11, 13). Matplotlib with the Agg backend, so they render headless."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["gain_plot", "response_plot", "bar_plot"]


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-12))


def _save(fig, ax, path, title: str, fontsize: int = 10) -> Path:
    ax.set_title(title, fontsize=fontsize)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def gain_plot(path, omega, curves: dict, *, bound: float | None = None, title: str = "") -> Path:
    """Gain [dB] against ω [rad/s] of named complex responses, e.g. R, Q, RQ."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, vals in curves.items():
        w, v = (vals if isinstance(vals, tuple) else (omega, vals))
        ax.semilogx(w, _db(v), label=label, lw=1.4)
    if bound is not None:
        ax.axhline(_db(bound), color="k", ls="--", lw=0.9, label=f"bound {bound:g} ({_db(bound):.2f} dB)")
    ax.set_xlabel("frequency ω [rad/s]")
    ax.set_ylabel("gain [dB]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, ax, path, title, fontsize=10)


def response_plot(path, t, curves: dict, *, ylabel: str, title: str = "", reference=None) -> Path:
    """Time responses (t [s]) of named signals, with an optional reference."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    if reference is not None:
        ax.plot(t, reference, color="0.6", lw=1.0, label="command")
    styles = ["-", "--", ":", "-."]
    for k, (label, y) in enumerate(curves.items()):
        ax.plot(t[: len(y)], y, styles[k % 4], lw=1.4, label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, ax, path, title, fontsize=9)


def bar_plot(path, labels, values, *, ylabel: str, title: str = "", log: bool = False) -> Path:
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.bar(range(len(values)), values)
    ax.set_xticks(range(len(values)), labels, rotation=30, ha="right", fontsize=8)
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    return _save(fig, ax, path, title, fontsize=10)
