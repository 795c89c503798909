"""The learner's hand in the closed loop: the FR3 MuJoCo scene under the 1 kHz controller."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.control.controller import run_guided_writing
from teachingbot_cli.robot import evaluate as ev


@pytest.fixture(scope="module")
def robot(paper_protocol):
    from teachingbot_cli.robot.mujoco_sim import MujocoRobot

    return MujocoRobot(paper_protocol.scene, paper_protocol.robot)


class Recording:
    """Passes the hand through and keeps a copy of every force it returned."""

    def __init__(self, hand):
        self.hand, self.forces = hand, []

    def begin(self, *a):
        self.hand.begin(*a)

    def force(self, t, x, v):
        f = self.hand.force(t, x, v)
        self.forces.append(f.copy())
        return f

    def end(self):
        self.hand.end()


def guided(protocol, robot, lr, char, target, k, key):
    strokes = Waypoints(tuple(target), "m")
    start = np.r_[strokes[0][0], protocol.trajectory.pen_up_height_m]
    ref = ev.fixed_stiffness_reference(protocol, strokes, k, 4.0, start)
    robot.reset_to_tip(ref.x[0])
    hand = Recording(lr.hand)
    g = run_guided_writing(robot, ref, hand, settings=ev.settings_with(protocol), char=char,
                           key=key)
    down = ref.stroke[:g.n] >= 0
    return g, down, np.array(hand.forces)


@pytest.mark.parametrize("pid", ["P0-3", "P2-2"])
def test_guided_writing_with_the_hand_completes_and_the_hand_pushes_toward_its_plan(
        paper_protocol, robot, make_learner, pid):
    lr_own, lr_ref = make_learner(pid), make_learner(pid)
    st = lr_ref.character("口")
    g_own, down_own, _ = guided(paper_protocol, robot, lr_own, "口", lr_own.plan("口"), 1200,
                                "口/teaching/0")
    plan0 = [p.copy() for p in st.plan()]
    g_ref, down_ref, f_ref = guided(paper_protocol, robot, lr_ref, "口", st.model, 1200,
                                    "口/teaching/0")
    assert g_own.completed and g_ref.completed, (g_own.stop_reason, g_ref.stop_reason)
    # the simulation applied exactly the forces the hand returned
    np.testing.assert_allclose(g_ref.hand_force[:len(f_ref)], f_ref[:g_ref.n], atol=1e-9)
    own = np.linalg.norm(g_own.hand_force[down_own, :2], axis=1).mean()
    ref = np.linalg.norm(g_ref.hand_force[down_ref, :2], axis=1).mean()
    assert ref > 1.3 * own
    # the joint-torque estimate of the interaction force sees the difference too
    est_own = np.linalg.norm(g_own.force_est[down_own, :2], axis=1).mean()
    est_ref = np.linalg.norm(g_ref.force_est[down_ref, :2], axis=1).mean()
    assert est_ref > est_own
    # and the learner learned from the felt path: its plan moved toward the reference
    gap = [np.linalg.norm(p - m, axis=1).mean() for p, m in zip(plan0, st.model, strict=True)]
    gap1 = [np.linalg.norm(p - m, axis=1).mean() for p, m in zip(st.plan(), st.model,
                                                                  strict=True)]
    assert np.mean(gap1) < np.mean(gap)


def test_a_novice_at_k_min_stays_within_the_safety_limits(paper_protocol, robot, make_learner):
    lr = make_learner("P0-1")
    st = lr.character("木")
    g, _, _ = guided(paper_protocol, robot, lr, "木", st.model, 200, "木/teaching/0")
    assert g.completed, g.stop_reason
    assert np.abs(g.hand_force[:, :2]).max() <= lr.params.hand.max_active_n + 2.0


class Interpreted(Recording):
    """The learner's hand with its per-tick function run by the Python interpreter
    (``hand_force.py_func``) instead of its compiled build."""

    def force(self, t, x, v):
        from teachingbot_cli.learner.hand import HAND_OK, hand_force

        out = np.zeros(3)
        assert hand_force.py_func(t, x[0], x[1], v[0], v[1], v[2], self.hand.data, out) == HAND_OK
        return out


def test_the_hand_compiled_into_the_fused_step_is_the_python_hand(paper_protocol, robot,
                                                                   make_learner):
    """The learner's hand called inside the simulation's native step (CompiledHand), the same
    compiled function called from Python every tick, and that function interpreted by Python:
    the same writing bit for bit, the same learning."""
    from teachingbot_cli.robot.interface import CompiledHand

    lr_c, lr_py, lr_i = make_learner("P1-1"), make_learner("P1-1"), make_learner("P1-1")
    assert isinstance(lr_c.hand, CompiledHand)
    out = []
    for lr, wrap in ((lr_c, lambda h: h), (lr_py, Recording), (lr_i, Interpreted)):
        strokes = Waypoints(tuple(lr.plan("木")), "m")
        start = np.r_[strokes[0][0], paper_protocol.trajectory.pen_up_height_m]
        ref = ev.fixed_stiffness_reference(paper_protocol, strokes, 600, 4.0, start)
        robot.reset_to_tip(ref.x[0])
        out.append(run_guided_writing(robot, ref, wrap(lr.hand), char="木", key="木/teaching/0",
                                      settings=ev.settings_with(paper_protocol)))
    fused = out[0]
    assert fused.completed and np.abs(fused.hand_force).max() > 1.0
    for other, lr in zip(out[1:], (lr_py, lr_i), strict=True):
        for name in ("x", "v", "tau", "hand_force", "contact_force", "force_est"):
            np.testing.assert_array_equal(getattr(fused, name), getattr(other, name),
                                          err_msg=name)
        for a, b in zip(lr_c.character("木").plan(), lr.character("木").plan(), strict=True):
            np.testing.assert_array_equal(a, b)
        assert lr_c.character("木").engagement == lr.character("木").engagement
