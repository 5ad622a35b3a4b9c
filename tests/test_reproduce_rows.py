"""The rows ``qsynth reproduce`` designs for joint 3, without designing them: the full run adds
convex and fixed order with ``slow_mode`` on the deployable problem, each after its method's row
without it, and the quick run leaves them out."""

from __future__ import annotations

from concurrent.futures import Future

import pytest

import qsynth.jobs.reproduce_designs as rd


class _InlinePool:
    """Runs each task when it is submitted (the order of the rows must not depend on when)."""

    def submit(self, fn, *args, **kwargs):
        fut = Future()
        fut.set_result(fn(*args, **kwargs))
        return fut


@pytest.mark.parametrize("quick", [False, True])
def test_the_deployable_rows_and_their_order(monkeypatch, quick):
    asked = []
    monkeypatch.setattr(rd, "deployable_problem", lambda f3, ident: "deployable")
    monkeypatch.setattr(rd, "_table_task", lambda *a, **k: [])
    monkeypatch.setattr(rd, "synthesize", lambda problem, method, **opts: asked.append((problem, method, opts)) or method)
    rows = rd._designs("fit", None, None, quick, lambda msg: None, pool=_InlinePool())
    labels = [r[0] for r in rows]
    n_c, n_f = (rd.QUICK_CONVEX[-1], rd.QUICK_FIXED[-1]) if quick else (rd.DIST_CONVEX, rd.DIST_FIXED)
    want = ["paper · deployable", f"convex · deployable {n_c}"]
    want += [] if quick else [f"convex · deployable slow {rd.SLOW_CONVEX}"]
    want += [f"fixed-order · deployable {n_f}"]
    want += [] if quick else [f"fixed-order · deployable slow {rd.SLOW_FIXED}"]
    assert labels == want + ["hinf · deployable"]
    slow = [(m, o) for p, m, o in asked if o.get("slow_mode")]
    assert all(p == "deployable" for p, _, _ in asked)
    assert slow == ([] if quick else [("fixed-order", {"order": rd.SLOW_FIXED, "slow_mode": True}),
                                      ("convex", {"order": rd.SLOW_CONVEX, "slow_mode": True})])
    assert all(not r[2] for r in rows)  # the deployable rows are not the output objective's
