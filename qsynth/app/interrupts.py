"""Ctrl-C and SIGTERM while a command runs: both end it, even inside CasADi/IPOPT (:class:`Interrupts`)."""

from __future__ import annotations

import os
import signal
import sys

from qsynth.app.exits import EXIT_INTERRUPTED, EXIT_TERMINATED

__all__ = ["Interrupts"]


class Interrupts:
    """Ctrl-C (and SIGTERM, handled the same way) that ends the run even inside CasADi/IPOPT.

    CasADi's IPOPT interface polls for signals between iterations and, on KeyboardInterrupt,
    stops IPOPT, prints a warning and *returns* (the exception does not reach Python), so the
    synthesizer would go on with its next start. Here the first SIGINT therefore (1) raises
    KeyboardInterrupt as usual, (2) silences file descriptor 2 so that native libraries do not
    print their own interruption notices, and (3) arms a 50 ms interval timer whose handler raises
    KeyboardInterrupt again, so the exception lands as soon as Python code runs again.
    cvxpy's solver (Clarabel) does not poll: the interrupt lands when the current solve returns.
    SIGTERM takes the same path (``signum`` tells which signal came first), so the code that
    cleans up on KeyboardInterrupt (a campaign's workers) runs for both.
    """

    def __init__(self):
        self.hit = False
        self.signum = None
        self._saved_fd = None
        self._old = {}
        self._timer = hasattr(signal, "setitimer") and hasattr(signal, "SIGALRM")

    def __enter__(self):
        try:
            self._old[signal.SIGINT] = signal.signal(signal.SIGINT, self._on_sigint)
            self._old[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._on_sigint)
            if self._timer:
                self._old[signal.SIGALRM] = signal.signal(signal.SIGALRM, self._on_alarm)
        except ValueError:  # not the main thread: leave Python's default handling
            self._old.clear()
        return self

    def _on_sigint(self, signum, frame):
        if not self.hit:
            self.hit = True
            self.signum = signum
            try:
                sys.stderr.flush()
                self._saved_fd = os.dup(2)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                os.close(devnull)
            except OSError:  # pragma: no cover - no usable fd 2
                self._saved_fd = None
            if self._timer:
                signal.setitimer(signal.ITIMER_REAL, 0.05, 0.05)
        raise KeyboardInterrupt

    def _on_alarm(self, signum, frame):
        if self.hit:
            raise KeyboardInterrupt

    def restore(self):
        """Stop the timer, give fd 2 back, reinstate the previous handlers (idempotent)."""
        while True:  # the timer may fire once more while this runs
            try:
                if self._timer:
                    signal.setitimer(signal.ITIMER_REAL, 0, 0)
                for sig, handler in self._old.items():
                    signal.signal(sig, handler)
                self._old.clear()
                if self._saved_fd is not None:
                    sys.stderr.flush()
                    os.dup2(self._saved_fd, 2)
                    os.close(self._saved_fd)
                    self._saved_fd = None
                return
            except KeyboardInterrupt:
                continue

    def __exit__(self, *exc):
        self.restore()
        return False

    def outcome(self) -> tuple[int, str]:
        """Exit status and line of the signal that stopped the run."""
        if self.signum == signal.SIGTERM:
            return EXIT_TERMINATED, "qsynth: terminated"
        return EXIT_INTERRUPTED, "qsynth: interrupted"
