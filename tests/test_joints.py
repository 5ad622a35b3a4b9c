"""Every controlled joint: Q designed and certified on each joint's own identified data, all the
joints run together on the nonlinear robot with their commands saturated at the drives."""

import json

import pytest

from qsynth.app.report.results_json import _joints, plain
from qsynth.jobs.identification_runs import identify
from qsynth.jobs.joints import NOT_DESIGNED, design_joints
from qsynth.jobs.robot_setup import JOINTS, RobotSetup


@pytest.fixture(scope="module")
def joints():
    setup = RobotSetup()
    return design_joints(setup, identify(setup, realizations=2, sampled=True))


@pytest.mark.slow
def test_every_controlled_joint_is_certified_on_its_data_and_runs_together(joints):
    assert tuple(r.joint for r in joints.rows) == JOINTS
    for r in joints.rows:
        assert r.certified and r.design.rs_norm <= r.design.bound
        assert r.design.order > 0  # a Q, not the PID alone
    assert joints.stable
    j3 = {r.joint: r for r in joints.rows}[3]
    assert j3.iae_disturbance < j3.iae_disturbance_pid  # the observer rejects the load step
    assert set(joints.not_designed) == {1} and 1 not in JOINTS


@pytest.mark.slow
def test_results_json_joints_section(joints):
    doc = json.loads(json.dumps(plain(_joints(joints))))
    assert [row["joint"] for row in doc["rows"]] == list(JOINTS)
    assert all(row["certified_on_data"] and row["rs_norm_data"] <= row["bound"] for row in doc["rows"])
    assert doc["not_designed"] == {"1": NOT_DESIGNED[1]} and doc["robot_together"] == "stable"


def test_no_joints_section_without_the_run():
    assert _joints(None) is None
