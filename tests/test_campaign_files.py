"""A campaign's files while it runs and when it resumes (qsynth/campaign_files.py, CampaignRecord),
and the engines' held signals. In this process; the real interrupts are in tests/test_faults.py."""

import json
import math
import signal
import threading

import pytest

from qsynth.core.errors import CampaignError
from qsynth.jobs import campaign as cp
from qsynth.jobs import campaign_files as files
from qsynth.jobs.campaign import run_campaign
from qsynth.jobs.campaign_record import CampaignRecord, run_parameters
from qsynth.jobs.campaign_rows import COLUMNS, Row, cells, row_from_cells
from qsynth.jobs.campaign_samples import CampaignRanges, CampaignSettings
from qsynth.jobs.campaign_worker import sample_rs_norm
from qsynth.jobs.engines import HeldSignals, SerialEngine


def _row(i, **kw):
    base = dict(index=i, q2=-1.5 + i * 1e-3, q3=0.1 * i, payload=0.5, friction=1.0, delay=1e-4, j_ratio=1.0 / 3,
                gravity_stiffness=2.0, rs_norm=0.7, rs_peak_rad_s=12.5, stable=True, dist_stable=True,
                cmd_stable=True, dist_iae=1e-3, dist_peak=2e-3, cmd_iae=0.1, cmd_overshoot=0.0, note="")
    base.update(kw)
    return Row(**base)


def test_row_cells_round_trip_exactly():
    rows = [_row(0), _row(1, rs_norm=math.inf, rs_peak_rad_s=math.nan, stable=False, cmd_stable=False,
                         note='the PID does not stabilize "this" plant, at all')]
    for r in rows:
        back = row_from_cells(cells(r))
        assert cells(back) == cells(r)
    assert row_from_cells(cells(rows[1])).stable is False
    assert math.isinf(row_from_cells(cells(rows[1])).rs_norm)


def test_a_row_file_keeps_complete_rows_and_a_reader_drops_a_cut_line(tmp_path):
    path = tmp_path / files.CSV
    f = files.RowFile(path, COLUMNS)
    f.append([cells(_row(3)), cells(_row(1))])
    f.append([cells(_row(2))])
    f.close()
    assert [int(r[0]) for r in files.read_rows(path, COLUMNS)] == [3, 1, 2]
    text = path.read_text(encoding="utf-8")
    path.write_text(text + ",".join(cells(_row(7)))[:40], encoding="utf-8")  # a write cut short by a crash
    assert [int(r[0]) for r in files.read_rows(path, COLUMNS)] == [3, 1, 2]
    again = files.RowFile(path, COLUMNS, files.read_rows(path, COLUMNS))
    again.close()
    assert path.read_text(encoding="utf-8") == text
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(files.CampaignFilesError, match="header"):
        files.read_rows(tmp_path / "other.csv", COLUMNS)


def test_an_used_folder_is_refused_and_force_clears_only_campaign_files(tmp_path):
    files.check_out(tmp_path / "new")  # a folder that does not exist yet
    files.check_out(tmp_path)  # an empty one
    for name in ("campaign_round4.csv", "campaign.csv.part", "worst.png"):
        (tmp_path / name).write_text("x")
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / "campaign_round4.csv.bak").write_text("mine too")
    with pytest.raises(files.CampaignFilesError, match="already holds a campaign .*--resume.*--force"):
        files.check_out(tmp_path)
    with pytest.raises(files.CampaignFilesError, match="no campaign to resume"):
        files.check_out(tmp_path, resume=True)
    files.check_out(tmp_path, force=True)
    removed = files.clear(tmp_path)
    assert sorted(p.name for p in removed) == ["campaign.csv.part", "campaign_round4.csv", "worst.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["campaign_round4.csv.bak", "notes.txt"]


def test_spec_differences_name_each_parameter():
    a = {"n": 16, "seed": 0, "ranges": {"q3": (-1.2, 1.2)}}
    b = {"n": 16, "seed": 3, "ranges": {"q3": [-1.2, 1.2]}}
    assert files.spec_differences(a, a) == []
    assert files.spec_differences(a, b) == ["seed: 0 → 3"]  # a tuple and its JSON list are the same value


@pytest.fixture
def python_sigint():
    """SIGINT with Python's own handler for the test, whatever the process inherited (a job
    started in the background of a non-interactive shell inherits SIGINT ignored, and Python then
    installs no handler of its own); the inherited disposition is put back afterwards."""
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_held_signals_wait_for_the_end_of_the_block(python_sigint):
    seen = []
    with pytest.raises(KeyboardInterrupt):
        with HeldSignals() as held:
            signal.raise_signal(signal.SIGINT)
            seen.append(list(held.pending))  # still running: the interrupt was only recorded
    assert seen == [[signal.SIGINT]]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with HeldSignals() as held:  # ignored for a moment: a signal in there is gone
        with held.ignoring_sigint():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            signal.raise_signal(signal.SIGINT)
        assert held.pending == []


def test_an_ignored_sigint_is_neither_held_nor_raised(python_sigint):
    """A process that inherited SIGINT ignored keeps ignoring it: nothing is held, and the end of
    the block raises nothing."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with HeldSignals() as held:
        signal.raise_signal(signal.SIGINT)
        assert held.pending == [] and signal.SIGINT not in held._old
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def test_held_signals_hold_nothing_outside_the_main_thread():
    out = {}

    def body():
        with HeldSignals() as held:
            out["held"] = dict(held._old)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert out["held"] == {}


# ----------------------------------------------------------------------------- resume
SETTINGS = CampaignSettings(chunk=2)
_SETUP = {}


def _cheap_chunk(task):
    """The campaign's certificate of each sample with made-up run metrics (the record does not
    care where a row comes from, and the nonlinear runs cost seconds)."""
    ctx, samples = task
    setup = _SETUP.setdefault("s", ctx.settings.setup())
    Q = ctx.q()
    rows = []
    for s in samples:
        rs, w, note = sample_rs_norm(setup, s, Q)
        rows.append(Row(s.index, s.q2, s.q3, s.payload, s.friction, s.delay, 1.0, 0.0, rs, w, True, True, True,
                        s.payload * 1e-3, s.friction * 1e-3, s.delay, 0.0, note))
    return rows, {}


class _StopAfter(SerialEngine):
    """The serial engine, interrupted (KeyboardInterrupt, as Ctrl-C) after ``n`` tasks."""

    def __init__(self, n):
        self.left = n

    def run_tasks(self, fn, tasks, on_result, on_loss=None):
        def counted(i, result):
            on_result(i, result)
            self.left -= 1
            if self.left == 0:
                raise KeyboardInterrupt

        super().run_tasks(fn, tasks, counted, on_loss)


def _run(out, engine, n=8, redesign=True, resume=False, seed=0):
    params = run_parameters(n, seed, ranges=CampaignRanges(), settings=SETTINGS, method="paper", options={},
                            redesign=redesign, models="nominal")
    record = (CampaignRecord.resume if resume else CampaignRecord.start)(out, params)
    try:
        res = run_campaign(n, seed, settings=SETTINGS, redesign=redesign, engine=engine, record=record)
    finally:
        record.close()
    record.finish(res)
    return res


def _texts(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.glob("campaign*.csv"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setattr(cp, "evaluate_chunk", _cheap_chunk)
    out = tmp_path_factory.mktemp("reference")
    res = _run(out, SerialEngine())
    mp.undo()
    assert len(res.rounds) >= 2  # the redesign happens: round files are kept
    return out, res


def test_a_stopped_redesign_resumes_to_the_same_files(tmp_path, reference, monkeypatch):
    monkeypatch.setattr(cp, "evaluate_chunk", _cheap_chunk)
    ref_dir, ref = reference
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, _StopAfter(5))  # round 0's four tasks, then one of round 1
    r0 = files.read_rows(tmp_path / files.round_csv(0), COLUMNS)
    r1 = files.read_rows(tmp_path / files.round_csv(1), COLUMNS)
    assert sorted(int(r[0]) for r in r0) == list(range(8)) and len(r1) == 2
    assert not (tmp_path / files.CSV).exists()
    spec = json.loads((tmp_path / files.SPEC).read_text())
    assert [r["round"] for r in spec["rounds"]] == [0, 1]
    res = _run(tmp_path, SerialEngine(), resume=True)
    assert res.recorded_rows == 10
    assert _texts(tmp_path) == _texts(ref_dir)
    assert [r.rows for r in res.rounds] == [r.rows for r in ref.rounds]


def test_a_one_round_redesign_keeps_no_round_file(tmp_path, monkeypatch):
    monkeypatch.setattr(cp, "evaluate_chunk", _cheap_chunk)
    res = _run(tmp_path, SerialEngine(), n=2, seed=1)
    assert len(res.rounds) == 1 and res.final.violation_share == 0
    assert sorted(_texts(tmp_path)) == [files.CSV]


def test_resume_refuses_other_parameters_and_another_design(tmp_path, reference, monkeypatch):
    monkeypatch.setattr(cp, "evaluate_chunk", _cheap_chunk)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, _StopAfter(1), redesign=False)
    with pytest.raises(CampaignError, match=r"n: 8 → 9"):
        _run(tmp_path, SerialEngine(), n=9, redesign=False, resume=True)
    with pytest.raises(CampaignError, match=r"redesign: false → true"):
        _run(tmp_path, SerialEngine(), resume=True)
    spec = json.loads((tmp_path / files.SPEC).read_text())
    spec["rounds"][0]["q_sha256"] = "0" * 64
    (tmp_path / files.SPEC).write_text(json.dumps(spec))
    with pytest.raises(CampaignError, match="round 0's design"):
        _run(tmp_path, SerialEngine(), redesign=False, resume=True)


def test_resume_refuses_a_row_of_another_draw(tmp_path, monkeypatch):
    monkeypatch.setattr(cp, "evaluate_chunk", _cheap_chunk)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, _StopAfter(1), redesign=False)
    path = tmp_path / files.CSV
    rows = files.read_rows(path, COLUMNS)
    rows[0][3] = repr(float(rows[0][3]) + 1e-9)  # another payload than sample 0's
    files.write_rows(path, COLUMNS, rows)
    with pytest.raises(CampaignError, match="not that sample of this draw"):
        _run(tmp_path, SerialEngine(), redesign=False, resume=True)
