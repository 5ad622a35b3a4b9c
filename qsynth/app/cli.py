"""Command line: ``qsynth reproduce | design | identify | export | campaign | sil``.

Every failure a user can cause ends with one line ``qsynth: error: …``. Exit status: 0 when
the job succeeded (for ``design``: the design is usable), 1 when a design was computed but is
not usable (a status other than optimal/feasible, or the loop with the true plant is
unstable) or a solver failed, 2 for bad input, 130 when interrupted (Ctrl-C), 143 when terminated
(SIGTERM).

How an error ends the run (:func:`failure`): a :class:`~qsynth.core.errors.SolverFailure`
exits 1 with ``qsynth: error: …``; any other :class:`~qsynth.core.errors.QsynthError` is bad
input (named by the package's checks), as is an :class:`OSError` (a file or folder the user
named that cannot be read or written): exit 2 with ``qsynth: error: …``. Anything else is a
bug of qsynth or of a library it calls: exit 1 with ``qsynth: internal error: <Type>:
<message> (please report; QSYNTH_TRACEBACK=1 shows the traceback)``, or the traceback itself
when ``QSYNTH_TRACEBACK`` is set.

This module imports only the standard library and the command line's own modules (parser,
checks, options), which import only :mod:`qsynth.core.errors`, :mod:`qsynth.core.defaults` and
:mod:`qsynth.core.limits`: ``--help`` and argument checks must not pay for python-control,
SciPy, cvxpy, CasADi or matplotlib, which the subcommands import when they run.
"""

from __future__ import annotations

import os
import re
import sys
import warnings

from qsynth.app.arguments import join_negative_values
from qsynth.app.checks import check_args
from qsynth.app.exits import (
    EXIT_INTERRUPTED,
    EXIT_NOT_USABLE,
    EXIT_OK,
    EXIT_TERMINATED,
    EXIT_USAGE,
)
from qsynth.app.interrupts import Interrupts
from qsynth.app.options import (
    CampaignOptions,
    DesignOptions,
    ExportOptions,
    IdentifyOptions,
    ReproduceOptions,
    SilOptions,
    options_from_args,
)
from qsynth.app.parser import build_parser
from qsynth.core.errors import QsynthError, SolverFailure, UsageError

__all__ = ["main", "build_parser", "failure", "EXIT_OK", "EXIT_NOT_USABLE", "EXIT_USAGE", "EXIT_INTERRUPTED",
           "EXIT_TERMINATED"]


_SYSTEM_REPR = re.compile(r"<(TransferFunction|StateSpace|LinearIOSystem|NonlinearIOSystem)>:?\s*(sys\[\d+\]|\S+)?")
_NUMPY_SCALAR = re.compile(r"np\.(float|int|complex|bool_)\d*\(([^()]*)\)")
_REPORT = "please report; QSYNTH_TRACEBACK=1 shows the traceback"


def _one_line(exc: BaseException) -> str:
    """The first line of an error's message, with library object reprs made readable: a
    python-control system printed as ``<TransferFunction>: sys[29]`` becomes "a transfer
    function", ``np.float64(nan)`` becomes ``nan``."""
    text = str(exc).strip()
    line = text.splitlines()[0] if text else type(exc).__name__
    line = _SYSTEM_REPR.sub(lambda m: "a transfer function" if m.group(1) == "TransferFunction" else "a system", line)
    return _NUMPY_SCALAR.sub(r"\2", line)


def _expected(exc: Exception) -> bool:
    """A failure qsynth names (bad input, a solver failure) or a file system error, not a bug."""
    return isinstance(exc, (QsynthError, OSError))


def failure(exc: Exception) -> tuple[int, str]:
    """Exit status and the one line that report ``exc`` (the rule of the module docstring)."""
    if isinstance(exc, SolverFailure):
        return EXIT_NOT_USABLE, f"qsynth: error: {_one_line(exc)}"
    if _expected(exc):
        return EXIT_USAGE, f"qsynth: error: {_one_line(exc)}"
    what = type(exc).__name__
    if str(exc).strip():
        what += f": {_one_line(exc)}"
    return EXIT_NOT_USABLE, f"qsynth: internal error: {what} ({_REPORT})"


def _warning_sentence(caught) -> str | None:
    """One sentence for the warnings that numerical libraries raised during a command."""
    if not caught:
        return None
    first = caught[0]
    text = str(first.message).strip().splitlines()[0] if str(first.message).strip() else ""
    more = f" and {len(caught) - 1} more" if len(caught) > 1 else ""
    return (f"qsynth: note: a numerical library warned during this run ({first.category.__name__}: {text}{more}); "
            "the printed verification (‖RQ‖∞ and the closed-loop poles) is computed independently of it")


def _reproduce(opts: ReproduceOptions) -> int:
    from qsynth.app.report import reproduce_command

    reproduce_command(opts.out, quick=opts.quick, workers=opts.workers)
    return EXIT_OK


def _design(opts: DesignOptions) -> int:
    from qsynth.app.design_cmd import design_command

    return EXIT_OK if design_command(opts).usable else EXIT_NOT_USABLE


def _identify(opts: IdentifyOptions) -> int:
    from qsynth.app.identify_cmd import identify_command

    identify_command(opts)
    return EXIT_OK


def _campaign(opts: CampaignOptions) -> int:
    from qsynth.core.errors import EngineError
    from qsynth.jobs.engines import make_engine  # standard library only

    try:
        engine = make_engine(opts.cluster, opts.scheduler, opts.workers)
    except EngineError as exc:
        raise UsageError(str(exc)) from None
    from qsynth.app.campaign_cmd import campaign_command

    campaign_command(opts, engine)
    return EXIT_OK


def _export(opts: ExportOptions) -> int:
    from qsynth.app.export_cmd import export_command

    export_command(opts)
    return EXIT_OK


def _sil(opts: SilOptions) -> int:
    from qsynth.app.sil_cmd import sil_command

    return EXIT_OK if sil_command(opts) else EXIT_NOT_USABLE


_COMMANDS = {ReproduceOptions: _reproduce, DesignOptions: _design, IdentifyOptions: _identify,
             CampaignOptions: _campaign, ExportOptions: _export, SilOptions: _sil}


def _run(args) -> int:
    check_args(args)
    opts = options_from_args(args)
    return _COMMANDS[type(opts)](opts)


def main(argv=None) -> int:
    argv = join_negative_values(list(sys.argv[1:] if argv is None else argv))
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a usage error (2, already printed)
        if exc.code == 0:
            raise
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("qsynth: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    interrupts = Interrupts()
    code, message, caught = EXIT_OK, None, []
    try:
        with interrupts, warnings.catch_warnings(record=True) as caught:  # the filters in force decide
            code = _run(args)
    except KeyboardInterrupt:
        code, message = interrupts.outcome()
    except Exception as exc:
        if interrupts.hit:  # a library turned the interrupt into its own error
            code, message = interrupts.outcome()
        elif not _expected(exc) and os.environ.get("QSYNTH_TRACEBACK"):
            raise
        else:
            code, message = failure(exc)
    finally:
        interrupts.restore()
    if message is not None:
        print(message, file=sys.stderr)
    else:
        note = _warning_sentence(caught)
        if note:
            print(note, file=sys.stderr)
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
