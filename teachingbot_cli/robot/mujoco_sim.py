"""The MuJoCo backend of :class:`~teachingbot_cli.robot.interface.Robot`: the FR3 writing scene.

One tick = ``read()`` (the state prepared at the end of the previous tick) then ``write(tau)``:
the torque goes to the joint motors, the hand force and the paper's tangential drag go to the
pen body (``xfrc_applied``), MuJoCo steps (``mj_step2`` then ``mj_step1``, so that the next
state's kinematics and bias forces are ready), and the new state is converted into the
workspace-frame :class:`RobotState`. All of that is one compiled call (``_physics_step``): it
calls MuJoCo's C functions directly (``mj_step2``, ``mj_step1``, ``mj_fullM`` from
``libmujoco``) and reaches MjData through the addresses of its arrays, which never move.
Nothing is allocated per tick.

:meth:`MujocoRobot.fused_stepper` goes one step further for the controller: the controller's
compiled tick and this physics step in one native call, so that a tick costs one crossing from
Python instead of several. It computes exactly what ``read``/``write`` compute (a test compares
the logs bit for bit); a real robot has no such path and needs none (its loop is paced by the
robot, not by the CPU). Its parts are compiled into it (numba ``inline="always"``: the tick
through ``control.controller.tick_table``, the physics step, its state kernels), so that a tick
makes no calls between compiled functions but MuJoCo's and the hand's.

The simulated robot behaves like the FR3 seen through libfranka:

- gravity is compensated by the robot (MuJoCo ``gravcomp``) when ``gravity_compensated``;
- ``tau_J`` is a link-side joint-torque sensor: τ_J = τ_cmd + g(q) (if compensated) − friction
  − damping, i.e. everything the joint transmits except the external forces and the inertia;
  so τ_model − τ_J = Jᵀ(F_hand, F_paper) exactly, as on the real arm;
- the model quantities (J, c, g, M) come from MuJoCo's own computations (the tests prove they
  agree with Pinocchio to 1e-9), or from Pinocchio when ``model_quantities = "pinocchio"``.

Pen–paper contact (``docs/robot.md``): ``frictionless_drag`` is a frictionless MuJoCo contact
(condim 1) plus a tangential drag F_t = −μ f_n v_t / √(|v_t|² + v_ε²) applied at the tip from the
previous tick's normal force; ``coulomb`` is MuJoCo's friction cone (kept for comparison).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

from teachingbot_cli.control.config import RobotConfig, SceneConfig
from teachingbot_cli.control.controller import (
    DONE,
    M_R,
    P_DT,
    RUNNING,
    T_EVENTS,
    T_LOGS,
    T_MEM,
    T_P,
    T_REF,
    T_SIZE,
    T_STATE,
    T_TAU,
    T_W,
    f64_at,
    mat_view,
    table_mat,
    table_vec,
    tick_table,
)
from teachingbot_cli.errors import RobotFault
from teachingbot_cli.robot.interface import HAND_FAILED, N_JOINTS, STATE_LAYOUT, RobotState
from teachingbot_cli.robot.model import HANDLE_SITE, JOINT_NAMES, TIP_SITE, PinocchioArm, fr3_limits
from teachingbot_cli.robot.scene import ARM_BODIES, WorkspaceFrame, build_scene

PEN_DOWN_ROT = np.diag([1.0, -1.0, -1.0])
"""Tip orientation in the workspace frame with the pen pointing straight down."""

TRUTH_SIZE = 7
"""``truth`` = [f_hand x, y, z, f_paper x, y, z, in_contact]."""
S_Q, S_DQ, S_TAU = (STATE_LAYOUT[k][0] for k in ("q", "dq", "tau_J"))
S_POS, S_ROT, S_VEL = (STATE_LAYOUT[k][0] for k in ("tip_pos", "tip_rot", "tip_vel"))
S_JAC, S_COR, S_GRAV, S_MASS = (STATE_LAYOUT[k][0] for k in ("jacobian", "coriolis", "gravity",
                                                              "mass"))


# constants of the scene packed for the kernels (one argument instead of many)
C_ROT, C_ORIGIN, C_GRAVITY, C_MU, C_VEPS, C_DRAG, C_MASS = 0, 9, 12, 15, 16, 17, 18

# the robot's own per-tick buffers, one float64 array: passive joint torque, mass matrix, and
# the count of MuJoCo's divergence warnings seen so far
B_PASSIVE = 0
B_MASS = B_PASSIVE + N_JOINTS
B_WARNINGS = B_MASS + N_JOINTS * N_JOINTS
B_SIZE = B_WARNINGS + 1

# addresses (int64) of the C structs and of the MjData arrays the step reads and writes
(A_MODEL, A_DATA, A_QPOS, A_QVEL, A_CTRL, A_XFRC, A_TIP, A_TIP_XMAT, A_HANDLE, A_COM, A_ANCHOR,
 A_AXIS, A_BODY_COM, A_GRAVCOMP, A_DAMPER, A_BIAS, A_ACT, A_CON, A_TOUCH, A_WARN, A_SIZE) = range(21)
DIVERGENCE_WARNINGS = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")
"""MuJoCo warnings after which it has reset the state: the simulation diverged."""

OK, DIVERGED = 0, -1
"""Results of a physics step (a fused step returns the controller's code, DIVERGED or
``robot.interface.HAND_FAILED``)."""


# ----------------------------------------------------------------------------- MuJoCo's C API
# Pointers travel as integers (x86-64 and arm64 pass both in the same registers); the symbols
# are resolved when a kernel is linked, after ``_load_libmujoco`` made them visible.
_mj_step1 = types.ExternalFunction("mj_step1", types.void(types.intp, types.intp))
_mj_step2 = types.ExternalFunction("mj_step2", types.void(types.intp, types.intp))
# MuJoCo 4: mj_fullM(const mjModel*, const mjData*, mjtNum* dst) — 3.x took (m, dst, qM)
_mj_fullM = types.ExternalFunction("mj_fullM", types.void(types.intp, types.intp, types.intp))
_libmujoco_loaded = False


def _load_libmujoco() -> None:
    """Make MuJoCo's C symbols visible to compiled code: the very library the bindings use; and
    turn MuJoCo's built-in profiler off (``_profiler_off``)."""
    global _libmujoco_loaded
    if _libmujoco_loaded:
        return
    import llvmlite.binding
    import mujoco

    if int(mujoco.__version__.split(".")[0]) != 4:
        raise RobotFault(f"MuJoCo {mujoco.__version__} is installed; the simulation calls the "
                         "C API of MuJoCo 4 (pip install 'mujoco>=4,<5')")
    folder = Path(mujoco.__file__).parent
    libs = sorted(folder.glob("libmujoco.so*")) + sorted(folder.glob("libmujoco*.dylib")) \
        + sorted(folder.glob("mujoco.dll"))
    if not libs:
        raise RobotFault(f"no MuJoCo library beside the mujoco package in {folder}")
    llvmlite.binding.load_library_permanently(str(libs[0]))
    _profiler_off(str(libs[0]))
    _libmujoco_loaded = True


def _profiler_off(library: str) -> None:
    """Clear ``mjcb_time``: MuJoCo profiles each step (``MjData.timer``) when that callback is
    set, and the Python bindings set it when they are imported. The profiler reads the clock
    about thirty times a step, ~1.3 µs of this scene's ~6 µs; nothing reads its statistics
    here. Only the timing statistics change, never the physics."""
    import ctypes

    try:
        ctypes.c_void_p.in_dll(ctypes.CDLL(library), "mjcb_time").value = None
    except ValueError:  # a MuJoCo without the callback: nothing to turn off
        pass


@intrinsic
def _i32_at(typingctx, address):
    """The address (int) as an int32 pointer, for ``carray``."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return types.CPointer(types.int32)(types.intp), codegen


@intrinsic
def _call_hand(typingctx, fn, t, x, v, data, n, out):
    """Call ``int64 fn(double t, double *x, double *v, double *data, int64 n, double *out)`` at
    the address ``fn`` (``robot.interface.CompiledHand``); pointers as integers."""
    sig = types.int64(types.intp, types.float64, types.intp, types.intp, types.intp, types.int64,
                      types.intp)

    def codegen(context, builder, signature, args):
        from llvmlite import ir

        f64p = ir.DoubleType().as_pointer()
        i64 = ir.IntType(64)
        fnty = ir.FunctionType(i64, [ir.DoubleType(), f64p, f64p, f64p, i64, f64p])
        ptr = builder.inttoptr(args[0], fnty.as_pointer())
        x_, v_, d_, o_ = (builder.inttoptr(a, f64p) for a in (args[2], args[3], args[4], args[6]))
        return builder.call(ptr, [args[1], x_, v_, d_, args[5], o_])
    return sig, codegen


@njit(cache=True, inline="always")
def _pre_step(tau, hand_ws, buf, tip_w, handle_w, com_w, passive_g, passive_d, consts,
              ctrl, xfrc, tau_passive, truth):
    """ctrl ← τ; pen body wrench ← hand at the handle + drag at the tip; passive part of τ_J."""
    n = ctrl.shape[0]
    for i in range(n):
        ctrl[i] = tau[i]
        tau_passive[i] = passive_g[i] + passive_d[i]
    rot = mat_view(consts, C_ROT, 3, 3)
    f_n = truth[5]
    fx = 0.0
    fy = 0.0
    if consts[C_DRAG] > 0.0 and f_n > 0.0:
        vx = buf[S_VEL]
        vy = buf[S_VEL + 1]
        v_eps = consts[C_VEPS]
        scale = -consts[C_MU] * f_n / np.sqrt(vx * vx + vy * vy + v_eps * v_eps)
        fx = scale * vx
        fy = scale * vy
    for a in range(3):
        truth[a] = hand_ws[a]
    truth[3] = fx
    truth[4] = fy
    for r in range(6):
        xfrc[r] = 0.0
    # hand (at the handle) and drag (at the tip), workspace → world, as force + torque at the COM
    for which in range(2):
        if which == 0:
            f0, f1, f2 = hand_ws[0], hand_ws[1], hand_ws[2]
            p = handle_w
        else:
            f0, f1, f2 = fx, fy, 0.0
            p = tip_w
        g0 = rot[0, 0] * f0 + rot[0, 1] * f1 + rot[0, 2] * f2
        g1 = rot[1, 0] * f0 + rot[1, 1] * f1 + rot[1, 2] * f2
        g2 = rot[2, 0] * f0 + rot[2, 1] * f1 + rot[2, 2] * f2
        r0, r1, r2 = p[0] - com_w[0], p[1] - com_w[1], p[2] - com_w[2]
        xfrc[0] += g0
        xfrc[1] += g1
        xfrc[2] += g2
        xfrc[3] += r1 * g2 - r2 * g1
        xfrc[4] += r2 * g0 - r0 * g2
        xfrc[5] += r0 * g1 - r1 * g0


@njit(cache=True, inline="always")
def _post_step(qpos, qvel, qfrc_act, qfrc_con, qfrc_bias, touch, tau_passive, tip_w, tip_xmat,
               anchors, axes, body_com, mass_full, contact_known, consts, buf, truth):
    """τ_J of the finished step, then the new state (into the RobotState buffer ``buf``)."""
    n = N_JOINTS
    rot = mat_view(consts, C_ROT, 3, 3)
    origin = consts[C_ORIGIN:C_ORIGIN + 3]
    grav_w = consts[C_GRAVITY:C_GRAVITY + 3]
    s_jac = mat_view(buf, S_JAC, 6, n)
    f_n = touch if touch > 0.0 else 0.0
    # tau_J = actuator + passive (gravcomp, damping) + joint friction; the constraint force minus
    # the contact's share J_zᵀ f_n is the friction (with the previous state's Jacobian)
    for i in range(n):
        fric = qfrc_con[i] - (s_jac[2, i] * f_n if contact_known else 0.0)
        buf[S_TAU + i] = qfrc_act[i] + tau_passive[i] + fric
    truth[5] = f_n
    truth[6] = 1.0 if f_n > 0.0 else 0.0
    for i in range(n):
        buf[S_Q + i] = qpos[i]
        buf[S_DQ + i] = qvel[i]
    # tip pose: p_ws = R_bwᵀ (p − o), R_ws = R_bwᵀ R
    for a in range(3):
        acc = 0.0
        for b in range(3):
            acc += rot[b, a] * (tip_w[b] - origin[b])
        buf[S_POS + a] = acc
        for c in range(3):
            acc = 0.0
            for b in range(3):
                acc += rot[b, a] * tip_xmat[3 * b + c]
            buf[S_ROT + 3 * a + c] = acc
    # Jacobian of revolute joints: linear axis_i × (p − anchor_i), angular axis_i (world), → ws
    for i in range(n):
        d0 = tip_w[0] - anchors[i, 0]
        d1 = tip_w[1] - anchors[i, 1]
        d2 = tip_w[2] - anchors[i, 2]
        l0 = axes[i, 1] * d2 - axes[i, 2] * d1
        l1 = axes[i, 2] * d0 - axes[i, 0] * d2
        l2 = axes[i, 0] * d1 - axes[i, 1] * d0
        for a in range(3):
            s_jac[a, i] = rot[0, a] * l0 + rot[1, a] * l1 + rot[2, a] * l2
            s_jac[3 + a, i] = rot[0, a] * axes[i, 0] + rot[1, a] * axes[i, 1] + rot[2, a] * axes[i, 2]
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += s_jac[r, i] * qvel[i]
        buf[S_VEL + r] = acc
    # g(q) = −Σ_b axis_i · ((com_b − anchor_i) × m_b g), bodies b at or after joint i
    n_bodies = body_com.shape[0]
    for i in range(n):
        acc = 0.0
        for b in range(i, n_bodies):
            m = consts[C_MASS + b]
            d0 = body_com[b, 0] - anchors[i, 0]
            d1 = body_com[b, 1] - anchors[i, 1]
            d2 = body_com[b, 2] - anchors[i, 2]
            f0, f1, f2 = m * grav_w[0], m * grav_w[1], m * grav_w[2]
            acc -= (axes[i, 0] * (d1 * f2 - d2 * f1) + axes[i, 1] * (d2 * f0 - d0 * f2)
                    + axes[i, 2] * (d0 * f1 - d1 * f0))
        buf[S_GRAV + i] = acc
        buf[S_COR + i] = qfrc_bias[i] - acc
        for j in range(n):
            buf[S_MASS + n * i + j] = mass_full[i, j]


@njit(cache=True, inline="always")
def _physics_step(tau, hand_ws, buf, truth, consts, own, addr, observe):
    """One tick of the scene: τ and forces in, ``mj_step2`` + ``mj_step1``, the new state out
    (``observe``; otherwise the caller observes). Returns OK or DIVERGED (MuJoCo warned and
    reset its state)."""
    n = N_JOINTS
    n_bodies = consts.shape[0] - C_MASS
    tau_passive = own[B_PASSIVE:B_PASSIVE + n]
    tip_w = carray(f64_at(addr[A_TIP]), 3)
    handle_w = carray(f64_at(addr[A_HANDLE]), 3)
    com_w = carray(f64_at(addr[A_COM]), 3)
    _pre_step(tau, hand_ws, buf, tip_w, handle_w, com_w, carray(f64_at(addr[A_GRAVCOMP]), n),
              carray(f64_at(addr[A_DAMPER]), n), consts, carray(f64_at(addr[A_CTRL]), n),
              carray(f64_at(addr[A_XFRC]), 6), tau_passive, truth)
    _mj_step2(addr[A_MODEL], addr[A_DATA])
    _mj_step1(addr[A_MODEL], addr[A_DATA])
    seen = 0.0
    for i in range(A_SIZE, addr.shape[0]):
        seen += carray(_i32_at(addr[A_WARN] + 4 * addr[i]), 1)[0]
    if seen != own[B_WARNINGS]:
        own[B_WARNINGS] = seen
        return DIVERGED
    if observe:
        mass = mat_view(own, B_MASS, n, n)
        _mj_fullM(addr[A_MODEL], addr[A_DATA], mass.ctypes.data)
        _post_step(carray(f64_at(addr[A_QPOS]), n), carray(f64_at(addr[A_QVEL]), n),
                   carray(f64_at(addr[A_ACT]), n), carray(f64_at(addr[A_CON]), n),
                   carray(f64_at(addr[A_BIAS]), n), carray(f64_at(addr[A_TOUCH]), 1)[0],
                   tau_passive, tip_w, carray(f64_at(addr[A_TIP_XMAT]), 9),
                   carray(f64_at(addr[A_ANCHOR]), (n, 3)), carray(f64_at(addr[A_AXIS]), (n, 3)),
                   carray(f64_at(addr[A_BODY_COM]), (n_bodies, 3)), mass,
                   consts[C_DRAG] > 0.0, consts, buf, truth)
    return OK


# the arrays of a fused step, passed as one table of (address, rows, columns) rows: a call from
# Python costs ~75 ns per array argument, which at 13 arrays was a tenth of the whole tick; the
# tick's own arrays first, in the rows of ``control.controller.tick_table``
V_BUF, V_REF, V_P, V_MEM, V_EVENTS, V_LOGS, V_TAU, V_W = (T_STATE, T_REF, T_P, T_MEM, T_EVENTS,
                                                          T_LOGS, T_TAU, T_W)
V_TRUTH_LOG, V_TRUTH, V_CONSTS, V_OWN, V_SIZE = range(T_SIZE, T_SIZE + 5)


def _view_table(arrays: list[np.ndarray]) -> np.ndarray:
    """(address, rows, columns) of each C-contiguous float64 array; columns 0 for vectors."""
    table = np.zeros((len(arrays), 3), dtype=np.int64)
    for i, a in enumerate(arrays):
        if a.dtype != np.float64 or not a.flags.c_contiguous or a.ndim not in (1, 2):
            raise TypeError(f"fused step array {i}: need a C-contiguous float64 vector or matrix")
        table[i] = a.ctypes.data, a.shape[0], a.shape[1] if a.ndim == 2 else 0
    return table


@njit(cache=True, inline="always")
def _controlled_step(k, hand_ws, views, addr, hand):
    """The compiled hand's force (if ``hand[0]``, its function's address), the controller's
    tick on the current state, then the physics step: one native call. Returns the tick's
    code, DIVERGED (the truth row of that tick is then not written) or HAND_FAILED (nothing
    was done)."""
    buf, tau, truth = table_vec(views, V_BUF), table_vec(views, V_TAU), table_vec(views, V_TRUTH)
    p = table_vec(views, V_P)
    if hand[0] != 0:
        b = views[V_BUF, 0]
        if _call_hand(hand[0], k * p[P_DT], b + 8 * S_POS, b + 8 * S_VEL, hand[1], hand[2],
                      hand_ws.ctypes.data) != 0:
            return HAND_FAILED
    code = tick_table(k, views)
    if _physics_step(tau, hand_ws, buf, truth, table_vec(views, V_CONSTS),
                     table_vec(views, V_OWN), addr, True) != OK:
        return DIVERGED
    truth_log = table_mat(views, V_TRUTH_LOG)
    for a in range(truth.shape[0]):
        truth_log[k, a] = truth[a]
    return code


@njit(cache=True)
def _controlled_run(k, k_end, r_last, hand_ws, views, addr, hand):
    """``_controlled_step`` for ticks k, k+1, … in one native call, until a tick ends the
    writing (DONE, or RUNNING with the reference index at ``r_last``), fails (DIVERGED,
    HAND_FAILED: that tick was not made) or tick ``k_end - 1`` is made. Returns the last
    tick's index and code."""
    mem = table_vec(views, V_MEM)
    while True:
        code = _controlled_step(k, hand_ws, views, addr, hand)
        if code == DIVERGED or code == HAND_FAILED or code == DONE:
            return k, code
        if (code == RUNNING and mem[M_R] >= r_last) or k + 1 >= k_end:
            return k, code
        k += 1


class MujocoRobot:
    """The simulated FR3 with pen in the writing scene (implements ``SimulatedRobot``)."""

    def __init__(self, scene: SceneConfig, robot: RobotConfig):
        import mujoco

        self._mj = mujoco
        self.scene_config = scene
        self.robot_config = robot
        self.model = build_scene(scene, robot)
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self.limits = fr3_limits()
        self.gravity_compensated = robot.gravity_compensated
        self.frame = WorkspaceFrame.from_config(scene)
        self.state = RobotState()
        self.state.elapsed[0] = self.dt  # a simulated tick is exactly one period
        self.truth = np.zeros(TRUTH_SIZE)
        self._hand = np.zeros(3)
        self._own = np.zeros(B_SIZE)
        self._tau_passive = self._own[B_PASSIVE:B_PASSIVE + N_JOINTS]
        self._mass = self._own[B_MASS:B_MASS + N_JOINTS * N_JOINTS].reshape(N_JOINTS, N_JOINTS)
        self._drag = scene.contact == "frictionless_drag"
        self._mu = float(scene.paper_friction)
        self._v_eps = float(scene.drag_speed_m_s)
        self._pin = (PinocchioArm(np.asarray(robot.joint_armature_kgm2))
                     if robot.model_quantities == "pinocchio" else None)
        self._ik_arm: PinocchioArm | None = None
        # Coulomb contact and Pinocchio's model quantities are observed in Python after a step
        self._observes_in_kernel = self._drag and self._pin is None

        m, d = self.model, self.data
        self._joint_ids = [m.joint(n).id for n in JOINT_NAMES]
        if self._joint_ids != list(range(N_JOINTS)) or (m.nq, m.nv, m.nu) != (N_JOINTS,) * 3:
            raise RobotFault("the writing scene must hold exactly the 7 FR3 joints, in order, "
                             "one motor each")
        self._tip = m.site(TIP_SITE).id
        self._handle = m.site(HANDLE_SITE).id
        self._pen = m.body("pen").id
        bodies = [m.body(n).id for n in ARM_BODIES]
        self._bodies = bodies
        self._consts = np.zeros(C_MASS + len(bodies))
        self._consts[C_ROT:C_ROT + 9] = self.frame.rot.ravel()
        self._consts[C_ORIGIN:C_ORIGIN + 3] = self.frame.origin
        self._consts[C_GRAVITY:C_GRAVITY + 3] = m.opt.gravity
        self._consts[C_MU], self._consts[C_VEPS] = self._mu, self._v_eps
        self._consts[C_DRAG] = float(self._drag)
        self._consts[C_MASS:] = m.body_mass[bodies]
        self._touch = m.sensor("pen_touch").adr[0]
        # views into MjData: their buffers never move, so they are taken once
        self._qpos, self._qvel = d.qpos[:N_JOINTS], d.qvel[:N_JOINTS]
        self._ctrl = d.ctrl
        self._xfrc = d.xfrc_applied[self._pen]
        self._tip_w, self._tip_xmat = d.site_xpos[self._tip], d.site_xmat[self._tip]
        self._handle_w, self._com_w = d.site_xpos[self._handle], d.xipos[self._pen]
        self._anchors, self._axes = d.xanchor[:N_JOINTS], d.xaxis[:N_JOINTS]
        self._body_com = d.xipos[bodies[0]:bodies[-1] + 1]
        self._gravcomp, self._damper, self._bias = d.qfrc_gravcomp, d.qfrc_damper, d.qfrc_bias
        self._qfrc_act, self._qfrc_con = d.qfrc_actuator, d.qfrc_constraint
        self._sensordata, self._zeros = d.sensordata, np.zeros(N_JOINTS)
        if bodies != list(range(bodies[0], bodies[0] + len(bodies))):
            raise RobotFault("the arm's bodies must be consecutive in the scene")
        self._warning_numbers = d.warning.number  # a view of MjData's int32 counters
        self._warning_ids = [int(getattr(mujoco.mjtWarning, w)) for w in DIVERGENCE_WARNINGS]
        self._addr = self._addresses()
        _load_libmujoco()
        self.reset(np.asarray(robot.posture_rad, dtype=float))

    def _addresses(self) -> np.ndarray:
        """The ``addr`` table of the compiled step: C structs, MjData arrays, warning ids."""
        arrays = {A_QPOS: self._qpos, A_QVEL: self._qvel, A_CTRL: self._ctrl, A_XFRC: self._xfrc,
                  A_TIP: self._tip_w, A_TIP_XMAT: self._tip_xmat, A_HANDLE: self._handle_w,
                  A_COM: self._com_w, A_ANCHOR: self._anchors, A_AXIS: self._axes,
                  A_BODY_COM: self._body_com, A_GRAVCOMP: self._gravcomp, A_DAMPER: self._damper,
                  A_BIAS: self._bias, A_ACT: self._qfrc_act, A_CON: self._qfrc_con,
                  A_TOUCH: self._sensordata[self._touch:self._touch + 1],
                  A_WARN: self._warning_numbers}
        addr = np.zeros(A_SIZE + len(self._warning_ids), dtype=np.int64)
        addr[A_MODEL], addr[A_DATA] = self.model._address, self.data._address
        for slot, a in arrays.items():
            ok = (a.dtype == np.int32 and a.strides[0] % 4 == 0 if slot == A_WARN
                  else a.dtype == np.float64 and a.flags.c_contiguous)
            if not ok:
                raise RobotFault(f"MjData array for slot {slot} has an unexpected memory layout")
            addr[slot] = a.ctypes.data
        # the counters are a strided view (one field of a struct array): index in int32 steps
        addr[A_SIZE:] = np.asarray(self._warning_ids) * (self._warning_numbers.strides[0] // 4)
        return addr

    # --------------------------------------------------------------- simulation-only controls
    def reset(self, q: np.ndarray, dq: np.ndarray | None = None) -> None:
        """Place the arm at ``q`` (at rest unless ``dq``), clear forces, recompute the state."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        d.qpos[:N_JOINTS] = q
        d.qvel[:N_JOINTS] = 0.0 if dq is None else dq
        mj.mj_forward(m, d)
        self.truth[:] = 0.0
        self._hand[:] = 0.0
        self._own[B_WARNINGS] = self._warning_count()
        self._observe(first=True)

    def reset_to_tip(self, p_ws: np.ndarray, rot_ws: np.ndarray | None = None) -> np.ndarray:
        """Place the arm at rest with the tip at ``p_ws`` (workspace frame), pen pointing down
        unless ``rot_ws`` says otherwise; inverse kinematics by Pinocchio from the posture."""
        if self._ik_arm is None:
            self._ik_arm = self._pin or PinocchioArm(
                np.asarray(self.robot_config.joint_armature_kgm2))
        arm = self._ik_arm
        rot = PEN_DOWN_ROT if rot_ws is None else np.asarray(rot_ws, dtype=float)
        q = arm.inverse_kinematics(self.frame.to_base(p_ws), self.frame.rot @ rot,
                                   np.asarray(self.robot_config.posture_rad), self.limits)
        self.reset(q)
        return q

    def set_handle_force(self, f: np.ndarray) -> None:
        self._hand[:] = f

    def tip_in_base(self, p_ws: np.ndarray) -> np.ndarray:
        return self.frame.to_base(p_ws)

    # --------------------------------------------------------------- Robot protocol
    def begin(self) -> RobotState:
        return self.read()

    def read(self) -> RobotState:
        self.state.t = self.data.time
        return self.state

    def write(self, tau: np.ndarray) -> None:
        in_kernel = self._observes_in_kernel
        if _physics_step(tau, self._hand, self.state.buf, self.truth, self._consts, self._own,
                         self._addr, in_kernel) != OK:
            raise self._divergence()
        if not in_kernel:
            self._observe(first=False)

    def fused_stepper(self, ref, p, mem, events, logs, tau, w, truth_log, hand=None):
        """``step(k, hand_force) -> code``: the controller's compiled tick (arguments as for
        ``control.controller.tick``) and this robot's step in one native call, with the truth
        row k written to ``truth_log``; raises RobotFault if the simulation diverged. With
        ``hand`` (``CompiledHand.compiled_force()``: address, data) the hand's function runs
        first and writes ``hand_force``. ``step.run(k, k_end, r_last, hand_force) -> (k, code)``
        makes ticks k, k+1, … in one call (``_controlled_run``), for a loop with nothing to do in
        Python per tick; its RobotFault names the tick that diverged (``tick``). ``None`` when
        this configuration observes its state in Python (Coulomb contact, Pinocchio's model
        quantities)."""
        if not self._observes_in_kernel:
            return None
        table = np.zeros(3, dtype=np.int64)
        if hand is not None:
            fn, data = hand
            if data.dtype != np.float64 or not data.flags.c_contiguous or data.ndim != 1:
                raise TypeError("compiled hand data: need a C-contiguous float64 vector")
            table[:] = int(fn), data.ctypes.data, data.shape[0]
        arrays = [None] * V_SIZE
        arrays[V_REF], arrays[V_P], arrays[V_MEM], arrays[V_EVENTS] = ref, p, mem, events
        arrays[V_LOGS], arrays[V_TAU], arrays[V_W], arrays[V_TRUTH_LOG] = logs, tau, w, truth_log
        arrays[V_BUF], arrays[V_TRUTH] = self.state.buf, self.truth
        arrays[V_CONSTS], arrays[V_OWN] = self._consts, self._own
        views, addr = _view_table(arrays), self._addr

        def step(k: int, hand_ws: np.ndarray) -> int:
            code = _controlled_step(k, hand_ws, views, addr, table)
            if code == DIVERGED:
                raise self._divergence()
            return code

        def run(k: int, k_end: int, r_last: int, hand_ws: np.ndarray) -> tuple[int, int]:
            k, code = _controlled_run(k, k_end, r_last, hand_ws, views, addr, table)
            if code == DIVERGED:
                fault = self._divergence()
                fault.tick = k  # the tick that diverged
                raise fault
            return k, code

        def hand_off() -> None:
            table[0] = 0
        step.hand_off, step.run = hand_off, run
        # the tables hold raw addresses: the arrays must outlive them
        step.keep_alive = (arrays, hand)
        return step

    def _divergence(self) -> RobotFault:
        return RobotFault(f"simulation diverged at t = {self.data.time:.3f} s (MuJoCo found a "
                          "bad position, velocity, acceleration or control and reset the state)")

    def _warning_count(self) -> int:
        return int(sum(self._warning_numbers[i] for i in self._warning_ids))

    def stop(self) -> None:
        self._ctrl[:] = 0.0
        self._hand[:] = 0.0

    # --------------------------------------------------------------- internals
    def _observe(self, first: bool) -> None:
        """Fill the state from MuJoCo's data (after ``reset`` or after a step)."""
        mj, m, d, s = self._mj, self.model, self.data, self.state
        contact_known = self._drag
        if first:
            touch, qfrc_act, qfrc_con = 0.0, self._zeros, self._zeros
        else:
            touch, qfrc_act, qfrc_con = self._sensordata[self._touch], self._qfrc_act, self._qfrc_con
            if not self._drag:
                qfrc_con = self._coulomb_truth(qfrc_con)
                contact_known = False
        mj.mj_fullM(m, d, self._mass)
        _post_step(self._qpos, self._qvel, qfrc_act, qfrc_con, self._bias, touch,
                   self._tau_passive, self._tip_w, self._tip_xmat, self._anchors, self._axes,
                   self._body_com, self._mass, contact_known, self._consts, s.buf, self.truth)
        s.t = d.time
        if first:
            s.tau_J[:] = s.gravity if self.gravity_compensated else 0.0
        if self._pin is not None:
            self._pinocchio_quantities()

    def _coulomb_truth(self, qfrc_con: np.ndarray) -> np.ndarray:
        """Coulomb contact: the full contact force from MuJoCo (slow path, for comparisons)."""
        mj, m, d = self._mj, self.model, self.data
        total = np.zeros(3)
        wrench = np.zeros(6)
        jacp = np.zeros((3, m.nv))
        fric = qfrc_con.copy()
        for i in range(d.ncon):
            c = d.contact[i]
            mj.mj_contactForce(m, d, i, wrench)
            f_world = c.frame.reshape(3, 3).T @ wrench[:3]
            # the force acts on the pen (geom2 is the pen tip when the paper is geom1)
            sign = 1.0 if m.geom_bodyid[c.geom2] == self._pen else -1.0
            mj.mj_jac(m, d, jacp, None, c.pos, self._pen)
            fric -= jacp.T @ (sign * f_world)
            total += sign * f_world
        f_ws = self.frame.rot.T @ total
        self.truth[3:6] = f_ws
        self.truth[6] = 1.0 if d.ncon > 0 else 0.0
        return fric

    def _pinocchio_quantities(self) -> None:
        """Replace J, c, g, M by Pinocchio's (``model_quantities = "pinocchio"``)."""
        s, arm, rot = self.state, self._pin, self.frame.rot
        jac = arm.tip_jacobian(s.q)
        s.jacobian[:3] = rot.T @ jac[:3]
        s.jacobian[3:] = rot.T @ jac[3:]
        s.tip_vel[:] = s.jacobian @ s.dq
        s.gravity[:] = arm.gravity(s.q)
        s.coriolis[:] = arm.bias(s.q, s.dq) - s.gravity
        s.mass[:] = arm.mass(s.q)
