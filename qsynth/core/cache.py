"""Where compiled helpers go: qsynth's cache folder, never the working directory.

CasADi's just-in-time compilation (``"jit": True`` with the ``shell`` compiler) writes the
generated C source (``jit_tmp*.c``) and the compiled library (``tmp_casadi_compiler_shell*.so``)
into the current directory unless told otherwise. :func:`jit_options` tells it: both go to
``cache_dir() / "jit"``, and CasADi removes them when the function is released. The robot's
compiled closed loops (``qsynth.robot.native_loop``) go to the same folder and stay there, named
by a hash of what they were compiled from, so that a later process loads them instead of
compiling them again.

The folder is, in this order: ``$QSYNTH_CACHE_DIR`` when set; on Windows
``%LOCALAPPDATA%\\qsynth``; on macOS ``~/Library/Caches/qsynth``; else
``$XDG_CACHE_HOME/qsynth`` (default ``~/.cache/qsynth``). This module imports only the
standard library (the robot package is a foundation that imports nothing else from qsynth).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

__all__ = ["CACHE_ENV", "cache_dir", "jit_directory", "jit_options"]

#: Environment variable that overrides the cache folder.
CACHE_ENV = "QSYNTH_CACHE_DIR"


def cache_dir() -> Path:
    """qsynth's cache folder (module docstring), not created."""
    given = os.environ.get(CACHE_ENV)
    if given:
        return Path(given).expanduser()
    if sys.platform == "win32" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "qsynth"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "qsynth"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "qsynth"


def jit_directory() -> Path:
    """``cache_dir() / "jit"``, created when missing; an ``OSError`` names the folder when it
    cannot be created (set ``QSYNTH_CACHE_DIR`` to a writable folder)."""
    d = cache_dir() / "jit"
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OSError(f"cannot create qsynth's cache folder {str(d)!r} for compiled code ({exc.strerror}); "
                      f"set {CACHE_ENV} to a writable folder") from exc
    return d


def jit_options(flags=("-O2",)) -> dict:
    """Options of a CasADi Function compiled just in time by the system C compiler, with its
    source and library in :func:`jit_directory` (removed by CasADi when the function is freed)."""
    return {"jit": True, "compiler": "shell",
            "jit_options": {"flags": list(flags), "verbose": False, "directory": str(jit_directory()) + os.sep}}
