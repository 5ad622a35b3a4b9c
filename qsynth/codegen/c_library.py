"""An export's controller as a shared library, called from Python through ctypes.

:func:`build_library` compiles one variant of an :class:`~qsynth.codegen.c_export.ExportResult`
(``name.c`` and ``name_casadi.c``) into a shared library; :class:`CController` loads it and runs
the exported ``name_step`` as a controller of the simulation's contract (``nx``, ``Ts``,
``initial_state()``, ``step(x, r, q)``): the C code itself, every sample, with the exported
default coefficients and a state struct of its own type (``name_state``, :data:`F32_STATE_REAL`
for the float variant).
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from qsynth.codegen.c_export import F32_STATE_REAL, ExportResult
from qsynth.core.errors import ExportError

__all__ = ["find_compiler", "library_command", "build_library", "CController"]

_CTYPES = {"double": ctypes.c_double, "float": ctypes.c_float}


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc``, ``gcc`` or ``clang`` on PATH; None if there is none."""
    return os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def library_command(result: ExportResult, output, *, f32: bool = False, cc: str = "cc") -> list[str]:
    """The ``cc`` command line that builds one variant of ``result`` as a shared library ``output``."""
    nm = result.name + ("_f32" if f32 else "")
    d = result.directory
    return [cc, "-std=c99", "-O2", "-shared", "-fPIC", "-I", str(d), str(d / f"{nm}.c"), str(d / f"{nm}_casadi.c"),
            "-o", str(output), "-lm"]


def build_library(result: ExportResult, output, *, f32: bool = False, cc: str | None = None) -> Path:
    """Compile one variant of ``result`` into the shared library ``output``.

    Raises
    ------
    ExportError
        No C compiler found (``cc`` None and none on PATH), or the compiler cannot be run or fails.
    """
    cc = cc or find_compiler()
    if not cc:
        raise ExportError("no C compiler found ('cc', 'gcc', 'clang' not on PATH and $CC unset): cannot build "
                          "the exported code")
    cmd = library_command(result, output, f32=f32, cc=cc)
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ExportError(f"cannot run the C compiler {cc!r}: {exc}") from exc
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or [""])[-1]
        raise ExportError(f"the C compiler {cc!r} failed on the exported code with status {p.returncode}: {last}")
    return Path(output)


class CController:
    """The exported step of a shared library (:func:`build_library`) as a simulation controller.

    Parameters
    ----------
    library : path-like
        The shared library of one variant.
    name : str
        That variant's C prefix (``result.name`` or ``result.name + "_f32"``).
    nx, n_coeffs : int
        The export's NX and coefficient count (:class:`~qsynth.codegen.c_export.ExportResult`).
    Ts : float
        Sampling period [s].
    real : {"double", "float"}
        The variant's arithmetic; the state is double for the double variant and
        :data:`F32_STATE_REAL` for the float one.

    ``step(x, r, q)`` copies x into the C state, calls ``name_step`` with the exported default
    coefficients and returns ``(x_next, u, xi, beta)`` as the Python controller does; r and q are
    rounded to the variant's type on the way in, as a drive's firmware would receive them.
    """

    def __init__(self, library, name: str, nx: int, n_coeffs: int, Ts: float, real: str = "double"):
        if real not in _CTYPES:
            raise ExportError(f"precision {real!r} must be 'double' or 'float'")
        try:
            self._lib = ctypes.CDLL(str(Path(library).resolve()))
            step = getattr(self._lib, f"{name}_step")
        except (OSError, AttributeError) as exc:
            raise ExportError(f"cannot load the controller {name!r} from {str(library)!r}: {exc}") from exc
        t = _CTYPES[real]
        s = _CTYPES[F32_STATE_REAL if real == "float" else "double"]
        self.nx, self.Ts, self.real, self.name = int(nx), float(Ts), real, name
        self._coeffs = (t * int(n_coeffs)).in_dll(self._lib, f"{name}_default_coeffs")
        self._state = (s * self.nx)()
        self._out = [t(), t(), t()]
        step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, t, t, ctypes.POINTER(t), ctypes.POINTER(t),
                         ctypes.POINTER(t)]
        step.restype = None
        self._step = step
        self._refs = [ctypes.byref(o) for o in self._out]
        self._coeff_ref, self._state_ref = ctypes.byref(self._coeffs), ctypes.byref(self._state)

    def initial_state(self) -> np.ndarray:
        """Zero state (``name_init``: all blocks at rest)."""
        return np.zeros(self.nx)

    def step(self, x, r, q):
        """One sample of the C step: ``(x_next, u, xi, beta)``."""
        self._state[:] = [float(v) for v in np.asarray(x, float).ravel()]
        self._step(self._coeff_ref, self._state_ref, float(r), float(q), *self._refs)
        return np.array(self._state[:], dtype=float), *(float(o.value) for o in self._out)
