"""The model file against independent truth: Franka's DH table and limits, and Pinocchio."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.robot.model import PinocchioArm, fr3_limits
from teachingbot_cli.robot.scene import build_scene

# Franka's published FR3 numbers (modified DH, Craig), written out independently of the file.
DH = [  # a, d, alpha
    (0.0, 0.333, 0.0), (0.0, 0.0, -np.pi / 2), (0.0, 0.316, np.pi / 2), (0.0825, 0.0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2), (0.0, 0.0, np.pi / 2), (0.088, 0.0, np.pi / 2),
]
FLANGE_D = 0.107
PEN_TIP = 0.16  # tip site below the flange along its z axis (the pen holder in the model file)
Q_MAX = [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159]
Q_MIN = [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159]
DQ_MAX = [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
TAU_MAX = [87, 87, 87, 87, 12, 12, 12]


def _mdh(a, d, alpha, theta):
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def dh_tip(q):
    T = np.eye(4)
    for (a, d, alpha), th in zip(DH, q, strict=True):
        T = T @ _mdh(a, d, alpha, th)
    return T @ _mdh(0.0, FLANGE_D + PEN_TIP, 0.0, 0.0)


@pytest.fixture(scope="module")
def scene_and_arm(paper_protocol):
    import mujoco

    m = build_scene(paper_protocol.scene, paper_protocol.robot)
    arm = PinocchioArm(np.asarray(paper_protocol.robot.joint_armature_kgm2))
    return m, mujoco.MjData(m), arm


def random_configurations(n, seed=7):
    lim = fr3_limits()
    rng = np.random.default_rng(seed)
    return [(rng.uniform(lim.q_min, lim.q_max), rng.normal(0, 1.0, 7)) for _ in range(n)]


def test_limits_are_franka_specification():
    lim = fr3_limits()
    np.testing.assert_allclose(lim.q_min, Q_MIN)
    np.testing.assert_allclose(lim.q_max, Q_MAX)
    np.testing.assert_allclose(lim.dq_max, DQ_MAX)
    np.testing.assert_allclose(lim.tau_max, TAU_MAX)
    np.testing.assert_allclose(lim.dtau_max, 1000)


@pytest.mark.parametrize("q_dq", random_configurations(3, seed=3))
def test_kinematics_follow_the_dh_table(scene_and_arm, q_dq):
    m, d, arm = scene_and_arm
    q, _ = q_dq
    pos, rot = arm.tip_pose(q)
    T = dh_tip(q)
    np.testing.assert_allclose(pos, T[:3, 3], atol=1e-12)
    np.testing.assert_allclose(rot, T[:3, :3], atol=1e-12)


@pytest.mark.parametrize("q_dq", random_configurations(5))
def test_pinocchio_and_mujoco_agree(scene_and_arm, q_dq):
    """Tip pose, Jacobian, mass matrix, bias and gravity forces to ≤ 1e-9."""
    import mujoco

    m, d, arm = scene_and_arm
    q, dq = q_dq
    d.qpos[:7], d.qvel[:7] = q, dq
    mujoco.mj_forward(m, d)
    tip = m.site("pen_tip").id
    pos, rot = arm.tip_pose(q)
    np.testing.assert_allclose(d.site_xpos[tip], pos, atol=1e-9)
    np.testing.assert_allclose(d.site_xmat[tip].reshape(3, 3), rot, atol=1e-9)
    jacp, jacr = np.zeros((3, 7)), np.zeros((3, 7))
    mujoco.mj_jacSite(m, d, jacp, jacr, tip)
    np.testing.assert_allclose(np.vstack([jacp, jacr]), arm.tip_jacobian(q), atol=1e-9)
    M = np.zeros((7, 7))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_allclose(M, arm.mass(q), atol=1e-9)
    np.testing.assert_allclose(d.qfrc_bias[:7], arm.bias(q, dq), atol=1e-9)
    np.testing.assert_allclose(d.qfrc_gravcomp[:7], arm.gravity(q), atol=1e-9)
    handle = m.site("handle").id
    arm.pin.framesForwardKinematics(arm.model, arm.data, q)
    np.testing.assert_allclose(d.site_xpos[handle], arm.data.oMf[arm.handle].translation,
                               atol=1e-9)


def test_inverse_kinematics_reaches_a_pen_down_pose(paper_protocol):
    arm = PinocchioArm()
    lim = fr3_limits()
    target = np.array([0.62, 0.1, 0.12])
    rot = np.diag([1.0, -1.0, -1.0])
    q = arm.inverse_kinematics(target, rot, np.asarray(paper_protocol.robot.posture_rad), lim)
    pos, r = arm.tip_pose(q)
    np.testing.assert_allclose(pos, target, atol=1e-8)
    np.testing.assert_allclose(r, rot, atol=1e-8)
    assert np.all(q >= lim.q_min) and np.all(q <= lim.q_max)


def test_unreachable_pose_is_a_one_line_error(paper_protocol):
    from teachingbot_cli.errors import TBError

    arm = PinocchioArm()
    with pytest.raises(TBError, match="inverse kinematics") as e:
        arm.inverse_kinematics([2.0, 0.0, 0.0], np.eye(3), np.asarray(
            paper_protocol.robot.posture_rad), fr3_limits(), iters=50)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("contact", ["frictionless_drag", "coulomb"])
def test_the_simulated_model_is_the_scene_files_own_bit_for_bit(paper_protocol, contact):
    """The compiled scene has its one contact as the explicit pair ``pen_on_paper`` (MuJoCo
    skips its broad phase) and leaves out what only a viewer shows (visual geoms of bodies with
    their own inertia, the light). Stepped side by side with the scene as the file has it —
    every geom, the pen tip and paper finding each other by their collision bits — the pen
    pressed, dragged, lifted and landed, every state, contact and touch reading is the same."""
    from unittest import mock

    import mujoco

    from teachingbot_cli.robot import scene as scene_module
    from teachingbot_cli.robot.mujoco_sim import MujocoRobot

    scene = paper_protocol.scene.model_copy(update={"contact": contact})
    compile_ = mujoco.MjSpec.compile

    def by_collision_bits(spec):
        spec.delete(spec.pair("pen_on_paper"))
        spec.geom("paper").conaffinity = 1
        return compile_(spec)

    simulated = build_scene(scene, paper_protocol.robot)
    with mock.patch.object(mujoco.MjSpec, "compile", by_collision_bits), \
            mock.patch.object(scene_module, "_drop_what_only_shows", lambda spec: None):
        own = build_scene(scene, paper_protocol.robot)
    assert (simulated.npair, own.npair) == (1, 0)
    assert (simulated.ngeom, simulated.nlight) == (4, 0) and own.ngeom == 13 and own.nlight == 1
    for name in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "dof_invweight0"):
        assert np.array_equal(getattr(simulated, name), getattr(own, name)), name
    robot = MujocoRobot(scene, paper_protocol.robot)
    robot.reset_to_tip([0.0, 0.0, -0.0002])
    jt = robot.read().jacobian[:3].T.copy()
    runs = []
    for m in (simulated, own):
        d = mujoco.MjData(m)
        d.qpos[:] = robot.data.qpos
        mujoco.mj_forward(m, d)
        rows = []
        for k in range(3000):
            d.ctrl[:] = jt @ [3.0 * np.sin(k / 300), 2.0 * np.cos(k / 500),
                              -2.4 + 2.5 * np.sin(k / 700)]
            mujoco.mj_step(m, d)
            rows.append(np.r_[d.qpos, d.qvel, d.qacc, d.sensordata, d.ncon, d.qfrc_constraint,
                              d.site_xpos.ravel()])
        runs.append(np.array(rows))
    in_contact = runs[0][:, 21] > 0
    assert 0.02 < in_contact.mean() < 0.98  # both touching and lifted
    assert np.array_equal(runs[0], runs[1])
