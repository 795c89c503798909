"""What a guided or transparent writing returns and passes on, on the arm in closed form: the
reference as the kernel sees it, the pen-down flags and the pen path with and without a contact
signal, what the hand is told, the result of a robot that cannot start, damping ratios.
Short trials, no compiled code needed (``docs/mutation.md``)."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.control.controller import (
    GuidedWriting,
    run_guided_writing,
    run_transparent_writing,
)
from teachingbot_cli.control.reference import Reference
from teachingbot_cli.robot.evaluate import ForcePulse
from tests.control.analytic_arm import AnalyticArm
from tests.control.test_safety_behaviour import (
    HOME,
    assert_follows_the_law,
    hold,
    line,
    run,
    settings,
)


class RecordingHand(ForcePulse):
    def __init__(self):
        super().__init__([0.0, 0.0, 0.0], 0.0, 0.0)
        self.calls = []

    def begin(self, char, key, windows, dt):
        self.calls.append(("begin", char, key, windows, dt))

    def end(self):
        self.calls.append(("end",))


def with_strokes(ref: Reference, stroke) -> Reference:
    return Reference(ref.dt, ref.x, ref.v, ref.stiffness, ref.damping, np.asarray(stroke),
                     a=ref.a)


def test_the_hand_is_told_what_is_written(paper_protocol):
    arm = AnalyticArm()
    st = settings(paper_protocol)
    ref = hold(HOME, 0.03)
    ref = with_strokes(ref, [-1] * 10 + [0] * 10 + [1] * 10)
    hand = RecordingHand()
    arm.reset_to_tip(HOME)
    run_guided_writing(arm, ref, hand, settings=st, char="木", key="pre-1")
    (_, char, key, windows, dt), end = hand.calls
    assert (char, key, dt, end) == ("木", "pre-1", 0.001, ("end",))
    assert [(w.stroke, w.t_start, w.t_end) for w in windows] == \
        [(0, 0.01, pytest.approx(0.019)), (1, 0.02, pytest.approx(0.029))]
    hand.calls.clear()
    arm.reset_to_tip(HOME)
    run_guided_writing(arm, ref, hand, settings=st)
    assert hand.calls[0][1:3] == ("", "")
    hand.calls.clear()
    arm.reset_to_tip(HOME)
    run_transparent_writing(arm, 0.01, hand, settings=st, char="口", key="eval-2")
    assert hand.calls == [("begin", "口", "eval-2", [], 0.001), ("end",)]
    hand.calls.clear()
    run_transparent_writing(arm, 0.01, hand, settings=st)
    assert hand.calls[0][1:3] == ("", "")


def test_results_are_untimed_unless_asked(paper_protocol):
    arm = AnalyticArm()
    st = settings(paper_protocol)
    arm.reset_to_tip(HOME)
    assert run_guided_writing(arm, hold(HOME, 0.01), settings=st).compute_us is None
    assert run_transparent_writing(arm, 0.01, settings=st).compute_us is None
    g = run_transparent_writing(arm, 0.01, settings=st, time_ticks=True)
    assert g.compute_us is not None and g.compute_us.shape == (10,)


def test_a_transparent_writing_is_at_least_one_tick(paper_protocol):
    arm = AnalyticArm()
    arm.reset_to_tip(HOME)
    assert run_transparent_writing(arm, 0.0004, settings=settings(paper_protocol)).n == 1


@pytest.mark.parametrize("one_row", [True, False])
def test_a_reference_without_acceleration_gets_the_gradient_of_its_velocity(paper_protocol,
                                                                          one_row):
    arm = AnalyticArm()
    st = settings(paper_protocol)
    full = hold(HOME, 0.001) if one_row else line(HOME, HOME + [0.01, -0.005, 0.0], 0.05,
                                                  hold_s=0.01)
    bare = Reference(full.dt, full.x, full.v, full.stiffness, full.damping, full.stroke)
    g = run(arm, bare, st)
    assert g.completed and g.n == full.n
    want = np.zeros((1, 3)) if one_row else np.gradient(full.v, full.dt, axis=0)
    truth = Reference(full.dt, full.x, full.v, full.stiffness, full.damping, full.stroke, a=want)
    assert_follows_the_law(g, truth, arm, st)
    if not one_row:
        assert np.abs(want).max() > 1.0  # the feed-forward was there to see


def test_reference_shapes_are_checked_by_name(paper_protocol):
    from teachingbot_cli.errors import DataError

    arm = AnalyticArm()
    ref = hold(HOME, 0.01)
    for name in ("x", "v", "stiffness", "damping"):
        parts = {n: getattr(ref, n) for n in ("x", "v", "stiffness", "damping")}
        parts[name] = parts[name][:, :2]
        bad = Reference(ref.dt, **parts, stroke=ref.stroke)
        with pytest.raises(DataError, match=rf"^reference\.{name} has shape \(10, 2\), "
                                            r"expected \(10, 3\)$"):
            run_guided_writing(arm, bad, settings=settings(paper_protocol))
    empty = Reference(ref.dt, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                      np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(DataError, match="^the reference is empty$"):
        run_guided_writing(arm, empty, settings=settings(paper_protocol))


def test_pen_down_and_the_pen_path_from_contact(paper_protocol):
    """In simulation pen-down is the contact signal; the path holds t, x, y of each run."""
    arm = AnalyticArm()
    st = settings(paper_protocol)  # debounce 50 ms
    ref = line([0.0, 0.0, 0.005], [0.02, 0.01, -0.003], 0.1, hold_s=0.15, start_s=0.05)
    g = run(arm, ref, st)
    assert g.completed
    # the arm's contact after tick k's step: z ≤ 0 in the next state
    np.testing.assert_array_equal(g.pen_down[:-1], g.x[1:, 2] <= 0.0)
    first = int(np.argmax(g.pen_down))
    assert 0 < first < g.n - 60 and g.pen_down[first:].all() and not g.pen_down[:first].any()
    (path,) = g.pen_path.strokes
    np.testing.assert_array_equal(path, np.column_stack([g.t, g.x[:, 0], g.x[:, 1]])[first:])
    assert g.hand_force is not None and g.contact_force is not None


def test_pen_down_without_a_contact_signal_is_the_tip_below_a_height(paper_protocol):
    arm = AnalyticArm(report_truth=False)
    st = settings(paper_protocol)
    below = st.control.pen_down_below_m
    ref = line([0.0, 0.0, 0.005], [0.02, 0.01, -0.003], 0.1, hold_s=0.15, start_s=0.05)
    g = run(arm, ref, st)
    np.testing.assert_array_equal(g.pen_down, g.x[:, 2] < below)
    assert g.pen_down.any() and not g.pen_down.all()
    assert g.hand_force is None and g.contact_force is None
    assert len(g.pen_path) == 1


def test_a_robot_that_cannot_start_returns_an_empty_writing(paper_protocol):
    class Dead(AnalyticArm):
        def read(self):
            raise OSError("no connection")

    g = run_guided_writing(Dead(), Reference(0.001, *[np.zeros((5, 3))] * 4, np.zeros(5)),
                           settings=settings(paper_protocol))
    assert g.dt == 0.001 and g.n == 0 and g.t.shape == (0,)
    for name in ("x", "v", "x_d", "v_d", "stiffness", "damping", "force_est"):
        assert getattr(g, name).shape == (0, 3), name
    assert g.tau.shape == (0, 7) and g.pen_down.shape == (0,) and g.pen_down.dtype == bool
    assert len(g.pen_path) == 0 and g.hand_force is None and g.contact_force is None
    s = g.stop
    assert (s.rule, s.kind, s.tick, s.t, s.count, s.unit) == ("robot_fault", "stop", 0, 0.0, 1, "")
    assert np.isnan(s.value) and np.isnan(s.limit)
    assert s.message == "OSError: no connection" and g.events == [s]


@pytest.mark.filterwarnings("error")  # K = 0 gives inf, quietly
def test_damping_ratio_of_a_writing():
    """ζ = B / (2 √(K m)) per tick and axis."""
    k = np.array([[800.0, 200.0, 1200.0], [0.0, 450.0, 100.0]])
    b = np.array([[56.0, 20.0, 48.0], [10.0, 30.0, 0.0]])
    z3 = np.zeros((2, 3))
    g = GuidedWriting(0.001, np.zeros(2), z3, z3, z3, z3, k, b, z3, np.zeros((2, 7)),
                      np.zeros(2, bool), None, None, None, [], None)
    zeta = g.damping_ratio([2.0, 8.0, 3.0])
    np.testing.assert_allclose(zeta[0], [56 / (2 * 40), 20 / (2 * 40), 48 / (2 * 60)])
    assert np.isinf(zeta[1, 0]) and zeta[1, 1] == pytest.approx(30 / (2 * 60))
    assert zeta[1, 2] == 0.0
    np.testing.assert_allclose(g.damping_ratio(np.array([2, 8, 3]))[0], zeta[0])  # integers
    assert g.stop_reason == "completed" and g.completed and g.n == 2


class ArmThatCannotStop(AnalyticArm):
    """Ending torque control raises (libfranka refusing the final command, a reflex in it):
    what happens to the arm after the writing is unknown."""

    fault_ends_session = True  # like the FR3

    def stop(self):
        from teachingbot_cli.errors import RobotFault

        raise RobotFault("cartesian_reflex while finishing the motion")


def test_a_failing_stop_after_a_completed_writing_is_recorded_and_ends_the_session(
        paper_protocol):
    from teachingbot_cli.errors import RobotFault
    from teachingbot_cli.study.session import _end_on_arm_fault

    arm = ArmThatCannotStop()
    ref = hold(HOME, 0.05)
    g = run(arm, ref, settings(paper_protocol))
    assert g.completed and g.stop is None and g.n == ref.n  # the writing itself is whole
    (ev,) = g.events
    assert (ev.rule, ev.tick, ev.t, ev.count) == ("robot_fault", g.n - 1, g.t[-1], 1)
    assert ev.message == ("ending torque control failed: RobotFault: cartesian_reflex while "
                          "finishing the motion")
    # the next writing must not start on that arm: the session ends, naming the cause
    with pytest.raises(RobotFault, match=r"^the FR3 stopped writing pre-1: ending torque "
                                         r"control failed: RobotFault: cartesian_reflex"):
        _end_on_arm_fault(arm, "pre-1", g)
    _end_on_arm_fault(AnalyticArm(), "pre-1", g)  # a simulated arm goes on


def test_a_failing_stop_after_a_safety_stop_keeps_both(paper_protocol):
    st = settings(paper_protocol)
    half = st.workspace_m[0] / 2 + st.safety.workspace_margin_m
    arm = ArmThatCannotStop()
    g = run(arm, line([half - 0.005, 0.0, 0.03], [half + 0.02, 0.0, 0.03], 0.1, start_s=0.1), st)
    assert g.stop.rule == "workspace" and g.stop.message == ""
    fault = next(e for e in g.events if e.rule == "robot_fault")
    assert fault.tick == g.n - 1 and "cartesian_reflex" in fault.message


def test_a_hand_fault_then_a_robot_fault_keep_their_own_messages(paper_protocol):
    """The hand fails at tick 100 (the stop), the robot at tick 120 while it stops, and ending
    torque control fails too: the stop says what the hand raised, the robot's event what the
    robot raised first."""
    from tests.control.analytic_arm import FaultyArm
    from tests.control.test_safety_behaviour import BrokenHand

    class Both(FaultyArm, ArmThatCannotStop):
        pass

    arm = Both(120, "raise")
    g = run(arm, hold(HOME, 0.4), settings(paper_protocol), BrokenHand([0.0, 3.0, 0.0], 0.0, 1.0))
    assert g.stop.rule == "hand_fault" and g.stop.tick == 100
    assert g.stop.message == "ValueError: the learner model failed"
    fault = next(e for e in g.events if e.rule == "robot_fault")
    assert fault.tick == 120 and fault.message == "RobotFault: communication_constraints_violation"
    assert g.n == 121
