"""``qsynth identify``: R of a recorded (xi, beta) CSV as frequency data and as a stable rational model.

:func:`run_identify` estimates R (H1 with Welch averaging, or the ETFE of a step record), fits
the rational model (in z at the record's period unless ``continuous``) and writes both files as
one set; :func:`identify_text` is what the command prints.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qsynth.app.options import IdentifyOptions
from qsynth.core.data_files import read_record, write_files, write_frequency_data, write_model
from qsynth.core.errors import DataError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import FIT_ERROR_MAX
from qsynth.core.lti import zpk_string
from qsynth.models.deviation_estimate import estimate_deviation, estimate_deviation_step
from qsynth.models.rational_fit import RationalFit, fit_rational

__all__ = ["IdentifyResult", "run_identify", "identify_text", "identify_command"]


@dataclass(frozen=True)
class IdentifyResult:
    """What ``qsynth identify`` estimated, fitted and wrote.

    Attributes
    ----------
    record : Path
    n_samples : int
        Rows of the record.
    Ts : float
        Its sampling period [s].
    data : FrequencyData
        The estimate of R (written to ``frequency_data``).
    fit : RationalFit
        The rational model (written to ``model``).
    fit_ts : float or None
        The fit's time base (None: continuous).
    error_limit : float
        The largest max relative fit error written without ``--accept-fit``.
    frequency_data, model : Path
        The files written.
    """

    record: Path
    n_samples: int
    Ts: float
    data: FrequencyData
    fit: RationalFit
    fit_ts: float | None
    error_limit: float
    frequency_data: Path
    model: Path


def run_identify(opts: IdentifyOptions) -> IdentifyResult:
    """Estimate, fit and write R (module docstring); nothing is written when the fit is refused."""
    xi, beta = read_record(opts.record)
    if opts.excitation == "step":
        fd = estimate_deviation_step(xi, beta, opts.ts)
    else:
        fd = estimate_deviation(xi, beta, opts.ts, nperseg=opts.nperseg)
    if not 0 <= opts.min_coherence < 1:
        raise DataError(f"--min-coherence = {float(opts.min_coherence):g} must lie in [0, 1)")
    out_dir = Path(opts.out)
    # the record is sampled at Ts: R is fitted in z (valid to Nyquist) unless --continuous
    fit_ts = None if opts.continuous else opts.ts
    fit = fit_rational(fd, opts.fit_order, min_coherence=opts.min_coherence, Ts=fit_ts)
    if fit.rel_error > FIT_ERROR_MAX and not opts.accept_fit:
        raise DataError(f"the rational fit of order {fit.order} has max relative error {fit.rel_error:.3g} against the "
                        f"{fit.n_points} coherent points (rms {fit.rms_rel_error:.3g}), above {FIT_ERROR_MAX:g}; nothing "
                        f"was written: try another --fit-order, or --accept-fit to write it")
    # one consistent set: both files written to temporary files, then renamed over the old ones
    csv_path, model_path = write_files({
        out_dir / "R.csv": lambda p: write_frequency_data(p, fd),
        out_dir / "R_model.json": lambda p: write_model(p, fit.model, order=fit.order, rel_error=fit.rel_error,
                                                        band_rad_s=list(fit.band), source=str(opts.record)),
    })
    return IdentifyResult(opts.record, int(xi.size), opts.ts, fd, fit, fit_ts, FIT_ERROR_MAX, csv_path, model_path)


def identify_text(result: IdentifyResult) -> str:
    """The result as ``qsynth identify`` prints it (lines joined by newlines, no final one)."""
    fd, fit, n, Ts = result.data, result.fit, result.n_samples, result.Ts
    coh = "none (single record)" if fd.coherence is None else f"median {np.median(fd.coherence):.3f}"
    limit = result.error_limit
    accepted = "" if fit.rel_error <= limit else f" (above {limit:g}: written because of --accept-fit)"
    where = "in s" if result.fit_ts is None else f"in z (Ts = {result.fit_ts:g} s)"
    return "\n".join([
        f"record        {result.record}: {n} samples at Ts = {Ts:g} s ({n * Ts:g} s)",
        f"estimate      {len(fd)} frequencies {fd.omega[0]:.4g}–{fd.omega[-1]:.4g} rad/s, coherence {coh}",
        f"fit           {where}, order {fit.order}, error against the {fit.n_points} coherent points: max relative "
        f"{fit.rel_error:.3g}, rms {fit.rms_rel_error:.3g}, on {fit.band[0]:.4g}–{fit.band[1]:.4g} rad/s{accepted}",
        f"              {zpk_string(fit.model)}",
        f"wrote         {result.frequency_data} and {result.model} (use with 'qsynth design --r-data' or '--r-model')",
    ])


def identify_command(opts: IdentifyOptions) -> IdentifyResult:
    """Run ``qsynth identify`` and print what it wrote."""
    result = run_identify(opts)
    print(identify_text(result))
    return result
