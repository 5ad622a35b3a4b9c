"""The LTI toolbox of qsynth in one namespace (``qs.lti``): SISO systems, frequency responses, norms.

Everything is SISO; continuous systems (dt = 0) are evaluated at ``s = jω``, discrete ones
(dt = Ts) on the unit circle at ``z = e^{jωTs}``, ω in (0, π/Ts]. The names are defined in

* :mod:`qsynth.core.systems` — conversion (:func:`as_ss`), time base, finiteness, stability
  and properness checks, inverse, minimal realization, zeros/poles/gain forms;
* :mod:`qsynth.core.frequency_response` — frequency grids, quadrature weights,
  :func:`freqresp`;
* :mod:`qsynth.core.norms` — exact and gridded H∞ and H2 norms (and their conventions);
* :mod:`qsynth.core.defaults`, :mod:`qsynth.core.limits` — the sampling period of the paper's
  controller (:data:`DEFAULT_TS`, one object wherever it is read) and its one validator
  (:func:`sampling_period`), in modules the command line reads before any numerical import.
"""

from __future__ import annotations

from qsynth.core.frequency_response import freqresp, log_grid, quadrature_weights
from qsynth.core.limits import DEFAULT_TS, sampling_period
from qsynth.core.norms import HinfNorm, grid_h2, grid_hinf, h2_norm, hinf_norm
from qsynth.core.systems import (
    STABILITY_TOL,
    as_ss,
    is_discrete,
    is_stable,
    minreal,
    relative_degree,
    require_finite,
    require_proper,
    require_stable,
    ss_inverse,
    timebase,
    zpk_discrete,
    zpk_string,
    zpk_tf,
)

__all__ = [
    "HinfNorm",
    "DEFAULT_TS",
    "as_ss",
    "is_discrete",
    "timebase",
    "freqresp",
    "log_grid",
    "sampling_period",
    "quadrature_weights",
    "hinf_norm",
    "h2_norm",
    "grid_hinf",
    "grid_h2",
    "is_stable",
    "relative_degree",
    "require_stable",
    "require_proper",
    "ss_inverse",
    "minreal",
    "zpk_string",
    "zpk_discrete",
    "zpk_tf",
    "STABILITY_TOL",
    "require_finite",
]
