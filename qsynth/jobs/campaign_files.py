"""The files of a campaign in its output folder, and how they are kept while it runs.

Standard library only: the command line checks an output folder (:func:`check_out`) before
any numerics are imported.

- ``campaign_spec.json`` is written when a run starts: its parameters (:data:`SPEC`) and, as
  each round's design is known, a fingerprint of that round's Q. ``--resume`` compares the
  parameters of the command with it.
- The rows of a round are appended to its row file as tasks finish (:class:`RowFile`):
  ``campaign.csv`` for a run without ``--redesign``, ``campaign_roundK.csv`` for round K of a
  run with it. The header is written once; each task's rows are written with one call, then
  flushed and fsync'd, so the file is always a valid CSV of complete rows, in the order the
  tasks finished. When the run ends, every row file is rewritten ordered by sample index
  (through a temporary file and a rename, :func:`write_rows`) and ``campaign.csv`` holds the
  final round: the same bytes as a run that was never stopped. A one-round ``--redesign`` run
  keeps no round file, as an uninterrupted one.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
from pathlib import Path

from qsynth.core.errors import CampaignFilesError

__all__ = ["CSV", "JSON", "FIGURE", "SPEC", "CampaignFilesError", "round_csv", "campaign_files", "check_out",
           "clear", "write_text", "read_spec", "write_spec", "spec_differences", "RowFile", "write_rows", "read_rows"]

CSV = "campaign.csv"
JSON = "campaign.json"
FIGURE = "worst.png"
SPEC = "campaign_spec.json"
_ROUND = re.compile(r"^campaign_round\d+\.csv$")
_PART = ".part"  # suffix of a file being replaced (write_rows, write_spec)



def round_csv(k: int) -> str:
    """The row file of round ``k`` of a ``--redesign`` run."""
    return f"campaign_round{int(k)}.csv"


def _is_campaign_file(name: str) -> bool:
    if name.endswith(_PART):
        name = name[:-len(_PART)]
    return name in (CSV, JSON, FIGURE, SPEC) or bool(_ROUND.match(name))


def campaign_files(folder) -> list[Path]:
    """The campaign's files in ``folder`` (row files, round files, JSON, figure, spec, and
    left-over temporary files), sorted; none for a folder that does not exist."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    return sorted(p for p in folder.iterdir() if p.is_file() and _is_campaign_file(p.name))


def check_out(folder, resume: bool = False, force: bool = False) -> None:
    """Refuse an output folder that holds an earlier campaign unless ``force`` or ``resume``;
    refuse ``resume`` when the folder holds no started run."""
    folder = Path(folder)
    if resume:
        if not (folder / SPEC).is_file():
            raise CampaignFilesError(f"--resume: {str(folder)!r} holds no campaign to resume (no {SPEC}); "
                                     "run without --resume")
        return
    found = campaign_files(folder)
    if found and not force:
        names = ", ".join(p.name for p in found[:4]) + (", …" if len(found) > 4 else "")
        raise CampaignFilesError(f"--out {str(folder)!r} already holds a campaign ({names}); give --resume to "
                                 "continue it or --force to replace it")


def clear(folder) -> list[Path]:
    """Remove the campaign's files from ``folder`` (only those, :func:`campaign_files`)."""
    found = campaign_files(folder)
    for p in found:
        p.unlink()
    return found


def write_text(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file, fsync'd, and a rename."""
    path = Path(path)
    tmp = path.with_name(path.name + _PART)
    with tmp.open("w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def write_spec(folder, spec: dict) -> Path:
    """``spec`` as ``campaign_spec.json`` (replaced whole: a reader never sees half of it)."""
    path = Path(folder) / SPEC
    write_text(path, json.dumps(spec, indent=1, sort_keys=True) + "\n")
    return path


def read_spec(folder) -> dict:
    path = Path(folder) / SPEC
    try:
        spec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CampaignFilesError(f"--resume: {str(path)!r} cannot be read ({exc}); --force starts over") from exc
    if not isinstance(spec, dict) or not isinstance(spec.get("parameters"), dict):
        raise CampaignFilesError(f"--resume: {str(path)!r} is not a campaign spec; --force starts over")
    return spec


def _normal(value):
    return json.loads(json.dumps(value, sort_keys=True))


def spec_differences(recorded: dict, given: dict) -> list[str]:
    """``"name: recorded → given"`` for each parameter that differs (JSON-normalized)."""
    a, b = _normal(recorded), _normal(given)
    out = []
    for key in sorted(set(a) | set(b)):
        if a.get(key) != b.get(key):
            out.append(f"{key}: {json.dumps(a.get(key))} → {json.dumps(b.get(key))}")
    return out


def _lines(rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def write_rows(path, header, rows) -> Path:
    """A whole CSV (``header`` then ``rows``, lists of cell strings), replaced atomically."""
    path = Path(path)
    write_text(path, _lines([list(header), *rows]))
    return path


def read_rows(path, header) -> list[list[str]]:
    """The complete rows of a row file: its text up to the last line break (a line cut short
    by a crash is dropped), each row with as many cells as ``header``."""
    with Path(path).open(encoding="utf-8", newline="") as fh:
        text = fh.read()
    complete = text[:text.rfind("\n") + 1]
    rows = list(csv.reader(io.StringIO(complete, newline="")))
    if not rows or rows[0] != list(header):
        raise CampaignFilesError(f"--resume: {str(path)!r} does not start with the campaign's header; "
                                 "--force starts over")
    return [r for r in rows[1:] if len(r) == len(header)]


class RowFile:
    """A row file that grows as tasks finish (module docstring).

    ``RowFile(path, header, rows)`` writes ``header`` and the already known ``rows`` (a resumed
    run's) afresh, then :meth:`append` adds rows; each call is one write, flushed and fsync'd.
    """

    def __init__(self, path, header, rows=()):
        self.path = Path(path)
        write_rows(self.path, header, rows)
        self._fh = self.path.open("a", encoding="utf-8", newline="")

    def append(self, rows) -> None:
        self._fh.write(_lines(rows))
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()
