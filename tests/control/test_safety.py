"""Every safety rule, triggered in the closed loop: recorded with its reason, never a torque
step, never an exception into the caller."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.control.controller import ControlSettings, run_guided_writing
from teachingbot_cli.control.reference import Reference
from teachingbot_cli.errors import RobotFault
from teachingbot_cli.robot.evaluate import ForcePulse, hold_reference
from teachingbot_cli.robot.mujoco_sim import MujocoRobot

HOME = np.array([0.0, 0.0, 0.03])  # pen up above the workspace centre


@pytest.fixture(scope="module")
def robot(paper_protocol):
    return MujocoRobot(paper_protocol.scene, paper_protocol.robot)


def settings(protocol, **safety) -> ControlSettings:
    base = ControlSettings.from_protocol(protocol)
    return ControlSettings(base.control, base.safety.model_copy(update=safety), base.impedance,
                           base.workspace_m)


def line(p0, p1, duration_s, k=1200.0, b=70.0, hold_s=0.2, dt=0.001) -> Reference:
    """Hold at p0, then a minimum-jerk move to p1, then hold."""
    n_hold, n_move = round(hold_s / dt), round(duration_s / dt)
    u = np.linspace(0.0, 1.0, n_move)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / duration_s
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    x = np.vstack([np.tile(p0, (n_hold, 1)), p0 + np.outer(s, p1 - p0), np.tile(p1, (n_hold, 1))])
    v = np.vstack([np.zeros((n_hold, 3)), np.outer(sd, p1 - p0), np.zeros((n_hold, 3))])
    n = len(x)
    return Reference(dt, x, v, np.full((n, 3), k), np.full((n, 3), b), np.full(n, -1))


def run(robot, ref, st, hand=None, start=None):
    robot.reset_to_tip(ref.x[0] if start is None else start)
    return run_guided_writing(robot, ref, hand, settings=st)


def assert_no_torque_step(g, st, robot):
    step = min(st.safety.dtau_max_nm_s, robot.limits.dtau_max.min()) * robot.dt
    tau = np.vstack([np.zeros((1, 7)), g.tau])  # the command before the trial was zero
    assert np.all(np.isfinite(g.tau))
    assert np.abs(np.diff(tau, axis=0)).max() <= step + 1e-9
    assert np.all(np.abs(g.tau) <= np.asarray(st.safety.tau_max_nm) + 1e-9)


def assert_stopped(g, st, robot, rule, settles=True):
    assert g.stop is not None and g.stop.rule == rule, g.events
    assert g.stop.kind == "stop" and g.stop_reason == rule
    assert rule in g.stop.describe()
    ramp = max(1, round(st.safety.stop_ramp_s / robot.dt))
    hold = round(st.safety.stop_hold_s / robot.dt)
    assert g.n == g.stop.tick + ramp + hold + 1  # blended, held, then ended
    assert_no_torque_step(g, st, robot)
    # the hold ends at K_min, slowing down (unless something keeps pushing)
    np.testing.assert_allclose(g.stiffness[-1], st.impedance.k_min)
    if settles:
        speed = np.linalg.norm(g.v, axis=1)
        assert speed[-1] < max(0.5 * speed[g.stop.tick], 0.01)


def test_workspace_box(paper_protocol, robot):
    st = settings(paper_protocol)
    g = run(robot, line(HOME, [0.26, 0.0, 0.03], 1.5), st)
    assert_stopped(g, st, robot, "workspace")
    limit = st.workspace_m[0] / 2 + st.safety.workspace_margin_m
    assert g.x[g.stop.tick, 0] > limit and g.x[g.stop.tick - 1, 0] <= limit


def test_interaction_force_limit(paper_protocol, robot):
    st = settings(paper_protocol)
    push = ForcePulse([0.0, 0.0, -60.0], 0.2, 2.0)
    g = run(robot, hold_reference(HOME, [1200] * 3, [70] * 3, 1.5, robot.dt), st, push)
    assert_stopped(g, st, robot, "force_limit")
    assert g.stop.value > st.safety.force_max_n == g.stop.limit


def test_joint_position_limit(paper_protocol, robot):
    lim = robot.limits
    robot.reset_to_tip(HOME)
    q = robot.read().q
    closest = float(np.min(np.minimum(q - lim.q_min, lim.q_max - q)))
    st = settings(paper_protocol, joint_margin_rad=closest + 0.01)
    g = run(robot, hold_reference(HOME, [1200] * 3, [70] * 3, 1.0, robot.dt), st)
    assert_stopped(g, st, robot, "joint_position")
    assert g.stop.tick == 0


def test_joint_velocity_limit(paper_protocol, robot):
    st = settings(paper_protocol, dq_max_rad_s=(0.05,) * 7)
    g = run(robot, line(HOME, [0.08, 0.05, 0.03], 1.0), st)
    assert_stopped(g, st, robot, "joint_velocity")
    assert g.stop.value > 1.0  # |dq| / dq_max


def test_torque_saturation_held_too_long(paper_protocol, robot):
    st = settings(paper_protocol, tau_max_nm=(0.3,) * 7)
    g = run(robot, line(HOME, [0.05, 0.0, 0.03], 0.5), st, ForcePulse([0, 8.0, 0], 0.2, 2.0))
    assert_stopped(g, st, robot, "torque_limit", settles=False)  # 0.3 N·m cannot hold a push
    sat = next(e for e in g.events if e.rule == "torque_limit")
    assert sat.count > st.safety.max_saturation_s / robot.dt


def test_stiffness_clamp_and_tracking_error_bound(paper_protocol, robot):
    """A reference with K beyond K_max and a 6 cm jump of x_d: clamped, bounded, recorded."""
    st = settings(paper_protocol)
    ref = hold_reference(HOME, [5000.0] * 3, [70.0] * 3, 1.5, robot.dt)
    x = ref.x.copy()
    x[500:, 0] += 0.06
    ref = Reference(ref.dt, x, ref.v, ref.stiffness, ref.damping, ref.stroke)
    g = run(robot, ref, st)
    assert g.completed, g.stop
    rules = {e.rule: e for e in g.events}
    assert rules["stiffness_clamp"].value == 5000.0 and rules["stiffness_clamp"].kind == "limit"
    assert np.all(g.stiffness <= np.asarray(st.impedance.k_max))
    err = rules["tracking_error"]
    assert err.value == pytest.approx(0.06, abs=2e-3) and err.limit == st.safety.max_error_m
    assert err.tick == 500
    assert "torque_rate" in rules  # the jump asked for a torque step; the limit spread it
    assert_no_torque_step(g, st, robot)
    np.testing.assert_allclose(g.x[-1, 0], HOME[0] + 0.06, atol=2e-3)  # and it got there


def test_nonfinite_command(paper_protocol, robot):
    st = settings(paper_protocol)
    ref = hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt)
    x = ref.x.copy()
    x[300, 1] = np.nan
    g = run(robot, Reference(ref.dt, x, ref.v, ref.stiffness, ref.damping, ref.stroke), st)
    assert_stopped(g, st, robot, "nonfinite_command")
    assert g.stop.tick == 300


class ProtocolOnly:
    """The simulated robot seen only through the Robot protocol (no fused step)."""

    def __init__(self, inner: MujocoRobot):
        self.inner = inner
        self.dt, self.limits = inner.dt, inner.limits
        self.gravity_compensated, self.truth = inner.gravity_compensated, inner.truth

    def read(self):
        return self.inner.read()

    def write(self, tau):
        self.inner.write(tau)

    def set_handle_force(self, f):
        self.inner.set_handle_force(f)

    def stop(self):
        self.inner.stop()


class FaultyRobot(ProtocolOnly):
    """From tick ``at`` on, the wrapped robot reports NaN or raises RobotFault."""

    def __init__(self, inner, at, mode):
        super().__init__(inner)
        self.at, self.mode, self.k = at, mode, 0

    def read(self):
        s = self.inner.read()
        if self.mode == "nan" and self.k >= self.at:
            s.q[3] = np.nan
        return s

    def write(self, tau):
        if self.mode == "raise" and self.k >= self.at:
            raise RobotFault("communication_constraints_violation")
        self.inner.write(tau)
        self.k += 1


def test_nonfinite_state_fades_the_torque(paper_protocol, robot):
    st = settings(paper_protocol)
    robot.reset_to_tip(HOME)
    g = run_guided_writing(FaultyRobot(robot, 300, "nan"),
                           hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt),
                           settings=st)
    assert g.stop.rule == "nonfinite_state" and g.stop.tick == 300
    assert_no_torque_step(g, st, robot)
    np.testing.assert_allclose(g.tau[-1], 0.0, atol=1e-12)  # faded to the compensation torque


def test_robot_fault_is_a_recorded_stop(paper_protocol, robot):
    st = settings(paper_protocol)
    robot.reset_to_tip(HOME)
    g = run_guided_writing(FaultyRobot(robot, 300, "raise"),
                           hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt),
                           settings=st)
    assert g.stop.rule == "robot_fault" and g.stop.tick == 300
    assert "communication_constraints_violation" in g.stop.message
    assert g.n == 301
    assert_no_torque_step(g, st, robot)


class BrokenHand(ForcePulse):
    def force(self, t, x, v):
        if t >= 0.3:
            raise ValueError("the learner model failed")
        return super().force(t, x, v)


def test_hand_fault_is_a_recorded_stop(paper_protocol, robot):
    st = settings(paper_protocol)
    hand = BrokenHand([0.0, 2.0, 0.0], 0.1, 1.0)
    g = run(robot, hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt), st, hand)
    assert_stopped(g, st, robot, "hand_fault")
    assert "the learner model failed" in g.stop.message


def test_a_session_loop_carries_on_after_stops(paper_protocol, robot):
    """The caller's loop over writings sees results, never exceptions."""
    st = settings(paper_protocol)
    reasons = []
    for target in ([0.26, 0.0, 0.03], [0.05, 0.0, 0.03]):
        reasons.append(run(robot, line(HOME, target, 1.0), st).stop_reason)
    assert reasons == ["workspace", "completed"]
