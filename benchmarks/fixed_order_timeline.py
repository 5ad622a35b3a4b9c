"""Where one fixed-order design's time goes on its workers: a timeline of its tasks, by order.

    uv run python benchmarks/fixed_order_timeline.py                      # the robot, order 6
    uv run python benchmarks/fixed_order_timeline.py --problem deployable --order 4

Runs ``synthesize(problem, "fixed-order", order=N)`` once, with its default workers, in this
process (the problems of ``benchmarks/speed.py``; the robot's R is identified first), and prints
every task of the design as it ran: when it started and ended (seconds from the design's start),
where ("ahead": queued ahead on a worker, ``ForkedWorkers.ahead``; "own": the order's own task on
a worker; "here": in the designing process), and what it was (screening or polish, order, start).
A task of the order that took a result queued ahead is marked "taken".

Then, per order, the time from its first screening to its last polish and the time of its
tasks from the order below (the screening and polish of the start that is the optimum of order
n − 1), and the chain of the ladder: the time before order 1 (the convex and paper starts,
designed one after the other) and those tasks of orders 2 … N. Each of them waits for the order
below to end, so on any number of workers the design ends no sooner than the convex start plus
those tasks, as long as it computes what it computes now.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problem", default="robot", choices=("robot", "paper-case", "deployable"))
    ap.add_argument("--order", type=int, default=6, help="fixed order (default 6)")
    return ap.parse_args(argv)


def main(argv=None) -> None:
    args = _parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import tempfile

    import speed

    import qsynth.synth.fixed_order as fo
    from qsynth.core import forked
    from qsynth.synth import synthesize

    with tempfile.TemporaryDirectory() as tmp:
        fit = str(Path(tmp) / "robot_fit.pkl")
        if args.problem == "robot":
            print("identifying the robot's joint 3 ...", flush=True)
            speed._robot_fit(fit)
        problem = speed._problem(args.problem, fit)
    events, t0 = [], [0.0]
    now = lambda: time.perf_counter() - t0[0]  # noqa: E731

    def label(task):
        return " ".join(str(k) for k in task.ahead[:3]) if task.ahead else task.remote.__name__

    submit, claim, local_run = forked.ForkedWorkers._submit, forked.ForkedWorkers._claim, forked.ForkedWorkers.run

    def traced_submit(self, task, own=False):
        start, fut = now(), submit(self, task, own)
        fut.add_done_callback(lambda f: events.append((start, now(), "own" if own else "ahead", label(task))))
        return fut

    def traced_claim(self, task):
        fut = claim(self, task)
        if fut is not None:
            events.append((now(), None, "taken", label(task)))
        return fut

    def traced_local(task):
        def local():
            start = now()
            try:
                return task.local()
            finally:
                events.append((start, now(), "here", label(task)))
        return forked.Task(local, task.remote, task.args, task.ahead)

    def traced_run(self, count, task_for, on_result=None):
        return local_run(self, count, lambda k: traced_local(task_for(k)), on_result)

    orders = {}
    screen, polish = fo.screen, fo.polish_best

    def traced_screen(problem, gp, nlp, *a, **kw):
        orders.setdefault(nlp.n, [now(), None])
        return screen(problem, gp, nlp, *a, **kw)

    def traced_polish(problem, gp, nlp, *a, **kw):
        try:
            return polish(problem, gp, nlp, *a, **kw)
        finally:
            orders[nlp.n][1] = now()

    ahead = forked.ForkedWorkers.ahead

    def traced_ahead(self, key, task, then=None, priority=0.0):  # the key names the task in the timeline
        return ahead(self, key, forked.Task(task.local, task.remote, task.args, key), then, priority)

    forked.ForkedWorkers._submit, forked.ForkedWorkers._claim = traced_submit, traced_claim
    forked.ForkedWorkers.ahead = traced_ahead
    forked.ForkedWorkers.run = traced_run
    fo.screen, fo.polish_best = traced_screen, traced_polish
    t0[0] = time.perf_counter()
    d = synthesize(problem, "fixed-order", order=args.order)
    total = now()
    print(f"\n{args.problem}, fixed order {args.order}: {total:.2f} s, objective {d.objective:.9g} ({d.status}), "
          f"{forked.forking()} worker(s)")
    print(f"{'start s':>8} {'end s':>7} {'where':<6} task")
    for start, end, where, what in sorted(events, key=lambda e: e[0]):
        print(f"{start:8.3f} {'' if end is None else f'{end:7.3f}':>7} {where:<6} {what}")
    first = min(v[0] for v in orders.values())
    print(f"\nthe starts designed before order 1: {first:.2f} s")
    ladder = 0.0
    for n in sorted(orders):
        a, b = orders[n]
        own = sum(e[1] - e[0] for e in events
                  if e[1] is not None and e[2] != "ahead" and e[3].endswith(f"{n} order {n - 1} optimum"))
        ladder += own
        print(f"order {n}: {a:.2f}–{b:.2f} s ({b - a:.2f} s), its tasks from the order below {own:.2f} s")
    print(f"the chain of the ladder: the starts {first:.2f} s + the tasks from the order below {ladder:.2f} s "
          f"= {first + ladder:.2f} s of the design's {total:.2f} s")

if __name__ == "__main__":
    main()
