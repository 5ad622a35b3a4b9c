"""Ctrl-C ends a long design with one line and exit status 130.

SIGINT goes to a subprocess once the solver's native library is loaded (read from
/proc/<pid>/maps), i.e. while the design runs, not while Python starts."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to see the solver load")


def _interrupt_when_loaded(argv, library: str, after: float = 0.5, timeout: float = 300.0):
    proc = subprocess.Popen([sys.executable, "-m", "qsynth.cli", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT)
    maps = Path(f"/proc/{proc.pid}/maps")
    deadline = time.monotonic() + timeout
    try:
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                if library in maps.read_text():
                    break
            except OSError:
                pass
            time.sleep(0.05)
        assert proc.poll() is None, f"the design ended before it could be interrupted: {proc.communicate()}"
        time.sleep(after)
        assert proc.poll() is None, "the design ended before it could be interrupted"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, out, err


def test_ctrl_c_during_the_convex_program():
    """Clarabel (through cvxpy) does not poll for signals: the interrupt lands when a solve returns."""
    code, out, err = _interrupt_when_loaded(["design", "--method", "convex", "--order", "64"], "clarabel")
    assert code == 130, err
    assert err.strip().splitlines() == ["qsynth: interrupted"], err
    assert out == ""


@pytest.mark.slow
def test_ctrl_c_during_ipopt():
    """CasADi's IPOPT interface catches KeyboardInterrupt and returns; the CLI still stops, and
    CasADi's own warning line does not reach the user."""
    code, out, err = _interrupt_when_loaded(["design", "--method", "fixed-order", "--order", "4"], "ipopt",
                                            after=2.0)
    assert code == 130, err
    assert err.strip().splitlines() == ["qsynth: interrupted"], err
