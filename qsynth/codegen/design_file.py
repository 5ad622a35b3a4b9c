"""The design file of ``qsynth design --json`` as ``qsynth export`` reads it: the record that lets
an export re-verify the certificate of the Q it turns into code.

Besides the printed results, the file holds

* ``controller``: what rebuilds the discrete controller, the plant (``Kt, J, B`` or
  ``plant_tf``), the PID gains, τ, ``Ts`` and Q as a state space with its ``dt`` (``dt = 0``: a
  continuous Q);
* ``R_models``: the deviation models the certificate is checked against, one record per model
  of the design problem and in its order,

  - ``{"kind": "rational", "label", "model": {"dt", "A", "B", "C", "D"}, "origin"}``;
  - ``{"kind": "data+fit", "label", "fit": {"dt", "A", "B", "C", "D"}, "data": {"omega_rad_s",
    "re", "im", "coherence", "averages"}, "r_outside", "unresolved_factor", "origin"}``: the
    frequency data themselves are embedded, not only named, so that the file certifies on its
    own wherever it is copied (``qsynth identify`` writes a few thousand points at most; a file
    with more than :data:`MAX_DATA_POINTS` is refused), with the stable rational fit the design
    used;

  ``origin`` says where a model came from, in typed fields: ``{"kind": "perturbed plant",
  "inertia", "damping", "delay_s", "pade", "sampled_ts"}`` or ``{"kind": "frequency data" or
  "model file", "path", "sha256"}`` (the SHA-256 of the file the design read);
* ``margin`` and ``bound`` (= 1 − margin).

:func:`verify_design` re-certifies a file: it rebuilds each model with
:func:`~qsynth.models.deviation_model.deviation_model` (the constructor of the design problem, given the
recorded fit), recomputes ‖R_k Q‖∞ for the file's Q by every route the certificate has (exact,
Hamiltonian, on a rational model; for frequency data also on the data with the coherence
radius, outside the band and at unresolved peaks) and the order of Q, and compares them with what
the file claims. A file written before ``R_models`` existed is refused with the advice to
re-run ``qsynth design --json``.

The sizes read from a file are bounded before any computation: :data:`MAX_Q_STATES`,
:data:`MAX_R_STATES`, :data:`MAX_R_MODELS`, :data:`MAX_DATA_POINTS` and
:data:`MAX_DESIGN_FILE_BYTES`.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from qsynth.core.errors import ExportError, QsynthError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import ORDER_RANGES
from qsynth.synth import METHODS
from qsynth.synth.status import DESIGN_STATUSES

__all__ = ["verify_design", "VerifiedDesign", "load_design_file", "read_q", "json_number", "json_matrix",
           "r_models_record", "file_origin", "perturbed_origin", "origin_text", "file_sha256", "MAX_Q_STATES",
           "MAX_R_STATES", "MAX_R_MODELS", "MAX_DATA_POINTS", "MAX_DESIGN_FILE_BYTES", "NORM_RTOL",
           "ACCEPTED_STATUSES", "METHOD_NAMES"]

#: Largest state dimension of Q read from a design file: twice the highest order a qsynth
#: synthesizer produces (the convex program's 64 basis functions, :data:`qsynth.core.limits.ORDER_RANGES`).
MAX_Q_STATES = 2 * max(hi for _, hi in ORDER_RANGES.values())
#: Largest state dimension of a recorded deviation model (a rational R or the fit of data); the
#: models qsynth builds have a few tens of states (plant, factors, Padé delay ≤ 12, fits ≤ 12).
MAX_R_STATES = 256
#: Largest number of deviation models in one file.
MAX_R_MODELS = 64
#: Largest number of frequency-data points of one recorded model.
MAX_DATA_POINTS = 200_000
#: Largest design file read [bytes].
MAX_DESIGN_FILE_BYTES = 64 * 2**20
#: Largest relative difference between a recorded ‖R_k Q‖∞ and the one recomputed on export: the
#: file holds the same matrices as the design (JSON writes floats exactly), so the two agree to
#: rounding of the same computation (measured: equal).
NORM_RTOL = 1e-6
#: Statuses of an accepted design (:data:`qsynth.synth.status.DESIGN_STATUSES`: feasible, optimal, trivial).
ACCEPTED_STATUSES = tuple(sorted(str(s) for s in DESIGN_STATUSES))
#: Method names a design file may carry (the synthesizers of :data:`qsynth.synth.METHODS`).
METHOD_NAMES = tuple(METHODS)
#: Longest path string kept in an origin record.
MAX_PATH_CHARS = 4096

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_FILE_ORIGINS = ("frequency data", "model file")


def _show(value, limit: int = 60) -> str:
    """``repr`` of a file value, on one line and shortened."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


# -- typed values of a JSON document -----------------------------------------------------------------
def json_number(value, where: str, *, low: float | None = None, low_open: bool = False) -> float:
    """``value`` as a float when it is a finite JSON number (not a string, not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ExportError(f"{where} = {_show(value)} must be a JSON number")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ExportError(f"{where} = {_show(value)} must be finite")
    if low is not None and (x <= low if low_open else x < low):
        raise ExportError(f"{where} = {x:.10g} must be {'above' if low_open else 'at least'} {low:g}")
    return x


def json_matrix(value, shape: tuple[int, int], where: str) -> np.ndarray:
    """A rows×cols matrix of JSON numbers as a float array (an empty matrix may be ``[]`` or ``[[]]``)."""
    rows, cols = shape
    if rows == 0 or cols == 0:
        if value == [] or value == [[]] or (isinstance(value, list) and all(r == [] for r in value)
                                            and len(value) == rows):
            return np.zeros(shape)
        raise ExportError(f"{where} must be an empty matrix ({rows}×{cols}), got {_show(value)}")
    if not (isinstance(value, list) and len(value) == rows
            and all(isinstance(r, list) and len(r) == cols for r in value)):
        raise ExportError(f"{where} must be a {rows}×{cols} matrix of numbers (a list of {rows} rows), "
                          f"got {_show(value)}")
    out = np.empty(shape)
    for i, r in enumerate(value):
        for j, v in enumerate(r):
            out[i, j] = json_number(v, f"{where}[{i}][{j}]")
    return out


def json_vector(value, where: str, max_len: int) -> np.ndarray:
    if not isinstance(value, list):
        raise ExportError(f"{where} must be a list of numbers, got {_show(value)}")
    if len(value) > max_len:
        raise ExportError(f"{where} has {len(value)} entries, more than the {max_len} a design file may hold")
    return np.array([json_number(v, f"{where}[{k}]") for k, v in enumerate(value)], dtype=float)


def _state_space(rec, where: str, max_states: int, what: str) -> ct.StateSpace:
    """A SISO state space ``{"dt", "A", "B", "C", "D"}`` of at most ``max_states`` states."""
    if not isinstance(rec, dict):
        raise ExportError(f"{where} must be an object with dt, A, B, C, D, got {_show(rec)}")
    for k in ("A", "B", "C", "D"):
        if k not in rec:
            raise ExportError(f"{where} has no {k!r}")
    if not isinstance(rec["A"], list):
        raise ExportError(f"{where}['A'] must be a square matrix of numbers, got {_show(rec['A'])}")
    n = len(rec["A"])
    if n > max_states:
        raise ExportError(f"{where}: {what} has {n} states, more than the {max_states} a design file may hold")
    dt = json_number(rec.get("dt", 0.0), f"{where}['dt']", low=0.0)
    A = json_matrix(rec["A"], (n, n), f"{where}['A']")
    B = json_matrix(rec["B"], (n, 1), f"{where}['B']")
    C = json_matrix(rec["C"], (1, n), f"{where}['C']")
    D = json_matrix(rec["D"], (1, 1), f"{where}['D']")
    return ct.ss(A, B, C, D, dt) if n else ct.ss([], [], [], D, dt)


def _ss_record(sys) -> dict:
    G = ct.ss(sys)
    dt = G.dt if (G.dt not in (0, None) and G.dt is not True) else 0.0
    return {"dt": float(dt), **{k: np.asarray(getattr(G, k), float).tolist() for k in "ABCD"}}


# -- reading -------------------------------------------------------------------------------------------
def _refuse_constant(name: str):
    raise ExportError(f"the design file holds the non-standard JSON constant {name}; numbers must be finite")


def load_design_file(path) -> tuple[dict, str]:
    """The JSON object of a design file, read with its size bounded and NaN/Infinity refused, and
    the SHA-256 of the bytes read.

    Raises
    ------
    ExportError
        Missing, too large or unreadable file, not UTF-8 JSON, not an object, or no ``controller`` field.
    """
    p = Path(path)
    if not p.is_file():
        raise ExportError(f"design file {str(p)!r} does not exist")
    try:
        size = p.stat().st_size
        if size > MAX_DESIGN_FILE_BYTES:
            raise ExportError(f"design file {str(p)!r} has {size} bytes, more than the {MAX_DESIGN_FILE_BYTES} "
                              "a design file may have")
        raw = p.read_bytes()
        text = raw.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ExportError(f"cannot read the design file {str(p)!r}: {exc}") from exc
    try:
        d = json.loads(text, parse_constant=_refuse_constant)
    except ExportError:
        raise
    except json.JSONDecodeError as exc:
        raise ExportError(f"design file {str(p)!r} is not JSON ({exc.msg} at line {exc.lineno})") from exc
    except ValueError as exc:  # e.g. an integer literal longer than Python converts
        raise ExportError(f"design file {str(p)!r} is not a design file: {exc}") from exc
    except RecursionError as exc:
        raise ExportError(f"design file {str(p)!r} nests too deeply to be a design file") from exc
    from qsynth.core.data_files import _depth
    from qsynth.core.limits import JSON_DEPTH_MAX

    if (depth := _depth(d)) > JSON_DEPTH_MAX:
        raise ExportError(f"design file {str(p)!r} is nested {depth} levels deep, above the {JSON_DEPTH_MAX} qsynth reads")
    if not isinstance(d, dict) or not isinstance(d.get("controller"), dict):
        raise ExportError(f"design file {str(p)!r} has no 'controller' field (plant, gains, Q): write it "
                          "with 'qsynth design --json' of this version")
    return d, hashlib.sha256(raw).hexdigest()


def read_q(controller: dict, where: str) -> ct.StateSpace:
    """Q of a design file's ``controller`` field, its size bounded by :data:`MAX_Q_STATES`."""
    if not isinstance(controller, dict) or "Q" not in controller:
        raise ExportError(f"{where} has no 'Q'")
    return _state_space(controller["Q"], f"{where}['Q']", MAX_Q_STATES, "Q")


def _data_record(rec, where: str) -> FrequencyData:
    if not isinstance(rec, dict):
        raise ExportError(f"{where} must be an object with omega_rad_s, re, im, coherence, averages")
    w = json_vector(rec.get("omega_rad_s"), f"{where}['omega_rad_s']", MAX_DATA_POINTS)
    re_ = json_vector(rec.get("re"), f"{where}['re']", MAX_DATA_POINTS)
    im = json_vector(rec.get("im"), f"{where}['im']", MAX_DATA_POINTS)
    coh = rec.get("coherence")
    coh = None if coh is None else json_vector(coh, f"{where}['coherence']", MAX_DATA_POINTS)
    avg = rec.get("averages")
    if avg is not None and (isinstance(avg, bool) or not isinstance(avg, int) or avg < 1):
        raise ExportError(f"{where}['averages'] = {_show(avg)} must be a positive integer or null")
    if not (w.size == re_.size == im.size) or (coh is not None and coh.size != w.size):
        raise ExportError(f"{where}: omega_rad_s, re, im (and coherence) must have one entry per frequency")
    try:
        return FrequencyData(w, re_ + 1j * im, coh, "", avg)
    except QsynthError as exc:
        raise ExportError(f"{where} is not valid frequency data: {exc}") from exc


def _origin(rec, where: str) -> dict:
    """An origin record with its typed fields checked (module docstring)."""
    if not isinstance(rec, dict) or not isinstance(rec.get("kind"), str):
        raise ExportError(f"{where} must be an object with a 'kind'")
    kind = rec["kind"]
    if kind == "perturbed plant":
        out = {"kind": kind}
        for k in ("inertia", "damping"):
            out[k] = json_number(rec.get(k), f"{where}[{k!r}]", low=0.0, low_open=True)
        out["delay_s"] = json_number(rec.get("delay_s"), f"{where}['delay_s']", low=0.0)
        for k in ("pade", "sampled_ts"):
            v = rec.get(k)
            if v is None:
                out[k] = None
            elif k == "pade":
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ExportError(f"{where}['pade'] = {_show(v)} must be a positive integer or null")
                out[k] = int(v)
            else:
                out[k] = json_number(v, f"{where}[{k!r}]", low=0.0, low_open=True)
        return out
    if kind in _FILE_ORIGINS:
        path, sha = rec.get("path"), rec.get("sha256")
        if not isinstance(path, str) or len(path) > MAX_PATH_CHARS:
            raise ExportError(f"{where}['path'] must be a string of at most {MAX_PATH_CHARS} characters")
        if not (isinstance(sha, str) and _SHA256.match(sha)):
            raise ExportError(f"{where}['sha256'] = {_show(sha)} must be 64 lower-case hexadecimal digits")
        return {"kind": kind, "path": path, "sha256": sha}
    raise ExportError(f"{where}['kind'] = {_show(kind)} must be 'perturbed plant', 'frequency data' or 'model file'")


def origin_text(origin: dict) -> str:
    """One line, in ASCII apart from a path, of where a model came from (from the typed fields)."""
    if origin["kind"] == "perturbed plant":
        delay = origin["delay_s"]
        how = ""
        if delay > 0:
            how = f", Pade order {origin['pade']}" if origin["pade"] is not None else ", exact"
        text = (f"perturbed plant (J x {origin['inertia']:g}, B x {origin['damping']:g}, "
                f"delay {delay * 1e3:g} ms{how})")
        if origin["sampled_ts"] is not None:
            text += f", sampled at Ts = {origin['sampled_ts']:g} s"
        return text
    return f"{origin['kind']} {origin['path']} (sha256 {origin['sha256'][:16]}...)"


# -- writing ----------------------------------------------------------------------------------------
def file_sha256(path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_origin(kind: str, path) -> dict:
    """The origin record of a model read from a file (``kind`` "frequency data" or "model file")."""
    if kind not in _FILE_ORIGINS:
        raise ExportError(f"origin kind {kind!r} must be one of {', '.join(_FILE_ORIGINS)}")
    return {"kind": kind, "path": str(path), "sha256": file_sha256(path)}


def perturbed_origin(inertia: float, damping: float, delay: float, pade: int | None, sampled_ts: float | None) -> dict:
    """The origin record of R computed from a perturbed plant (``pade`` None: the delay exact)."""
    return {"kind": "perturbed plant", "inertia": float(inertia), "damping": float(damping), "delay_s": float(delay),
            "pade": None if pade is None else int(pade),
            "sampled_ts": None if sampled_ts is None else float(sampled_ts)}


def r_models_record(problem, origins) -> list[dict]:
    """``R_models`` of a design file: every model of ``problem`` with its origin (module docstring)."""
    models = problem.models
    if len(origins) != len(models):
        raise ExportError(f"{len(origins)} origins for {len(models)} deviation models")
    out = []
    for m, origin in zip(models, origins):
        rec = {"label": m.label, "kind": m.kind}
        if m.data is None:
            rec["model"] = _ss_record(m.model)
        else:
            d = m.data
            rec["fit"] = _ss_record(m.model)
            rec["data"] = {"omega_rad_s": d.omega.tolist(), "re": d.values.real.tolist(), "im": d.values.imag.tolist(),
                           "coherence": None if d.coherence is None else d.coherence.tolist(), "averages": d.averages}
            rec["r_outside"] = None if problem.r_outside is None else float(problem.r_outside)
            rec["unresolved_factor"] = float(problem.unresolved_factor)
        rec["origin"] = origin
        out.append(rec)
    return out


# -- verification --------------------------------------------------------------------------------------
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
        raise ExportError(f"{where} is not accepted ('accepted' = {_show(acc)}, not the JSON boolean true; status "
                          f"{_show(doc.get('status'))}): its certificate does not hold, refusing to export it")
    if "usable" in doc and doc["usable"] is not True:
        raise ExportError(f"{where} has 'usable' = {_show(doc['usable'])}, not the JSON boolean true (the design "
                          "command found it not usable); refusing to export it")
    status = doc.get("status")
    if not (isinstance(status, str) and status in ACCEPTED_STATUSES):
        raise ExportError(f"{where} has status {_show(status)}, not one of {', '.join(ACCEPTED_STATUSES)}; "
                          "refusing to export it")
    method = doc.get("method")
    if not (isinstance(method, str) and method in METHOD_NAMES):
        raise ExportError(f"{where} has method {_show(method)}, not one of {', '.join(METHOD_NAMES)}")
    order = doc.get("order")
    if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= MAX_Q_STATES:
        raise ExportError(f"{where} has order {_show(order)}, not an integer from 0 to {MAX_Q_STATES}")
    bound = json_number(doc.get("bound"), f"{where} 'bound'", low=0.0, low_open=True)
    if bound > 1:
        raise ExportError(f"{where} has bound {bound:.10g} above 1: the small-gain condition needs ‖RQ‖∞ < 1")
    rs = json_number(doc.get("rs_norm"), f"{where} 'rs_norm'", low=0.0)
    exact = doc.get("rs_norm_exact")
    if not isinstance(exact, bool):
        raise ExportError(f"{where} has rs_norm_exact = {_show(exact)}, not a JSON boolean")
    return method, status, order, bound, rs, exact


def _models(doc: dict, where: str, Ts: float | None):
    from qsynth.models.deviation_model import deviation_model

    recs = doc.get("R_models")
    if recs is None:
        raise ExportError(f"{where} has no 'R_models' (the deviation models its certificate is checked against), "
                          "so its Q cannot be re-verified: re-run qsynth design --json of this version")
    if not isinstance(recs, list) or not 1 <= len(recs) <= MAX_R_MODELS:
        raise ExportError(f"{where} 'R_models' must be a list of 1 to {MAX_R_MODELS} models")
    models, origins = [], []
    for k, rec in enumerate(recs):
        at = f"{where} R_models[{k}]"
        if not isinstance(rec, dict):
            raise ExportError(f"{at} must be an object")
        kind = rec.get("kind")
        label = f"R{k + 1}" if len(recs) > 1 else "R"
        origins.append(_origin(rec.get("origin"), f"{at}['origin']"))
        try:
            if kind == "rational":
                sys = _state_space(rec.get("model"), f"{at}['model']", MAX_R_STATES, "the model")
                models.append(deviation_model(sys, Ts, label=label))
            elif kind == "data+fit":
                fit = _state_space(rec.get("fit"), f"{at}['fit']", MAX_R_STATES, "the fit")
                data = _data_record(rec.get("data"), f"{at}['data']")
                r_out = rec.get("r_outside")
                r_out = None if r_out is None else json_number(r_out, f"{at}['r_outside']", low=0.0)
                factor = json_number(rec.get("unresolved_factor"), f"{at}['unresolved_factor']", low=1.0)
                models.append(deviation_model(data, Ts, label=label, fit=fit, r_outside=r_out,
                                              unresolved_factor=factor))
            else:
                raise ExportError(f"{at}['kind'] = {_show(kind)} must be 'rational' or 'data+fit'")
        except ExportError:
            raise
        except QsynthError as exc:
            raise ExportError(f"{at} is not a valid deviation model: {exc}") from exc
    return models, origins


def verify_design(doc: dict, where: str = "the design") -> VerifiedDesign:
    """Re-certify a design file (the dict of ``qsynth design --json``) for its own Q.

    In order: the file's verdict (``accepted`` the JSON boolean true, ``usable`` true when
    present, an accepted status, a known method, an integer order, a bound in (0, 1]), Q from
    ``controller`` (at most :data:`MAX_Q_STATES` states) with exactly ``order`` states, the
    recorded models (module docstring), then ‖R_k Q‖∞ recomputed per model: each must hold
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
    models, origins = _models(doc, where, Ts)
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
                              f"{_show(cert.get('accepted') if isinstance(cert, dict) else cert)})")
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
