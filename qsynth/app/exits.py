"""Exit statuses of the command line, and the help's paragraph that states them."""

from __future__ import annotations

import textwrap

__all__ = ["EXIT_OK", "EXIT_NOT_USABLE", "EXIT_USAGE", "EXIT_INTERRUPTED", "EXIT_TERMINATED", "EXIT_EPILOG"]

EXIT_OK = 0
EXIT_NOT_USABLE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

EXIT_EPILOG = textwrap.fill(  # the help keeps line breaks (RawDescriptionHelpFormatter)
    "exit status: 0 success (design: a usable design), 1 design not usable (a status other than "
    "optimal, feasible or trivial, the verified ‖RQ‖∞ above the bound, or unstable with the true "
    "plant) or a solver failure, 2 bad input, 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).", width=88)
