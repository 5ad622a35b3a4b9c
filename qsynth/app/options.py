"""The options of each subcommand, typed: one frozen record per subcommand.

:func:`options_from_args` builds them from the parsed command line (after the cheap checks of
:mod:`qsynth.app.checks`); the commands take these records, never the argparse namespace.
Standard library only: the command line builds them before any numerical import.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, fields
from pathlib import Path

__all__ = ["ReproduceOptions", "DesignOptions", "IdentifyOptions", "CampaignOptions", "ExportOptions",
           "SilOptions", "Options", "options_from_args"]


def _method_options(method: str, order: int | None, cutoff: float | None, gain: float | None = None) -> dict:
    """The synthesizer's keyword options that were given: cutoff and gain for the paper's
    method, the order for the others (the command line refuses the other combinations)."""
    if method == "paper":
        return {k: v for k, v in (("cutoff", cutoff), ("gain", gain)) if v is not None}
    return {} if order is None else {"order": order}


@dataclass(frozen=True)
class ReproduceOptions:
    """``qsynth reproduce``: the report folder, whether to run the short version, and the worker
    processes (None: the default of :func:`qsynth.jobs.pool.default_workers`)."""

    out: Path
    quick: bool
    workers: int | None = None


@dataclass(frozen=True)
class DesignOptions:
    """``qsynth design``: the axis, the PID gains, where R comes from, the synthesizer and the output.

    The names and units are the command line's (``qsynth design --help``): the plant ``kt``,
    ``J``, ``B`` or ``plant_tf`` ("num;den"); the gains ``kp``, ``ki``, ``kv``, ``tau_d`` and the
    factor time constant ``tau``; R from ``r_data`` / ``r_model`` files or from the perturbed
    plant (``inertia``, ``damping``: None for the defaults 1.6, 1.2; ``delay`` [s], ``pade``), with
    ``r_outside`` the stated bound on |R| outside the data's band (None: none stated);
    the synthesizer ``method`` with ``order`` / ``cutoff`` / ``gain`` (None: the method's
    default), ``margin``, ``ts``, ``continuous``, ``objective`` ("output", "input-disturbance" or
    ("sum", alpha)), ``dc`` (None: observer when ``ki`` = 0, else auto), ``settle`` ("pid", seconds or None),
    ``noise_factor`` (None: no bound), ``noise_corner``; the output
    ``json`` and ``bode`` (a PNG path or None).
    """

    kt: float
    J: float
    B: float
    plant_tf: str | None
    kp: float
    ki: float
    kv: float
    tau_d: float
    tau: float
    inertia: float | None
    damping: float | None
    delay: float
    pade: int
    r_data: tuple[Path, ...]
    r_model: tuple[Path, ...]
    r_outside: float | None
    method: str
    order: int | None
    cutoff: float | None
    gain: float | None
    margin: float
    ts: float
    continuous: bool
    objective: str | tuple
    dc: str | None
    settle: str | float | None
    noise_factor: float | None
    noise_corner: float | None
    json: bool
    bode: Path | None
    slow_mode: bool = False

    @property
    def dc_mode(self) -> str:
        """The DC condition: as given; else "observer" for the optimizing methods when the PID has
        no integral action (Ki = 0), so the observer supplies it, and "auto" otherwise — also for
        the paper's algorithm, whose single gain (step 2c) cannot hold a DC condition."""
        if self.dc is not None:
            return self.dc
        return "observer" if self.ki == 0 and self.method != "paper" else "auto"

    @property
    def synth_options(self) -> dict:
        """Keyword options of :func:`qsynth.synth.synthesize` for :attr:`method`."""
        opts = _method_options(self.method, self.order, self.cutoff, self.gain)
        return {**opts, "slow_mode": True} if self.slow_mode else opts


@dataclass(frozen=True)
class IdentifyOptions:
    """``qsynth identify``: the record, its period, the estimate, the fit and the output folder."""

    record: Path
    ts: float
    excitation: str
    nperseg: int | None
    fit_order: int
    min_coherence: float
    continuous: bool
    out: Path
    accept_fit: bool


@dataclass(frozen=True)
class CampaignOptions:
    """``qsynth campaign``: the draw, the design, the engine and the output folder."""

    n: int
    out: Path
    seed: int
    redesign: bool
    models: str
    method: str
    order: int | None
    cutoff: float | None
    workers: int
    cluster: str | None
    scheduler: str | None
    resume: bool
    force: bool

    @property
    def synth_options(self) -> dict:
        """Keyword options of :func:`qsynth.synth.synthesize` for :attr:`method`."""
        return _method_options(self.method, self.order, self.cutoff)


@dataclass(frozen=True)
class ExportOptions:
    """``qsynth export``: the C folder, the design file (None: the reproduce job's joint-3
    design), the C prefix, the number of test vectors (None: the default), ``quick`` and the
    actuator limit ``u_max`` (None: none)."""

    c: Path
    design: Path | None
    name: str
    vectors: int | None
    quick: bool
    u_max: float | None = None


@dataclass(frozen=True)
class SilOptions:
    """``qsynth sil``: the design file (None: the reproduce job's joint-3 design), the folder to keep
    the export and libraries in (None: a temporary one) and ``quick``."""

    design: Path | None
    out: Path | None
    quick: bool


Options = ReproduceOptions | DesignOptions | IdentifyOptions | CampaignOptions | ExportOptions | SilOptions

_BY_COMMAND = {"reproduce": ReproduceOptions, "design": DesignOptions, "identify": IdentifyOptions,
               "campaign": CampaignOptions, "export": ExportOptions, "sil": SilOptions}


def options_from_args(args: argparse.Namespace) -> Options:
    """The options record of the parsed subcommand (a repeatable option given no time: ``()``)."""
    cls = _BY_COMMAND[args.command]
    repeatable = {"r_data", "r_model"}
    return cls(**{f.name: tuple(getattr(args, f.name) or ()) if f.name in repeatable else getattr(args, f.name)
                  for f in fields(cls)})
