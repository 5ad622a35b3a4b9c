"""Issue 11, figures and report: the step-disturbance metrics of Fig. 9 on the robot do not
depend on the window once each run has settled."""

import pytest

import qsynth as qs
from qsynth.jobs.experiments import RobotSetup, settled_disturbance


@pytest.mark.slow
def test_fig9_ratios_window_independent_on_the_robot():
    """Doubling every window changes the IAE ratio (2-DOF ÷ PID baseline) by < 1 % and the
    peak ratio by < 0.1 %; the old 2 s window does not settle the PID baseline."""
    from qsynth.jobs.reproduce import joint3_design

    setup = RobotSetup()
    d = joint3_design(quick=True, setup=setup)
    _, gains = qs.presets.paper_pid_baseline()
    designs = {"pid": (None, gains), "2dof": (d.design.Q, None)}
    a = settled_disturbance(setup, designs, windows=(5.0, 80.0))
    b = settled_disturbance(setup, designs, windows=(10.0, 160.0))
    for out in (a, b):
        assert all(m.settled for _, m in out.values())
    ra = a["2dof"][1].iae / a["pid"][1].iae
    rb = b["2dof"][1].iae / b["pid"][1].iae
    assert abs(rb / ra - 1) < 0.01
    pa = a["2dof"][1].peak / a["pid"][1].peak
    pb = b["2dof"][1].peak / b["pid"][1].peak
    assert abs(pb / pa - 1) < 1e-3
    short = settled_disturbance(setup, {"pid": (None, gains)}, windows=(2.0,))
    assert not short["pid"][1].settled
