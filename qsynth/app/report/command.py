"""``qsynth reproduce``: run the reproduce job, print its tables, write its figures,
``results.json`` and ``report.md``."""

from __future__ import annotations

import time
from pathlib import Path

from qsynth.app.report.figures import draw_figures
from qsynth.app.report.markdown import write_report
from qsynth.app.report.results_json import write_results
from qsynth.app.report.text import case_table, design_table, sampled_case_table, summary
from qsynth.jobs.reproduce import run
from qsynth.jobs.reproduce_records import ReproduceResult

__all__ = ["Progress", "reproduce_command"]


class Progress:
    """Prints each message with the seconds since it was made: ``[  12.3 s] message``."""

    def __init__(self):
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        print(f"[{time.perf_counter() - self.t0:6.1f} s] {msg}", flush=True)


def reproduce_command(out, quick: bool = False, workers: int | None = None) -> ReproduceResult:
    """Run the reproduce job (``quick``: the shorter runs; ``workers``: its worker processes,
    :func:`qsynth.jobs.reproduce.run`) with its progress on stdout, print its
    tables and sentences, and write the figures, ``results.json`` and ``report.md`` into the
    folder ``out`` (created if missing). Returns the job's records."""
    say = Progress()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result = run(quick=quick, progress=say, workers=workers)
    figs = draw_figures(out, result)
    tables = {"cases": case_table(result), "sampled": sampled_case_table(result),
              "designs": design_table(result.designs)}
    print(summary(result, tables))
    write_results(out / "results.json", result, tables)
    write_report(out / "report.md", result, tables, figs)
    say(f"wrote {out / 'report.md'}, {out / 'results.json'} and {len(figs)} figures")
    return result
