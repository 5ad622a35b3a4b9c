"""The per-frequency functions of the fixed-order NLP compiled to C, kept in qsynth's cache folder.

IPOPT spends most of an iteration evaluating the per-frequency terms of
:mod:`qsynth.synth.fixed_order_structure` (the Hessian of the Lagrangian above all, then f and g,
which it evaluates at every trial point: twice an iteration). CasADi's virtual machine evaluates
them about ten times slower than the same operations compiled, so the small SX functions of one
shape (the terms of f and g and their derivatives) are generated as C (``casadi.CodeGenerator``), compiled once by
the system C compiler into :func:`qsynth.core.cache.jit_directory` under a hash of their source,
the flags, the compiler and CasADi's version, and loaded with ``casadi.external``; a later
process loads the library instead of compiling it. The compiled code runs the operations of the
SX functions in their order (``-ffp-contract=off``: no fused multiply-add), so it gives the
numbers the virtual machine gives.

Without a C compiler, when compiling or loading fails, or with ``QSYNTH_NLP_JIT=0``, the SX
functions are used as they are (the same numbers, slower).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile

import casadi as ca

from qsynth.core.cache import jit_directory

__all__ = ["FLAGS", "JIT_ENV", "compiled"]

#: Compiler flags of the generated C.
FLAGS = ("-O2", "-ffp-contract=off")
#: Environment variable: "0" evaluates the SX functions instead of compiling them.
JIT_ENV = "QSYNTH_NLP_JIT"

_LOADED: dict = {}


def _compiler() -> str | None:
    return shutil.which("gcc") or shutil.which("cc")


def _library(source: str, cc: str):
    """The compiled library of ``source`` (from the cache folder, or compiled into it now), or None."""
    machine = os.uname().machine if hasattr(os, "uname") else ""
    key = "\n".join([source, " ".join(FLAGS), cc, ca.__version__, sys.platform, machine])
    name = "nlp_" + hashlib.sha256(key.encode()).hexdigest()[:32]
    folder = jit_directory()
    lib = folder / (name + (".dll" if sys.platform == "win32" else ".so"))
    if lib.exists():
        return lib
    fd, tmp_src = tempfile.mkstemp(suffix=".c", prefix=name + ".", dir=folder)
    with os.fdopen(fd, "w") as fh:
        fh.write(source)
    tmp_lib = tmp_src[:-2] + lib.suffix
    try:
        proc = subprocess.run([cc, *FLAGS, "-fPIC", "-shared", tmp_src, "-o", tmp_lib, "-lm"],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            return None
        os.replace(tmp_lib, lib)  # atomic: a process that finds the library finds it whole
    finally:
        for p in (tmp_src, tmp_lib):
            if os.path.exists(p):
                os.remove(p)
    return lib


def compiled(functions: dict) -> dict:
    """``functions`` (name → SX Function, distinct function names) as compiled external
    functions of the same signatures, or as given when they cannot be compiled (module docstring)."""
    cc = _compiler()
    if cc is None or os.environ.get(JIT_ENV, "1").strip() == "0":
        return functions
    gen = ca.CodeGenerator("qsynth_nlp", {"with_header": False})
    for f in functions.values():
        gen.add(f)
    source = gen.dump()
    if source in _LOADED:
        return dict(_LOADED[source])
    try:
        lib = _library(source, cc)
        if lib is None:
            return functions
        out = {k: ca.external(f.name(), str(lib)) for k, f in functions.items()}
    except (OSError, RuntimeError):  # an unwritable cache folder, a library that does not load
        return functions
    _LOADED[source] = out
    return dict(out)
