"""The C sources of an export: the checked prefix, the CasADi-generated step, the API header and
thin wrapper of each variant, and the test driver.

Everything written into C text is a checked C identifier (:func:`check_name`), a C type name, an
integer, a number written from a float (:func:`c_number`) or the header comment (whose every line
passed :func:`qsynth.codegen.header_comment.comment_safe`); the fixed text comes from the
templates of :mod:`qsynth.codegen.c_template`. The controller sources include ``math.h`` only
(:data:`ALLOWED_INCLUDES`).
"""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np

from qsynth.codegen.c_template import render
from qsynth.controller.twodof import BLOCK_ORDER, TwoDOFController
from qsynth.core.errors import ExportError

__all__ = ["MAX_NAME", "ALLOWED_INCLUDES", "check_name", "c_number", "write_variant", "driver_source"]


_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


#: C99 and C11 keywords: not accepted as the prefix ``name`` (nor is any name with a leading underscore).
_C_RESERVED = frozenset("auto break case char const continue default do double else enum extern float for goto if "
                        "inline int long register restrict return short signed sizeof static struct switch "
                        "typedef union unsigned void volatile while _Bool _Complex _Imaginary _Alignas _Alignof "
                        "_Atomic _Generic _Noreturn _Static_assert _Thread_local".split())


#: Longest C prefix accepted.
MAX_NAME = 40


#: Headers the controller sources may include (the test driver may include more).
ALLOWED_INCLUDES = frozenset({"math.h"})


#: Options of :class:`casadi.CodeGenerator` for the step: plain C with a header, no memory
#: management, ``math.h`` included; ``casadi_real`` is set per variant.
_CASADI_OPTIONS = {"with_header": True, "casadi_int": "int", "with_mem": False, "main": False, "mex": False,
                   "cpp": False, "with_export": False, "include_math": True, "verbose": False}


def check_name(name) -> str:
    """``name`` when it may prefix every C symbol and file of the export, else ExportError."""
    if not isinstance(name, str) or not _IDENT.fullmatch(name) or len(name) > MAX_NAME:
        shown = repr(name) if isinstance(name, str) else f"of type {type(name).__name__}"
        raise ExportError(f"name {shown[:80]} must be a C identifier of at most {MAX_NAME} characters (letters, "
                          "digits, _, not starting with a digit)")
    if name in _C_RESERVED:
        raise ExportError(f"name {name!r} is a C keyword; choose another prefix")
    if name.startswith("_"):
        raise ExportError(f"name {name!r} starts with an underscore: such identifiers are reserved to the C "
                          "implementation; choose another prefix")
    if name.lower().startswith("casadi"):
        raise ExportError(f"name {name!r} starts with 'casadi', the prefix of the CasADi-generated code's own "
                          "names; choose another prefix")
    if name == "test_driver":
        raise ExportError("name 'test_driver' would write test_driver.c twice (the controller and the driver); "
                          "choose another prefix")
    return name


def c_number(v: float, real: str) -> str:
    """``v`` as a C literal of type ``real``: 17 significant digits for double, 10 (rounded to float) for float."""
    if real == "float":
        return f"{float(np.float32(v)):.9e}f"
    return f"{v:.17e}"


def _casadi_step(f: ca.Function, directory: Path, core: str, real: str) -> ca.Function:
    """Write ``core.c`` and ``core.h``, the CasADi code of ``f`` as ``core_step`` in ``casadi_real = real``."""
    fun = ca.Function(f"{core}_step", f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out())
    cg = ca.CodeGenerator(core + ".c", {**_CASADI_OPTIONS, "casadi_real": real})
    cg.add(fun)
    cg.generate(str(directory) + "/")
    return fun


def _api_header(controller: TwoDOFController, name: str, real: str, state_real: str, n_p: int, layout,
                comment: str) -> str:
    """The text of ``name.h`` (template ``api.h.in``)."""
    up = name.upper()
    offsets = "\n".join(f"#define {up}_OFF_{k.upper()} {off}   /* {rows} x {cols} */"
                        for k, (off, rows, cols) in layout.items() if rows * cols)
    orders = "\n".join(f"#define {up}_ORDER_{b.upper()} {controller.blocks[b].n}" for b in BLOCK_ORDER)
    return render("api.h.in", comment=comment, guard=f"{up}_H", real=real, state_real=state_real, name=name, up=up,
                  nx=str(controller.nx), n_p=str(n_p), ts=f"{controller.Ts:.17g}", orders=orders, offsets=offsets)


def _api_source(name: str, real: str, fun: ca.Function, pvec) -> str:
    """The text of ``name.c`` (template ``api.c.in``): the default coefficients and the wrapper of ``fun``."""
    n_p = pvec.size
    init = ",\n".join("    " + ", ".join(c_number(v, real) for v in pvec[i:i + 4]) for i in range(0, n_p, 4))
    sz_iw, sz_w = fun.sz_iw(), fun.sz_w()
    work = ""
    call_iw, call_w = "0", "0"
    if sz_iw:
        work += f"    int iw[{sz_iw}];\n"
        call_iw = "iw"
    if sz_w:
        work += f"    {name}_real w[{sz_w}];\n"
        call_w = "w"
    return render("api.c.in", name=name, up=name.upper(), core=f"{name}_casadi", fname=fun.name(), init=init,
                  n_arg=str(max(fun.sz_arg(), 4)), n_res=str(max(fun.sz_res(), 4)), work=work, call_iw=call_iw,
                  call_w=call_w)


def write_variant(controller: TwoDOFController, directory: Path, name: str, real: str, state_real: str,
                  f: ca.Function, pvec, layout, comment: str) -> list[Path]:
    """Write one variant of the code into ``directory``: ``name.h``, ``name.c``, ``name_casadi.c/.h``.

    Parameters
    ----------
    controller : TwoDOFController
    directory : pathlib.Path
    name : str
        The variant's checked C prefix.
    real, state_real : str
        ``"double"`` or ``"float"``: the step's arithmetic (``casadi_real``), and the state's type.
    f : casadi.Function
        The parametric step (:func:`qsynth.controller.coefficients.parametric_step`).
    pvec : numpy.ndarray
        The default coefficients, already rounded for ``real``.
    layout : mapping
        The coefficient layout, for the header's offsets.
    comment : str
        The header comment (:func:`qsynth.codegen.header_comment.header_comment`).

    Returns
    -------
    list of pathlib.Path
        The four files, in the order above.
    """
    core = f"{name}_casadi"
    fun = _casadi_step(f, directory, core, real)
    hp, cp = directory / f"{name}.h", directory / f"{name}.c"
    hp.write_text(_api_header(controller, name, real, state_real, pvec.size, layout, comment))
    cp.write_text(_api_source(name, real, fun, pvec))
    return [hp, cp, directory / f"{core}.c", directory / f"{core}.h"]


def driver_source(name: str) -> str:
    """The text of ``test_driver.c`` for the checked prefix ``name`` (template ``test_driver.c.in``)."""
    return render("test_driver.c.in", name=name, up=name.upper())
