"""The command line's option values, its help formatter and its parser.

Each value type parses one option's text and raises :class:`argparse.ArgumentTypeError` with
one sentence that names the value (the parser prints it as ``qsynth: error: …``, exit 2).
Standard library and :mod:`qsynth.core.limits` only: ``--help`` and these checks import no
numerics.
"""

from __future__ import annotations

import argparse
import math
import re
import textwrap

from qsynth.app.exits import EXIT_USAGE
from qsynth.core.limits import DEFAULT_TS, ORDER_RANGES, PADE_MAX, TS_RANGE, sampling_period

__all__ = ["fmt", "positive", "nonnegative", "period", "fraction", "count", "pade_order", "objective",
           "noise_factor", "q_order", "HelpFormatter", "Parser", "join_negative_values", "wrap"]


def fmt(v: float) -> str:
    return f"{v:g}"


def _number(name, allow_zero: bool, hint: str = ""):
    need = "non-negative" if allow_zero else "positive"

    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
            raise argparse.ArgumentTypeError(f"{name} must be {need}{hint}, got {text!r}")
        return v

    return parse


def positive(name, hint=""):
    return _number(name, allow_zero=False, hint=hint)


def nonnegative(name, hint=""):
    return _number(name, allow_zero=True, hint=hint)


def period(text):
    v = positive("Ts")(text)
    v = sampling_period(v, argparse.ArgumentTypeError)
    lo, hi = TS_RANGE
    if not lo <= v <= hi:
        raise argparse.ArgumentTypeError(
            f"Ts = {fmt(v)} s is outside the range of controller sampling periods qsynth accepts, "
            f"{fmt(lo)}–{fmt(hi)} s (the paper samples at {fmt(DEFAULT_TS)} s)")
    return v


def fraction(name):
    def parse(text):
        v = nonnegative(name)(text)
        if not v < 1:
            raise argparse.ArgumentTypeError(f"{name} must lie in [0, 1), got {text!r}")
        return v

    return parse


def count(name, low=1, high=None, why=""):
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            try:  # 1e6 or 1000.0: a whole number written as a float
                f = float(text)
            except ValueError:
                f = math.nan
            if not (math.isfinite(f) and f.is_integer()):
                raise argparse.ArgumentTypeError(f"{name} must be an integer, got {text!r}") from None
            v = int(f)
        if v < low:
            raise argparse.ArgumentTypeError(f"{name} must be at least {low}, got {v}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"{name} must be at most {high}{why}, got {v}")
        return v

    return parse


def pade_order(text):
    v = count("Padé order")(text)
    if v > PADE_MAX:
        raise argparse.ArgumentTypeError(
            f"Padé order {v} is above {PADE_MAX}: beyond it the loop realization of R loses accuracy to rounding "
            "(measured: 2 % error at order 16, 21 % at 25) while the Padé model itself is already exact to rounding")
    return v


def objective(text):
    """``output``, ``input-disturbance`` or ``sum:ALPHA`` (checked fully by DesignProblem)."""
    if text in ("output", "input-disturbance"):
        return text
    if text.startswith("sum:"):
        try:
            alpha = float(text[4:])
        except ValueError:
            alpha = float("nan")
        if math.isfinite(alpha) and alpha >= 0:
            return ("sum", alpha)
    raise argparse.ArgumentTypeError(
        f"objective must be 'output', 'input-disturbance' or 'sum:ALPHA' with ALPHA ≥ 0, got {text!r}")


def settle_time(text):
    """``pid``, ``off`` or a positive time constant in seconds (the design problem's ``settle``)."""
    if text.lower() == "pid":
        return "pid"
    if text.lower() in ("off", "none"):
        return None
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"settle must be 'pid', 'off' or a positive number of seconds, got {text!r}")
    return v


def noise_factor(text):
    if text.lower() in ("off", "none"):
        return None
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"noise factor must be a number above 1 or 'off', got {text!r}") from None
    if not (math.isfinite(v) and v > 1):
        raise argparse.ArgumentTypeError(f"noise factor must be a number above 1 or 'off', got {text!r}")
    return v


def q_order(text):
    """Q order: an integer in the union of the methods' ranges; the method's own range is
    checked once the method is known (:mod:`qsynth.app.checks`)."""
    lo = min(r[0] for r in ORDER_RANGES.values())
    hi = max(r[1] for r in ORDER_RANGES.values())
    ranges = ", ".join(f"{m} {a}–{b}" for m, (a, b) in ORDER_RANGES.items())
    v = count("order", low=lo)(text)
    if v > hi:
        raise argparse.ArgumentTypeError(f"order must be at most {hi} ({ranges}), got {v}")
    return v


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Shows the default of every option that does not state it in its help text."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default is argparse.SUPPRESS or "default" in text or action.option_strings == []:
            return text
        if isinstance(action, (argparse._StoreTrueAction, argparse._HelpAction)):
            return text
        d = action.default
        shown = "none" if d is None else (fmt(d) if isinstance(d, float) else str(d))
        return f"{text} (default: {shown})" if text else f"(default: {shown})"


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message):  # one line, exit 2, as for every other bad input
        self.exit(EXIT_USAGE, f"qsynth: error: {message}\n")


_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


def join_negative_values(argv):
    """``--delay -1e-3`` → ``--delay=-1e-3``: argparse reads a value that starts with '-' and is
    not a plain integer or decimal as an option ("expected one argument"); joined, it reaches
    the option's type check, which says what is wrong with it."""
    out = []
    for tok in argv:
        if out and _NEGATIVE_NUMBER.match(tok) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


def wrap(text: str) -> str:
    """Paragraphs (one per line) filled to the terminal-friendly width the help uses."""
    return "\n".join(textwrap.fill(par, width=88) for par in text.split("\n"))

