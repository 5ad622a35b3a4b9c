"""What the header of an export states about the design: the claim, in values the exporter has
checked or computed, never in text read from a file.

:func:`design_claim` takes a :class:`~qsynth.synth.Design` (which must be accepted), a
:class:`~qsynth.codegen.design_verify.VerifiedDesign` or the dict of ``qsynth design --json``
(re-verified first); :func:`check_design_q` refuses a claim whose Q is not the controller's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qsynth.codegen.design_file import origin_text
from qsynth.codegen.design_verify import VerifiedDesign, verify_design
from qsynth.controller.twodof import TwoDOFController
from qsynth.core.errors import ExportError
from qsynth.core.lti import as_ss, freqresp, zpk_string

__all__ = ["Claim", "design_claim", "check_design_q", "Q_MATCH_TOL"]


#: Largest relative difference of Q on a frequency grid accepted between ``design.Q`` and the
#: controller's Q, so that the header does not certify a Q the code does not run.
Q_MATCH_TOL = 1e-8


@dataclass(frozen=True)
class Claim:
    """What the header states about the design, in values the exporter has checked or computed."""

    method: str
    status: str
    order: int
    zpk: str
    rs_norm: float
    exact: bool
    bound: float
    against: tuple  #: lines naming what the certificate is against
    Q: object  #: the design's Q, compared with the controller's


def _time_base_text(Ts) -> str:
    """``"continuous"`` or ``"discrete, Ts = … s"``."""
    return "continuous" if Ts is None else f"discrete, Ts = {Ts:g} s"


def design_claim(design, description) -> Claim | None:
    """The header's claim of a Design, a :class:`VerifiedDesign` or the dict of ``qsynth design --json``
    (which is re-verified: :func:`qsynth.codegen.design_verify.verify_design`); None for no design.

    ``description`` (the export's free text) only changes how a Design's line names its R.

    Raises
    ------
    ExportError
        A design of another type, a Design that is not accepted, or a dict that fails re-verification.
    """
    if design is None:
        return None
    if isinstance(design, dict):
        design = verify_design(design)
    if isinstance(design, VerifiedDesign):
        v = design
        against = [f"recomputed on export for this Q against the design file's {len(v.checks)} model"
                   f"{'s' if len(v.checks) > 1 else ''} of R ({_time_base_text(v.Ts)}):"]
        for m, o in zip(v.checks, v.origins):
            what = f"rational, order {m.order}" if m.kind == "rational" else \
                f"frequency data with a stable rational fit of order {m.order}"
            against.append(f"{m.label} = {origin_text(o)}; {what}; ||R Q||inf = {m.norm:.4f}")
        return Claim(v.method, v.status, v.order, zpk_string(v.Q), v.rs_norm, v.exact, v.bound, tuple(against), v.Q)
    from qsynth.synth import Design

    if not isinstance(design, Design):
        raise ExportError(f"design must be a Design, a VerifiedDesign or the dict of 'qsynth design --json', got a "
                          f"{type(design).__name__}")
    if not design.accepted:
        raise ExportError(f"the design has status {design.status!r} and is not accepted (its ‖RQ‖∞ certificate does "
                          "not hold); refusing to export it")
    against = "the design problem's R (see Context)" if description else "the design problem's R"
    return Claim(design.method, design.status, int(design.order), design.zpk, float(design.rs_norm),
                  bool(design.rs_exact), float(design.bound), (f"against R = {against};",), design.Q)


def check_design_q(controller: TwoDOFController, Qd) -> None:
    """Refuse (ExportError) a design's Q that differs from the controller's Q by more than
    :data:`Q_MATCH_TOL` (relative, on a grid up to 0.9 × Nyquist) or has another time base."""
    Qc = as_ss(controller.Q)
    Qd = as_ss(Qd)
    if (Qc.dt or 0) != (Qd.dt or 0):
        raise ExportError(f"the design's Q has dt = {Qd.dt!r} but the controller's Q has dt = {Qc.dt!r}")
    top = np.pi / controller.Ts
    w = np.geomspace(top * 1e-6, top * 0.9, 200)
    a, b = freqresp(Qc, w), freqresp(Qd, w)
    err = float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))
    if not err <= Q_MATCH_TOL:
        raise ExportError(f"the design's Q differs from the controller's Q by {err:.3g} (relative, on "
                          f"{w[0]:.3g}…{w[-1]:.3g} rad/s): the header would certify a Q the code does not run")
