"""Files a user exchanges with qsynth: records of (ξ, β), frequency data of R, fitted models.

Formats (CSV with a header line, comma separated):

* record: columns ``xi`` and ``beta`` (any order; other columns ignored), one sample a row;
* frequency data: ``omega_rad_s, re, im`` and optionally ``coherence``;
* model: JSON ``{"kind": "statespace", "A": [[…]], "B": [[…]], "C": [[…]], "D": [[…]]}``
  (continuous time), with optional metadata.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import control as ct
import numpy as np

from .errors import DataError
from .frequency_data import FrequencyData

__all__ = ["read_record", "write_frequency_data", "read_frequency_data", "write_model", "read_model"]


def _require_file(p: Path, what: str = "file") -> None:
    if p.is_dir():
        raise DataError(f"{what} {str(p)!r} is a directory, not a file")
    if not p.exists():
        raise DataError(f"{what} {str(p)!r} does not exist")
    if not p.is_file():
        raise DataError(f"{what} {str(p)!r} is not a regular file")


def _output_path(path) -> Path:
    """``path`` for writing: its folder is created when missing if the folder's parent exists;
    a directory named as the file, or a file named as the folder, is a one-line error."""
    p = Path(path)
    if p.is_dir():
        raise DataError(f"cannot write {str(p)!r}: it is a directory")
    parent = p.parent
    if parent.exists() and not parent.is_dir():
        raise DataError(f"cannot write {str(p)!r}: {str(parent)!r} is a file, not a folder")
    if not parent.exists():
        if not parent.parent.is_dir():
            raise DataError(f"cannot write {str(p)!r}: folder {str(parent.parent)!r} does not exist")
        parent.mkdir()
    return p


def _rows(path) -> tuple[list[str], list[list[str]]]:
    p = Path(path)
    _require_file(p)
    try:
        with p.open(newline="") as fh:
            rows = [r for r in csv.reader(fh) if r and not r[0].lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"cannot read {str(p)!r} as CSV: {exc}") from exc
    if len(rows) < 2:
        raise DataError(f"{str(p)!r} has no data rows below its header")
    return [h.strip().lower() for h in rows[0]], rows[1:]


def _column(path, header, rows, name) -> np.ndarray:
    if name not in header:
        raise DataError(f"{str(path)!r} has no column {name!r} (its header is {', '.join(header)})")
    j = header.index(name)
    out = np.empty(len(rows))
    for i, r in enumerate(rows):
        try:
            out[i] = float(r[j])
        except (IndexError, ValueError):
            cell = r[j] if j < len(r) else "<missing>"
            raise DataError(f"{str(path)!r} line {i + 2}: column {name!r} holds {cell!r}, not a number") from None
    bad = ~np.isfinite(out)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise DataError(f"{str(path)!r} line {k + 2}: column {name!r} holds {float(out[k])}, not a finite number")
    return out


def read_record(path) -> tuple[np.ndarray, np.ndarray]:
    """(ξ, β) from a CSV with columns ``xi`` and ``beta``."""
    header, rows = _rows(path)
    return _column(path, header, rows, "xi"), _column(path, header, rows, "beta")


def write_frequency_data(path, fd: FrequencyData) -> Path:
    p = _output_path(path)
    cols = [fd.omega, fd.values.real, fd.values.imag]
    head = ["omega_rad_s", "re", "im"]
    if fd.coherence is not None:
        cols.append(fd.coherence)
        head.append("coherence")
    if fd.averages is not None:  # the Welch averages behind the coherence (its uncertainty radius needs them)
        cols.append(np.full(fd.omega.size, float(fd.averages)))
        head.append("averages")
    np.savetxt(p, np.column_stack(cols), delimiter=",", header=",".join(head), comments="", fmt="%.12g")
    return p


def read_frequency_data(path, label: str = "") -> FrequencyData:
    header, rows = _rows(path)
    w = _column(path, header, rows, "omega_rad_s")
    v = _column(path, header, rows, "re") + 1j * _column(path, header, rows, "im")
    coh = _column(path, header, rows, "coherence") if "coherence" in header else None
    avg = None
    if "averages" in header:
        a = _column(path, header, rows, "averages")
        if not (np.all(a == a[0]) and a[0] >= 1 and float(a[0]).is_integer()):
            raise DataError(f"{path}: column 'averages' must hold one positive integer, got {a[0]!r}")
        avg = int(a[0])
    return FrequencyData(w, v, coh, label or Path(path).name, avg)


def write_model(path, sys, **meta) -> Path:
    G = ct.ss(sys)
    p = _output_path(path)
    discrete = G.dt not in (0, None) and G.dt is not True
    time_base = {"time": "discrete", "dt": float(G.dt)} if discrete else {"time": "continuous"}
    doc = {"kind": "statespace", **time_base, "A": G.A.tolist(), "B": G.B.tolist(),
           "C": G.C.tolist(), "D": G.D.tolist(), **meta}
    p.write_text(json.dumps(doc, indent=1, default=float))
    return p


def _matrix(p: Path, doc: dict, key: str, shape: tuple[int, int]) -> np.ndarray:
    raw = doc[key]
    try:
        M = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise DataError(f"{str(p)!r}: {key} is not a matrix of numbers") from None
    if M.size == 0 and 0 in shape:
        return np.zeros(shape)
    if M.ndim == 1 and M.size == shape[0] * shape[1] and 1 in shape:
        M = M.reshape(shape)
    if M.shape != shape:
        raise DataError(f"{str(p)!r}: {key} has shape {'×'.join(map(str, M.shape)) or 'scalar'}, "
                        f"expected {shape[0]}×{shape[1]} for a single-input single-output model with {len(doc['A'])} states")
    if not np.all(np.isfinite(M)):
        raise DataError(f"{str(p)!r}: {key} holds a non-finite entry")
    return M


def read_model(path) -> ct.StateSpace:
    """A SISO state-space model written by :func:`write_model` (continuous, or discrete with its dt)."""
    p = Path(path)
    _require_file(p, "model file")
    try:
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{str(p)!r} is not a valid model file: {exc}") from None
    if not isinstance(doc, dict) or doc.get("kind") != "statespace":
        kind = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        raise DataError(f"{str(p)!r} is not a qsynth state-space model (kind = {kind!r})")
    missing = [k for k in ("A", "B", "C", "D") if k not in doc]
    if missing:
        raise DataError(f"{str(p)!r} lacks {', '.join(missing)}")
    if not isinstance(doc["A"], list):
        raise DataError(f"{str(p)!r}: A is not a matrix of numbers")
    n = len(doc["A"])
    A = _matrix(p, doc, "A", (n, n))
    B = _matrix(p, doc, "B", (n, 1))
    C = _matrix(p, doc, "C", (1, n))
    D = _matrix(p, doc, "D", (1, 1))
    if doc.get("time", "continuous") == "discrete":
        dt = doc.get("dt")
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise DataError(f"{str(p)!r}: a discrete model needs a positive sampling period dt, got {dt!r}")
        return ct.ss(A, B, C, D, float(dt))
    return ct.ss(A, B, C, D)
