"""Building and running an export's test driver (``test_driver.c``): the compiler command line of
one variant and the driver's report parsed into numbers.
"""

from __future__ import annotations

import subprocess

from qsynth.codegen.c_export import ExportResult
from qsynth.core.errors import ExportError

__all__ = ["compile_command", "run_driver"]


def compile_command(result: ExportResult, output, *, f32: bool = False, cc: str = "cc", flags=()) -> list[str]:
    """The ``cc`` command line that builds ``test_driver`` for one variant of ``result``."""
    nm = result.name + ("_f32" if f32 else "")
    d = result.directory
    return [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", *flags, *(["-DTEST_F32"] if f32 else []),
            "-I", str(d), str(d / "test_driver.c"), str(d / f"{nm}.c"), str(d / f"{nm}_casadi.c"),
            "-o", str(output), "-lm"]


def run_driver(executable, vectors, *args, timeout: float = 120.0) -> dict:
    """Run a built ``test_driver`` on ``vectors`` (more arguments: ``-p FILE``, ``-i``, ``-b N``, …) and
    parse its report: ``{"samples", "u", "xi", "beta"}``, each signal ``{"max_abs_err", "max_abs",
    "rel_to_max"}``, with ``"interleaved_max_diff"`` (``-i``) and ``"ns_per_step"`` (``-b``).

    Raises
    ------
    ExportError
        The driver cannot be run, times out or exits with a non-zero status.
    """
    try:
        p = subprocess.run([str(executable), str(vectors), *map(str, args)], capture_output=True, text=True,
                           timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ExportError(f"cannot run {str(executable)!r}: {exc}") from exc
    if p.returncode != 0:
        raise ExportError(f"{str(executable)!r} exited with {p.returncode}: {p.stderr.strip()}")
    out = {}
    for line in p.stdout.splitlines():
        w = line.split()
        if w and w[0] in ("u", "xi", "beta"):
            out[w[0]] = {"max_abs_err": float(w[2]), "max_abs": float(w[4]), "rel_to_max": float(w[6])}
        elif w and w[0] == "samples":
            out["samples"] = int(w[1])
        elif w and w[0] == "interleaved_max_diff":
            out["interleaved_max_diff"] = float(w[1])
        elif w and w[0] == "steps":
            out["ns_per_step"] = float(w[3])
    return out
