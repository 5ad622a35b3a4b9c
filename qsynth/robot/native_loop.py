"""The sampled closed loop as a compiled C loop over one sample's function, kept across processes.

:mod:`qsynth.robot.loop_graph` describes one sample of the loop as a CasADi SX function
``(s, θ, r_k, τ_d[k]) -> (s_k+1, y_k)``. Here CasADi's code generator writes that function in C
and a short C driver runs it: for each of ``batch`` runs, ``n`` samples one after the other, the
state kept in two local buffers, each sample's outputs written straight into the caller's array.
Neither n nor the batch size is part of the compiled code, so one library serves every run length
and batch of a structure.

The library is compiled once with the system C compiler and the flags of
:data:`qsynth.robot.loop_graph.JIT_FLAGS` (no contraction into fused multiply-adds, no fast-math:
the compiled code rounds every operation as CasADi's virtual machine does) and kept in qsynth's
cache folder (:func:`qsynth.core.cache.jit_directory`, never the working directory) under a name
that hashes the generated source, the flags, the compiler's path and the CasADi version: a later
process with the same structure loads it without compiling. The source is kept beside it.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from qsynth.core.cache import jit_directory
from qsynth.core.errors import SimulationError

__all__ = ["NativeLoop", "compiler", "threads", "THREADS_ENV"]

_DRIVER = r"""
#include <string.h>
#include <pthread.h>

#define QS_NS {ns}
#define QS_NT {nt}
#define QS_NC {nc}
#define QS_NY {ny}
#define QS_SZ_ARG {sz_arg}
#define QS_SZ_RES {sz_res}
#define QS_SZ_IW {sz_iw}
#define QS_SZ_W {sz_w}

typedef struct {{
  const double *s0, *theta, *r, *d;
  double *s_n, *y;
  long long n, first, last;
  int status;
}} qs_job;

/* runs first .. last - 1 of the batch: s0 (batch, ns), theta (batch, nt), r (batch, n, nc),
   d (batch, n, 3) -> s_n (batch, ns), y (batch, n, ny), all row-major */
static void* qs_runs(void* job_) {{
  qs_job* job = (qs_job*) job_;
  const casadi_real* arg[QS_SZ_ARG];
  casadi_real* res[QS_SZ_RES];
  casadi_int iw[QS_SZ_IW + 1];
  casadi_real w[QS_SZ_W + 1];
  casadi_real s[2][QS_NS];
  long long b, k, n = job->n;
  int cur;
  job->status = 0;
  for (b = job->first; b < job->last; ++b) {{
    memcpy(s[0], job->s0 + b * QS_NS, sizeof(double) * QS_NS);
    cur = 0;
    for (k = 0; k < n; ++k) {{
      long long row = b * n + k;
      arg[0] = s[cur];
      arg[1] = job->theta + b * QS_NT;
      arg[2] = job->r + row * QS_NC;
      arg[3] = job->d + row * 3;
      res[0] = s[1 - cur];
      res[1] = job->y + row * QS_NY;
      if (qsynth_sample(arg, res, iw, w, 0)) {{ job->status = 1; return 0; }}
      cur = 1 - cur;
    }}
    memcpy(job->s_n + b * QS_NS, s[cur], sizeof(double) * QS_NS);
  }}
  return 0;
}}

/* the batch's runs on up to 8 threads, each a contiguous share of the runs (the runs are
   independent: the same numbers whatever the number of threads) */
CASADI_SYMBOL_EXPORT int qsynth_loop(const double* s0, const double* theta, const double* r, const double* d,
                                     double* s_n, double* y, long long n, long long batch, int threads) {{
  qs_job jobs[8];
  pthread_t ids[8];
  int started[8] = {{0}};
  int t, status = 0;
  if (threads < 1) threads = 1;
  if (threads > 8) threads = 8;
  if (threads > batch) threads = (int) (batch > 0 ? batch : 1);
  for (t = 0; t < threads; ++t) {{
    jobs[t].s0 = s0; jobs[t].theta = theta; jobs[t].r = r; jobs[t].d = d;
    jobs[t].s_n = s_n; jobs[t].y = y; jobs[t].n = n;
    jobs[t].first = batch * t / threads;
    jobs[t].last = batch * (t + 1) / threads;
  }}
  for (t = 1; t < threads; ++t) started[t] = pthread_create(&ids[t], 0, qs_runs, &jobs[t]) == 0;
  qs_runs(&jobs[0]);
  for (t = 1; t < threads; ++t) {{
    if (started[t]) pthread_join(ids[t], 0);
    else qs_runs(&jobs[t]);  /* no thread: this one runs them */
  }}
  for (t = 0; t < threads; ++t) status |= jobs[t].status;
  return status;
}}
"""


def compiler() -> str | None:
    """The system C compiler (``gcc``, else ``cc``), or None."""
    return shutil.which("gcc") or shutil.which("cc")


def _source(sample: ca.Function) -> str:
    """C source of ``sample`` (``qsynth_sample``) and the driver ``qsynth_loop``."""
    gen = ca.CodeGenerator("qsynth_loop_lib", {"with_header": False})
    gen.add(sample)
    sizes = dict(ns=sample.nnz_in(0), nt=sample.nnz_in(1), nc=sample.nnz_in(2), ny=sample.nnz_out(1),
                 sz_arg=sample.sz_arg(), sz_res=sample.sz_res(), sz_iw=sample.sz_iw(), sz_w=sample.sz_w())
    return gen.dump() + _DRIVER.format(**sizes)


def _library(source: str, flags: tuple[str, ...]) -> Path:
    """The compiled library of ``source``, from the cache folder or compiled into it now."""
    cc = compiler()
    key = "\n".join([source, _environment(flags)])
    name = "loop_" + hashlib.sha256(key.encode()).hexdigest()[:32]
    folder = jit_directory()
    lib = folder / (name + (".dll" if sys.platform == "win32" else ".so"))
    if lib.exists():
        return lib
    src = folder / (name + ".c")
    fd, tmp_src = tempfile.mkstemp(suffix=".c", prefix=name + ".", dir=folder)
    with os.fdopen(fd, "w") as fh:
        fh.write(source)
    tmp_lib = tmp_src[:-2] + lib.suffix
    try:
        proc = subprocess.run([cc, *flags, "-fPIC", "-shared", "-pthread", tmp_src, "-o", tmp_lib, "-lm"],
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise SimulationError(f"compiling the closed loop failed ({cc}):\n{proc.stderr.strip()[-2000:]}")
        os.replace(tmp_src, src)  # atomic: a process that finds the library finds it whole
        os.replace(tmp_lib, lib)
    finally:
        for p in (tmp_src, tmp_lib):
            if os.path.exists(p):
                os.remove(p)
    return lib


_LIBRARIES: dict = {}

#: Environment variable: the most threads one batch of runs uses (default: the cores this process may use).
THREADS_ENV = "QSYNTH_THREADS"


def threads() -> int:
    """Threads for the runs of one batch: ``$QSYNTH_THREADS``, else the cores available (at most 8)."""
    given = os.environ.get(THREADS_ENV, "").strip()
    if given:
        try:
            return max(1, min(8, int(given)))
        except ValueError:
            raise SimulationError(f"{THREADS_ENV} = {given!r} must be a whole number of threads") from None
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(8, cores))


def _environment(flags: tuple[str, ...]) -> str:
    cc = compiler()
    if cc is None:
        raise SimulationError("no C compiler (gcc or cc) on the PATH for the compiled closed loop")
    machine = os.uname().machine if hasattr(os, "uname") else ""
    return "\n".join([" ".join(flags), cc, ca.__version__, sys.platform, machine])


@functools.lru_cache(maxsize=1)
def _builders() -> str:
    """Hash of the modules that turn a loop structure into its sample function (an index entry
    written by other code is not read)."""
    here = Path(__file__).parent
    h = hashlib.sha256()
    for name in ("loop_graph.py", "dynamics.py", "model.py", "params.py", "controllers.py", "native_loop.py"):
        h.update((here / name).read_bytes())
    return h.hexdigest()


def _index(structure: str, flags: tuple[str, ...]) -> Path:
    """The file that names the library of ``structure`` (the repr of a loop structure)."""
    key = "\n".join([structure, _builders(), _environment(flags)])
    return jit_directory() / ("index_" + hashlib.sha256(key.encode()).hexdigest()[:32] + ".txt")


class NativeLoop:
    """The sample ``(s, θ, r, τ_d) -> (s_next, θ, y)`` of :mod:`.loop_graph` (an SX function) run by
    the compiled C driver (θ is not passed on: it is the same in every sample).

    ``structure`` (the repr of what the sample was built from, a :class:`LoopStructure` without its
    run length and batch) indexes the library: :meth:`indexed` finds it again in a later process
    without building the sample.
    """

    def __init__(self, sample: ca.Function, flags: tuple[str, ...], structure: str | None = None):
        ins = sample.sx_in()
        s_next, _, y = sample.call(ins)
        source = _source(ca.Function("qsynth_sample", ins, [s_next, y], sample.name_in(), ["s_next", "y"],
                                     {"cse": True}))
        path = _library(source, tuple(flags))
        if structure is not None:
            index = _index(structure, tuple(flags))
            fd, tmp = tempfile.mkstemp(suffix=".txt", prefix=index.stem + ".", dir=index.parent)
            with os.fdopen(fd, "w") as fh:
                fh.write(path.name)
            os.replace(tmp, index)
        self._load(path, (sample.nnz_in(0), sample.nnz_in(1), sample.nnz_in(2), sample.nnz_out(2)))

    @classmethod
    def indexed(cls, structure: str, sizes: tuple[int, int, int, int], flags: tuple[str, ...]):
        """The loop of ``structure`` compiled by an earlier process, or None. ``sizes``: entries of
        s, θ, r and y."""
        index = _index(structure, tuple(flags))
        try:
            path = index.parent / index.read_text().strip()
        except OSError:
            return None
        if not path.name.startswith("loop_") or not path.is_file():
            return None
        loop = cls.__new__(cls)
        loop._load(path, sizes)
        return loop

    def _load(self, path: Path, sizes: tuple[int, int, int, int]) -> None:
        self.ns, self.nt, self.nc, self.ny = (int(v) for v in sizes)
        if path not in _LIBRARIES:
            _LIBRARIES[path] = ctypes.CDLL(str(path))
        self.path = path
        self._fn = _LIBRARIES[path].qsynth_loop
        ptr = ctypes.POINTER(ctypes.c_double)
        self._fn.argtypes = [ptr] * 6 + [ctypes.c_longlong] * 2 + [ctypes.c_int]
        self._fn.restype = ctypes.c_int

    def evaluate(self, s0: np.ndarray, theta: np.ndarray, r: np.ndarray, tau_d: np.ndarray):
        """Runs ``s0`` (B, ns), ``theta`` (B, nθ), ``r`` (B, n, nc), ``tau_d`` (B, n, 3) -> the state
        after the last sample (B, ns) and the outputs (B, n, ny)."""
        B, n = r.shape[0], r.shape[1]
        args = [np.ascontiguousarray(a, dtype=float) for a in (s0, theta, r, tau_d)]
        shapes = [(B, self.ns), (B, self.nt), (B, n, self.nc), (B, n, 3)]
        if any(a.shape != s for a, s in zip(args, shapes)):
            raise SimulationError(f"shapes {[a.shape for a in args]}; expected {shapes}")
        states, outputs = np.empty((B, self.ns)), np.empty((B, n, self.ny))
        ptr = ctypes.POINTER(ctypes.c_double)
        ptrs = [a.ctypes.data_as(ptr) for a in (*args, states, outputs)]
        if self._fn(*ptrs, n, B, min(B, threads())) != 0:
            raise SimulationError("the compiled closed loop failed")
        return states, outputs
