"""Figures in the paper's manner: gain plots of R, Q and RQ (Fig. 7, 10, 12), identification
(gain, phase, coherence) and time responses (Fig. 8, 9, 11, 13). Matplotlib with the Agg
backend, so they render headless.

Every function takes ``path`` (a PNG is written and its Path returned) or ``path=None`` (the
open Figure is returned, for tests and notebooks). ``title`` names the figure, ``subtitle``
the plant, gains and design it shows; both are drawn as the figure's title.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import (  # noqa: E402
    FuncFormatter,
    LogFormatterSciNotation,
    LogLocator,
    NullFormatter,
)

__all__ = ["design_styles", "gain_plot", "gain_panels", "identification_plot", "response_plot", "disturbance_plot",
           "violation_plot", "bar_plot", "log_axis", "design_colors"]

DATA_BAND_COLOR = "#d8ecd8"
MODEL_BAND_COLOR = "#eeeeee"


def _db(x):
    return 20 * np.log10(np.maximum(np.abs(x), 1e-12))


def _finish(fig, path, title: str, subtitle: str = "", fontsize: int = 10):
    import textwrap

    width = int(fig.get_figwidth() * 12.5 * 10 / fontsize)
    lines = textwrap.wrap(title, width) + (textwrap.wrap(subtitle, int(width * 1.1)) if subtitle else [])
    fig.suptitle("\n".join(lines), fontsize=fontsize)
    fig.tight_layout()
    if path is None:
        return fig
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def design_colors(n: int) -> list:
    """``n`` distinguishable colours for the designs of a table (tab10, then tab20)."""
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [cmap(k % cmap.N) for k in range(n)]


#: Line styles cycled with the colours, so that neighbours in a legend differ in both.
LINE_STYLES = ("-", "--", "-.", ":")


def design_styles(n: int) -> list[tuple]:
    """``n`` (colour, line style) pairs: a colour of its own for each of up to 20 designs (tab10,
    tab20 above ten) and the line styles in turn, so no two designs share a colour."""
    cmap = plt.get_cmap("tab10" if n <= 10 else "tab20")
    return [(cmap(k % cmap.N), LINE_STYLES[k % len(LINE_STYLES)]) for k in range(n)]


def log_axis(ax, lo: float | None = None, hi: float | None = None) -> None:
    """Readable log-frequency ticks: labels on the majors only (1, 2, 5 × 10^k on an axis of
    less than three decades, 10^k otherwise); minor ticks unlabeled (matplotlib otherwise
    labels minors on a narrow log axis, and they collide)."""
    if lo is None or hi is None:
        lo, hi = ax.get_xlim()
    decades = np.log10(hi / lo) if lo > 0 and hi > 0 else 10
    if decades < 3:
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
    else:
        ax.xaxis.set_major_locator(LogLocator(base=10, numticks=12))
        ax.xaxis.set_major_formatter(LogFormatterSciNotation(base=10))
    ax.xaxis.set_minor_locator(LogLocator(base=10, subs=np.arange(2, 10), numticks=12))
    ax.xaxis.set_minor_formatter(NullFormatter())


def _bands(ax, data_band, model_band, labels: bool, model_label: str | None = None):
    if model_band is not None:
        ax.axvspan(*model_band, color=MODEL_BAND_COLOR, zorder=0, lw=0,
                   label=(model_label or model_band_label(model_band)) if labels else None)
    if data_band is not None:
        ax.axvspan(*data_band, color=DATA_BAND_COLOR, zorder=0, lw=0,
                   label=f"green: R data, coherent, {data_band[0]:.3g}–{data_band[1]:.3g} rad/s" if labels else None)


def model_band_label(band) -> str:
    return "grey: no coherent data, R is the fitted model only"


def gain_panels(path, panels: list[dict], *, title: str = "", subtitle: str = "", data_band=None,
                model_band=None, model_label: str | None = None, marks: dict | None = None, xlim=None,
                figsize=None):
    """Gain [dB] against ω [rad/s], one axis per panel, sharing the frequency axis.

    Each panel: ``lines`` {label: (ω, complex)} drawn as lines, ``points`` {label: (ω,
    complex)} drawn as markers (measured data), optional ``bound`` (a dashed line at that
    gain), ``ylabel``. ``data_band`` (ω_lo, ω_hi): where R has coherent data (shaded green);
    ``model_band``: the whole range of the plot where R is the fitted model (shaded grey
    behind the data band; ``model_label`` names it). ``marks`` {label: ω}: vertical lines.
    """
    n = len(panels)
    fig, axes = plt.subplots(n, 1, figsize=figsize or (7.2, 3.2 + 2.6 * n), sharex=True, squeeze=False)
    axes = axes[:, 0]
    lo, hi = np.inf, 0.0
    for ax, p in zip(axes, panels):
        _bands(ax, data_band, model_band, ax is axes[0], model_label)
        for k, (mlabel, wm) in enumerate((marks or {}).items()):
            ax.axvline(wm, color="m", lw=1.0, ls="-.", label=mlabel if ax is axes[0] else None)
        for k, (label, (w, v)) in enumerate(p.get("lines", {}).items()):
            style = p.get("styles", {}).get(label, {})
            ax.semilogx(w, _db(v), label=label, **({"lw": 1.3} | style))
            lo, hi = min(lo, np.min(w)), max(hi, np.max(w))
        for label, (w, v) in p.get("points", {}).items():
            style = p.get("styles", {}).get(label, {})
            ax.semilogx(w, _db(v), ls="none", label=label, **({"marker": ".", "ms": 4} | style))
            lo, hi = min(lo, np.min(w)), max(hi, np.max(w))
        b = p.get("bound")
        if b is not None:
            ax.axhline(_db(b), color="k", ls="--", lw=0.9, label=f"bound {b:g} ({_db(b):.2f} dB)")
        ax.set_ylabel(p.get("ylabel", "gain [dB]"))
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.12)
        if p.get("legend_loc") == "right":  # outside, beside the axis
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, ncol=p.get("ncol", 1), borderaxespad=0)
        else:
            ax.legend(loc=p.get("legend_loc", "best"), fontsize=7, ncol=p.get("ncol", 1))
    axes[-1].set_xlabel("frequency ω [rad/s]")
    if xlim is not None:
        lo, hi = xlim
    axes[-1].set_xlim(lo, hi)
    for ax in axes:
        log_axis(ax, lo, hi)
    return _finish(fig, path, title, subtitle)


def gain_plot(path, omega, curves: dict, *, bound: float | None = None, title: str = "", subtitle: str = "",
              points: dict | None = None, data_band=None, model_band=None):
    """One-panel :func:`gain_panels`: ``curves`` {label: values on ``omega`` or (ω, values)}."""
    lines = {k: (v if isinstance(v, tuple) else (omega, v)) for k, v in curves.items()}
    return gain_panels(path, [{"lines": lines, "points": points or {}, "bound": bound}], title=title,
                       subtitle=subtitle, data_band=data_band, model_band=model_band)


def identification_plot(path, data, fit_omega, fit_values, *, step=None, fit_label: str = "fit",
                        min_coherence: float | None = None, title: str = "", subtitle: str = "",
                        data_band=None):
    """Identified R: gain [dB], phase [deg] and coherence of the H1 data (points), the
    rational fit (line) and, optionally, the step ETFE (``step``: FrequencyData, thin line)."""
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.2, 8.6), sharex=True,
                                     gridspec_kw={"height_ratios": [3, 2, 1.3]})
    for ax in (a1, a2, a3):
        _bands(ax, data_band, None, ax is a1)
    if step is not None:
        a1.semilogx(step.omega, _db(step.values), color="0.55", lw=0.6, label=step.label or "step ETFE")
        a2.semilogx(step.omega, np.degrees(np.angle(step.values)), color="0.55", lw=0.6)
    a1.semilogx(data.omega, _db(data.values), ".", ms=4, color="C0", label=data.label or "H1 data")
    a1.semilogx(fit_omega, _db(fit_values), color="C3", lw=1.4, label=fit_label)
    a2.semilogx(data.omega, np.degrees(np.angle(data.values)), ".", ms=4, color="C0")
    a2.semilogx(fit_omega, np.degrees(np.angle(fit_values)), color="C3", lw=1.4)
    if data.coherence is not None:
        a3.semilogx(data.omega, data.coherence, ".", ms=4, color="C0", label="coherence (H1)")
    if min_coherence is not None:
        a3.axhline(min_coherence, color="k", ls="--", lw=0.9, label=f"fit threshold {min_coherence:g}")
    a1.set_ylabel("|R| [dB]")
    a2.set_ylabel("phase R [deg]")
    a2.set_ylim(-200, 200)
    a2.set_yticks([-180, -90, 0, 90, 180])
    a3.set_ylabel("coherence")
    a3.set_ylim(0, 1.05)
    a3.set_xlabel("frequency ω [rad/s]")
    lo, hi = min(fit_omega[0], data.omega[0]), max(fit_omega[-1], data.omega[-1])
    for ax in (a1, a2, a3):
        ax.grid(True, which="major", alpha=0.35)
        ax.set_xlim(lo, hi)
        log_axis(ax, lo, hi)
    a1.legend(loc="best", fontsize=7)
    a3.legend(loc="lower left", fontsize=7)
    return _finish(fig, path, title, subtitle)


def response_plot(path, t, curves: dict, *, ylabel: str, title: str = "", subtitle: str = "", reference=None,
                  onset: float | None = None):
    """Time responses (t [s]) of named signals, with an optional reference and onset mark."""
    fig, ax = plt.subplots(figsize=(7.2, 4.6))
    if reference is not None:
        ax.plot(t, reference, color="0.6", lw=1.0, label="command")
    styles = ["-", "--", ":", "-."]
    for k, (label, y) in enumerate(curves.items()):
        ax.plot(t[: len(y)], y, styles[k % 4], lw=1.4, label=label)
    if onset is not None:
        ax.axvline(onset, color="k", lw=0.8, ls=":", label=f"onset {onset:g} s")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return _finish(fig, path, title, subtitle, fontsize=9)


def disturbance_plot(path, runs: dict, *, onset: float, zoom: float = 3.0, title: str = "", subtitle: str = "",
                     ylabel: str = "joint 3 deviation [rad]", magnify: float = 0.2):
    """Fig. 9: ``runs`` {label: (t, e, metrics)} with ``metrics`` a SettledMetrics-like object
    (``settling_time``, ``peak``). Top left: the first ``zoom`` s after the onset, every design.
    Top right: the same, magnified to the designs whose peak is below ``magnify`` × the largest.
    Bottom: each whole record on a log time axis from the onset, its settling time (2 % band)
    marked ○."""
    fig = plt.figure(figsize=(11.0, 8.4))
    gs = fig.add_gridspec(2, 2)
    a1, a3, a2 = fig.add_subplot(gs[0, 0]), fig.add_subplot(gs[0, 1]), fig.add_subplot(gs[1, :])
    top = max(m.peak for _, _, m in runs.values())
    small = [k for k, (_, _, m) in runs.items() if m.peak < magnify * top]
    for (label, (t, e, m)), (c, ls) in zip(runs.items(), design_styles(len(runs))):
        keep = t <= onset + zoom
        a1.plot(t[keep], e[keep], color=c, ls=ls, lw=1.3, label=label)
        if label in small:
            a3.plot(t[keep], 1e3 * e[keep], color=c, ls=ls, lw=1.3, label=label)
        after = t > onset
        a2.semilogx(t[after] - onset, e[after], color=c, ls=ls, lw=1.3, label=label)
        ts = m.settling_time
        i = min(np.searchsorted(t, onset + ts), t.size - 1)
        a2.plot([max(ts, t[1] - t[0])], [e[i]], "o", color=c, ms=6, mfc="none")
    for ax in (a1, a3):
        ax.axvline(onset, color="k", lw=0.9, ls=":", label=f"disturbance onset {onset:g} s")
        ax.set_xlabel("time [s]")
    a1.set_ylabel(ylabel)
    a1.set_title(f"first {zoom:g} s, every design", fontsize=9)
    a3.set_ylabel(ylabel.replace("[rad]", "[mrad]"))
    a3.set_title(f"magnified: the designs with a peak below {magnify:g} × the largest", fontsize=9)
    a2.set_xlabel("time after the onset [s] (log)")
    a2.set_ylabel(ylabel)
    a2.set_xlim(1e-2, None)
    a2.set_title("whole records (each run lasts until it has settled); ○ = within 2 % of its peak from here on",
                 fontsize=9)
    for ax in (a1, a2, a3):
        ax.grid(True, which="both", alpha=0.3)
    a1.legend(loc="best", fontsize=7)
    if small:
        a3.legend(loc="best", fontsize=7)
    return _finish(fig, path, title, subtitle)


def violation_plot(path, t, deviation, torque, *, tau_max: float, onset: float, zoom=None, title: str = "",
                   subtitle: str = "", zoom_note: str = ""):
    """Fig. 11, 13: deviation [mrad] and motor torque [Nm] on separate axes over the whole
    run, and a zoom (``zoom`` = (t0, t1) [s]) with both, where the oscillation's period and
    amplitude can be read."""
    n = 3 if zoom is not None else 2
    fig, axes = plt.subplots(n, 1, figsize=(7.2, 2.6 * n + 1.2))
    a1, a2 = axes[0], axes[1]
    a1.plot(t, 1e3 * deviation, color="C0", lw=1.0)
    a1.set_ylabel("joint 3 deviation [mrad]")
    a2.plot(t, torque, color="C1", lw=0.4)
    if np.max(np.abs(torque)) > 0.5 * tau_max:
        for s in (-1, 1):
            a2.axhline(s * tau_max, color="k", ls="--", lw=0.8)
        a2.set_ylabel(f"joint 3 torque [Nm]\n(limit ±{tau_max:g}, dashed)")
    else:
        a2.set_ylabel(f"joint 3 torque [Nm]\n(limit ±{tau_max:g}, off scale)")
    for ax in (a1, a2):
        ax.axvline(onset, color="k", lw=0.8, ls=":")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("time [s]")
    a1.text(onset, a1.get_ylim()[1], f" onset {onset:g} s", va="top", fontsize=7)
    if zoom is not None:
        a1.axvspan(*zoom, color="0.85", zorder=0)
        a3 = axes[2]
        k = (t >= zoom[0]) & (t <= zoom[1])
        # about their means over the zoom, so an oscillation far smaller than the level shows
        dm, tm = float(np.mean(deviation[k])), float(np.mean(torque[k]))
        a3.plot(t[k], 1e6 * (deviation[k] - dm), ".-", color="C0", lw=1.0, ms=3)
        a3.set_ylabel(f"deviation − {1e3 * dm:.3f} mrad\n[µrad]", color="C0")
        b3 = a3.twinx()
        big = float(np.ptp(torque[k])) > 1.0  # a limit cycle at the torque limit: Nm, else mNm
        b3.plot(t[k], (1.0 if big else 1e3) * (torque[k] - tm), ".-", color="C1", lw=0.8, ms=3)
        b3.set_ylabel(f"torque − {tm:.3f} Nm\n[{'Nm' if big else 'mNm'}]", color="C1")
        a3.set_xlabel("time [s] (zoom; dots are the 400 µs samples)")
        a3.grid(True, alpha=0.3)
        a3.set_title(zoom_note or f"zoom {zoom[0]:g}–{zoom[1]:g} s", fontsize=8)
    return _finish(fig, path, title, subtitle, fontsize=9)


def bar_plot(path, labels, values, *, ylabel: str, title: str = "", subtitle: str = "", log: bool = False):
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.bar(range(len(values)), values)
    ax.set_xticks(range(len(values)), labels, rotation=30, ha="right", fontsize=8)
    if log:
        ax.set_yscale("log")
    ax.set_ylabel(ylabel)
    ax.grid(True, axis="y", alpha=0.3)
    return _finish(fig, path, title, subtitle)
