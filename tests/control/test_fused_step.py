"""The simulation's fused step (controller tick + physics in one native call, a compiled hand's
force in it too) computes exactly what the Robot protocol's read/write loop computes: same logs
bit for bit, same stops."""

from __future__ import annotations

import numpy as np
import pytest
from numba import carray, cfunc, types

from teachingbot_cli.control import controller as C
from teachingbot_cli.control import safety as sf
from teachingbot_cli.control.controller import (
    ControlSettings,
    run_guided_writing,
    run_transparent_writing,
)
from teachingbot_cli.robot import evaluate as ev
from teachingbot_cli.robot.interface import CompiledHand
from teachingbot_cli.robot.mujoco_sim import MujocoRobot
from tests.control.test_controller import PushingHand, WritingHand
from tests.control.test_safety import HOME, BrokenHand, ProtocolOnly, line

ARRAYS = ("t", "x", "v", "x_d", "v_d", "stiffness", "damping", "force_est", "tau", "pen_down",
          "hand_force", "contact_force")


@pytest.fixture(scope="module")
def robot(paper_protocol):
    return MujocoRobot(paper_protocol.scene, paper_protocol.robot)


@pytest.fixture(scope="module")
def settings(paper_protocol):
    return ControlSettings.from_protocol(paper_protocol)


def both(robot, start, run):
    """Run the same writing fused and through the protocol, from the same start."""
    out = []
    for r in (robot, ProtocolOnly(robot)):
        robot.reset_to_tip(start)
        out.append(run(r))
    return out


def assert_identical(a, b):
    assert a.n == b.n and a.n > 0
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert [(e.rule, e.kind, e.tick, e.count, e.message) for e in a.events] == \
        [(e.rule, e.kind, e.tick, e.count, e.message) for e in b.events]
    assert a.stop_reason == b.stop_reason


def test_the_study_configuration_is_fused(robot, settings):
    p = settings.parameters(robot, robot.read().q.copy(), False)
    assert robot.fused_stepper(np.zeros((1, C.R_COLS)), p, np.zeros(C.M_SIZE),
                               sf.new_event_table(), np.zeros((1, C.L_COLS)), np.zeros(7),
                               np.zeros(C.W_SIZE), np.zeros((1, 7))) is not None


def test_the_fused_step_refuses_arrays_it_cannot_address(robot, settings):
    p = settings.parameters(robot, robot.read().q.copy(), False)
    with pytest.raises(TypeError, match="C-contiguous float64"):
        robot.fused_stepper(np.zeros((1, C.R_COLS)), p, np.zeros(C.M_SIZE),
                            sf.new_event_table(), np.zeros((1, C.L_COLS)), np.zeros(7),
                            np.zeros(C.W_SIZE), np.zeros((1, 7), dtype=np.float32))


def test_a_guided_character_with_a_pushing_hand_is_identical(paper_protocol, robot, settings,
                                                             char_source):
    from teachingbot_cli.characters.page import Page

    page = Page.from_config(paper_protocol.page, paper_protocol.characters.image_size)
    strokes = ev.medians_in_metres(char_source.get("木"), page)
    start = np.r_[strokes[0][0], paper_protocol.trajectory.pen_up_height_m]
    ref = ev.fixed_stiffness_reference(paper_protocol, strokes, 800.0, 3.0, start)
    fused, plain = both(robot, ref.x[0], lambda r: run_guided_writing(
        r, ref, PushingHand(), settings=settings))
    assert fused.completed and np.abs(fused.hand_force).max() > 4.0
    assert_identical(fused, plain)


def test_a_transparent_writing_is_identical(robot, settings):
    fused, plain = both(robot, [-0.03, 0.0, 0.004], lambda r: run_transparent_writing(
        r, 1.0, WritingHand([-0.03, 0.0], [0.03, 0.02], 0.3, 0.9), settings=settings))
    assert_identical(fused, plain)


def test_safety_stops_are_identical(robot, settings):
    ref = line(HOME, [0.26, 0.0, 0.03], 1.0)  # out of the workspace box
    fused, plain = both(robot, HOME, lambda r: run_guided_writing(r, ref, settings=settings))
    assert fused.stop_reason == "workspace"
    assert_identical(fused, plain)
    hold = ev.hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt)
    fused, plain = both(robot, HOME, lambda r: run_guided_writing(
        r, hold, BrokenHand([0.0, 2.0, 0.0], 0.1, 1.0), settings=settings))
    assert fused.stop_reason == "hand_fault"
    assert_identical(fused, plain)


def test_a_diverging_fused_step_ends_the_writing_as_the_protocol_loop_does(robot, settings):
    hold = ev.hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 0.5, robot.dt)
    out = []
    for r in (robot, ProtocolOnly(robot)):
        robot.reset_to_tip(HOME)
        robot.reset(robot.read().q.copy(), np.full(7, 1e12))  # MuJoCo gives up and resets
        out.append(run_guided_writing(r, hold, settings=settings))
    fused, plain = out
    assert fused.n == 1 and "robot_fault" in [e.rule for e in fused.events]
    assert_identical(fused, plain)
    robot.reset_to_tip(HOME)  # the robot is usable again after a reset
    assert run_guided_writing(robot, hold, settings=settings).completed


class ShapelessHand:
    def begin(self, char, key, windows, dt):
        pass

    def force(self, t, x, v):
        return np.zeros(2)

    def end(self):
        pass


def test_a_hand_force_of_the_wrong_shape_is_a_hand_fault(robot, settings):
    """The fused step reads three numbers from the hand's force: anything else stops first."""
    hold = ev.hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 0.5, robot.dt)
    robot.reset_to_tip(HOME)
    g = run_guided_writing(robot, hold, ShapelessHand(), settings=settings)
    assert g.stop.rule == "hand_fault" and "shape (2,)" in g.stop.message


@cfunc(types.int64(types.float64, types.CPointer(types.float64), types.CPointer(types.float64),
                   types.CPointer(types.float64), types.int64, types.CPointer(types.float64)))
def _pulse_then_fail(t, x, v, data, n, out):
    """data = [fx, fy, fz, t0, t1, t_fail]: ForcePulse's force, then a failure from t_fail."""
    d = carray(data, n)
    if t >= d[5]:
        return 1
    on = d[3] <= t < d[4]
    for a in range(3):
        out[a] = d[a] if on else 0.0
    return 0


class CompiledBrokenHand(BrokenHand):
    """BrokenHand with the same force as a compiled function (robot.interface.CompiledHand)."""

    def compiled_force(self):
        self.data = np.r_[self.f, self.t0, self.t1, 0.3]
        return _pulse_then_fail.address, self.data


def test_a_compiled_hand_that_fails_stops_as_a_python_hand_that_raises(robot, settings):
    hold = ev.hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 1.0, robot.dt)
    compiled = CompiledBrokenHand([0.0, 2.0, 0.0], 0.1, 1.0)
    assert isinstance(compiled, CompiledHand)
    robot.reset_to_tip(HOME)
    fused = run_guided_writing(robot, hold, compiled, settings=settings)
    robot.reset_to_tip(HOME)
    plain = run_guided_writing(ProtocolOnly(robot), hold, BrokenHand([0.0, 2.0, 0.0], 0.1, 1.0),
                               settings=settings)
    assert fused.stop_reason == plain.stop_reason == "hand_fault"
    assert "compiled force failed at t = 0.300 s" in fused.stop.message
    assert np.abs(fused.hand_force[:300, 1]).max() == 2.0
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(fused, name), getattr(plain, name), err_msg=name)
    assert [(e.rule, e.kind, e.tick) for e in fused.events] == \
        [(e.rule, e.kind, e.tick) for e in plain.events]


class CompiledPulse(ev.ForcePulse):
    """ForcePulse with the same force as a compiled function: the fused loop runs many ticks
    a call (``step.run``)."""

    def compiled_force(self):
        self.data = np.r_[self.f, self.t0, self.t1, np.inf]
        return _pulse_then_fail.address, self.data


@pytest.mark.parametrize("f, t0", [([0.0, 2.0, 0.0], 0.1), ([0.0, 1e13, 0.0], 0.2505)])
def test_a_fused_run_of_many_ticks_is_the_protocol_loop(robot, settings, f, t0):
    """Ticks made many a call: the same writing, and a divergence in the middle of a call ends
    it at the same tick as the read/write loop (a pulse too strong for MuJoCo at t0)."""
    hold = ev.hold_reference(HOME, [1200.0] * 3, [70.0] * 3, 0.6, robot.dt)
    robot.reset_to_tip(HOME)
    fused = run_guided_writing(robot, hold, CompiledPulse(f, t0, 1.0), settings=settings)
    robot.reset_to_tip(HOME)
    plain = run_guided_writing(ProtocolOnly(robot), hold, ev.ForcePulse(f, t0, 1.0),
                               settings=settings)
    assert_identical(fused, plain)
    if f[1] > 1e6:
        assert fused.stop_reason == "robot_fault" and fused.n == 252  # tick 251 % 100 != 0
        assert "diverged" in fused.stop.message
    else:
        assert fused.completed
    robot.reset_to_tip(HOME)
