"""Re-verification of a design file: its Q against the deviation models it records, before the
Q is turned into code.

:func:`verify_design` rebuilds each model with
:func:`~qsynth.models.deviation_model.deviation_model` (the constructor of the design problem, given the
recorded fit; :func:`qsynth.codegen.design_file.read_r_models`), recomputes ‖R_k Q‖∞ for the file's Q
by every route the certificate has (exact, Hamiltonian, on a rational model; for frequency data
also on the data with the coherence radius, outside the band and at unresolved peaks) and the
order of Q, and compares them with what the file claims. A file without ``R_models`` is refused
with the advice to re-run ``qsynth design --json``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control as ct

from qsynth.codegen.design_file import MAX_Q_STATES, read_q, read_r_models
from qsynth.codegen.design_json import json_number, shown
from qsynth.core.errors import ExportError, QsynthError
from qsynth.synth import METHODS
from qsynth.synth.status import DESIGN_STATUSES

__all__ = ["verify_design", "VerifiedDesign", "NORM_RTOL", "ACCEPTED_STATUSES", "METHOD_NAMES"]


#: Largest relative difference between a recorded ‖R_k Q‖∞ and the one recomputed on export: the
#: file holds the same matrices as the design (JSON writes floats exactly), so the two agree to
#: rounding of the same computation (measured: equal).
NORM_RTOL = 1e-6
#: Statuses of an accepted design (:data:`qsynth.synth.status.DESIGN_STATUSES`: feasible, optimal, trivial).
ACCEPTED_STATUSES = tuple(sorted(str(s) for s in DESIGN_STATUSES))
#: Method names a design file may carry (the synthesizers of :data:`qsynth.synth.METHODS`).
METHOD_NAMES = tuple(METHODS)


@dataclass(frozen=True)
class VerifiedDesign:
    """A design file's Q with the certificate recomputed on export (every value typed).

    Attributes
    ----------
    method, status : str
        One of :data:`METHOD_NAMES`, one of :data:`ACCEPTED_STATUSES`.
    order : int
        States of Q (the file's ``order``, checked).
    Q : control.StateSpace
    rs_norm, peak_frequency : float
        max_k ‖R_k Q‖∞ recomputed, and where it peaks [rad/s].
    bound : float
    exact : bool
        Every model rational (the norm is a Hamiltonian value).
    checks : tuple of ModelCheck
        Per model, recomputed.
    origins : tuple of dict
        Per model, the checked origin record.
    Ts : float or None
        The time base of Q and of the models (None: continuous).
    """

    method: str
    status: str
    order: int
    Q: ct.StateSpace
    rs_norm: float
    peak_frequency: float
    bound: float
    exact: bool
    checks: tuple
    origins: tuple
    Ts: float | None


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= NORM_RTOL * max(abs(a), abs(b), 1e-300)


def _claims(doc: dict, where: str) -> tuple[str, str, int, float, float, bool]:
    """The file's own verdict, checked before any computation."""
    acc = doc.get("accepted")
    if acc is not True:
        raise ExportError(f"{where} is not accepted ('accepted' = {shown(acc)}, not the JSON boolean true; status "
                          f"{shown(doc.get('status'))}): its certificate does not hold, refusing to export it")
    if "usable" in doc and doc["usable"] is not True:
        raise ExportError(f"{where} has 'usable' = {shown(doc['usable'])}, not the JSON boolean true (the design "
                          "command found it not usable); refusing to export it")
    status = doc.get("status")
    if not (isinstance(status, str) and status in ACCEPTED_STATUSES):
        raise ExportError(f"{where} has status {shown(status)}, not one of {', '.join(ACCEPTED_STATUSES)}; "
                          "refusing to export it")
    method = doc.get("method")
    if not (isinstance(method, str) and method in METHOD_NAMES):
        raise ExportError(f"{where} has method {shown(method)}, not one of {', '.join(METHOD_NAMES)}")
    order = doc.get("order")
    if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= MAX_Q_STATES:
        raise ExportError(f"{where} has order {shown(order)}, not an integer from 0 to {MAX_Q_STATES}")
    bound = json_number(doc.get("bound"), f"{where} 'bound'", low=0.0, low_open=True)
    if bound > 1:
        raise ExportError(f"{where} has bound {bound:.10g} above 1: the small-gain condition needs ‖RQ‖∞ < 1")
    rs = json_number(doc.get("rs_norm"), f"{where} 'rs_norm'", low=0.0)
    exact = doc.get("rs_norm_exact")
    if not isinstance(exact, bool):
        raise ExportError(f"{where} has rs_norm_exact = {shown(exact)}, not a JSON boolean")
    return method, status, order, bound, rs, exact


def verify_design(doc: dict, where: str = "the design") -> VerifiedDesign:
    """Re-certify a design file (the dict of ``qsynth design --json``) for its own Q.

    In order: the file's verdict (``accepted`` the JSON boolean true, ``usable`` true when
    present, an accepted status, a known method, an integer order, a bound in (0, 1]), Q from
    ``controller`` (at most :data:`~qsynth.codegen.design_file.MAX_Q_STATES` states) with exactly ``order`` states, the
    recorded models (:func:`qsynth.codegen.design_file.read_r_models`), then ‖R_k Q‖∞ recomputed per model: each must hold
    (≤ bound, the certificate's test) and be below 1, and the maximum must match ``rs_norm``,
    the certificate's ``norm`` and each recorded model norm within :data:`NORM_RTOL`.

    Raises
    ------
    ExportError
        Naming the first field that fails and its values.
    """
    if not isinstance(doc, dict):
        raise ExportError(f"{where} must be a JSON object, got {type(doc).__name__}")
    method, status, order, bound, rs_file, exact_file = _claims(doc, where)
    c = doc.get("controller")
    if not isinstance(c, dict):
        raise ExportError(f"{where} has no 'controller' field (plant, gains, Q): write it with 'qsynth design --json' "
                          "of this version")
    Q = read_q(c, f"{where} controller")
    if Q.nstates != order:
        raise ExportError(f"{where} has order {order} but its Q (controller['Q']) has {Q.nstates} states: the file's Q "
                          "is not the one its certificate was computed for; refusing to export it")
    dt = float(Q.dt or 0.0)
    Ts = dt if dt > 0 else None
    if Ts is not None and "Ts" in c:
        ts_c = json_number(c["Ts"], f"{where} controller['Ts']", low=0.0, low_open=True)
        if abs(Ts - ts_c) > 1e-15 * ts_c:
            raise ExportError(f"{where}: Q has dt = {Ts:g} s but the controller's Ts is {ts_c:g} s")
    models, origins = read_r_models(doc, where, Ts)
    Qv = Q if Q.nstates or Ts is None else ct.ss([], [], [], Q.D, Ts)
    try:
        checks = tuple(m.check(Qv, bound) for m in models)
    except QsynthError as exc:
        raise ExportError(f"{where}: ‖R Q‖∞ cannot be recomputed: {exc}") from exc
    worst = max(checks, key=lambda m: m.norm)
    norm = float(worst.norm)
    exact = all(m.data is None for m in models)
    for k, m in enumerate(checks):
        if not (m.holds and m.norm < 1):
            raise ExportError(f"{where}: ‖R Q‖∞ recomputed against R_models[{k}] is {m.norm:.10g} at "
                              f"{m.peak_frequency:.4g} rad/s, not below the bound {bound:.10g}; refusing to export it")
    if not _close(norm, rs_file):
        raise ExportError(f"{where} has rs_norm = {rs_file:.10g} but ‖R Q‖∞ recomputed from its Q and R_models is "
                          f"{norm:.10g} (relative difference above {NORM_RTOL:g}): the file's Q is not the one its "
                          "certificate was computed for; refusing to export it")
    if exact != exact_file:
        raise ExportError(f"{where} has rs_norm_exact = {str(exact_file).lower()} but its R_models make the norm "
                          f"{'exact' if exact else 'a bound from data'}; refusing to export it")
    cert = doc.get("certificate")
    if cert is not None:
        if not isinstance(cert, dict) or cert.get("accepted") is not True:
            raise ExportError(f"{where} has a certificate that is not accepted ('certificate' 'accepted' = "
                              f"{shown(cert.get('accepted') if isinstance(cert, dict) else cert)})")
        c_norm = json_number(cert.get("norm"), f"{where} certificate 'norm'", low=0.0)
        if not _close(norm, c_norm):
            raise ExportError(f"{where} has certificate norm {c_norm:.10g} but ‖R Q‖∞ recomputed is {norm:.10g}; "
                              "refusing to export it")
        c_models = cert.get("models")
        if not isinstance(c_models, list) or len(c_models) != len(checks):
            raise ExportError(f"{where}: the certificate lists {len(c_models) if isinstance(c_models, list) else 'no'} "
                              f"models but R_models has {len(checks)}")
        for k, (cm, m) in enumerate(zip(c_models, checks)):
            v = json_number(cm.get("norm") if isinstance(cm, dict) else cm, f"{where} certificate models[{k}] 'norm'")
            if not _close(m.norm, v):
                raise ExportError(f"{where}: the certificate gives ‖R Q‖∞ = {v:.10g} for model {k + 1}, recomputed "
                                  f"{m.norm:.10g}; refusing to export it")
    return VerifiedDesign(method=method, status=status, order=order, Q=Q, rs_norm=norm,
                          peak_frequency=float(worst.peak_frequency), bound=bound, exact=exact, checks=checks,
                          origins=tuple(origins), Ts=Ts)
