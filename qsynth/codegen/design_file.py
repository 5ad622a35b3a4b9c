"""The design file of ``qsynth design --json`` as ``qsynth export`` reads it: the record that lets
an export re-verify the certificate of the Q it turns into code, and rebuild the controller.

Besides the printed results, the file holds

* ``controller``: what rebuilds the discrete controller, the plant (``Kt, J, B`` or
  ``plant_tf``), the PID gains, τ, ``Ts`` and Q as a state space with its ``dt`` (``dt = 0``: a
  continuous Q); :func:`read_controller` builds it;
* ``R_models``: the deviation models the certificate is checked against, one record per model
  of the design problem and in its order (:func:`r_models_record` writes them,
  :func:`read_r_models` reads them back),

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

:func:`qsynth.codegen.design_verify.verify_design` re-certifies a file's Q against its ``R_models``.

The sizes read from a file are bounded before any computation: :data:`MAX_Q_STATES`,
:data:`MAX_R_STATES`, :data:`MAX_R_MODELS`, :data:`MAX_DATA_POINTS` and
:data:`MAX_DESIGN_FILE_BYTES`; every value is a checked JSON value (:mod:`qsynth.codegen.design_json`).
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from typing import TYPE_CHECKING

import control as ct

from qsynth.codegen.design_json import json_number, json_vector, read_state_space, shown, ss_record
from qsynth.core.errors import ExportError, QsynthError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import ORDER_RANGES, TS_RANGE, sampling_period

if TYPE_CHECKING:
    from qsynth.controller.twodof import TwoDOFController

__all__ = ["load_design_file", "read_q", "read_controller", "controller_from_design_json", "read_r_models",
           "read_origin", "origin_text", "r_models_record", "file_origin", "perturbed_origin", "file_sha256",
           "MAX_Q_STATES", "MAX_R_STATES", "MAX_R_MODELS", "MAX_DATA_POINTS", "MAX_DESIGN_FILE_BYTES"]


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
#: Longest path string kept in an origin record.
MAX_PATH_CHARS = 4096

_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_FILE_ORIGINS = ("frequency data", "model file")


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
    return read_state_space(controller["Q"], f"{where}['Q']", MAX_Q_STATES, "Q")


def read_controller(d: dict, where: str, Q=None) -> TwoDOFController:
    """The discrete controller of a design file's ``controller`` field (every value a checked JSON number).

    Parameters
    ----------
    d : dict
        The design file's JSON object (:func:`load_design_file`).
    where : str
        How error messages name the file (e.g. ``"design file 'd.json'"``).
    Q : control.StateSpace, optional
        Q as already read from the file (e.g. the Q a re-verification certified); read with
        :func:`read_q` when not given.

    Raises
    ------
    ExportError
        A field missing or malformed, a ``Ts`` outside :data:`qsynth.core.limits.TS_RANGE`, a
        discrete Q whose ``dt`` is not ``Ts``, or factors from which no controller is built.
    """
    from qsynth.controller.twodof import TwoDOFController
    from qsynth.core.plant import JointPlant, PIDGains
    from qsynth.factors.continuous import factorize, factorize_general

    c = d.get("controller")
    if not isinstance(c, dict):
        raise ExportError(f"{where} has no 'controller' field (plant, gains, Q): write it with 'qsynth design --json' "
                          "of this version")
    at = f"{where} controller"
    try:
        g = c["gains"]
        if not isinstance(g, dict):
            raise ExportError(f"{at}['gains'] must be an object with Kp, Ki, Kv, tau_d")
        gains = PIDGains(**{k: json_number(g[k], f"{at}['gains'][{k!r}]", low=0.0)
                            for k in ("Kp", "Ki", "Kv", "tau_d")})
        tau = json_number(c["tau"], f"{at}['tau']", low=0.0, low_open=True)
        Ts = sampling_period(json_number(c["Ts"], f"{at}['Ts']"), ExportError)
        if not TS_RANGE[0] <= Ts <= TS_RANGE[1]:
            raise ExportError(f"{at}['Ts'] = {Ts:g} s is outside {TS_RANGE[0]:g}–{TS_RANGE[1]:g} s")
        Q = read_q(c, at) if Q is None else Q
        dt = float(Q.dt or 0.0)
        if c.get("plant_tf") is not None:
            if dt > 0:
                raise ExportError(f"{at}: a discrete Q needs the joint plant (Kt, J, B), not plant_tf")
            pt = c["plant_tf"]
            if not (isinstance(pt, list) and len(pt) == 2):
                raise ExportError(f"{at}['plant_tf'] must be [numerator, denominator]")
            num, den = (list(_json_list(v, f"{at}['plant_tf'][{k}]")) for k, v in enumerate(pt))
            factors = factorize_general(ct.tf(num, den), gains.tf, tau=tau)
        else:
            pl = c["plant"]
            if not isinstance(pl, dict):
                raise ExportError(f"{at}['plant'] must be an object with Kt, J, B")
            Kt, J, B = (json_number(pl[k], f"{at}['plant'][{k!r}]") for k in ("Kt", "J", "B"))
            # a Q designed in z runs on the discrete factors of that period, as designed
            factors = factorize(JointPlant(Kt, J, B), gains, tau=tau, Ts=dt if dt > 0 else None)
        if dt > 0 and abs(dt - Ts) > 1e-15 * Ts:
            raise ExportError(f"{at}: Q has dt = {dt:g} s but the controller's Ts is {Ts:g} s")
    except ExportError:
        raise
    except KeyError as exc:
        raise ExportError(f"{at} has no {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        if isinstance(exc, QsynthError):
            raise ExportError(f"{at} is not a valid design: {exc}") from exc
        raise ExportError(f"{at} is malformed: {exc}") from exc
    Qc = float(Q.D[0, 0]) if Q.nstates == 0 else Q
    try:
        return TwoDOFController.from_factors(factors, Qc, Ts=Ts)
    except QsynthError as exc:
        raise ExportError(f"{at} gives no controller: {exc}") from exc


def _json_list(value, where: str) -> list[float]:
    """A polynomial's coefficients: 1 to ``MAX_Q_STATES + 1`` JSON numbers."""
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_Q_STATES + 1:
        raise ExportError(f"{where} must be a list of 1 to {MAX_Q_STATES + 1} coefficients")
    return [json_number(v, f"{where}[{k}]") for k, v in enumerate(value)]


def controller_from_design_json(path) -> tuple[TwoDOFController, dict]:
    """The controller of a design written by ``qsynth design --json``, and the json dict.

    Rebuilt from the json's ``controller`` field: the plant (``Kt, J, B`` or ``plant_tf``), the PID
    gains, τ, ``Ts`` and Q as a state space (``dt = 0``: continuous, discretized by Tustin at
    ``Ts`` as in :meth:`TwoDOFController.from_factors`). Every value must be a JSON number; Q has
    at most :data:`MAX_Q_STATES` states. The certificate is not checked here:
    :func:`qsynth.codegen.design_verify.verify_design` (which ``qsynth export`` runs first) does.

    Raises
    ------
    ExportError
        Missing, unreadable or too large file, not JSON, or a field missing or malformed.
    """
    d, _ = load_design_file(path)
    return read_controller(d, f"design file {str(path)!r}"), d


def _data_record(rec, where: str) -> FrequencyData:
    """The frequency data of a ``data+fit`` record, at most :data:`MAX_DATA_POINTS` points."""
    if not isinstance(rec, dict):
        raise ExportError(f"{where} must be an object with omega_rad_s, re, im, coherence, averages")
    w = json_vector(rec.get("omega_rad_s"), f"{where}['omega_rad_s']", MAX_DATA_POINTS)
    re_ = json_vector(rec.get("re"), f"{where}['re']", MAX_DATA_POINTS)
    im = json_vector(rec.get("im"), f"{where}['im']", MAX_DATA_POINTS)
    coh = rec.get("coherence")
    coh = None if coh is None else json_vector(coh, f"{where}['coherence']", MAX_DATA_POINTS)
    avg = rec.get("averages")
    if avg is not None and (isinstance(avg, bool) or not isinstance(avg, int) or avg < 1):
        raise ExportError(f"{where}['averages'] = {shown(avg)} must be a positive integer or null")
    if not (w.size == re_.size == im.size) or (coh is not None and coh.size != w.size):
        raise ExportError(f"{where}: omega_rad_s, re, im (and coherence) must have one entry per frequency")
    try:
        return FrequencyData(w, re_ + 1j * im, coh, "", avg)
    except QsynthError as exc:
        raise ExportError(f"{where} is not valid frequency data: {exc}") from exc


def read_r_models(doc: dict, where: str, Ts: float | None) -> tuple[list, list]:
    """The deviation models of a design file's ``R_models`` (built by
    :func:`~qsynth.models.deviation_model.deviation_model`, the constructor of the design problem, given
    the recorded fit) and their checked origin records, both in the file's order."""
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
        origins.append(read_origin(rec.get("origin"), f"{at}['origin']"))
        try:
            if kind == "rational":
                sys = read_state_space(rec.get("model"), f"{at}['model']", MAX_R_STATES, "the model")
                models.append(deviation_model(sys, Ts, label=label))
            elif kind == "data+fit":
                fit = read_state_space(rec.get("fit"), f"{at}['fit']", MAX_R_STATES, "the fit")
                data = _data_record(rec.get("data"), f"{at}['data']")
                r_out = rec.get("r_outside")
                r_out = None if r_out is None else json_number(r_out, f"{at}['r_outside']", low=0.0)
                factor = json_number(rec.get("unresolved_factor"), f"{at}['unresolved_factor']", low=1.0)
                models.append(deviation_model(data, Ts, label=label, fit=fit, r_outside=r_out,
                                              unresolved_factor=factor))
            else:
                raise ExportError(f"{at}['kind'] = {shown(kind)} must be 'rational' or 'data+fit'")
        except ExportError:
            raise
        except QsynthError as exc:
            raise ExportError(f"{at} is not a valid deviation model: {exc}") from exc
    return models, origins


def read_origin(rec, where: str) -> dict:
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
                    raise ExportError(f"{where}['pade'] = {shown(v)} must be a positive integer or null")
                out[k] = int(v)
            else:
                out[k] = json_number(v, f"{where}[{k!r}]", low=0.0, low_open=True)
        return out
    if kind in _FILE_ORIGINS:
        path, sha = rec.get("path"), rec.get("sha256")
        if not isinstance(path, str) or len(path) > MAX_PATH_CHARS:
            raise ExportError(f"{where}['path'] must be a string of at most {MAX_PATH_CHARS} characters")
        if not (isinstance(sha, str) and _SHA256.match(sha)):
            raise ExportError(f"{where}['sha256'] = {shown(sha)} must be 64 lower-case hexadecimal digits")
        return {"kind": kind, "path": path, "sha256": sha}
    raise ExportError(f"{where}['kind'] = {shown(kind)} must be 'perturbed plant', 'frequency data' or 'model file'")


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
            rec["model"] = ss_record(m.model)
        else:
            d = m.data
            rec["fit"] = ss_record(m.model)
            rec["data"] = {"omega_rad_s": d.omega.tolist(), "re": d.values.real.tolist(), "im": d.values.imag.tolist(),
                           "coherence": None if d.coherence is None else d.coherence.tolist(), "averages": d.averages}
            rec["r_outside"] = None if problem.r_outside is None else float(problem.r_outside)
            rec["unresolved_factor"] = float(problem.unresolved_factor)
        rec["origin"] = origin
        out.append(rec)
    return out
