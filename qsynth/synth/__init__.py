"""Synthesizers of the free parameter Q, all on one :class:`DesignProblem`, all returning a
:class:`Design`. Pick one with :func:`synthesize`."""

from __future__ import annotations

import ast
import difflib
import inspect
import textwrap
from importlib import import_module
from importlib.util import find_spec
from pathlib import Path

from qsynth.core.errors import DesignError
from qsynth.core.limits import ORDER_RANGES, check_order
from qsynth.synth.certificate import Certificate
from qsynth.synth.design import Design, check_q, make_design
from qsynth.synth.records import GivenSteps
from qsynth.synth.problem import DesignProblem
from qsynth.synth.compiled import RSNorm
from qsynth.synth.loop_maps import default_weight
from qsynth.synth.status import Status

__all__ = ["synthesize", "verify", "METHODS", "DesignProblem", "Design", "Certificate", "Status", "default_weight", "check_q",
           "make_design", "RSNorm"]

#: method name → (module, function). Modules are imported on first use so that the paper
#: algorithm does not pay for cvxpy or CasADi.
METHODS = {
    "paper": ("qsynth.synth.paper", "synthesize_paper"),
    "convex": ("qsynth.synth.convex", "synthesize_convex"),
    "fixed-order": ("qsynth.synth.fixed_order", "synthesize_fixed_order"),
    "hinf": ("qsynth.synth.hinf", "synthesize_hinf"),
}


def _synthesizer(method):
    if not isinstance(method, str) or method not in METHODS:
        shown = repr(method) if isinstance(method, str) else f"of type {type(method).__name__}"
        raise DesignError(f"unknown synthesis method {shown}; choose one of {', '.join(METHODS)}")
    mod, fn = METHODS[method]
    return getattr(import_module(mod), fn)


def _option_names(fn) -> list[str]:
    params = list(inspect.signature(fn).parameters.values())[1:]  # after ``problem``
    return [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]


def synthesize(problem: DesignProblem, method: str = "paper", *args, **options) -> Design:
    # The docstring is assembled below from the synthesizers' own signatures and docstrings.
    if not isinstance(problem, DesignProblem):
        raise DesignError(f"problem must be a DesignProblem, got a {type(problem).__name__}")
    fn = _synthesizer(method)
    if args:
        raise DesignError(f"options of method {method!r} go by keyword (e.g. order=4), got {len(args)} positional")
    valid = _option_names(fn)
    for name in options:
        if name not in valid:
            close = difflib.get_close_matches(name, valid, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            others = [m for m, (mod, f) in METHODS.items() if m != method]
            elsewhere = [m for m in others if name in _signature_names(m)]
            where = f"; it is an option of {', '.join(elsewhere)}" if elsewhere else ""
            raise DesignError(f"method {method!r} has no option {name!r}{hint}{where}; "
                              f"its options are {', '.join(valid)}")
    if "order" in options and method in ORDER_RANGES:
        options["order"] = check_order(method, options["order"], DesignError)
    return fn(problem, **options)


def _signature_names(method: str) -> list[str]:
    """Option names of ``method`` from its source (no import: cvxpy/CasADi stay unloaded)."""
    return [name for name, _, _ in _source_options(method)]


def _source_options(method: str) -> list[tuple[str, str, str]]:
    """(name, default, first line of its description) for each option of ``method``, read from
    the synthesizer's source with :mod:`ast`, so that the docstring follows the code."""
    mod, fn = METHODS[method]
    try:
        spec = find_spec(mod)
        tree = ast.parse(Path(spec.origin).read_text(encoding="utf-8"))
    except (OSError, AttributeError, SyntaxError, ValueError):  # pragma: no cover - source missing
        return []
    node = next((n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == fn), None)
    if node is None:  # pragma: no cover
        return []
    a = node.args
    pos = a.posonlyargs + a.args
    defaults = [None] * (len(pos) - len(a.defaults)) + list(a.defaults)
    items = list(zip(pos, defaults))[1:] + list(zip(a.kwonlyargs, a.kw_defaults))
    doc = _parameter_lines(ast.get_docstring(node) or "")
    return [(arg.arg, "required" if d is None else ast.unparse(d), doc.get(arg.arg, "")) for arg, d in items]


def _parameter_lines(doc: str) -> dict[str, str]:
    """name → description (joined into one line), from a numpydoc "Parameters" section."""
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines[:-1])
                     if ln.strip() == "Parameters" and set(lines[i + 1].strip()) == {"-"}) + 2
    except StopIteration:
        return {}
    out: dict[str, list[str]] = {}
    names: list[str] = []
    for k in range(start, len(lines)):
        ln, text = lines[k], lines[k].strip()
        if not text:
            continue
        if not ln[:1].isspace():
            if k + 1 < len(lines) and set(lines[k + 1].strip()) == {"-"}:
                break  # the next section
            names = [n.strip() for n in text.split(" : ")[0].split(",")]
            for n in names:
                out.setdefault(n, [])
        else:
            for n in names:
                out[n].append(text)
    return {n: " ".join(v) for n, v in out.items()}


def _synthesize_doc() -> str:
    lines = [
        'Design Q for ``problem`` with ``method`` ∈ {"paper", "convex", "fixed-order"}.',
        "",
        "Options go by keyword to the method's synthesizer; an option the method does not have,",
        "or an order outside the documented range, is a :class:`~qsynth.core.errors.DesignError` that",
        "names it and lists the valid ones. Ranges: "
        + "; ".join(f"{m} order {lo}–{hi}" for m, (lo, hi) in ORDER_RANGES.items()) + ".",
        "",
        "Options by method (name = default: description)",
        "-----------------------------------------------",
    ]
    for method, (mod, fn) in METHODS.items():
        lines += ["", f'method="{method}" (:func:`{mod}.{fn}`):']
        for name, default, desc in _source_options(method):
            lines.append(f"    {name} = {default}")
            if desc:
                lines += textwrap.wrap(desc, 92, initial_indent="        ", subsequent_indent="        ")
    lines += ["", "Returns", "-------", "Design", "    Verified: exact ‖R Q‖∞ where R is rational; see :class:`Design`."]
    return "\n".join(lines)


synthesize.__doc__ = _synthesize_doc()


def verify(problem: DesignProblem, Q, method: str = "user") -> Certificate:
    """The :class:`~qsynth.synth.certificate.Certificate` of a Q of your own on ``problem``: every
    statement (robust stability on every model and route, DC, objective, roll-off), its numbers
    (``rs_norm``, ``objective``, …) and ``accepted``.

    Q is checked and made minimal as a synthesizer's Q is. ``method`` only words the roll-off
    statement. Raises :class:`~qsynth.core.errors.UnstableError` /
    :class:`~qsynth.core.errors.ImproperError` when Q is not in RH∞, and
    :class:`~qsynth.core.errors.DesignError` when ``problem`` is not a DesignProblem or ``method``
    not a string. The status is FEASIBLE when every binding statement holds, else VIOLATED.
    """
    import time

    if not isinstance(problem, DesignProblem):
        raise DesignError(f"problem must be a DesignProblem, got a {type(problem).__name__}")
    if not isinstance(method, str):
        raise DesignError(f"method label must be a string, got a {type(method).__name__}")
    return make_design(problem, Q, method, Status.FEASIBLE, time.perf_counter(), GivenSteps("given")).certificate
