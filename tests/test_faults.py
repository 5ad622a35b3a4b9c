"""A campaign stopped on the way: signals, a killed worker, resume, a used output folder.

The runs are real ``qsynth campaign`` processes (``python -m qsynth.app.cli``) in their own session,
so every process they start (the pool's workers, multiprocessing's resource tracker) can be
found: through psutil when it is installed, else through /proc."""

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from qsynth.app.cli import main

ROOT = Path(__file__).resolve().parents[1]
N = 32  # four tasks of 8 samples: a signal after the first finished task finds work left
HEADER = ("index,q2,q3,payload,friction,delay,j_ratio,gravity_stiffness,rs_norm,rs_peak_rad_s,stable,dist_stable,"
          "cmd_stable,dist_iae,dist_peak,cmd_iae,cmd_overshoot,note").split(",")

try:
    import psutil
except ImportError:  # pragma: no cover - psutil is in the environment through the notebook tools
    psutil = None

needs_processes = pytest.mark.skipif(psutil is None and not Path("/proc/self/stat").exists(),
                                     reason="needs psutil or /proc to see the child processes")


# ----------------------------------------------------------------------------- processes
def _proc_stat(pid: int):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None


def _family(pid: int) -> dict[int, str]:
    """pid → command line of ``pid`` and every live process below it (its session)."""
    if psutil is not None:
        out = {}
        try:
            top = psutil.Process(pid)
            for p in [top, *top.children(recursive=True)]:
                try:
                    if p.status() != psutil.STATUS_ZOMBIE:
                        out[p.pid] = " ".join(p.cmdline())
                except psutil.NoSuchProcess:
                    pass
        except psutil.NoSuchProcess:
            pass
        return out
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        f = _proc_stat(int(stat.parent.name))
        if f and int(f[3]) == pid and f[0] != "Z":  # field 6: the session
            try:
                out[int(stat.parent.name)] = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                pass
    return out


def _alive(pid: int) -> bool:
    if psutil is not None:
        try:
            return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
        except psutil.NoSuchProcess:
            return False
    f = _proc_stat(pid)
    return f is not None and f[0] != "Z"


def _all_gone(pids, timeout=10.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = [p for p in pids if _alive(p)]
        if not left:
            return []
        time.sleep(0.1)
    return [p for p in pids if _alive(p)]


def _workers(family: dict[int, str]) -> list[int]:
    return [pid for pid, cmd in family.items() if "spawn_main" in cmd]


class Run:
    """``qsynth campaign ARGS --out OUT`` in a new session."""

    def __init__(self, out, *args):
        self.out = Path(out)
        self.proc = subprocess.Popen([sys.executable, "-m", "qsynth.app.cli", "campaign", "--n", str(N), *args,
                                      "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, cwd=ROOT, start_new_session=True)
        self.lines = []

    def wait_for(self, prefix: str, timeout: float = 300.0) -> None:
        deadline = time.monotonic() + timeout
        for line in self.proc.stdout:
            self.lines.append(line)
            if line.startswith(prefix) or time.monotonic() > deadline:
                break
        assert self.proc.poll() is None, f"the campaign ended before {prefix!r}: {self.finish()}"

    def wait_for_workers(self, timeout: float = 300.0) -> dict[int, str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self.proc.poll() is None:
            fam = _family(self.proc.pid)
            if _workers(fam):
                return fam
            time.sleep(0.02)
        raise AssertionError(f"no pool worker appeared: {self.finish()}")

    def finish(self, timeout: float = 600.0):
        try:
            out, err = self.proc.communicate(timeout=timeout)
        finally:
            self.kill()
        return self.proc.returncode, "".join(self.lines) + (out or ""), err

    def kill(self):
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.communicate()


def _complete_rows(path: Path, n: int = N, seed: int = 0) -> list[list[str]]:
    """The rows of a partial campaign.csv, checked: the header once, complete rows of whole tasks,
    each the row of its sample of the draw."""
    from qsynth.jobs.campaign_rows import cell
    from qsynth.jobs.campaign_samples import draw_samples

    text = path.read_bytes().decode("utf-8")
    assert text.endswith("\r\n"), "the file ends inside a row"
    rows = list(csv.reader(io.StringIO(text, newline="")))
    assert rows[0] == HEADER and HEADER not in rows[1:]
    body = rows[1:]
    assert all(len(r) == len(HEADER) for r in body)
    for r in body:
        [float(c) for c in r[1:10] + r[13:17]]  # every number parses
    idx = [int(r[0]) for r in body]
    assert len(set(idx)) == len(idx) and set(idx) <= set(range(n))
    assert len(idx) % 8 == 0, "rows of a task are written together"
    draw = draw_samples(n, seed)
    for r in body:
        s = draw[int(r[0])]
        assert r[1:6] == [cell(v) for v in (s.q2, s.q3, s.payload, s.friction, s.delay)]
    return body


# ----------------------------------------------------------------------------- a used --out
def test_a_rerun_into_a_used_out_is_refused(tmp_path, capsys):
    (tmp_path / "campaign.csv").write_text("index\n0\n")
    (tmp_path / "campaign_round1.csv").write_text("index\n0\n")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    code = main(["campaign", "--n", "4", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "already holds a campaign" in err
    assert "--resume" in err and "--force" in err and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    code = main(["campaign", "--n", "4", "--out", str(tmp_path), "--resume", "--force"])
    assert code == 2 and "not allowed with" in capsys.readouterr().err
    code = main(["campaign", "--n", "4", "--out", str(tmp_path / "empty"), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "no campaign to resume" in err


def test_the_used_out_check_imports_no_numerics(tmp_path):
    """The refusal comes from the argument checks, before python-control, CasADi and the rest load."""
    (tmp_path / "campaign.json").write_text("{}")
    heavy = ("control", "casadi", "cvxpy", "matplotlib", "scipy.signal")
    script = ("import json, sys\nfrom qsynth.app.cli import main\n"
              f"code = main(['campaign', '--n', '4', '--out', {str(tmp_path)!r}])\n"
              f"print(json.dumps([code, [m for m in {heavy!r} if m in sys.modules]]))\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert json.loads(proc.stdout) == [2, []], proc.stderr
    assert "already holds a campaign (campaign.json)" in proc.stderr


def test_resume_with_other_options_is_refused(tmp_path, capsys):
    from qsynth.jobs.campaign_record import CampaignRecord, run_parameters
    from qsynth.jobs.campaign_samples import CampaignRanges, CampaignSettings

    CampaignRecord.start(tmp_path, run_parameters(4, 0, ranges=CampaignRanges(), settings=CampaignSettings(),
                                                  method="paper", options={}, redesign=False, models="nominal"))
    code = main(["campaign", "--n", "4", "--seed", "1", "--out", str(tmp_path), "--resume"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "seed: 0 → 1" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign_spec.json"]


# ----------------------------------------------------------------------------- signals
@needs_processes
@pytest.mark.slow  # a whole campaign round (about 20 s); the Ctrl-C test at start-up stays in the default suite
def test_sigterm_mid_run_ends_every_process_and_keeps_whole_rows(tmp_path):
    """SIGTERM to the command alone (as ``kill PID``): exit 143 with one line, its workers and the
    resource tracker end with it, campaign.csv holds the finished tasks' rows."""
    run = Run(tmp_path / "c")
    try:
        run.wait_for("round 0:")
        family = _family(run.proc.pid)
        assert len(_workers(family)) == 2 and any("resource_tracker" in c for c in family.values())
        run.proc.send_signal(signal.SIGTERM)
        code, out, err = run.finish(timeout=60)
    finally:
        run.kill()
    assert code == 143, err
    assert err.strip().splitlines() == ["qsynth: terminated"]
    assert _all_gone(family) == []
    rows = _complete_rows(tmp_path / "c" / "campaign.csv")
    assert 8 <= len(rows) < N
    assert (tmp_path / "c" / "campaign_spec.json").is_file() and not (tmp_path / "c" / "campaign.json").exists()


@needs_processes
def test_ctrl_c_while_the_workers_start_ends_the_command(tmp_path):
    """Ctrl-C (SIGINT to the process group) as soon as the pool's first worker exists, while the
    workers import their libraries: the command exits 130 at once, nothing survives it."""
    run = Run(tmp_path / "c")
    try:
        run.wait_for_workers()
        time.sleep(0.3)
        family = _family(run.proc.pid)
        os.killpg(run.proc.pid, signal.SIGINT)
        code, out, err = run.finish(timeout=60)
    finally:
        run.kill()
    assert code == 130, err
    assert err.strip().splitlines() == ["qsynth: interrupted"]
    assert _all_gone(family) == []
    assert _complete_rows(tmp_path / "c" / "campaign.csv") == []


# ----------------------------------------------------------------------------- slow: against a whole run
@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An undisturbed run, started with --force in a folder that holds an earlier campaign."""
    out = tmp_path_factory.mktemp("reference")
    for name in ("campaign.csv", "campaign_round2.csv", "campaign.json", "worst.png"):
        (out / name).write_text("stale")
    (out / "notes.txt").write_text("not the campaign's")
    code, stdout, err = Run(out, "--force").finish()
    assert code == 0, err
    return out, stdout, err


@pytest.mark.slow
def test_force_clears_the_earlier_campaign_and_only_it(reference):
    out, stdout, err = reference
    assert err == ""
    assert sorted(p.name for p in out.iterdir()) == ["campaign.csv", "campaign.json", "campaign_spec.json",
                                                    "notes.txt", "worst.png"]
    assert (out / "notes.txt").read_text() == "not the campaign's"
    assert "cleared" in stdout and "campaign_round2.csv" in stdout
    assert [int(r[0]) for r in _complete_rows(out / "campaign.csv")] == list(range(N))


@pytest.mark.slow
@needs_processes
def test_ctrl_c_mid_run_then_resume_gives_the_same_csv(tmp_path, reference):
    run = Run(tmp_path / "c")
    try:
        run.wait_for("round 0:")
        family = _family(run.proc.pid)
        os.killpg(run.proc.pid, signal.SIGINT)
        code, out, err = run.finish(timeout=60)
    finally:
        run.kill()
    assert code == 130 and err.strip().splitlines() == ["qsynth: interrupted"], err
    assert _all_gone(family) == []
    kept = _complete_rows(tmp_path / "c" / "campaign.csv")
    assert 8 <= len(kept) < N
    code, out, err = Run(tmp_path / "c", "--resume").finish()
    assert code == 0, err
    assert f"{len(kept)}/{N} samples recorded by the stopped run" in out
    assert (tmp_path / "c" / "campaign.csv").read_bytes() == (reference[0] / "campaign.csv").read_bytes()
    assert json.loads((tmp_path / "c" / "campaign.json").read_text())["recorded_rows"] == len(kept)


@pytest.mark.slow
@needs_processes
def test_a_killed_worker_is_replaced_and_the_csv_is_the_same(tmp_path, reference):
    """SIGKILL of one pool worker after the first finished task: its tasks run again on a new pool,
    one line on stderr says so, campaign.json records it, the CSV is the undisturbed run's."""
    run = Run(tmp_path / "c")
    try:
        run.wait_for("round 0:")
        victim = _workers(_family(run.proc.pid))[0]
        os.kill(victim, signal.SIGKILL)
        code, out, err = run.finish()
    finally:
        run.kill()
    assert code == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qsynth: note: round 0: worker process")
    assert f"{victim} (SIGKILL)" in lines[0] and "run again on a new pool (retry 1 of 2)" in lines[0]
    losses = json.loads((tmp_path / "c" / "campaign.json").read_text())["worker_losses"]
    assert len(losses) == 1 and {"pid": victim, "exit_code": -signal.SIGKILL} in losses[0]["workers"]
    assert losses[0]["samples_run_again"]
    assert (tmp_path / "c" / "campaign.csv").read_bytes() == (reference[0] / "campaign.csv").read_bytes()
