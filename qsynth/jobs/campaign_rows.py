"""One row of a campaign's CSV per sample (:class:`Row`), its cells, and the CSV of rows.

Floats are written as their shortest exact repr, booleans as 1/0, so that a row read back is
the row written and the rows of two engines compare as text. Standard library only.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, fields
from pathlib import Path

from qsynth.jobs import campaign_files as files

__all__ = ["Row", "COLUMNS", "cell", "cells", "row_from_cells", "write_csv", "read_csv"]


@dataclass(frozen=True)
class Row:
    """One CSV row: the sample, its certificate and its two runs (:mod:`qsynth.jobs.campaign_worker`).

    ``rs_norm``: exact ‖R Q‖∞ (inf when R does not exist), ``rs_peak_rad_s`` where it peaks;
    ``j_ratio``: the sample's joint-3 inertia over the commissioned one; ``dist_iae`` [rad·s]
    and ``dist_peak`` [rad] of the deviation after the disturbance step; ``cmd_iae`` [rad·s]
    of the tracking error and ``cmd_overshoot`` (fraction of the step) after the command step;
    metrics of an unstable run are inf.
    """

    index: int
    q2: float
    q3: float
    payload: float
    friction: float
    delay: float
    j_ratio: float
    gravity_stiffness: float
    rs_norm: float
    rs_peak_rad_s: float
    stable: bool
    dist_stable: bool
    cmd_stable: bool
    dist_iae: float
    dist_peak: float
    cmd_iae: float
    cmd_overshoot: float
    note: str


#: The CSV's columns: :class:`Row`'s fields, in order.
COLUMNS = tuple(f.name for f in fields(Row))


_PARSE = {"int": int, "float": float, "bool": lambda c: {"1": True, "0": False}[c], "str": str}


def cell(v) -> str:
    """One value as its CSV cell."""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)  # round-trips exactly: rows of two engines compare as text
    return str(v)


def cells(row: Row) -> list[str]:
    """The CSV cells of ``row``, in :data:`COLUMNS` order."""
    return [cell(getattr(row, n)) for n in COLUMNS]


def row_from_cells(values) -> Row:
    """A :class:`Row` from its CSV cells (the inverse of :func:`cells`: floats are exact reprs)."""
    return Row(*(_PARSE[f.type](c) for f, c in zip(fields(Row), values)))


def write_csv(path, rows) -> Path:
    """``rows`` (:class:`Row`) as CSV, one row a sample, floats as their shortest exact repr
    (replaced whole, through a temporary file)."""
    return files.write_rows(path, COLUMNS, [cells(r) for r in rows])


def read_csv(path) -> list[dict]:
    """The rows of a campaign CSV as dicts of strings."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))
