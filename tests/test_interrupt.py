"""Ctrl-C ends a long design with one line and exit status 130.

SIGINT goes to a subprocess once the solver's native library is loaded (read from
/proc/<pid>/maps), i.e. while the design runs, not while Python starts."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc to see the solver load")


def _interrupt_when_loaded(argv, library: str, after: float = 0.5, timeout: float = 300.0):
    proc = subprocess.Popen([sys.executable, "-m", "qsynth.app.cli", *argv], stdout=subprocess.PIPE,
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


def _session_members(sid: int) -> list[int]:
    """pids of the live processes in session ``sid`` (field 6 of /proc/<pid>/stat)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _interrupt_session(proc) -> None:
    """Ctrl-C to the whole session of ``proc`` (as a terminal sends it): the command ends with one
    line and status 130, and no process of its session outlives it."""
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["qsynth: interrupted"], err
    deadline = time.monotonic() + 10
    while _session_members(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _session_members(proc.pid) == []


@pytest.mark.slow  # a campaign on worker processes (about 15 s); Ctrl-C during the convex program stays default
def test_ctrl_c_during_a_campaign_ends_its_workers(tmp_path):
    """Ctrl-C at the terminal reaches the whole process group: the pool's workers ignore it, the
    command ends them, prints one line and exits 130, and no worker outlives it."""
    proc = subprocess.Popen([sys.executable, "-m", "qsynth.app.cli", "campaign", "--n", "400", "--out", str(tmp_path / "c")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True)
    try:
        for line in proc.stdout:  # wait until the workers have finished a task
            if line.startswith("round 0:"):
                break
        assert proc.poll() is None, "the campaign ended before it could be interrupted"
        assert len(_session_members(proc.pid)) >= 3  # the command and its two workers
        _interrupt_session(proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


@pytest.mark.slow  # a fixed-order design to order 6 on two forked workers, interrupted at its workers' start
def test_ctrl_c_during_a_fixed_order_design_on_workers_ends_them():
    """Ctrl-C at the terminal while the fixed-order starts run on forked workers: the workers
    ignore it, the command ends them, prints one line and exits 130, and no worker outlives it."""
    env = {**os.environ, "QSYNTH_WORKERS": "2"}
    proc = subprocess.Popen([sys.executable, "-m", "qsynth.app.cli", "design", "--method", "fixed-order", "--order", "6"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True, env=env)
    try:
        deadline = time.monotonic() + 120
        while len(_session_members(proc.pid)) < 3 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)  # the command and its two workers (forked at order 3)
        assert proc.poll() is None, f"the design ended before it could be interrupted: {proc.communicate()}"
        assert len(_session_members(proc.pid)) >= 3
        time.sleep(0.5)
        _interrupt_session(proc)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
