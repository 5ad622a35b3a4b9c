"""Files a user exchanges with qsynth: records of (ξ, β), frequency data of R, fitted models.

Formats (CSV with a header line, comma separated; UTF-8 with or without a byte-order mark):

* record: columns ``xi`` and ``beta`` (any order; other columns ignored), one sample a row;
* frequency data: ``omega_rad_s, re, im`` and optionally ``coherence`` and ``averages``;
* model: JSON ``{"kind": "statespace", "A": [[…]], "B": [[…]], "C": [[…]], "D": [[…]]}``
  (continuous time, or ``"time": "discrete", "dt": Ts``), with optional metadata.

Every reader is bounded (:mod:`qsynth.core.limits`, "Sizes"): file size, rows, JSON nesting and the
model's order, so that a file a user names is refused with one sentence rather than read into
memory without end. :func:`write_files` writes a set of files so that they are replaced together.
"""

from __future__ import annotations

import csv
import json
import math
import os
import tempfile
from array import array
from pathlib import Path

import control as ct
import numpy as np

from qsynth.core.errors import DataError
from qsynth.core.frequency_data import FrequencyData
from qsynth.core.limits import (
    CSV_BYTES_MAX,
    CSV_LINE_MAX,
    FREQUENCY_DATA_POINTS_MAX,
    JSON_BYTES_MAX,
    JSON_DEPTH_MAX,
    R_ORDER_MAX,
    RECORD_SAMPLES_MAX,
)

__all__ = ["read_record", "write_frequency_data", "read_frequency_data", "write_model", "read_model", "read_json",
           "write_files"]


def _require_file(p: Path, what: str = "file") -> None:
    if p.is_dir():
        raise DataError(f"{what} {str(p)!r} is a directory, not a file")
    if not p.exists():
        raise DataError(f"{what} {str(p)!r} does not exist")
    if not p.is_file():
        raise DataError(f"{what} {str(p)!r} is not a regular file")


def _check_size(p: Path, limit: int, what: str) -> None:
    size = p.stat().st_size
    if size > limit:
        raise DataError(f"{what} {str(p)!r} is {size / 2**20:.1f} MiB, above the {limit / 2**20:g} MiB qsynth reads")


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


def write_files(writers: dict) -> list[Path]:
    """Write a set of files so that they replace the old ones together.

    ``writers`` maps each target path to a function that writes a file at the path it is given.
    Every file is first written to a temporary file in its target's folder; only when all of
    them are written are they renamed over the targets (``os.replace``, atomic per file, and the
    renames follow one another with no computation between them). When a writer fails, the
    temporary files are removed and no target is created or changed.
    """
    targets = [_output_path(p) for p in writers]
    done = []
    try:
        for target, write in zip(targets, writers.values()):
            fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            os.close(fd)
            done.append((Path(tmp), target))
            write(Path(tmp))
    except BaseException:
        for tmp, _ in done:
            tmp.unlink(missing_ok=True)
        raise
    for tmp, target in done:
        os.replace(tmp, target)
    return targets


def _lines(fh, p: Path):
    """The lines of ``fh``, each at most :data:`~qsynth.core.limits.CSV_LINE_MAX` characters (a longer
    line is refused before the CSV reader splits it into fields)."""
    while True:
        line = fh.readline(CSV_LINE_MAX + 1)
        if not line:
            return
        if len(line) > CSV_LINE_MAX:
            raise DataError(f"{str(p)!r} has a line longer than {CSV_LINE_MAX} characters; it is not a CSV of numbers")
        yield line


def _read_columns(path, names, optional=(), *, max_rows: int) -> dict:
    """The columns ``names`` (required) and ``optional`` of a CSV file with a header line, as
    float arrays, read row by row (the file is never held as text or as lists of strings).

    UTF-8 with or without a byte-order mark; lines starting with ``#`` and empty lines are
    skipped; header names are case-insensitive. At most ``max_rows`` data rows and
    :data:`~qsynth.core.limits.CSV_BYTES_MAX` bytes; every cell read must be a finite number.
    """
    p = Path(path)
    _require_file(p)
    _check_size(p, CSV_BYTES_MAX, "CSV file")
    try:
        with p.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(_lines(fh, p))
            rows = (r for r in reader if r and not r[0].lstrip().startswith("#"))
            header = next(rows, None)
            if header is None:
                raise DataError(f"{str(p)!r} is empty; it needs a header line and data rows")
            header = [h.strip().lower() for h in header]
            for name in names:
                if name not in header:
                    raise DataError(f"{str(p)!r} has no column {name!r} (its header is {', '.join(header)})")
            index = {n: header.index(n) for n in (*names, *optional) if n in header}
            cols = {n: array("d") for n in index}
            count = 0
            for r in rows:
                count += 1
                if count > max_rows:
                    raise DataError(f"{str(p)!r} has more than {max_rows} data rows, the most qsynth reads from it")
                for n, j in index.items():
                    cell = r[j] if j < len(r) else None
                    try:
                        v = float(cell)
                    except (TypeError, ValueError):
                        shown = "nothing" if cell is None else repr(cell)
                        raise DataError(f"{str(p)!r} line {reader.line_num}: column {n!r} holds {shown}, "
                                        "not a number") from None
                    if not math.isfinite(v):
                        raise DataError(f"{str(p)!r} line {reader.line_num}: column {n!r} holds {v}, "
                                        "not a finite number")
                    cols[n].append(v)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DataError(f"cannot read {str(p)!r} as CSV: {exc}") from exc
    if count == 0:
        raise DataError(f"{str(p)!r} has no data rows below its header")
    return {n: np.array(c, dtype=float) for n, c in cols.items()}


def read_record(path) -> tuple[np.ndarray, np.ndarray]:
    """(ξ, β) from a CSV with columns ``xi`` and ``beta`` (at most
    :data:`~qsynth.core.limits.RECORD_SAMPLES_MAX` rows)."""
    cols = _read_columns(path, ("xi", "beta"), max_rows=RECORD_SAMPLES_MAX)
    return cols["xi"], cols["beta"]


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
    """Frequency data of R from a CSV with columns ``omega_rad_s, re, im`` and optionally
    ``coherence`` and ``averages`` (at most :data:`~qsynth.core.limits.FREQUENCY_DATA_POINTS_MAX` rows)."""
    cols = _read_columns(path, ("omega_rad_s", "re", "im"), ("coherence", "averages"),
                         max_rows=FREQUENCY_DATA_POINTS_MAX)
    w = cols["omega_rad_s"]
    v = cols["re"] + 1j * cols["im"]
    coh = cols.get("coherence")
    avg = None
    if "averages" in cols:
        a = cols["averages"]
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


def _depth(doc) -> int:
    """Nesting depth of a parsed JSON document (1 for a scalar), without recursion."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if isinstance(node, dict):
            stack.extend((v, d + 1) for v in node.values())
        elif isinstance(node, list):
            stack.extend((v, d + 1) for v in node)
    return deepest


def read_json(path, what: str = "JSON file"):
    """The parsed JSON document of ``path``, or :class:`DataError` naming the file: missing, above
    :data:`~qsynth.core.limits.JSON_BYTES_MAX` bytes, not UTF-8 JSON, or nested deeper than
    :data:`~qsynth.core.limits.JSON_DEPTH_MAX` levels."""
    p = Path(path)
    _require_file(p, what)
    _check_size(p, JSON_BYTES_MAX, what)
    try:
        doc = json.loads(p.read_text(encoding="utf-8-sig"))
    except json.JSONDecodeError as exc:
        raise DataError(f"{str(p)!r} is not a valid {what}: it is not JSON ({exc.msg} at line {exc.lineno})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read the {what} {str(p)!r}: {exc}") from None
    except RecursionError:
        raise DataError(f"{what} {str(p)!r} is nested too deeply to read (more than {JSON_DEPTH_MAX} levels "
                        "are refused)") from None
    depth = _depth(doc)
    if depth > JSON_DEPTH_MAX:
        raise DataError(f"{what} {str(p)!r} is nested {depth} levels deep, above the {JSON_DEPTH_MAX} qsynth reads")
    return doc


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
        i, j = (int(v) for v in np.argwhere(~np.isfinite(M))[0])
        raise DataError(f"{str(p)!r}: {key}[{i}, {j}] = {float(M[i, j])}; every entry must be finite")
    return M


def read_model(path) -> ct.StateSpace:
    """A SISO state-space model written by :func:`write_model` (continuous, or discrete with its dt),
    of at most :data:`~qsynth.core.limits.R_ORDER_MAX` states."""
    p = Path(path)
    doc = read_json(p, "model file")
    if not isinstance(doc, dict) or doc.get("kind") != "statespace":
        kind = doc.get("kind") if isinstance(doc, dict) else type(doc).__name__
        raise DataError(f"{str(p)!r} is not a qsynth state-space model (kind = {kind!r})")
    missing = [k for k in ("A", "B", "C", "D") if k not in doc]
    if missing:
        raise DataError(f"{str(p)!r} lacks {', '.join(missing)}")
    if not isinstance(doc["A"], list):
        raise DataError(f"{str(p)!r}: A is not a matrix of numbers")
    n = len(doc["A"])
    if n > R_ORDER_MAX:
        raise DataError(f"{str(p)!r} holds a model of {n} states, above the {R_ORDER_MAX} qsynth designs against; "
                        "fit R with a lower order")
    A = _matrix(p, doc, "A", (n, n))
    B = _matrix(p, doc, "B", (n, 1))
    C = _matrix(p, doc, "C", (1, n))
    D = _matrix(p, doc, "D", (1, 1))
    if doc.get("time", "continuous") == "discrete":
        dt = doc.get("dt")
        if not (isinstance(dt, (int, float)) and not isinstance(dt, bool) and np.isfinite(dt) and dt > 0):
            raise DataError(f"{str(p)!r}: a discrete model needs a positive sampling period dt, got {dt!r}")
        return ct.ss(A, B, C, D, float(dt))
    return ct.ss(A, B, C, D)
