"""Anti-windup on the nonlinear robot: a step command that keeps joint 3's drive at its limit.

Joint 3 runs a disturbance observer with integral action (Q(1) = Y(1)/N(1)) on the paper's case-1
PD. With the joint's drive limited to 0.5 Nm (the robot's 30 Nm cannot be reached by a step of
this soft loop), a 1 rad step saturates it for hundreds of milliseconds. The controller limited
to the drive's command (:func:`qsynth.robot.model.command_limits`) recovers like the PD under the
same limit; the unconditioned one (its observer fed the computed, not the applied, command)
winds up: it stays saturated longer, overshoots and settles later.
"""

from dataclasses import replace

import numpy as np
import pytest

from qsynth.controller.twodof import TwoDOFController
from qsynth.jobs.robot_setup import OffsetController, RobotSetup
from qsynth.robot.model import command_limits
from qsynth.robot.sampled_loop import RobotLoop

from test_twodof_saturation import observer_q

#: Joint 3's torque limit in this test [Nm], the step [rad], its onset [samples], the run [samples].
TAU_MAX3, STEP, ONSET, N = 0.5, 1.0, 250, 12_500
#: Settling band, relative to the step's own final value.
BAND = 0.02


def _metrics(res, q0, tau_max):
    """Saturated time [s], overshoot over the run's final value (fraction of the step), settling
    time after the step into ±BAND of that final value [s]."""
    e = res.q[:, 2] - q0
    final = e[-1]
    outside = np.flatnonzero(np.abs(e - final) > BAND * abs(final))
    settle = (outside[-1] + 1 - ONSET) * res.Ts if outside.size else 0.0
    saturated = np.count_nonzero(np.abs(res.torque[:, 2]) >= tau_max * (1 - 1e-12)) * res.Ts
    return saturated, max(0.0, float(np.max(e) - final)) / STEP, settle, final


@pytest.fixture(scope="module")
def runs():
    base = RobotSetup()
    joints = list(base.params.joints)
    joints[2] = replace(joints[2], tau_max=TAU_MAX3)
    setup = RobotSetup(params=replace(base.params, joints=tuple(joints)))
    u_max = float(command_limits(setup.params)[2])
    f3 = setup.sampled_factors(3)
    pd = TwoDOFController.from_factors(f3, None)
    dob = TwoDOFController.from_factors(f3, observer_q(f3))
    q0 = setup.config[2]
    r = np.full(N, q0)
    r[ONSET:] += STEP
    out = {}
    for name, ctrl in (("pd", pd.with_limit(u_max)), ("conditioned", dob.with_limit(u_max)), ("plain", dob)):
        loop = RobotLoop(setup.params, {3: OffsetController(ctrl, q0)}, n_samples=N)
        res = loop.run(r={3: r}, x0=setup.x0())
        assert res.stable, (name, res.message)
        out[name] = _metrics(res, q0, TAU_MAX3)
    return out


@pytest.mark.slow
def test_conditioned_observer_recovers_where_the_plain_one_winds_up(runs):
    sat_pd, over_pd, settle_pd, _ = runs["pd"]
    sat_c, over_c, settle_c, final_c = runs["conditioned"]
    sat_p, over_p, settle_p, _ = runs["plain"]
    print(f"\nsaturated / overshoot / settling: PD {sat_pd * 1e3:.0f} ms / {over_pd:.2%} / {settle_pd * 1e3:.0f} ms; "
          f"conditioned {sat_c * 1e3:.0f} ms / {over_c:.2%} / {settle_c * 1e3:.0f} ms; "
          f"plain {sat_p * 1e3:.0f} ms / {over_p:.2%} / {settle_p * 1e3:.0f} ms")
    assert sat_c >= 0.05  # the step keeps the drive at its limit for 50 ms at least
    assert abs(final_c - STEP) < 1e-3  # the observer's integral action removes gravity's offset
    # no worse than the PD under the same limit: settling, and overshoot within 1 % of the step
    # (the observer's own overshoot without saturation, 0.3 %; the PD stops short of the step)
    assert settle_c <= settle_pd
    assert over_c <= over_pd + 0.01
    # the unconditioned observer winds up: longer at the limit, overshoot, later settling
    assert sat_p > 2 * sat_c
    assert over_p > 0.1 and over_p > 10 * over_c
    assert settle_p > settle_c + 0.3


def test_the_setup_limits_a_controller_to_its_drive():
    setup = RobotSetup()
    ctrl = setup.controller(3, None, sampled=True, saturated=True)
    limits = command_limits(setup.params)
    assert ctrl.inner.u_max == float(limits[2])
    assert float(limits[2]) * 1.387733 == pytest.approx(30.0, rel=1e-5)  # τ_max = 30 Nm, Kt (Table 1, model)
    assert setup.controller(3, None, sampled=True).inner.u_max is None
