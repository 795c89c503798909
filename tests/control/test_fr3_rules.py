"""The FR3 rules of the compiled tick, each on its own: the position-dependent velocity
envelope, the robot's clock (gaps, skipped ticks), the first command from the measured
torque, the torque step allowed on the arm; and the FR3 kinematics of the real-arm backend."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from teachingbot_cli.control import safety as sf
from teachingbot_cli.control.controller import ControlSettings, run_guided_writing
from teachingbot_cli.robot.evaluate import hold_reference
from teachingbot_cli.robot.model import fr3_limits
from teachingbot_cli.robot.mujoco_sim import MujocoRobot
from tests.control.test_safety import HOME, ProtocolOnly

LIM = fr3_limits()


def test_envelope_is_franka_s_formula():
    # joint 1 (v_max 2.62, offset 0.30, decel 6.0): 0.5 rad from the limit
    assert sf.velocity_envelope(0.5, 2.62, 0.30, 6.0) == pytest.approx(-0.30 + np.sqrt(6.0))
    assert sf.velocity_envelope(2.0, 2.62, 0.30, 6.0) == 2.62  # capped at v_max
    assert sf.velocity_envelope(0.005, 2.62, 0.30, 6.0) == 0.0  # inside the offset zone
    assert sf.velocity_envelope(-0.1, 2.62, 0.30, 6.0) == 0.0  # past the limit


def _ratio(q, dq, dq_max=None):
    dq_max = LIM.dq_max * 0.8 if dq_max is None else dq_max
    return sf.joint_velocity_envelope_ratio(np.asarray(q, float), np.asarray(dq, float), dq_max,
                                            LIM.dq_max, LIM.dq_offset, LIM.dq_decel,
                                            LIM.q_min, LIM.q_max)


def test_envelope_ratio_far_from_limits_is_the_constant_rule():
    q = 0.5 * (LIM.q_min + LIM.q_max)
    dq = np.full(7, 0.3)
    assert _ratio(q, dq) == pytest.approx(float(np.max(dq / (0.8 * LIM.dq_max))))
    assert _ratio(q, dq) == sf.joint_velocity_ratio(dq, 0.8 * LIM.dq_max)  # bit for bit
    # a limit the envelope's own scale does not reproduce exactly (2.62 · (0.7 / 2.62) ≠ 0.7):
    # far from the limits the ratio is still the constant rule's, in both directions
    dq_max = np.array([0.7, 2.1, 2.1, 2.1, 4.2, 3.3, 4.2])
    for sign in (1.0, -1.0):
        dq = np.zeros(7)
        dq[0] = sign * 0.35
        assert _ratio(q, dq, dq_max) == 0.5 == sf.joint_velocity_ratio(dq, dq_max)


def test_envelope_ratio_tightens_towards_the_limit_it_moves_to():
    q = 0.5 * (LIM.q_min + LIM.q_max)
    q[0] = LIM.q_max[0] - 0.1  # joint 1, 0.1 rad below its upper limit
    env = 0.8 * (-LIM.dq_offset[0] + np.sqrt(2 * LIM.dq_decel[0] * 0.1))
    dq = np.zeros(7)
    dq[0] = 0.9 * env
    assert _ratio(q, dq) == pytest.approx(0.9)  # towards the limit: the envelope
    dq[0] = 1.1 * env
    assert _ratio(q, dq) == pytest.approx(1.1)
    dq[0] = -1.1 * env  # away from it: the far limit's (large) envelope
    assert _ratio(q, dq) < 1.0
    q[0] = LIM.q_max[0] - 0.001  # at the limit: any motion towards it violates
    dq[0] = 1e-3
    assert _ratio(q, dq) > 1.0


@pytest.fixture(scope="module")
def robot(paper_protocol):
    return MujocoRobot(paper_protocol.scene, paper_protocol.robot)


class PacedRobot(ProtocolOnly):
    """The simulated arm seen as a robot-paced one: a torque step limit of its own, a
    gap limit, a measured torque before tick 0, and elapsed times we choose."""

    def __init__(self, inner, step_nm=0.9, gap_s=0.015, elapsed=None, tau_before=None):
        super().__init__(inner)
        self.limits = dataclasses.replace(inner.limits, dtau_max=np.full(7, step_nm / inner.dt))
        self.max_gap_s = gap_s
        self.elapsed = elapsed or {}
        self.tau_before = tau_before
        self.k = 0

    def begin(self):
        s = self.inner.read()
        if self.tau_before is not None:
            s.tau_J[:] = s.gravity + self.tau_before
        s.elapsed[0] = 0.0  # the first state of a control
        self.k = 0
        return s

    def read(self):
        s = self.inner.read()
        self.k += 1
        s.elapsed[0] = self.elapsed.get(self.k, self.inner.dt)
        return s


def _run(robot, paper_protocol, target=HOME, **kw):
    robot.reset_to_tip(HOME)
    ref = hold_reference(target, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt)
    try:
        return run_guided_writing(PacedRobot(robot, **kw), ref,
                                  settings=ControlSettings.from_protocol(paper_protocol))
    finally:
        robot.state.elapsed[0] = robot.dt


def test_torque_step_on_the_arm_is_its_own_limit(robot, paper_protocol):
    g = _run(robot, paper_protocol, HOME + np.array([0.02, 0.0, 0.0]), step_nm=0.05)
    steps = np.abs(np.diff(np.vstack([g.tau_start[None], g.tau]), axis=0))
    assert steps.max() <= 0.05 + 1e-12
    assert any(e.rule == "torque_rate" for e in g.events)


def test_first_command_starts_from_the_measured_torque(robot, paper_protocol):
    before = np.array([0.6, -0.4, 0.3, 0.0, 0.1, 0.0, -0.2])
    g = _run(robot, paper_protocol, tau_before=before)
    np.testing.assert_allclose(g.tau_start, before, atol=1e-12)
    assert np.abs(g.tau[0] - before).max() <= 0.9 + 1e-12
    g0 = _run(robot, paper_protocol)  # from rest: zero, as before
    np.testing.assert_allclose(g0.tau_start, 0.0, atol=1e-12)


def test_a_gap_in_the_robots_clock_is_a_safe_stop(robot, paper_protocol):
    g = _run(robot, paper_protocol, elapsed={200: 0.030})
    assert g.stop is not None and g.stop.rule == "tick_gap" and g.stop.tick == 200
    assert g.stop.value == pytest.approx(0.030) and g.stop.limit == 0.015
    assert g.t[200] - g.t[199] == pytest.approx(0.030)  # logged on the robot's clock


def test_skipped_ticks_below_the_limit_advance_the_reference(robot, paper_protocol):
    g = _run(robot, paper_protocol, elapsed={100: 0.003, 101: 0.002})
    assert g.completed
    assert g.t[100] == pytest.approx(0.102) and g.t[101] == pytest.approx(0.104)
    assert g.t[102] == pytest.approx(0.105)
    assert g.n == 1000 - 3  # the 1 s reference ran out on the robot's clock


def test_fr3_kinematics_match_pinocchio():
    from teachingbot_cli.robot.fr3 import tip_kinematics
    from teachingbot_cli.robot.model import PinocchioArm

    tip = np.array([0.01, -0.02, 0.15])
    arm = PinocchioArm(tip_offset=tip)
    rng = np.random.default_rng(3)
    pos, rot, jac, frames = np.zeros(3), np.zeros((3, 3)), np.zeros((6, 7)), np.zeros((8, 12))
    for _ in range(5):
        q = rng.uniform(LIM.q_min + 0.1, LIM.q_max - 0.1)
        tip_kinematics(q, tip, pos, rot, jac, frames)
        p, r = arm.tip_pose(q)
        np.testing.assert_allclose(pos, p, atol=1e-12)
        np.testing.assert_allclose(rot, r, atol=1e-12)
        np.testing.assert_allclose(jac, arm.tip_jacobian(q), atol=1e-12)


def test_positioning_moves_keep_the_fr3_limits():
    from teachingbot_cli.robot.fr3 import DDDQ_MAX, DDQ_MAX, READY_Q, plan_move

    q1 = np.array([-0.273, 0.374, 0.283, -2.023, -0.148, 2.379, -1.471])
    m = plan_move(READY_Q, q1, LIM, 0.25, 0.25, 0.1, 0.1)
    t = np.arange(0.0, m.duration_s + 0.002, 0.001)
    q = np.array([m.at(x)[0] for x in t])
    v, a = np.diff(q, axis=0) / 1e-3, np.diff(q, 2, axis=0) / 1e-6
    j = np.diff(q, 3, axis=0) / 1e-9
    assert np.all(np.abs(v) <= 0.25 * LIM.dq_max + 1e-6)
    assert np.all(np.abs(a) <= 0.25 * DDQ_MAX + 1e-3)
    assert np.all(np.abs(j) <= 0.1 * DDDQ_MAX * 1.05)
    np.testing.assert_allclose(q[-1], q1, atol=1e-12)
    with pytest.raises(ValueError, match="joint 4"):
        plan_move(READY_Q, np.r_[q1[:3], 0.0, q1[4:]], LIM, 0.25, 0.25, 0.1, 0.1)


def test_calibration_fit_and_refusals():
    from teachingbot_cli.errors import TBError
    from teachingbot_cli.robot.calibration import accept, fit_sheet
    from teachingbot_cli.robot.lab import CalibrationConfig

    marks = np.array([[-0.15, -0.15], [0.15, -0.15], [0.15, 0.15], [-0.15, 0.15]])
    yaw = np.deg2rad(30.0)
    rot = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    o = np.array([0.55, 0.05, 0.12])
    pts = np.column_stack([marks, np.zeros(4)]) @ rot.T + o
    fit = fit_sheet(marks, pts)
    np.testing.assert_allclose(fit.origin, o, atol=1e-12)
    np.testing.assert_allclose(fit.rot, rot, atol=1e-12)
    assert fit.residual_m < 1e-12 and fit.tilt_deg < 1e-6
    cal = CalibrationConfig(marks_m=marks.tolist(), max_residual_m=0.002, max_tilt_deg=3.0,
                            settle_speed_m_s=0.002)
    accept(fit, cal)
    bad = pts.copy()
    bad[2] += [0.0, 0.0, 0.01]
    with pytest.raises(TBError, match="mm"):
        accept(fit_sheet(marks, bad), cal)
    tilt = np.array([[1, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]])
    with pytest.raises(TBError, match="tilted"):
        accept(fit_sheet(marks, np.column_stack([marks, np.zeros(4)]) @ tilt.T + o), cal)
