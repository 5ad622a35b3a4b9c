"""``qsynth reproduce``: the main job."""

from __future__ import annotations

import json
import time
from pathlib import Path

__all__ = ["run"]


def _progress(msg: str, t0: float) -> None:
    print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", flush=True)


def _table(rows: list[dict], cols: list[tuple[str, str, str]]) -> str:
    """Fixed-width text table; cols = (key, header, format)."""
    cells = [[h for _, h, _ in cols]]
    for r in rows:
        cells.append([("—" if r.get(k) is None else format(r[k], f)) for k, _, f in cols])
    width = [max(len(c[i]) for c in cells) for i in range(len(cols))]
    lines = ["  ".join(c[i].ljust(width[i]) for i in range(len(cols))) for c in cells]
    lines.insert(1, "  ".join("-" * w for w in width))
    return "\n".join(lines)


def run(out: Path, quick: bool = False) -> dict:
    from .paper_cases import paper_cases

    t0 = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results: dict = {}
    _progress("paper cases 1 and 2 (LTI, R from J×1.6, B×1.2, 0.6 ms delay)", t0)
    rows = [r.as_dict() for r in paper_cases()]
    results["paper_cases"] = rows
    table = _table(rows, [("case", "case", "s"), ("variant", "variant", "s"), ("order", "order", "d"),
                          ("gain", "gain", ".4f"), ("cutoff", "corner rad/s", ".4g"), ("rs_norm", "‖RQ‖∞ exact", ".4f"),
                          ("objective", "‖WS‖₂", ".4f"), ("objective_q0", "‖WS‖₂ Q=0", ".4f"),
                          ("distance_to_published", "vs published Q", ".2%"), ("status", "status", "s")])
    print(table)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float))
    (out / "report.md").write_text("# qsynth reproduce\n\n## The paper's two design cases (LTI)\n\n```\n" + table + "\n```\n")
    _progress(f"wrote {out / 'report.md'} and {out / 'results.json'}", t0)
    return results
