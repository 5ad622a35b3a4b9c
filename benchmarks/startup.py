"""Start-up cost of the command line, against the interpreter's own, in one run.

    uv run python benchmarks/startup.py            # 7 repetitions
    uv run python benchmarks/startup.py --repeat 15

Runs, alternating so that the machine's load hits all alike:

* ``python -c pass`` (the interpreter alone);
* ``qsynth --help`` and ``qsynth design --help``;
* ``qsynth design --kp -1`` (a one-line error from the argument checks);
* ``python -c "import qsynth, control"`` (for scale: what the help used to pay);

and prints the median wall time of each and its ratio to ``python -c pass``. ``qsynth`` is the
console script next to the interpreter (``python -m qsynth.app.cli`` where there is none).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
from pathlib import Path

PY = [sys.executable]
SCRIPT = Path(sys.executable).with_name("qsynth")  # the console script next to this interpreter
CLI = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "qsynth.app.cli"]

CASES = {
    "python -c pass": PY + ["-c", "pass"],
    "qsynth --help": CLI + ["--help"],
    "qsynth design --help": CLI + ["design", "--help"],
    "qsynth design --kp -1 (error)": CLI + ["design", "--kp", "-1"],
    "import qsynth, control (scale)": PY + ["-c", "import qsynth, control"],
}


def _parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=7, help="repetitions of each command (default 7)")
    return ap.parse_args(argv)


def _time(args) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=False)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    args = _parse_args(argv)
    if args.repeat < 1:
        raise SystemExit("startup.py: error: --repeat must be at least 1")
    for a in CASES.values():  # warm the file-system cache and the byte-code files
        _time(a)
    times = {name: [] for name in CASES}
    for _ in range(args.repeat):
        for name, a in CASES.items():
            times[name].append(_time(a))
    base = statistics.median(times["python -c pass"])
    print(f"{args.repeat} repetitions each; interpreter {sys.executable}; qsynth = {' '.join(CLI)}")
    print(f"{'command':<34} {'median s':>9} {'min s':>7} {'÷ python -c pass':>17}")
    for name, ts in times.items():
        med = statistics.median(ts)
        print(f"{name:<34} {med:>9.3f} {min(ts):>7.3f} {med / base:>17.1f}")


if __name__ == "__main__":
    main()
