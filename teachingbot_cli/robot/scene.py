"""The simulated writing scene, built from the scene file and the protocol's [scene] / [robot].

The workspace frame (``docs/architecture.md``) sits in the robot's base frame at
``workspace_xyz_m`` rotated by ``workspace_yaw_deg`` about z: p_base = R_bw p_ws + o_bw. That one
transform places the paper; the contact model, joint friction, damping, rotor inertia and
gravity compensation are applied to the compiled model here, so that the model file stays the
robot's data only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teachingbot_cli.control.config import RobotConfig, SceneConfig
from teachingbot_cli.robot.model import JOINT_NAMES, SCENE_MODEL

ARM_BODIES = ("fr3_link1", "fr3_link2", "fr3_link3", "fr3_link4", "fr3_link5", "fr3_link6",
              "fr3_link7", "pen")


@dataclass(frozen=True)
class WorkspaceFrame:
    """p_base = rot @ p_ws + origin (the workspace → base transform)."""

    origin: np.ndarray
    rot: np.ndarray

    @classmethod
    def from_config(cls, scene: SceneConfig) -> WorkspaceFrame:
        yaw = np.deg2rad(scene.workspace_yaw_deg)
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return cls(np.asarray(scene.workspace_xyz_m, dtype=float), rot)

    def to_base(self, p_ws: np.ndarray) -> np.ndarray:
        return np.asarray(p_ws, dtype=float) @ self.rot.T + self.origin

    def to_workspace(self, p_base: np.ndarray) -> np.ndarray:
        return (np.asarray(p_base, dtype=float) - self.origin) @ self.rot


def build_scene(scene: SceneConfig, robot: RobotConfig):
    """Compile the writing scene (an ``mujoco.MjModel``) for these parameters."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(SCENE_MODEL))
    spec.option.timestep = scene.timestep_s
    frame = WorkspaceFrame.from_config(scene)
    ws = spec.body("workspace")
    ws.pos = frame.origin
    half = np.deg2rad(scene.workspace_yaw_deg) / 2
    ws.quat = [np.cos(half), 0.0, 0.0, np.sin(half)]
    for i, name in enumerate(JOINT_NAMES):
        j = spec.joint(name)
        j.frictionloss = robot.joint_friction_nm[i]
        j.damping = [robot.joint_damping_nms[i], 0.0, 0.0]
        j.armature = robot.joint_armature_kgm2[i]
    for name in ARM_BODIES:
        spec.body(name).gravcomp = 1.0 if robot.gravity_compensated else 0.0
    condim = 1 if scene.contact == "frictionless_drag" else 3
    solref = [scene.contact_timeconst_s, scene.contact_dampratio]
    friction = [scene.paper_friction, 0.005, 0.0001]  # sliding, torsional, rolling
    for name in ("pen_tip", "paper"):
        g = spec.geom(name)
        g.condim = condim
        g.friction = friction
        g.solref = solref
    # The contact is the explicit pair (the scene file says why): given what MuJoCo's mixing of
    # the two geoms' equal values gives — the same contact, bit for bit, as the geoms' own
    pair = spec.pair("pen_on_paper")
    tip = spec.geom("pen_tip")
    pair.condim = condim
    pair.friction = [friction[0], friction[0], friction[1], friction[2], friction[2]]
    pair.solref = solref
    pair.solimp = list(tip.solimp)
    pair.margin, pair.gap = tip.margin, tip.gap
    _drop_what_only_shows(spec)
    return spec.compile()


def _drop_what_only_shows(spec) -> None:
    """Leave out of the compiled model what only a viewer shows: the light, and each geom that
    collides with nothing (no collision bits; the contact is the pair) on a body whose inertia
    is given, not made from its geoms. MuJoCo places every geom and light at every step
    (~4 % of a step here); without these, every mass, inertia and state is the same bit for bit
    (tests/robot/test_model.py). The geoms of bodies that get their inertia from them (the
    arm's base, the paper's table) stay: their mass moves the arm's centre-of-mass frame. The
    scene file keeps everything for a viewer."""
    for body in spec.bodies:
        if not body.explicitinertial:
            continue
        for g in list(body.geoms):
            if g.contype == 0 and g.conaffinity == 0:
                spec.delete(g)
    for light in list(spec.lights):
        spec.delete(light)
