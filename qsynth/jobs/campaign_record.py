"""A campaign's rows kept in its output folder as they finish, and what a resumed run must repeat.

:func:`run_parameters` is what decides a run's rows (recorded in its spec, compared on
``--resume``); :class:`CampaignRecord` keeps the rows of each round in its row file
(:mod:`qsynth.jobs.campaign_files` describes the files and their contract).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict
from pathlib import Path

from qsynth.core.errors import CampaignError
from qsynth.jobs import campaign_files as files
from qsynth.jobs.campaign_results import CampaignResult, CampaignRound, loss_entry
from qsynth.jobs.campaign_rows import COLUMNS, Row, cell, cells, row_from_cells
from qsynth.jobs.campaign_samples import CampaignRanges, CampaignSettings
from qsynth.jobs.engines import WorkerLoss

__all__ = ["run_parameters", "CampaignRecord"]


def run_parameters(n: int, seed: int, *, ranges: CampaignRanges, settings: CampaignSettings, method: str,
                   options: dict, redesign: bool, models: str, max_rounds: int = 3) -> dict:
    """What decides a run's rows, as recorded in its spec (a resumed run must give the same)."""
    return {"n": int(n), "seed": int(seed), "method": method, "options": dict(sorted(options.items())),
            "models": models, "redesign": bool(redesign), "max_rounds": int(max_rounds), "ranges": asdict(ranges),
            "settings": asdict(settings), "columns": list(COLUMNS)}


class CampaignRecord:
    """A run's rows kept in its output folder as they finish (:mod:`qsynth.jobs.campaign_files`).

    :meth:`start` begins a run (writes ``campaign_spec.json``), :meth:`resume` continues one
    (its parameters must be the recorded ones). :func:`qsynth.jobs.campaign.run_campaign` calls :meth:`start_round`
    when a round's design is known (it records, or on resume checks, the fingerprint of Q and
    returns the rows the round's file already holds), :meth:`add` for each finished task and
    :meth:`loss` for a lost worker; :meth:`finish` writes the final files ordered by sample index.
    """

    def __init__(self, out, spec: dict):
        self.out = Path(out)
        self.spec = spec
        self._file = None
        self._cells: dict[int, dict[int, list[str]]] = {}

    @classmethod
    def start(cls, out, parameters: dict) -> "CampaignRecord":
        spec = {"parameters": parameters, "rounds": [], "worker_losses": []}
        files.write_spec(out, spec)
        return cls(out, spec)

    @classmethod
    def resume(cls, out, parameters: dict) -> "CampaignRecord":
        spec = files.read_spec(out)
        diffs = files.spec_differences(spec["parameters"], parameters)
        if diffs:
            raise CampaignError(f"--resume: the run in {str(out)!r} was started with other parameters "
                                f"({'; '.join(diffs)}); give its options again, or --force to start over")
        spec.setdefault("rounds", [])
        spec.setdefault("worker_losses", [])
        return cls(out, spec)

    @property
    def redesign(self) -> bool:
        return bool(self.spec["parameters"].get("redesign"))

    def row_file(self, k: int) -> Path:
        """Where round ``k``'s rows go while the run lasts."""
        return self.out / (files.round_csv(k) if self.redesign else files.CSV)

    def _known(self, path: Path, samples) -> dict[int, list[str]]:
        known = {}
        for c in files.read_rows(path, COLUMNS):
            try:
                i = int(c[0])
                s = samples[i] if 0 <= i < len(samples) else None
                row_from_cells(c)
            except (ValueError, KeyError) as exc:
                raise CampaignError(f"--resume: {str(path)!r} holds a row that is not a campaign row ({exc}); "
                                    "--force starts over") from None
            if s is None or c[1:6] != [cell(v) for v in (s.q2, s.q3, s.payload, s.friction, s.delay)]:
                raise CampaignError(f"--resume: the row of sample {c[0]} in {str(path)!r} is not that sample of "
                                    "this draw; --force starts over")
            if known.get(i, c) != c:
                raise CampaignError(f"--resume: {str(path)!r} holds two different rows of sample {i}; "
                                    "--force starts over")
            known[i] = c
        return known

    def start_round(self, k: int, labels, q, samples) -> dict[int, Row]:
        """Begin round ``k`` (``labels``: its models, ``q``: its Q's matrices): the rows known."""
        self.close()
        entry = {"round": int(k), "models": list(labels), "q_sha256": hashlib.sha256(repr(q).encode()).hexdigest()}
        rounds = self.spec["rounds"]
        path = self.row_file(k)
        known = {}
        if k < len(rounds):
            if rounds[k] != entry:
                raise CampaignError(f"--resume: round {k}'s design (models {', '.join(labels)}) is not the one its "
                                    f"recorded rows were evaluated with (another Q than in {files.SPEC}); "
                                    "--force starts over")
            if path.is_file():
                known = self._known(path, samples)
        else:
            rounds.append(entry)
            files.write_spec(self.out, self.spec)
        self._file = files.RowFile(path, COLUMNS, [known[i] for i in sorted(known)])
        self._cells[k] = known
        return {i: row_from_cells(c) for i, c in known.items()}

    def add(self, k: int, rows) -> None:
        """Append a finished task's rows to round ``k``'s file (one write, flushed, fsync'd)."""
        new = [cells(r) for r in rows]
        self._file.append(new)
        self._cells[k].update((r.index, c) for r, c in zip(rows, new))

    def loss(self, k: int, loss: WorkerLoss, indices) -> None:
        self.spec["worker_losses"].append(loss_entry(k, loss, indices))
        files.write_spec(self.out, self.spec)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def _ordered(self, rnd: CampaignRound) -> list[list[str]]:
        known = self._cells.get(rnd.round, {})
        return [known.get(r.index) or cells(r) for r in rnd.rows]

    def finish(self, result: CampaignResult) -> Path:
        """The final files: each round's (a run of several rounds) and ``campaign.csv`` (the
        final round), ordered by sample index; a one-round ``redesign`` run keeps no round file."""
        self.close()
        if self.redesign and len(result.rounds) > 1:
            for rnd in result.rounds:
                files.write_rows(self.out / files.round_csv(rnd.round), COLUMNS, self._ordered(rnd))
        path = files.write_rows(self.out / files.CSV, COLUMNS, self._ordered(result.final))
        if self.redesign and len(result.rounds) == 1:
            (self.out / files.round_csv(0)).unlink(missing_ok=True)
        return path
