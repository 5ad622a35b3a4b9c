"""Renderers of the reproduce job's records: the printed tables and sentences (:mod:`.text`),
``report.md`` (:mod:`.markdown`), the figures (:mod:`.figures`) and ``results.json``
(:mod:`.results_json`); :func:`reproduce_command` runs the job and renders all of them."""

from qsynth.app.report.command import reproduce_command

__all__ = ["reproduce_command"]
