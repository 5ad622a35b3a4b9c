"""Typed values of a design file's JSON: finite numbers, matrices, vectors and SISO state spaces,
each read with its size bounded and named by where it stands in the file when it is refused.

Every reader raises :class:`~qsynth.core.errors.ExportError` with one sentence naming the value's
place (``where``) and the value itself (shortened by :func:`shown`).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from qsynth.core.errors import ExportError

__all__ = ["shown", "json_number", "json_matrix", "json_vector", "read_state_space", "ss_record"]


def shown(value, limit: int = 60) -> str:
    """``repr`` of a file value, on one line and shortened."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def json_number(value, where: str, *, low: float | None = None, low_open: bool = False) -> float:
    """``value`` as a float when it is a finite JSON number (not a string, not a boolean)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ExportError(f"{where} = {shown(value)} must be a JSON number")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ExportError(f"{where} = {shown(value)} must be finite")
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
        raise ExportError(f"{where} must be an empty matrix ({rows}×{cols}), got {shown(value)}")
    if not (isinstance(value, list) and len(value) == rows
            and all(isinstance(r, list) and len(r) == cols for r in value)):
        raise ExportError(f"{where} must be a {rows}×{cols} matrix of numbers (a list of {rows} rows), "
                          f"got {shown(value)}")
    out = np.empty(shape)
    for i, r in enumerate(value):
        for j, v in enumerate(r):
            out[i, j] = json_number(v, f"{where}[{i}][{j}]")
    return out


def json_vector(value, where: str, max_len: int) -> np.ndarray:
    """A list of at most ``max_len`` JSON numbers as a float array."""
    if not isinstance(value, list):
        raise ExportError(f"{where} must be a list of numbers, got {shown(value)}")
    if len(value) > max_len:
        raise ExportError(f"{where} has {len(value)} entries, more than the {max_len} a design file may hold")
    return np.array([json_number(v, f"{where}[{k}]") for k, v in enumerate(value)], dtype=float)


def read_state_space(rec, where: str, max_states: int, what: str) -> ct.StateSpace:
    """A SISO state space ``{"dt", "A", "B", "C", "D"}`` of at most ``max_states`` states."""
    if not isinstance(rec, dict):
        raise ExportError(f"{where} must be an object with dt, A, B, C, D, got {shown(rec)}")
    for k in ("A", "B", "C", "D"):
        if k not in rec:
            raise ExportError(f"{where} has no {k!r}")
    if not isinstance(rec["A"], list):
        raise ExportError(f"{where}['A'] must be a square matrix of numbers, got {shown(rec['A'])}")
    n = len(rec["A"])
    if n > max_states:
        raise ExportError(f"{where}: {what} has {n} states, more than the {max_states} a design file may hold")
    dt = json_number(rec.get("dt", 0.0), f"{where}['dt']", low=0.0)
    A = json_matrix(rec["A"], (n, n), f"{where}['A']")
    B = json_matrix(rec["B"], (n, 1), f"{where}['B']")
    C = json_matrix(rec["C"], (1, n), f"{where}['C']")
    D = json_matrix(rec["D"], (1, 1), f"{where}['D']")
    return ct.ss(A, B, C, D, dt) if n else ct.ss([], [], [], D, dt)


def ss_record(sys) -> dict:
    """``{"dt", "A", "B", "C", "D"}`` of a SISO system (``dt = 0``: continuous), the record
    :func:`read_state_space` reads."""
    G = ct.ss(sys)
    dt = G.dt if (G.dt not in (0, None) and G.dt is not True) else 0.0
    return {"dt": float(dt), **{k: np.asarray(getattr(G, k), float).tolist() for k in "ABCD"}}
