"""The Franka Research 3 as data: kinematics, motion limits, compiled state conversion and the
joint-space moves that bring the pen where a writing starts.

The figures are Franka's published FR3 specification as libfranka states them (its joint
limits, the position-based velocity limits, joint acceleration 10 rad/s² and jerk 5000 rad/s³,
torque rate 1000 N·m/s) and the modified Denavit–Hartenberg table of the arm (the same table
``models/fr3_pen.xml`` is written from; ``tests/robot/test_fr3.py`` checks the kinematics here
against Pinocchio's model of that file).

The tip pose and Jacobian on the real arm are computed here from the measured joint angles
(pylibfranka 0.21 does not bind ``Model.pose``; the simulator's ``O_T_EE`` is reported at the
joint-7 frame, 0.107 m from the flange), with the pen tip ``tip_offset`` in the flange frame —
the same transform the arm is given with ``set_EE``. Mass matrix, Coriolis and gravity come
from libfranka's model of the arm and its load.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from teachingbot_cli.robot.interface import N_JOINTS, STATE_LAYOUT

# modified DH (Craig): joint i's frame = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i) TransZ(d_i);
# the flange follows joint 7 by d = 0.107 m
DH_A = np.array([0.0, 0.0, 0.0, 0.0825, -0.0825, 0.0, 0.088, 0.0])
DH_D = np.array([0.333, 0.0, 0.316, 0.0, 0.384, 0.0, 0.0, 0.107])
DH_ALPHA = np.array([0.0, -np.pi / 2, np.pi / 2, np.pi / 2, -np.pi / 2, np.pi / 2, np.pi / 2, 0.0])

DDQ_MAX = np.full(N_JOINTS, 10.0)
"""The FR3's joint acceleration limit, rad/s² (libfranka's ``kMaxJointAcceleration``)."""
DDDQ_MAX = np.full(N_JOINTS, 5000.0)
"""The FR3's joint jerk limit, rad/s³ (libfranka's ``kMaxJointJerk``)."""
READY_Q = np.array([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])
"""Franka's usual "ready" posture, the default rest pose."""

# raw per-tick input of the state conversion: what libfranka hands over, in this order
RAW_Q, RAW_DQ, RAW_TAU, RAW_COR, RAW_GRAV, RAW_MASS, RAW_ELAPSED = 0, 7, 14, 21, 28, 35, 84
RAW_SIZE = 85
# constants of the conversion: workspace → base rotation (row-major), origin, tip offset
K_ROT, K_ORIGIN, K_TIP, K_SIZE = 0, 9, 12, 15

_S_Q, _S_DQ, _S_TAU = (STATE_LAYOUT[k][0] for k in ("q", "dq", "tau_J"))
_S_POS, _S_ROT, _S_VEL = (STATE_LAYOUT[k][0] for k in ("tip_pos", "tip_rot", "tip_vel"))
_S_JAC, _S_COR, _S_GRAV, _S_MASS = (STATE_LAYOUT[k][0] for k in ("jacobian", "coriolis",
                                                                  "gravity", "mass"))
_S_EL = STATE_LAYOUT["elapsed"][0]


@njit(cache=True)
def tip_kinematics(q, tip, pos, rot, jac, frames):
    """Tip position (3), rotation (3×3) and 6×7 geometric Jacobian (linear rows first), base
    frame, for joint angles ``q`` and the tip at ``tip`` in the flange frame. ``frames``
    (8×12 scratch) receives each joint frame's rotation (row-major) and origin."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    px, py, pz = 0.0, 0.0, 0.0
    for i in range(8):
        ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
        th = q[i] if i < 7 else 0.0
        ct, st = np.cos(th), np.sin(th)
        # T = RotX(a) TransX(a) RotZ(th) TransZ(d): rotation RotX(alpha) RotZ(th)
        l00, l01, l02 = ct, -st, 0.0
        l10, l11, l12 = ca * st, ca * ct, -sa
        l20, l21, l22 = sa * st, sa * ct, ca
        lx, ly, lz = DH_A[i], -sa * DH_D[i], ca * DH_D[i]
        px, py, pz = (px + r00 * lx + r01 * ly + r02 * lz, py + r10 * lx + r11 * ly + r12 * lz,
                      pz + r20 * lx + r21 * ly + r22 * lz)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * l00 + r01 * l10 + r02 * l20, r00 * l01 + r01 * l11 + r02 * l21,
            r00 * l02 + r01 * l12 + r02 * l22, r10 * l00 + r11 * l10 + r12 * l20,
            r10 * l01 + r11 * l11 + r12 * l21, r10 * l02 + r11 * l12 + r12 * l22,
            r20 * l00 + r21 * l10 + r22 * l20, r20 * l01 + r21 * l11 + r22 * l21,
            r20 * l02 + r21 * l12 + r22 * l22)
        f = frames[i]
        f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8] = (r00, r01, r02, r10, r11, r12,
                                                                r20, r21, r22)
        f[9], f[10], f[11] = px, py, pz
    pos[0] = px + r00 * tip[0] + r01 * tip[1] + r02 * tip[2]
    pos[1] = py + r10 * tip[0] + r11 * tip[1] + r12 * tip[2]
    pos[2] = pz + r20 * tip[0] + r21 * tip[1] + r22 * tip[2]
    rot[0, 0], rot[0, 1], rot[0, 2] = r00, r01, r02
    rot[1, 0], rot[1, 1], rot[1, 2] = r10, r11, r12
    rot[2, 0], rot[2, 1], rot[2, 2] = r20, r21, r22
    for i in range(7):  # joint i turns about the z axis of its frame
        f = frames[i]
        zx, zy, zz = f[2], f[5], f[8]
        dx, dy, dz = pos[0] - f[9], pos[1] - f[10], pos[2] - f[11]
        jac[0, i] = zy * dz - zz * dy
        jac[1, i] = zz * dx - zx * dz
        jac[2, i] = zx * dy - zy * dx
        jac[3, i], jac[4, i], jac[5, i] = zx, zy, zz


@njit(cache=True)
def convert_state(raw, consts, buf, pos, rot, jac, frames):
    """libfranka's per-tick numbers (``raw``) → the RobotState buffer ``buf``, Cartesian
    quantities in the workspace frame: p_ws = Rᵀ(p − o), R_ws = Rᵀ R_tip, J_ws = Rᵀ J (both
    halves), tip velocity J_ws q̇; the mass matrix from column-major to row-major."""
    n = N_JOINTS
    tip_kinematics(raw[RAW_Q:RAW_Q + n], consts[K_TIP:K_TIP + 3], pos, rot, jac, frames)
    wr = consts[K_ROT:K_ROT + 9].reshape(3, 3)
    o = consts[K_ORIGIN:K_ORIGIN + 3]
    for i in range(n):
        buf[_S_Q + i] = raw[RAW_Q + i]
        buf[_S_DQ + i] = raw[RAW_DQ + i]
        buf[_S_TAU + i] = raw[RAW_TAU + i]
        buf[_S_COR + i] = raw[RAW_COR + i]
        buf[_S_GRAV + i] = raw[RAW_GRAV + i]
        for j in range(n):
            buf[_S_MASS + n * i + j] = raw[RAW_MASS + n * j + i]
    for a in range(3):
        acc = 0.0
        for b in range(3):
            acc += wr[b, a] * (pos[b] - o[b])
        buf[_S_POS + a] = acc
        for c in range(3):
            acc = 0.0
            for b in range(3):
                acc += wr[b, a] * rot[b, c]
            buf[_S_ROT + 3 * a + c] = acc
    for i in range(n):
        for a in range(3):
            lin = 0.0
            ang = 0.0
            for b in range(3):
                lin += wr[b, a] * jac[b, i]
                ang += wr[b, a] * jac[3 + b, i]
            buf[_S_JAC + n * a + i] = lin
            buf[_S_JAC + n * (3 + a) + i] = ang
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += buf[_S_JAC + n * r + i] * raw[RAW_DQ + i]
        buf[_S_VEL + r] = acc
    buf[_S_EL] = raw[RAW_ELAPSED]


# ----------------------------------------------------------------------------- positioning
@dataclass(frozen=True)
class JointMove:
    """A rest-to-rest joint-space move: q(t) = q0 + (q1 − q0) s(t/T), s the minimum-jerk
    profile 10u³ − 15u⁴ + 6u⁵ (zero velocity and acceleration at both ends)."""

    q0: np.ndarray
    q1: np.ndarray
    duration_s: float

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(q, q̇) at time ``t`` (clamped to the move)."""
        T = self.duration_s
        u = min(max(t / T, 0.0), 1.0) if T > 0 else 1.0
        s = u ** 3 * (10 - 15 * u + 6 * u * u)
        ds = 30 * u * u * (1 - u) ** 2 / T if T > 0 else 0.0
        d = self.q1 - self.q0
        return self.q0 + d * s, d * ds


def plan_move(q0, q1, limits, speed_fraction: float, accel_fraction: float,
              jerk_fraction: float, margin_rad: float) -> JointMove:
    """The shortest minimum-jerk move from ``q0`` to ``q1`` whose peak velocity (1.875 D/T),
    acceleration (5.77 D/T²) and jerk (60 D/T³, also its first step) stay within the given
    fractions of the FR3's limits on every joint, and whose velocity stays within the fraction
    of the position-based envelope all along. Raises ValueError if ``q1`` is not inside the
    joint limits by ``margin_rad``."""

    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    lo, hi = limits.q_min + margin_rad, limits.q_max - margin_rad
    bad = np.flatnonzero((q1 < lo) | (q1 > hi))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"joint {i + 1} target {q1[i]:.3f} rad is outside "
                         f"[{lo[i]:.3f}, {hi[i]:.3f}] (the FR3's limits less {margin_rad} rad)")
    d = np.abs(q1 - q0)
    if not np.any(d > 1e-6):
        return JointMove(q0, q1, 0.0)
    v = speed_fraction * limits.dq_max
    a = accel_fraction * DDQ_MAX
    j = jerk_fraction * DDDQ_MAX
    T = float(np.max(np.maximum.reduce([1.875 * d / v, np.sqrt(5.7735 * d / a),
                                        np.cbrt(60.0 * d / j)])))
    move = JointMove(q0, q1, T)
    u = np.linspace(0.0, 1.0, 400)[:, None]
    path = q0 + (q1 - q0) * (u ** 3 * (10 - 15 * u + 6 * u * u))
    shape = 30 * u * u * (1 - u) ** 2 * (q1 - q0)  # q̇ · T along the path
    dist = np.where(shape > 0, limits.q_max - path, path - limits.q_min)
    env = speed_fraction * np.minimum(limits.dq_max, np.maximum(
        0.0, -limits.dq_offset + np.sqrt(2.0 * limits.dq_decel * np.maximum(dist, 0.0))))
    moving = np.abs(shape) > 0
    if np.any(moving & (env <= 0.0)):
        raise ValueError("the move passes a joint limit")
    # the velocity scales with 1/T: the shortest T that keeps |q̇| within the envelope
    need = float(np.max(np.where(moving, np.abs(shape) / np.where(env > 0, env, 1.0), 0.0)))
    return JointMove(q0, q1, max(move.duration_s, need))
