"""The Monte-Carlo campaign (issue 12): samples, the sample's R, the engines, the command line."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import control as ct
import numpy as np
import pytest

import qsynth as qs
from qsynth.core.errors import CampaignError
from qsynth.jobs.campaign import run_campaign
from qsynth.jobs.campaign_record import CampaignRecord, run_parameters
from qsynth.jobs.campaign_rows import read_csv, write_csv
from qsynth.jobs.campaign_samples import CampaignRanges, CampaignSettings, Sample, draw_samples, sample_deviation
from qsynth.jobs.campaign_worker import WorkerContext, evaluate_chunk, q_matrices
from qsynth.app.cli import main
from qsynth.jobs.engines import DaskEngine, EngineError, ProcessEngine, SerialEngine
from qsynth.robot import ClosedLoop, linearized_joint

ROOT = Path(__file__).resolve().parents[1]
#: R of the campaign against an independent interconnection of the same discrete systems.
R_RTOL = 1e-7
#: the campaign's graph against ClosedLoop for the nominal robot (same arithmetic, other graph).
RUN_TOL = 1e-9

try:
    import distributed  # noqa: F401
    HAVE_DASK = True
except ImportError:
    HAVE_DASK = False


SETTINGS = CampaignSettings()
NOMINAL = SETTINGS.nominal()


@pytest.fixture(scope="module")
def setup():
    return SETTINGS.setup()


def test_samples_are_seeded_within_their_ranges_and_validated():
    r = CampaignRanges()
    a, b, c = draw_samples(50, 7), draw_samples(50, 7), draw_samples(50, 8)
    assert a == b and a != c
    assert [s.index for s in a] == list(range(50))
    for name in ("q2", "q3", "payload", "friction", "delay"):
        v = np.array([getattr(s, name) for s in a])
        lo, hi = getattr(r, name)
        assert np.all((v >= lo) & (v <= hi)) and np.ptp(v) > 0.5 * (hi - lo)
    # the first samples do not depend on how many are drawn... (one (n, 5) draw: they do not)
    assert draw_samples(10, 7) == a[:10]
    for bad in (0, -1, 2.5, True):
        with pytest.raises(CampaignError, match="n = "):
            draw_samples(bad)
    with pytest.raises(CampaignError, match="delay"):
        CampaignRanges(delay=(0.0, 400e-6))
    with pytest.raises(CampaignError, match="payload"):
        CampaignRanges(payload=(-1.0, 3.0))
    with pytest.raises(CampaignError, match="chunk"):
        CampaignSettings(chunk=0)


def test_the_sample_r_is_the_sampled_loop_of_the_linearized_joint(setup):
    """Independent route (as tests/test_experiments.exact_sampled_r): the controller's (r, q) → β
    closed around z⁻¹·ZOH{Kt/(J s² + B s + K)}, with the joint linearized by hand from the model."""
    s = Sample(0, -math.pi / 2 + 0.2, 0.8, 0.2, 1.3, 0.0)
    R = sample_deviation(setup, s)
    kt, J, B, K = linearized_joint(setup.params, 3, s.config, s.payload, s.friction)
    m = qs.robot.robot_model(setup.params.with_payload(s.payload))
    assert J == pytest.approx(float(np.array(m.mass_matrix(s.config))[2, 2]), rel=1e-12)
    assert B == pytest.approx(1.3 * float(m.viscous[2]), rel=1e-12)
    # gravity stiffness by central differences of the model's gravity torque
    h = 1e-6
    g = [float(np.array(m.gravity(np.add(s.config, [0, 0, d]))).ravel()[2]) for d in (h, -h)]
    assert K == pytest.approx((g[0] - g[1]) / (2 * h), rel=1e-6)
    Ts = setup.Ts
    C = setup.controller(3, sampled=True).inner.as_statespace()
    G = ct.ss(ct.sample_system(ct.tf([kt], [J, B, K]), Ts, "zoh") * ct.tf([1.0], [1.0, 0.0], Ts))
    Cs = ct.ss(C.A, C.B, C.C, C.D, Ts, inputs=["r", "q"], outputs=["u", "xi", "beta"], name="C")
    Gs = ct.ss(G.A, G.B, G.C, G.D, Ts, inputs="u", outputs="q", name="G")
    loop = ct.interconnect([Cs, Gs], inplist=["r"], outlist=["beta"], check_unused=False)
    w = np.logspace(-1, math.log10(0.9 * math.pi / Ts), 40)
    truth = np.array([complex(loop(np.exp(1j * x * Ts))) for x in w])
    got = qs.lti.freqresp(R, w)
    assert np.max(np.abs(got - truth) / np.abs(truth)) < R_RTOL


def test_the_nominal_sample_metrics_match_closed_loop(setup):
    """The campaign's row of the nominal robot against the same step disturbance on ClosedLoop."""
    problem = qs.DesignProblem(setup.sampled_factors(3), sample_deviation(setup, NOMINAL), noise_factor=None)
    d = qs.synthesize(problem, "paper")
    settings = CampaignSettings(chunk=1)
    rows, env = evaluate_chunk((WorkerContext(q_matrices(d.Q), settings), [NOMINAL]))
    row = rows[0]
    n = settings.n_samples(setup.Ts)
    k0 = int(round(settings.t_step / setup.Ts))
    td = np.zeros(n)
    td[k0:] = settings.torque
    ctrl = {2: setup.controller(2, sampled=True), 3: setup.controller(3, d.Q)}  # both on the sampled factors
    run = ClosedLoop(setup.params.with_payload(NOMINAL.payload), ctrl, n_samples=n).run(
        r={2: setup.config[1], 3: setup.config[2]},
        tau_d={3: td}, x0=setup.x0())
    e = run.q[k0:, 2] - setup.config[2]
    assert row.stable and run.stable
    assert row.dist_peak == pytest.approx(float(np.max(np.abs(e))), abs=RUN_TOL)
    assert row.dist_iae == pytest.approx(float(np.sum(np.abs(e)) * setup.Ts), abs=RUN_TOL)
    assert row.rs_norm == pytest.approx(d.rs_norm, rel=1e-6)
    assert row.j_ratio == pytest.approx(1.0, rel=1e-12)


def _csv_text(tmp_path, name, res):
    return write_csv(tmp_path / f"{name}.csv", res.final.rows).read_text()


#: 4 samples in 2 tasks: the pool's two workers share them
ENGINE_SETTINGS = CampaignSettings(chunk=2)


@pytest.fixture(scope="module")
def serial_text(tmp_path_factory):
    res = run_campaign(4, 3, settings=ENGINE_SETTINGS, engine=SerialEngine())
    return _csv_text(tmp_path_factory.mktemp("serial"), "serial", res)


@pytest.mark.slow  # two spawned workers, end to end (tests/test_pool.py checks workers against in-process results)
def test_the_process_pool_gives_the_serial_rows(tmp_path, serial_text):
    pool = run_campaign(4, 3, settings=ENGINE_SETTINGS, engine=ProcessEngine(2))
    assert _csv_text(tmp_path, "pool", pool) == serial_text
    assert dict(pool.worker_thread_env)["OPENBLAS_NUM_THREADS"] == "1"
    assert dict(pool.worker_thread_env)["OMP_NUM_THREADS"] == "1"
    rows = read_csv(tmp_path / "pool.csv")
    assert len(rows) == 4 and [int(r["index"]) for r in rows] == [0, 1, 2, 3]
    assert len({r["rs_norm"] for r in rows}) == 4  # four different robots


def test_a_dask_local_cluster_gives_the_serial_rows(tmp_path, serial_text):
    if not HAVE_DASK:
        pytest.skip("dask.distributed is an optional extra (uv sync --extra dask)")
    dask = run_campaign(4, 3, settings=ENGINE_SETTINGS, engine=DaskEngine(None, 2))
    assert _csv_text(tmp_path, "dask", dask) == serial_text
    assert dict(dask.worker_thread_env)["OPENBLAS_NUM_THREADS"] == "1"


@pytest.mark.slow
def test_a_running_dask_scheduler_gives_the_serial_rows(tmp_path, serial_text):
    """--scheduler ADDRESS: a cluster started elsewhere (here a LocalCluster with one worker)."""
    if not HAVE_DASK:
        pytest.skip("dask.distributed is an optional extra (uv sync --extra dask)")
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        res = run_campaign(4, 3, settings=ENGINE_SETTINGS, engine=DaskEngine(cluster.scheduler_address))
    assert res.workers == 1 and res.engine.startswith("dask scheduler tcp://")
    assert _csv_text(tmp_path, "scheduler", res) == serial_text


class _StopAfter:
    """``engine``, interrupted (KeyboardInterrupt, as Ctrl-C) once ``n`` tasks have finished."""

    def __init__(self, engine, n):
        self.engine, self.left = engine, n
        self.name, self.workers = engine.name, engine.workers

    def __enter__(self):
        self.engine.__enter__()
        return self

    def __exit__(self, *exc):
        return self.engine.__exit__(*exc)

    def run_tasks(self, fn, tasks, on_result, on_loss=None):
        def counted(i, result):
            on_result(i, result)
            self.left -= 1
            if self.left == 0:
                raise KeyboardInterrupt

        self.engine.run_tasks(fn, tasks, counted, on_loss)


def _recorded_run(out, engine, resume=False):
    params = run_parameters(4, 3, ranges=CampaignRanges(), settings=ENGINE_SETTINGS, method="paper", options={},
                            redesign=False, models="nominal")
    record = (CampaignRecord.resume if resume else CampaignRecord.start)(out, params)
    try:
        res = run_campaign(4, 3, settings=ENGINE_SETTINGS, engine=engine, record=record)
    finally:
        record.close()
    return record.finish(res)


def test_a_dask_campaign_appends_its_rows_and_resumes_to_the_serial_rows(tmp_path, serial_text):
    """The dask engine under the same record as the pool: a stopped run keeps the rows of its
    finished task, a resumed one (here a new LocalCluster) evaluates the rest."""
    if not HAVE_DASK:
        pytest.skip("dask.distributed is an optional extra (uv sync --extra dask)")
    with pytest.raises(KeyboardInterrupt):
        _recorded_run(tmp_path, _StopAfter(DaskEngine(None, 2), 1))
    assert len(read_csv(tmp_path / "campaign.csv")) == 2
    assert _recorded_run(tmp_path, DaskEngine(None, 2), resume=True).read_text() == serial_text


def _session(sid: int) -> list[int]:
    """pids of the live processes of session ``sid`` (field 6 of /proc/<pid>/stat)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            f = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(f[3]) == sid and f[0] != "Z":
            out.append(int(stat.parent.name))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("sig,code,line", [(signal.SIGINT, 130, "qsynth: interrupted"),
                                           (signal.SIGTERM, 143, "qsynth: terminated")], ids=["sigint", "sigterm"])
def test_a_signal_stops_the_dask_local_cluster(tmp_path, sig, code, line):
    """Ctrl-C (to the process group) or SIGTERM (to the command) during a --cluster local run: one
    line, the exit status of the signal, the LocalCluster's processes end, the rows are kept."""
    if not HAVE_DASK:
        pytest.skip("dask.distributed is an optional extra (uv sync --extra dask)")
    if not Path("/proc/self/stat").exists():
        pytest.skip("needs /proc to see the cluster's processes")
    out = tmp_path / "c"
    proc = subprocess.Popen([sys.executable, "-m", "qsynth.app.cli", "campaign", "--n", "32", "--cluster", "local",
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            start_new_session=True)
    try:
        for text in proc.stdout:
            if text.startswith("round 0:"):
                break
        assert proc.poll() is None, "the campaign ended before it could be stopped"
        assert len(_session(proc.pid)) >= 3  # the command and the cluster's worker processes
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    assert proc.returncode == code, err
    assert err.strip().splitlines() == [line]
    deadline = time.monotonic() + 10
    while _session(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _session(proc.pid) == []
    rows = read_csv(out / "campaign.csv")
    assert rows and len(rows) % 8 == 0 and len({r["index"] for r in rows}) == len(rows)


def test_the_tool_removed_breaks_the_certificate_of_the_nominal_design(setup):
    """The paper's Q designed for the nominal robot (commissioned with its 1.5 kg tool) on the robot
    without the tool: ‖RQ‖∞ exceeds 1 (the paper's violation case); the nominal robot and a
    heavier one stay certified."""
    problem = qs.DesignProblem(setup.sampled_factors(3), sample_deviation(setup, NOMINAL), noise_factor=None)
    d = qs.synthesize(problem, "paper")
    light = Sample(0, -math.pi / 2, 0.0, 0.0, 1.0, 300e-6)
    heavy = Sample(1, -math.pi / 2, 0.0, 3.0, 1.0, 300e-6)
    rows, _ = evaluate_chunk((WorkerContext(q_matrices(d.Q), CampaignSettings(chunk=3)), [NOMINAL, light, heavy]))
    assert rows[0].rs_norm < 1 and rows[2].rs_norm < 1
    assert rows[1].rs_norm > 1
    assert rows[1].j_ratio < 0.5 < 1.0 < rows[2].j_ratio


def _cli(argv, capsys):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("n", ["0", "-3", "x"])
def test_cli_refuses_a_sample_count_below_one(n, tmp_path, capsys):
    code, out, err = _cli(["campaign", "--n", n, "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and err.count("\n") == 1 and err.startswith("qsynth: error:") and "--n" in err
    assert "Traceback" not in err + out


def test_cli_refuses_a_file_as_the_output_folder(tmp_path, capsys):
    f = tmp_path / "file.csv"
    f.write_text("x")
    code, out, err = _cli(["campaign", "--n", "3", "--out", str(f)], capsys)
    assert code == 2 and err.count("\n") == 1 and "is a file" in err and "Traceback" not in err


def test_cli_refuses_both_engines(tmp_path, capsys):
    code, out, err = _cli(["campaign", "--n", "3", "--out", str(tmp_path / "o"), "--cluster", "local",
                           "--scheduler", "tcp://127.0.0.1:8786"], capsys)
    assert code == 2 and err.count("\n") == 1 and "--scheduler" in err and "--cluster" in err


def test_cli_without_dask_says_how_to_install_it(tmp_path):
    """dask hidden from the import system (sys.modules[...] = None): one line, exit 2."""
    script = ("import sys; sys.modules['distributed'] = None; sys.modules['dask'] = None\n"
              "from qsynth.app.cli import main\n"
              f"sys.exit(main(['campaign', '--n', '2', '--out', {str(tmp_path / 'o')!r}, '--cluster', 'local']))\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "dask" in proc.stderr and "--extra dask" in proc.stderr
    assert "Traceback" not in proc.stderr and not (tmp_path / "o").exists()


def test_an_unreachable_scheduler_is_an_engine_error():
    if not HAVE_DASK:
        pytest.skip("dask.distributed is an optional extra")
    with pytest.raises(EngineError, match="127.0.0.1:9"):
        with DaskEngine("tcp://127.0.0.1:9", timeout=1.0):
            pass


def test_cli_writes_the_csv_and_the_figure(tmp_path, capsys):
    out_dir = tmp_path / "c"
    code, out, err = _cli(["campaign", "--n", "3", "--out", str(out_dir), "--cluster", "serial", "--seed", "5"], capsys)
    assert code == 0, err
    rows = read_csv(out_dir / "campaign.csv")
    assert len(rows) == 3 and (out_dir / "worst.png").stat().st_size > 10_000
    assert "payload 0…3 kg" in out and "3/3 samples" in out and "evaluations/s" in out
    ref = draw_samples(3, 5)
    assert [float(r["payload"]) for r in rows] == [s.payload for s in ref]


def test_redesign_adds_the_worst_sample_and_does_not_get_worse():
    settings = CampaignSettings(chunk=4)
    res = run_campaign(8, 0, settings=settings, redesign=True, engine=SerialEngine())
    first, second = res.rounds[0], res.rounds[1]
    assert first.worst.rs_norm > 1 and first.violation_share > 0  # a round 0 that needs a redesign
    assert second.models == ("nominal", f"sample {first.worst.index}")
    # the added sample is now certified by the design's bound, and fewer samples violate in the end
    assert second.rows[first.worst.index].rs_norm <= second.design.bound + 1e-6
    assert res.final.violation_share < first.violation_share
    assert len(res.rounds) <= 4


def test_corner_models_certify_every_corner_and_are_the_first_design_set():
    ranges = CampaignRanges()
    from qsynth.jobs.campaign_samples import corner_samples

    corners = corner_samples(ranges)
    assert {(c.payload, c.q3) for c in corners} == {(m, q) for m in ranges.payload for q in ranges.q3}
    assert all(c.delay == ranges.delay[1] for c in corners)
    settings = CampaignSettings(chunk=4)
    res = run_campaign(4, 0, settings=settings, models="corners", engine=SerialEngine())
    rnd = res.final
    assert len(rnd.models) == 5 and rnd.models[0] == "nominal"
    setup = settings.setup()
    for c in corners:  # each corner's R is held by the design, checked exactly and independently of the set
        assert qs.hinf_norm(sample_deviation(setup, c) * rnd.design.Q).value <= rnd.design.bound * (1 + 1e-9)
    with pytest.raises(CampaignError, match="models"):
        run_campaign(2, 0, settings=settings, models="all", engine=SerialEngine())
