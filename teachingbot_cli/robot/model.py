"""The FR3 + pen model file, its limits, and the independent Pinocchio model of it.

The robot is data: ``models/fr3_pen.xml`` (the arm) and ``models/writing_scene.xml`` (arm,
table, paper, motors). MuJoCo simulates the scene; Pinocchio builds its own rigid-body model
from the same arm file (``pin.buildModelFromMJCF``) and is the independent check of MuJoCo's
kinematics and dynamics, the inverse kinematics of the start posture, and optionally the
controller's model source. Both are in the robot's base frame (= the MuJoCo world frame).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path

import numpy as np

from teachingbot_cli.errors import TBError
from teachingbot_cli.robot.interface import N_JOINTS, JointLimits

MODELS_DIR = Path(__file__).resolve().parent / "models"
ARM_MODEL = MODELS_DIR / "fr3_pen.xml"
SCENE_MODEL = MODELS_DIR / "writing_scene.xml"
TIP_SITE = "pen_tip"
HANDLE_SITE = "handle"
JOINT_NAMES = tuple(f"fr3_joint{i}" for i in range(1, N_JOINTS + 1))


@cache
def fr3_limits() -> JointLimits:
    """Joint limits as the model file states them (ranges, torque ranges, custom numerics)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(ARM_MODEL))
    ids = [m.joint(n).id for n in JOINT_NAMES]
    return JointLimits(
        q_min=m.jnt_range[ids, 0].copy(),
        q_max=m.jnt_range[ids, 1].copy(),
        dq_max=m.numeric("dq_max").data.copy(),
        tau_max=m.jnt_actfrcrange[ids, 1].copy(),
        dtau_max=m.numeric("dtau_max").data.copy(),
        dq_offset=m.numeric("dq_offset").data.copy(),
        dq_decel=m.numeric("dq_decel").data.copy(),
    )


def _site_in_body(path: Path, site: str) -> tuple[str, np.ndarray, np.ndarray]:
    """(parent body name, pos, quat wxyz) of a site as written in the MJCF file."""
    root = ET.parse(path).getroot()
    for body in root.iter("body"):
        for s in body.findall("site"):
            if s.get("name") == site:
                pos = np.array([float(v) for v in s.get("pos", "0 0 0").split()])
                quat = np.array([float(v) for v in s.get("quat", "1 0 0 0").split()])
                return body.get("name"), pos, quat / np.linalg.norm(quat)
    raise TBError(f"{path.name}: no site named {site!r}")


class PinocchioArm:
    """Pinocchio's model of the arm + pen: tip pose, Jacobian, M, bias, gravity, and IK.

    ``buildModelFromMJCF`` can drop the offset of a fixed child body from the frames of the sites
    it holds, so the site frames are rebuilt here from the body frame and the site's own offset
    in the file (the tests check them against MuJoCo).
    """

    def __init__(self, armature: np.ndarray | None = None, path: Path = ARM_MODEL,
                 tip_offset: np.ndarray | None = None):
        """``tip_offset`` (flange frame, m) replaces the file's pen tip: a real pen holder."""
        import pinocchio as pin

        self.pin = pin
        self.model = pin.buildModelFromMJCF(str(path))
        if self.model.nv != N_JOINTS:
            raise TBError(f"{path.name}: expected {N_JOINTS} joints, Pinocchio found {self.model.nv}")
        if armature is not None:
            self.model.armature = np.asarray(armature, dtype=float).copy()
        for site in (TIP_SITE, HANDLE_SITE):
            body, pos, quat = _site_in_body(path, site)
            if site == TIP_SITE and tip_offset is not None:  # the pen body sits on the flange
                pos, quat = np.asarray(tip_offset, dtype=float), np.array([1.0, 0.0, 0.0, 0.0])
            body_frame = self.model.frames[self.model.getFrameId(body)]
            local = pin.SE3(pin.Quaternion(*quat).matrix(), pos)
            placement = body_frame.placement * local
            if self.model.existFrame(site):
                self.model.frames[self.model.getFrameId(site)].placement = placement
            else:
                self.model.addFrame(pin.Frame(site, body_frame.parentJoint, placement,
                                              pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self.tip = self.model.getFrameId(TIP_SITE)
        self.handle = self.model.getFrameId(HANDLE_SITE)

    def tip_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), rotation (3, 3)) of the pen tip in the base frame."""
        pin = self.pin
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        oMf = self.data.oMf[self.tip]
        return oMf.translation.copy(), oMf.rotation.copy()

    def tip_jacobian(self, q: np.ndarray) -> np.ndarray:
        """6×7 Jacobian of the tip, base-frame axes at the tip (linear rows first)."""
        pin = self.pin
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, dtype=float),
                                        self.tip, pin.LOCAL_WORLD_ALIGNED).copy()

    def mass(self, q: np.ndarray) -> np.ndarray:
        m = self.pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        return np.triu(m) + np.triu(m, 1).T

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """c(q, q̇) + g(q), N·m."""
        return self.pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(dq, float),
                             np.zeros(N_JOINTS)).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        return self.pin.computeGeneralizedGravity(self.model, self.data,
                                                  np.asarray(q, dtype=float)).copy()

    def inverse_kinematics(self, pos: np.ndarray, rot: np.ndarray, q_seed: np.ndarray,
                           limits: JointLimits, iters: int = 200, tol: float = 1e-9) -> np.ndarray:
        """Joint angles putting the tip at ``pos`` with orientation ``rot`` (base frame).

        Damped least squares on the 6-D pose error, with a null-space pull to ``q_seed`` so the
        redundant joint stays near the preferred posture; joints kept inside their limits.
        Raises TBError when the pose is not reached (out of reach or against a limit).
        """
        pin = self.pin
        q = np.clip(np.asarray(q_seed, dtype=float).copy(), limits.q_min, limits.q_max)
        target = pin.SE3(np.asarray(rot, float), np.asarray(pos, float))
        err = np.inf
        for _ in range(iters):
            pin.framesForwardKinematics(self.model, self.data, q)
            current = self.data.oMf[self.tip]
            e = np.concatenate([target.translation - current.translation,
                                pin.log3(target.rotation @ current.rotation.T)])
            err = float(np.linalg.norm(e))
            if err < tol:
                return q
            jac = self.tip_jacobian(q)
            jjt = jac @ jac.T + 1e-8 * np.eye(6)
            step = jac.T @ np.linalg.solve(jjt, e)
            if err > 1e-4:  # pull towards the seed posture only while far from the target
                null = np.eye(N_JOINTS) - jac.T @ np.linalg.solve(jjt, jac)
                step += null @ (0.2 * (q_seed - q))
            q = np.clip(q + step, limits.q_min, limits.q_max)
        raise TBError(f"inverse kinematics did not reach the tip pose {np.round(pos, 4).tolist()} "
                      f"(residual {err:.2g}): move the workspace within the robot's reach")
