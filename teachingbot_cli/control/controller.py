"""The 1 kHz variable impedance controller of the paper (§III-F, Eq. 2), with its safety layer.

Per tick (T_s = 1 ms), in the workspace frame at the pen tip:

    F   = −K_d (x − x_d) − B_d (ẋ − ẋ_d)                     K_d, B_d diagonal, from the Reference
    m   = K_o e_o − D_o ω,   e_o = ½ Σ_i r_i × r_d,i          pen orientation held at R_d
    u   = ρ(t) [Jᵀ (F; m) + N (k_n (q₀ − q) − d_n q̇)] + τ_ff + c(q, q̇) (+ g(q))
    N   = I − Jᵀ (J Jᵀ)⁻¹ J                                    null space of the 6-D task
    τ_ff = M J⁺ (ẍ_d; 0)                                       optional inertia feed-forward

ρ(t) fades the impedance in over ``start_ramp_s``; g(q) is added only when the robot does not
compensate gravity itself (the FR3 does). The paper's F_fd ("compensates the robot dynamics") is
c(q, q̇) (+ g) (+ τ_ff). The pen axis z is part of the same 3×3 law: the Reference holds
z_d = −contact_depth while the pen is down and K_d,z = k_z, so the commanded normal force on the
paper is k_z · contact_depth (2.4 N for the paper protocol); transfers lift z_d to the pen-up
height.

The interaction force is estimated from joint torques as the FR3 does:
τ̂_ext = M q̈ + c + g − τ_J (q̈ from consecutive q̇), F̂ = force part of (Jᵀ)⁺ τ̂_ext =
(J Jᵀ)⁻¹ J τ̂_ext, then a first-order low-pass (like ``tau_ext_hat_filtered``). It is the force
the hand and the paper apply to the pen (workspace frame).

The tick is one compiled kernel (numba) that also runs the safety layer
(:mod:`teachingbot_cli.control.safety`) and writes the log row; the Python loop around it only
calls the hand, then ticks and writes the torque. A simulated robot that offers
``fused_stepper`` runs the tick and its physics step in one native call instead (the same
numbers, bit for bit), and a hand that offers a compiled force (``CompiledHand``, the simulated
learner's) is called inside that call too; any other robot goes through ``read``/``write``.
Nothing is allocated per tick. The tick's helpers and the safety rules are compiled into it
(numba ``inline="always"``), and the tick into the fused step (:func:`tick_table`): a call
between compiled functions passes each array as its fields and counts its references, which
cost ~8 % of a simulated tick; inlined, the numbers are the same bit for bit (only their
order of operations matters, and that is the source's).

The kernels are compiled once and cached on disk (numba ``cache=True``, ~10 s otherwise), in a
folder named by a digest of their sources (:mod:`teachingbot_cli.jit_cache`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import gc
import time
from collections.abc import Callable
from contextvars import ContextVar
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic, overload

from teachingbot_cli.characters.types import PenPath
from teachingbot_cli.control import safety as sf
from teachingbot_cli.control.config import ControlConfig, ImpedanceConfig, SafetyConfig
from teachingbot_cli.control.reference import Reference
from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.robot.interface import (
    HAND_FAILED,
    N_JOINTS,
    STATE_LAYOUT,
    STATE_SIZE,
    CompiledHand,
    ExternalLoop,
    FusedStepping,
    Hand,
    Robot,
)

# ----------------------------------------------------------------------------- layouts
# state buffer offsets (robot.interface.RobotState)
S_Q = STATE_LAYOUT["q"][0]
S_DQ = STATE_LAYOUT["dq"][0]
S_TAU = STATE_LAYOUT["tau_J"][0]
S_POS = STATE_LAYOUT["tip_pos"][0]
S_ROT = STATE_LAYOUT["tip_rot"][0]
S_VEL = STATE_LAYOUT["tip_vel"][0]
S_JAC = STATE_LAYOUT["jacobian"][0]
S_COR = STATE_LAYOUT["coriolis"][0]
S_GRAV = STATE_LAYOUT["gravity"][0]
S_MASS = STATE_LAYOUT["mass"][0]
S_ELAPSED = STATE_LAYOUT["elapsed"][0]

# reference columns: x_d, ẋ_d, ẍ_d, K_d, B_d (3 each), stroke
R_X, R_V, R_A, R_K, R_B, R_STROKE, R_COLS = 0, 3, 6, 9, 12, 15, 16

# parameter vector
P_DT = 0
P_K_ROT = 1
P_D_ROT = 2
P_K_NULL = 3
P_D_NULL = 4
P_INERTIA_FF = 5
P_FILTER_ALPHA = 6
P_START_TICKS = 7
P_ADD_GRAVITY = 8
P_DTAU_STEP = 9
P_SAT_TICKS = 10
P_E_MAX = 11
P_F_MAX = 12
P_Q_MARGIN = 13
P_RAMP_TICKS = 14
P_HOLD_TICKS = 15
P_B_HOLD = 16
P_TRANSPARENT = 17
P_DTAU_MAX = 18
P_GAP_MAX = 19
P_TAU_MAX = 20
P_Q_MIN = P_TAU_MAX + 7
P_Q_MAX = P_Q_MIN + 7
P_DQ_MAX = P_Q_MAX + 7
P_Q0 = P_DQ_MAX + 7
P_BOX = P_Q0 + 7
P_K_MIN = P_BOX + 6
P_K_MAX = P_K_MIN + 3
P_V_MAX = P_K_MAX + 3  # the arm's own velocity limits and its position-based envelope
P_DQ_OFFSET = P_V_MAX + 7
P_DQ_DECEL = P_DQ_OFFSET + 7
P_SIZE = P_DQ_DECEL + 7

# controller memory (persists across ticks)
M_TAU_PREV = 0
M_DQ_PREV = 7
M_FHAT = 14
M_RD = 17
M_XD_OK = 26
M_VD_OK = 29
M_K_OK = 32
M_B_OK = 35
M_X0 = 38
M_V0 = 41
M_K0 = 44
M_B0 = 47
M_XSTOP = 50
M_TAU_SAFE = 53
M_STOP_RULE = 60
M_STOP_TICK = 61
M_STOP_VALUE = 62
M_STOP_LIMIT = 63
M_SAT_COUNT = 64
M_FADE = 65
M_HAVE_PREV = 66
M_CLOCK = 67  # 1 once tick 0 ran: the robot's clock counts from there
M_R = 68  # robot ticks since tick 0 (the reference index; = k unless the robot skipped ticks)
M_STOP_R = 69  # robot tick of the stop (its ramp and hold run on the robot's clock)
M_SIZE = 70

# log columns
L_T = 0
L_X = 1
L_V = 4
L_XD = 7
L_VD = 10
L_K = 13
L_B = 16
L_F = 19
L_TAU = 22
L_MODE = 29
L_COLS = 30

# scratch: 6×6 Cholesky factor, vectors
W_CHOL = 0
W_VEC6 = 36
W_VEC6B = 42
W_TAU = 48
W_TAU0 = 55
W_E = 62
W_K = 65
W_B = 68
W_XD = 71
W_VD = 74
W_SIZE = 77

RUNNING, STOPPING, DONE = 0, 1, 2
"""Return codes of a tick: normal, in a safe stop, finished (stop ramp and hold done)."""

_ZERO3 = np.zeros(3)
"""Reference velocity, stiffness and damping logged while a stop fades (read-only constant)."""


# ----------------------------------------------------------------------------- compiled parts
def mat_view(a, offset, rows, cols):
    """``a[offset:offset + rows·cols]`` as a ``(rows, cols)`` matrix (a view). Compiled, the
    same view is made without numba's reshape, which calls a C helper each time (~30–50 ns;
    a tick and its physics step made eight): :func:`_mat_view_compiled`."""
    return a[offset:offset + rows * cols].reshape(rows, cols)


@intrinsic
def f64_at(typingctx, address):
    """The address (int) as a float64 pointer, for ``carray``."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
    return types.CPointer(types.float64)(types.intp), codegen


@overload(mat_view)
def _mat_view_compiled(a, offset, rows, cols):
    """:func:`mat_view` in compiled code: the matrix over the vector's own memory."""
    if not (isinstance(a, types.Array) and a.ndim == 1 and a.dtype == types.float64):
        return None

    def impl(a, offset, rows, cols):
        if a.strides[0] != 8 or offset < 0 or offset + rows * cols > a.shape[0]:
            raise ValueError("mat_view: needs a contiguous float64 vector holding the matrix")
        return carray(f64_at(a.ctypes.data + 8 * offset), (rows, cols))
    return impl


@njit(cache=True, inline="always")
def _log_row(log, t, x, vel, xd, vd, kd, bd, fhat, tau, mode):
    """One row of the 1 kHz log, in the L_* column layout (mode 0 law, 1 stopping, 2 fading)."""
    log[L_T] = t
    for a in range(3):
        log[L_X + a] = x[a]
        log[L_V + a] = vel[a]
        log[L_XD + a] = xd[a]
        log[L_VD + a] = vd[a]
        log[L_K + a] = kd[a]
        log[L_B + a] = bd[a]
        log[L_F + a] = fhat[a]
    for i in range(tau.shape[0]):
        log[L_TAU + i] = tau[i]
    log[L_MODE] = mode


@njit(cache=True, inline="always")
def _cholesky6(jac, lam2, L):
    """L Lᵀ = J Jᵀ + λ² I (6×6), L stored row-major in ``L`` (36)."""
    n = jac.shape[1]
    for r in range(6):
        for c in range(r + 1):
            acc = 0.0
            for i in range(n):
                acc += jac[r, i] * jac[c, i]
            if r == c:
                acc += lam2
            for k in range(c):
                acc -= L[6 * r + k] * L[6 * c + k]
            if r == c:
                L[6 * r + r] = np.sqrt(acc) if acc > 0.0 else 1e-12
            else:
                L[6 * r + c] = acc / L[6 * c + c]


@njit(cache=True, inline="always")
def _chol_solve6(L, b):
    """b ← (L Lᵀ)⁻¹ b, in place."""
    for r in range(6):
        acc = b[r]
        for k in range(r):
            acc -= L[6 * r + k] * b[k]
        b[r] = acc / L[6 * r + r]
    for r in range(5, -1, -1):
        acc = b[r]
        for k in range(r + 1, 6):
            acc -= L[6 * k + r] * b[k]
        b[r] = acc / L[6 * r + r]


@njit(cache=True)
def _begin_stop(k, rule, value, limit, x, mem):
    if mem[M_STOP_RULE] >= 0:
        return
    mem[M_STOP_RULE] = rule
    mem[M_STOP_TICK] = k
    mem[M_STOP_R] = mem[M_R]
    mem[M_STOP_VALUE] = value
    mem[M_STOP_LIMIT] = limit
    finite = True
    for a in range(3):
        if not np.isfinite(x[a]):
            finite = False
    for a in range(3):
        mem[M_XSTOP + a] = x[a] if finite else mem[M_XD_OK + a]
        mem[M_X0 + a] = mem[M_XD_OK + a]
        mem[M_V0 + a] = mem[M_VD_OK + a]
        mem[M_K0 + a] = mem[M_K_OK + a]
        mem[M_B0 + a] = mem[M_B_OK + a]


@njit(cache=True, inline="always")
def tick(k, s, ref, p, mem, events, logs, tau, w):
    """One control tick: state buffer ``s`` → torque ``tau``; returns RUNNING/STOPPING/DONE.

    ``ref`` (n × R_COLS) is the reference, ``p`` the parameters, ``mem`` the controller's
    memory, ``events`` the safety event table, ``logs`` the log (row k is written), ``w``
    scratch. ``k`` counts executed ticks; time runs on the robot's clock: the state's
    ``elapsed`` (whole periods) advances the reference, the ramps and the logged time, and
    divides the velocity difference of the acceleration estimate. Tick 0 is the first state
    of the control: its elapsed time is not counted, and the previous command is taken to be
    the torque the robot measures (τ_J, less gravity where the robot adds it itself).
    """
    n = N_JOINTS
    log = logs[k]
    dt = p[P_DT]
    q = s[S_Q:S_Q + n]
    dq = s[S_DQ:S_DQ + n]
    tau_j = s[S_TAU:S_TAU + n]
    x = s[S_POS:S_POS + 3]
    rot = mat_view(s, S_ROT, 3, 3)
    vel = s[S_VEL:S_VEL + 6]
    jac = mat_view(s, S_JAC, 6, n)
    cor = s[S_COR:S_COR + n]
    grav = s[S_GRAV:S_GRAV + n]
    mass = mat_view(s, S_MASS, n, n)
    tau_prev = mem[M_TAU_PREV:M_TAU_PREV + n]
    step = p[P_DTAU_STEP]
    add_g = p[P_ADD_GRAVITY] > 0.0

    # ---- the robot's clock: whole periods since the previous state (none before tick 0)
    elapsed = s[S_ELAPSED]
    if mem[M_CLOCK] == 0.0:
        mem[M_CLOCK] = 1.0
        periods = 0.0
        for i in range(n):  # the first command starts from what the arm applies now
            t_meas = tau_j[i] - (0.0 if add_g else grav[i])
            tau_prev[i] = t_meas if np.isfinite(t_meas) else 0.0
    else:
        periods = np.floor(elapsed / dt + 0.5) if np.isfinite(elapsed) else 1.0
        if periods < 1.0:
            periods = 1.0
    mem[M_R] += periods
    r_k = mem[M_R]
    if np.isnan(mem[M_STOP_R]):  # a stop begun outside the kernel before this tick
        mem[M_STOP_R] = r_k
    el = periods * dt if periods > 0.0 else dt

    # ---- non-finite state: the law cannot be evaluated, fade to the compensation torque
    if mem[M_FADE] == 0.0 and not sf.all_finite(s):
        sf.record(events, sf.NONFINITE_STATE, k, np.nan, np.nan)
        if mem[M_STOP_RULE] < 0:
            _begin_stop(k, sf.NONFINITE_STATE, np.nan, np.nan, x, mem)
        else:  # already stopping: keep the stop's reason, fade from here
            mem[M_STOP_TICK] = k
            mem[M_STOP_R] = r_k
        mem[M_FADE] = 1.0
    stopped = mem[M_STOP_RULE] >= 0
    since = r_k - mem[M_STOP_R]
    if mem[M_FADE] > 0.0:
        for i in range(n):
            tau[i] = mem[M_TAU_SAFE + i]
        sf.rate_limit(tau, tau_prev, step)
        for i in range(n):
            tau_prev[i] = tau[i]
        _log_row(log, r_k * dt, x, vel, mem[M_XSTOP:M_XSTOP + 3], _ZERO3, _ZERO3, _ZERO3,
                 mem[M_FHAT:M_FHAT + 3], tau, 2.0)
        return DONE if since >= p[P_RAMP_TICKS] + p[P_HOLD_TICKS] else STOPPING

    # ---- first tick: hold the pen orientation it starts with; q̇ history for q̈
    if mem[M_HAVE_PREV] == 0.0:
        for a in range(9):
            mem[M_RD + a] = s[S_ROT + a]
        for i in range(n):
            mem[M_DQ_PREV + i] = dq[i]
        mem[M_HAVE_PREV] = 1.0

    # ---- interaction force estimate: F̂ = (J Jᵀ)⁻¹ J (M q̈ + c + g − τ_J), low-passed
    L = w[W_CHOL:W_CHOL + 36]
    _cholesky6(jac, 1e-9, L)
    t0 = w[W_TAU0:W_TAU0 + n]
    for i in range(n):
        acc = cor[i] + grav[i] - tau_j[i]
        for j in range(n):
            acc += mass[i, j] * (dq[j] - mem[M_DQ_PREV + j]) / el
        t0[i] = acc
    b6 = w[W_VEC6:W_VEC6 + 6]
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += jac[r, i] * t0[i]
        b6[r] = acc
    _chol_solve6(L, b6)
    alpha = p[P_FILTER_ALPHA]
    for a in range(3):
        mem[M_FHAT + a] += alpha * (b6[a] - mem[M_FHAT + a])
    for i in range(n):
        mem[M_DQ_PREV + i] = dq[i]
    fhat = mem[M_FHAT:M_FHAT + 3]

    # ---- stop rules (while running)
    if not stopped:
        v = sf.joint_position_violation(q, p[P_Q_MIN:P_Q_MIN + n], p[P_Q_MAX:P_Q_MAX + n],
                                        p[P_Q_MARGIN])
        if v > 0.0:
            _begin_stop(k, sf.JOINT_POSITION, v, 0.0, x, mem)
        r = sf.joint_velocity_envelope_ratio(
            q, dq, p[P_DQ_MAX:P_DQ_MAX + n], p[P_V_MAX:P_V_MAX + n],
            p[P_DQ_OFFSET:P_DQ_OFFSET + n], p[P_DQ_DECEL:P_DQ_DECEL + n],
            p[P_Q_MIN:P_Q_MIN + n], p[P_Q_MAX:P_Q_MAX + n])
        if r > 1.0:
            _begin_stop(k, sf.JOINT_VELOCITY, r, 1.0, x, mem)
        v = sf.box_violation(x, p[P_BOX:P_BOX + 6])
        if v > 0.0:
            _begin_stop(k, sf.WORKSPACE, v, 0.0, x, mem)
        f = np.sqrt(fhat[0] ** 2 + fhat[1] ** 2 + fhat[2] ** 2)
        if f > p[P_F_MAX]:
            _begin_stop(k, sf.FORCE_LIMIT, f, p[P_F_MAX], x, mem)
        if elapsed > p[P_GAP_MAX] and periods > 0.0:
            _begin_stop(k, sf.TICK_GAP, elapsed, p[P_GAP_MAX], x, mem)
        stopped = mem[M_STOP_RULE] >= 0
        since = 0.0

    # ---- this tick's target: the reference, or the safe-stop blend
    kk = min(int(r_k), ref.shape[0] - 1)
    xd = w[W_XD:W_XD + 3]
    vd = w[W_VD:W_VD + 3]
    kd = w[W_K:W_K + 3]
    bd = w[W_B:W_B + 3]
    transparent = p[P_TRANSPARENT] > 0.0
    if not stopped:
        if transparent:
            for a in range(3):
                xd[a] = x[a]
                vd[a] = vel[a]
                kd[a] = 0.0
                bd[a] = 0.0
        else:
            for a in range(3):
                xd[a] = ref[kk, R_X + a]
                vd[a] = ref[kk, R_V + a]
                bd[a] = ref[kk, R_B + a]
            ax = sf.clamp_stiffness(ref[kk, R_K:R_K + 3], p[P_K_MIN:P_K_MIN + 3],
                                    p[P_K_MAX:P_K_MAX + 3], kd)
            if ax >= 0:  # the stiffness asked for, against the bound it was clamped to
                sf.record(events, sf.STIFFNESS_CLAMP, k, ref[kk, R_K + ax], kd[ax])
        ok = True
        for a in range(3):
            if not (np.isfinite(xd[a]) and np.isfinite(vd[a]) and np.isfinite(bd[a])
                    and bd[a] >= 0.0 and np.isfinite(kd[a])):
                ok = False
        if ok:
            for a in range(3):
                mem[M_XD_OK + a] = xd[a]
                mem[M_VD_OK + a] = vd[a]
                mem[M_K_OK + a] = kd[a]
                mem[M_B_OK + a] = bd[a]
        else:
            _begin_stop(k, sf.NONFINITE_COMMAND, np.nan, np.nan, x, mem)
            stopped = True
            since = 0.0
    if stopped:
        u = sf.smoothstep(since / max(p[P_RAMP_TICKS], 1.0))
        for a in range(3):
            xd[a] = (1.0 - u) * mem[M_X0 + a] + u * mem[M_XSTOP + a]
            vd[a] = (1.0 - u) * mem[M_V0 + a]
            kd[a] = (1.0 - u) * mem[M_K0 + a] + u * p[P_K_MIN + a]
            bd[a] = (1.0 - u) * mem[M_B0 + a] + u * max(p[P_B_HOLD], mem[M_B0 + a])

    # ---- task wrench (F; m)
    e = w[W_E:W_E + 3]
    for a in range(3):
        e[a] = x[a] - xd[a]
    err = sf.bound_error(e, p[P_E_MAX])
    if err > p[P_E_MAX]:
        sf.record(events, sf.TRACKING_ERROR, k, err, p[P_E_MAX])
    wrench = w[W_VEC6B:W_VEC6B + 6]
    for a in range(3):
        wrench[a] = -kd[a] * e[a] - bd[a] * (vel[a] - vd[a])
    rd = mat_view(mem, M_RD, 3, 3)
    # e_o = ½ Σ_i r_i × r_d,i (columns): points from the current towards the held orientation
    for a in range(3):
        b_ = (a + 1) % 3
        c_ = (a + 2) % 3
        acc = 0.0
        for i in range(3):
            acc += rot[b_, i] * rd[c_, i] - rot[c_, i] * rd[b_, i]
        wrench[3 + a] = p[P_K_ROT] * 0.5 * acc - p[P_D_ROT] * vel[3 + a]

    # ---- joint torques: ρ (Jᵀ wrench + N τ₀) + τ_ff + c (+ g)
    rho = sf.smoothstep(r_k / p[P_START_TICKS]) if p[P_START_TICKS] > 0.0 else 1.0
    for i in range(n):
        t0[i] = p[P_K_NULL] * (p[P_Q0 + i] - q[i]) - p[P_D_NULL] * dq[i]
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += jac[r, i] * t0[i]
        b6[r] = acc
    _chol_solve6(L, b6)
    for i in range(n):
        acc = t0[i]
        for r in range(6):
            acc += jac[r, i] * (wrench[r] - b6[r])
        tau[i] = rho * acc + cor[i] + (grav[i] if add_g else 0.0)
    if p[P_INERTIA_FF] > 0.0 and not stopped and not transparent:
        for r in range(6):
            b6[r] = ref[kk, R_A + r] if r < 3 else 0.0
        _chol_solve6(L, b6)
        ff = w[W_TAU:W_TAU + n]
        for i in range(n):
            acc = 0.0
            for r in range(6):
                acc += jac[r, i] * b6[r]
            ff[i] = acc
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += mass[i, j] * ff[j]
            tau[i] += rho * acc
    if not sf.all_finite(tau):
        _begin_stop(k, sf.NONFINITE_COMMAND, np.nan, np.nan, x, mem)
        mem[M_FADE] = 1.0
        for i in range(n):
            tau[i] = mem[M_TAU_SAFE + i]
    else:
        for i in range(n):
            mem[M_TAU_SAFE + i] = grav[i] if add_g else 0.0

    # ---- limits: saturation, then rate (the previous command was within the saturation)
    worst, limit = sf.saturate(tau, p[P_TAU_MAX:P_TAU_MAX + n])
    if worst > 0.0:  # the largest torque asked for, against its joint's limit
        sf.record(events, sf.TORQUE_LIMIT, k, worst, limit)
        mem[M_SAT_COUNT] += 1.0
        if mem[M_SAT_COUNT] > p[P_SAT_TICKS]:
            _begin_stop(k, sf.TORQUE_LIMIT, worst, limit, x, mem)
    else:
        mem[M_SAT_COUNT] = 0.0
    worst = sf.rate_limit(tau, tau_prev, step)
    if worst > 0.0:
        sf.record(events, sf.TORQUE_RATE, k, worst / dt, p[P_DTAU_MAX])
    for i in range(n):
        tau_prev[i] = tau[i]

    _log_row(log, r_k * dt, x, vel, xd, vd, kd, bd, fhat, tau,
             1.0 if mem[M_STOP_RULE] >= 0 else 0.0)
    if mem[M_STOP_RULE] >= 0:
        if r_k - mem[M_STOP_R] >= p[P_RAMP_TICKS] + p[P_HOLD_TICKS]:
            return DONE
        return STOPPING
    return RUNNING


# a tick's arrays as one table of (address, rows, columns) rows, columns 0 for vectors (a fused
# robot's step, ``robot.mujoco_sim``): one argument instead of eight, for a call from compiled
# code as from Python (each array argument costs a call ~75 ns from Python, and its fields and
# reference counts in compiled code)
T_STATE, T_REF, T_P, T_MEM, T_EVENTS, T_LOGS, T_TAU, T_W, T_SIZE = range(9)


@njit(cache=True, inline="always")
def table_vec(views, i):
    """Row ``i`` of a table of arrays as a vector."""
    return carray(f64_at(views[i, 0]), views[i, 1])


@njit(cache=True, inline="always")
def table_mat(views, i):
    """Row ``i`` of a table of arrays as a matrix."""
    return carray(f64_at(views[i, 0]), (views[i, 1], views[i, 2]))


@njit(cache=True)
def tick_table(k, views):
    """:func:`tick` on the arrays of rows T_STATE … T_W of ``views``: the same numbers. The tick
    is compiled into this function whole, so that a fused step calls it with two arguments."""
    return tick(k, table_vec(views, T_STATE), table_mat(views, T_REF), table_vec(views, T_P),
                table_vec(views, T_MEM), table_mat(views, T_EVENTS), table_mat(views, T_LOGS),
                table_vec(views, T_TAU), table_vec(views, T_W))


# ----------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class ControlSettings:
    """What the loop needs from a protocol: [control], [safety], [impedance] and the workspace."""

    control: ControlConfig
    safety: SafetyConfig
    impedance: ImpedanceConfig
    workspace_m: tuple[float, float]

    @classmethod
    def from_protocol(cls, protocol) -> ControlSettings:
        """From a ``study.protocol.Protocol`` (or anything with those sections)."""
        return cls(protocol.control, protocol.safety, protocol.impedance,
                   tuple(protocol.page.workspace_m))

    def parameters(self, robot: Robot, posture: np.ndarray, transparent: bool) -> np.ndarray:
        """The kernel's parameter vector for this robot."""
        c, sa, imp = self.control, self.safety, self.impedance
        dt = robot.dt
        if abs(dt - c.period_s) > 1e-9:
            raise TBError(f"the robot ticks every {dt:g} s but [control] period_s = "
                          f"{c.period_s:g}: make them equal")
        p = np.zeros(P_SIZE)
        p[P_DT] = dt
        p[P_K_ROT], p[P_D_ROT] = c.rot_stiffness, c.rot_damping
        p[P_K_NULL], p[P_D_NULL] = c.nullspace_stiffness, c.nullspace_damping
        p[P_INERTIA_FF] = float(c.inertia_feedforward)
        p[P_FILTER_ALPHA] = 1.0 - np.exp(-2.0 * np.pi * c.force_filter_hz * dt)
        p[P_START_TICKS] = round(c.start_ramp_s / dt)
        p[P_ADD_GRAVITY] = 0.0 if robot.gravity_compensated else 1.0
        p[P_DTAU_MAX] = sa.dtau_max_nm_s
        p[P_DTAU_STEP] = min(sa.dtau_max_nm_s, float(np.min(robot.limits.dtau_max))) * dt
        p[P_SAT_TICKS] = round(sa.max_saturation_s / dt)
        p[P_E_MAX] = sa.max_error_m
        p[P_F_MAX] = sa.force_max_n
        p[P_Q_MARGIN] = sa.joint_margin_rad
        p[P_RAMP_TICKS] = max(1, round(sa.stop_ramp_s / dt))
        p[P_HOLD_TICKS] = round(sa.stop_hold_s / dt)
        p[P_B_HOLD] = sa.hold_damping_ns_m
        p[P_TRANSPARENT] = float(transparent)
        p[P_TAU_MAX:P_TAU_MAX + 7] = np.minimum(sa.tau_max_nm, robot.limits.tau_max)
        p[P_Q_MIN:P_Q_MIN + 7] = robot.limits.q_min
        p[P_Q_MAX:P_Q_MAX + 7] = robot.limits.q_max
        p[P_DQ_MAX:P_DQ_MAX + 7] = np.minimum(sa.dq_max_rad_s, robot.limits.dq_max)
        p[P_V_MAX:P_V_MAX + 7] = robot.limits.dq_max
        p[P_DQ_OFFSET:P_DQ_OFFSET + 7] = robot.limits.dq_offset
        p[P_DQ_DECEL:P_DQ_DECEL + 7] = robot.limits.dq_decel
        # the longest time between two states the robot tolerates (a real arm's loop is paced
        # by the robot; a simulation never skips a tick)
        p[P_GAP_MAX] = float(getattr(robot, "max_gap_s", np.inf))
        p[P_Q0:P_Q0 + 7] = posture
        half_x = self.workspace_m[0] / 2 + sa.workspace_margin_m
        half_y = self.workspace_m[1] / 2 + sa.workspace_margin_m
        p[P_BOX:P_BOX + 6] = [-half_x, half_x, -half_y, half_y, sa.z_min_m, sa.z_max_m]
        p[P_K_MIN:P_K_MIN + 3] = imp.k_min
        p[P_K_MAX:P_K_MAX + 3] = imp.k_max
        return p


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class GuidedWriting:
    """Everything one guided (or transparent) writing recorded, per control tick.

    Arrays have one row per executed tick: ``t`` (s), tip ``x``/``v`` and targets ``x_d``/
    ``v_d`` (workspace frame, m, m/s), the ``stiffness``/``damping`` diagonals actually used
    (after the clamp; during a stop the hold's), ``force_est`` F̂ (N, what hand and paper apply
    to the pen), ``tau`` (commanded N·m, without gravity on a gravity-compensating robot) and
    ``pen_down``. In simulation also ``hand_force`` and ``contact_force`` (the truth, N) —
    ``None`` on a real robot. ``pen_path`` is what the pen wrote. ``stop`` is the safety event
    that ended the trial (``None`` when the reference ran to its end); ``events`` every rule
    that acted. ``compute_us`` holds the controller's compute time per tick when timed;
    ``client_us`` the client's whole time per tick on a robot that paces the loop (from its
    state arriving to the command leaving: conversion, model, tick; ``None`` in simulation).
    ``t`` runs on the robot's clock, so a skipped tick shows as a 2 ms step. ``tau_start`` is
    the torque the arm applied before tick 0, which the first command starts from.
    """

    dt: float
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    x_d: np.ndarray
    v_d: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    force_est: np.ndarray
    tau: np.ndarray
    pen_down: np.ndarray
    pen_path: PenPath
    hand_force: np.ndarray | None
    contact_force: np.ndarray | None
    events: list[sf.SafetyEvent]
    stop: sf.SafetyEvent | None
    compute_us: np.ndarray | None = field(default=None, repr=False)
    client_us: np.ndarray | None = field(default=None, repr=False)
    tau_start: np.ndarray | None = field(default=None, repr=False)

    @property
    def completed(self) -> bool:
        return self.stop is None

    @property
    def stop_reason(self) -> str:
        return "completed" if self.stop is None else self.stop.rule

    @property
    def n(self) -> int:
        return len(self.t)

    def damping_ratio(self, mass_kg) -> np.ndarray:
        """ζ = B / (2√(K m)) per tick and axis for apparent masses ``mass_kg`` (3,)."""
        m = np.asarray(mass_kg, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.damping / (2.0 * np.sqrt(self.stiffness * m))


def pen_down_runs(flags: np.ndarray, min_ticks: int) -> list[tuple[int, int]]:
    """[start, stop) tick ranges of pen-down: gaps shorter than ``min_ticks`` merged, then runs
    shorter than ``min_ticks`` dropped (contact chatter is not a stroke)."""
    f = np.asarray(flags, dtype=bool)
    if not f.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], f.astype(np.int8), [0]])))
    runs = list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))
    merged = [runs[0]]
    for a, b in runs[1:]:
        if a - merged[-1][1] < min_ticks:
            merged[-1] = (merged[-1][0], b)
        else:
            merged.append((a, b))
    return [(a, b) for a, b in merged if b - a >= min_ticks]


def pen_path_from(t: np.ndarray, x: np.ndarray, pen_down: np.ndarray, min_ticks: int) -> PenPath:
    """The written path: one ``[t, x, y]`` array per pen-down run."""
    return PenPath(tuple(np.column_stack([t[a:b], x[a:b, 0], x[a:b, 1]])
                         for a, b in pen_down_runs(pen_down, min_ticks)))


# ----------------------------------------------------------------------------- loops
def _reference_array(reference: Reference) -> np.ndarray:
    n = reference.n
    if n < 1:
        raise DataError("the reference is empty")
    arr = np.empty((n, R_COLS))
    parts = {"x": reference.x, "v": reference.v, "stiffness": reference.stiffness,
             "damping": reference.damping}
    for name, a in parts.items():
        a = np.asarray(a, dtype=float)
        if a.shape != (n, 3):
            raise DataError(f"reference.{name} has shape {a.shape}, expected ({n}, 3)")
    acc = getattr(reference, "a", None)
    if acc is None:
        acc = np.gradient(np.asarray(reference.v, dtype=float), reference.dt, axis=0) if n > 1 \
            else np.zeros((n, 3))
    arr[:, R_X:R_X + 3] = reference.x
    arr[:, R_V:R_V + 3] = reference.v
    arr[:, R_A:R_A + 3] = acc
    arr[:, R_K:R_K + 3] = reference.stiffness
    arr[:, R_B:R_B + 3] = reference.damping
    arr[:, R_STROKE] = reference.stroke
    return arr


@dataclass
class LoopArrays:
    """The loop's working memory, allocated before tick 0: the log (one row per tick), the
    safety event table, the controller's memory and ``progress`` = [ticks done, finished,
    end requested] (a watcher sets the last to end a transparent recording where it is).
    They may live in shared memory, so that a watchdog outside the loop's process can read what
    was recorded even when that process has to be killed (``robot.franka``)."""

    log: np.ndarray
    events: np.ndarray
    mem: np.ndarray
    progress: np.ndarray

    @staticmethod
    def sizes(n_max: int) -> tuple[int, ...]:
        """Float64 counts of log, events, mem and progress (in this order)."""
        return n_max * L_COLS, sf.N_RULES * 4, M_SIZE, 3

    @classmethod
    def within(cls, buf: np.ndarray, n_max: int) -> LoopArrays:
        """Views into one float64 buffer of at least ``sum(sizes(n_max))`` values."""
        parts, offset = [], 0
        for size in cls.sizes(n_max):
            parts.append(buf[offset:offset + size])
            offset += size
        log, events, mem, progress = parts
        return cls(log.reshape(n_max, L_COLS), events.reshape(sf.N_RULES, 4), mem, progress)

    @classmethod
    def allocate(cls, n_max: int) -> LoopArrays:
        return cls.within(np.zeros(sum(cls.sizes(n_max))), n_max)

    def reset(self) -> None:
        self.log[:] = np.nan
        self.events[:] = sf.new_event_table()
        self.mem[:] = 0.0
        self.mem[M_STOP_RULE] = -1.0
        self.mem[M_STOP_TICK] = -1.0
        self.progress[:] = 0.0


class LoopWatch(Protocol):
    """Something outside the loop that follows it as it runs (the live view, ``live.stream``).

    Before tick 0 it is handed the loop's :class:`LoopArrays` (the log is NaN until a tick
    writes its row, the time first; ``progress[1]`` is set once the loop has ended), the
    simulation's truth rows (``None`` on a real robot) and the reference; a loop that runs in
    the robot's own process takes ``external(...)`` as ``ExternalLoop.run_loop``'s ``watch``.
    It reads them from a thread of its own: nothing is added to a tick.
    """

    def watch(self, dt: float, arrays: LoopArrays, truth: np.ndarray | None,
              ref: np.ndarray) -> None: ...

    def external(self, dt: float, ref: np.ndarray) -> Callable[[LoopArrays], bool]: ...


LOOP_WATCH: ContextVar[LoopWatch | None] = ContextVar("teachingbot_loop_watch", default=None)
"""The loop's watcher in this thread, if any (set by ``teachingbot_cli.live``)."""


FUSED_RUN_TICKS = 100
"""Ticks a fused robot makes per native call when the loop has nothing to do in Python between
ticks (a compiled hand or none): the per-tick crossing is gone, and a watcher's thread still
gets the interpreter every 0.1 s of simulated time."""


def loop_length(settings: ControlSettings, robot: Robot, n_ticks: int) -> int:
    """Rows the loop may need: the reference's ticks, a whole stop ramp and hold, two more."""
    dt = robot.dt
    sa = settings.safety
    return n_ticks + max(1, round(sa.stop_ramp_s / dt)) + round(sa.stop_hold_s / dt) + 2


def _run(robot: Robot, ref: np.ndarray, n_ticks: int, hand: Hand | None, settings: ControlSettings,
         transparent: bool, time_ticks: bool, arrays: LoopArrays | None = None) -> GuidedWriting:
    watcher = LOOP_WATCH.get()
    if isinstance(robot, ExternalLoop):  # the loop runs in the robot's own process
        if watcher is not None:
            return robot.run_loop(ref, n_ticks, settings, transparent,
                                  watch=watcher.external(robot.dt, ref))
        return robot.run_loop(ref, n_ticks, settings, transparent)
    dt = robot.dt
    p = settings.parameters(robot, np.zeros(N_JOINTS), transparent)  # posture: at tick 0
    n_max = loop_length(settings, robot, n_ticks)
    arrays = arrays or LoopArrays.allocate(n_max)
    arrays.reset()
    log, events, mem, progress = arrays.log, arrays.events, arrays.mem, arrays.progress
    truth_src = getattr(robot, "truth", None)
    truth = np.zeros((n_max, 7)) if truth_src is not None else None
    if watcher is not None:  # the live view: reads the arrays from its thread, never in a tick
        watcher.watch(dt, arrays, truth, ref)
    timing = np.zeros(n_max) if time_ticks else None
    tau = np.zeros(N_JOINTS)
    w = np.zeros(W_SIZE)
    set_force = getattr(robot, "set_handle_force", None) if hand is not None else None
    if set_force is None:
        hand = None
    no_force = np.zeros(3)
    hand_f = no_force
    perf = time.perf_counter_ns
    hand_fault = ""  # what the hand model raised
    robot_fault = ""  # what the robot raised (in a tick, or ending torque control)
    k = 0
    # compile (or load the cached build) before the robot's control starts, on copies (tick 0
    # writes the log's first row only: a copy of that row, not of the whole log)
    tick(0, np.zeros(STATE_SIZE), ref, p, mem.copy(), events.copy(), log[:1].copy(), tau.copy(),
         w.copy())
    gc_was_enabled = gc.isenabled()
    gc.disable()  # no collector pauses inside a writing (the loop allocates no containers)
    try:
        try:
            state = getattr(robot, "begin", robot.read)()  # the state right before tick 0
        except Exception as e:  # a backend that cannot even start or report its state
            return _fault_result(dt, e)
        buf = state.buf
        p[P_Q0:P_Q0 + N_JOINTS] = state.q  # the posture the null space holds
        tau_start = state.tau_J - (0.0 if p[P_ADD_GRAVITY] > 0.0 else state.gravity)
        x_view, v_view = state.tip_pos, state.tip_vel[:3]
        # the "last good command" before any tick: no impedance, at the start (a stop in the
        # first tick then blends from nothing to the hold where the tip is, not from the origin)
        if np.all(np.isfinite(state.tip_pos)):
            mem[M_XD_OK:M_XD_OK + 3] = state.tip_pos
        # a simulated robot may run the tick and its step in one native call (same results),
        # and call a compiled hand in it too
        step = None
        if isinstance(robot, FusedStepping) and truth is not None and not time_ticks:
            compiled = None
            if isinstance(hand, CompiledHand):
                with contextlib.suppress(Exception):  # if not, its force() runs (and may fail)
                    compiled = hand.compiled_force()
            step = robot.fused_stepper(ref, p, mem, events, log, tau, w, truth, hand=compiled)
            if step is not None and compiled is not None:
                hand, hand_f = None, np.zeros(3)  # the step writes the hand's force here
        while k < n_max:
            # the hand acts on the state of tick k, whatever torque the controller sends in it
            if hand is not None:
                try:
                    hand_f = hand.force(k * dt, x_view, v_view)
                    if hand_f.shape != (3,):
                        raise ValueError(f"the hand's force has shape {hand_f.shape}, not (3,)")
                    if step is None:
                        set_force(hand_f)
                except Exception as e:  # the hand model failed: stop, never raise into the caller
                    hand_fault = f"{type(e).__name__}: {e}"
                    hand, hand_f = None, no_force
                    if mem[M_STOP_RULE] < 0:
                        _begin_stop(k, sf.HAND_FAULT, np.nan, np.nan, x_view, mem)
                        mem[M_STOP_R] = np.nan  # its ramp starts on tick k's robot clock
                    if step is None:  # the fused step takes hand_f itself
                        with contextlib.suppress(Exception):  # a failing robot shows in write()
                            set_force(no_force)
            try:
                if step is not None:
                    if hand is None:  # nothing to do in Python per tick: many ticks a call
                        k, code = step.run(k, min(n_max, k + FUSED_RUN_TICKS), n_ticks - 1,
                                           hand_f)
                    else:
                        code = step(k, hand_f)
                    if code == HAND_FAILED:  # as a failing Python hand: stop, no more force
                        hand_fault = f"the hand's compiled force failed at t = {k * dt:.3f} s"
                        hand_f = no_force
                        step.hand_off()
                        if mem[M_STOP_RULE] < 0:
                            _begin_stop(k, sf.HAND_FAULT, np.nan, np.nan, x_view, mem)
                            mem[M_STOP_R] = np.nan
                        code = step(k, hand_f)
                else:
                    if time_ticks:
                        t0 = perf()
                        code = tick(k, buf, ref, p, mem, events, log, tau, w)
                        timing[k] = (perf() - t0) * 1e-3
                    else:
                        code = tick(k, buf, ref, p, mem, events, log, tau, w)
                    robot.write(tau)
                    if truth is not None:
                        truth[k] = truth_src
                    progress[0] = k + 1  # what a watcher sees (robot.franka)
                    if progress[2]:
                        k += 1
                        break  # a watcher asked to end (a transparent recording)
                    robot.read()
            except Exception as e:  # robot fault: record it, the robot can take no more commands
                k = getattr(e, "tick", k)  # the tick of a fused run that failed
                robot_fault = f"{type(e).__name__}: {e}"
                sf.record(events, sf.ROBOT_FAULT, k, np.nan, np.nan)
                if mem[M_STOP_RULE] < 0:
                    mem[M_STOP_RULE], mem[M_STOP_TICK] = sf.ROBOT_FAULT, k
                    mem[M_STOP_VALUE] = mem[M_STOP_LIMIT] = np.nan
                k += 1
                progress[0] = k
                break
            k += 1
            if code == DONE or (code == RUNNING and mem[M_R] >= n_ticks - 1):
                break  # stopped and held, or the reference ran out (on the robot's clock)
        try:
            robot.stop()
        except Exception as e:
            # torque control did not end cleanly: whatever the writing did, the arm's state is
            # unknown now, and the next writing must not start on it as if nothing happened
            # (on the FR3 a robot_fault ends the session until the arm is recovered)
            if not robot_fault:
                robot_fault = f"ending torque control failed: {type(e).__name__}: {e}"
                sf.record(events, sf.ROBOT_FAULT, max(k - 1, 0), np.nan, np.nan)
    finally:
        if gc_was_enabled:
            gc.enable()
    progress[0], progress[1] = k, 1.0
    client = getattr(robot, "client_us", None)
    stop_rule = int(mem[M_STOP_RULE])
    return _result(robot, settings, log[:k], truth[:k] if truth is not None else None,
                   timing[:k] if timing is not None else None, events, mem,
                   hand_fault if stop_rule == sf.HAND_FAULT else "",
                   client_us=None if client is None else client[:k].copy(),
                   tau_start=tau_start.copy(), robot_fault=robot_fault)


def _fault_result(dt: float, e: Exception) -> GuidedWriting:
    empty3 = np.zeros((0, 3))
    stop = sf.SafetyEvent("robot_fault", "stop", 0, 0.0, 1, np.nan, np.nan, "",
                          f"{type(e).__name__}: {e}")
    return GuidedWriting(dt, np.zeros(0), empty3, empty3, empty3, empty3, empty3, empty3, empty3,
                         np.zeros((0, N_JOINTS)), np.zeros(0, bool), PenPath(()), None, None,
                         [stop], stop)


def _result(robot, settings, log, truth, timing, events, mem, message, *,
            client_us=None, tau_start=None, robot_fault: str = "") -> GuidedWriting:
    """The writing from the loop's arrays; ``message`` goes with the stop, ``robot_fault``
    (what the robot raised) with the ``robot_fault`` event, whether it was the stop or not."""
    dt = robot.dt
    t = log[:, L_T]
    x = log[:, L_X:L_X + 3]
    if truth is not None:
        pen_down = truth[:, 6] > 0.5
    else:
        pen_down = x[:, 2] < settings.control.pen_down_below_m
    min_ticks = max(1, round(settings.control.pen_debounce_s / dt))
    stop_rule = int(mem[M_STOP_RULE])
    evs = sf.events_from_table(events, dt, stop_rule, int(mem[M_STOP_TICK]),
                               float(mem[M_STOP_VALUE]), float(mem[M_STOP_LIMIT]), message, t)
    if robot_fault:
        evs = [dataclasses.replace(e, message=robot_fault) if e.rule == "robot_fault" else e
               for e in evs]
    stop = next((e for e in evs if sf.RULE_CODES[e.rule] == stop_rule), None)
    return GuidedWriting(
        dt=dt, t=t, x=x, v=log[:, L_V:L_V + 3], x_d=log[:, L_XD:L_XD + 3],
        v_d=log[:, L_VD:L_VD + 3], stiffness=log[:, L_K:L_K + 3], damping=log[:, L_B:L_B + 3],
        force_est=log[:, L_F:L_F + 3], tau=log[:, L_TAU:L_TAU + N_JOINTS], pen_down=pen_down,
        pen_path=pen_path_from(t, x, pen_down, min_ticks),
        hand_force=truth[:, 0:3] if truth is not None else None,
        contact_force=truth[:, 3:6] if truth is not None else None,
        events=evs, stop=stop, compute_us=timing, client_us=client_us, tau_start=tau_start)


def run_guided_writing(robot: Robot, reference: Reference, hand: Hand | None = None, *,
                       settings: ControlSettings, char: str = "", key: str = "",
                       time_ticks: bool = False) -> GuidedWriting:
    """Guide the pen along ``reference`` with its per-tick K_d, B_d; the hand (simulation) acts
    on the handle every tick. Never raises for what happens in the loop: a safety rule or a
    faulting robot ends the trial with ``stop`` set. Bad arguments raise TBError before any
    torque is sent.

    The robot should rest near ``reference.x[0]`` (the impedance pulls it there over the start
    ramp otherwise; ``MujocoRobot.reset_to_tip`` places the simulated arm).
    """
    if abs(reference.dt - robot.dt) > 1e-12:
        raise TBError(f"the reference is sampled every {reference.dt:g} s but the robot ticks "
                      f"every {robot.dt:g} s: build the reference at the control period")
    ref = _reference_array(reference)
    if hand is not None:
        hand.begin(char, key, reference.windows(), robot.dt)
    try:
        return _run(robot, ref, reference.n, hand, settings, False, time_ticks)
    finally:
        if hand is not None:
            hand.end()


def run_transparent_writing(robot: Robot, duration_s: float, hand: Hand | None = None, *,
                            settings: ControlSettings, char: str = "", key: str = "",
                            time_ticks: bool = False) -> GuidedWriting:
    """Record what a person writes while holding the handle: zero translational stiffness and
    damping (the compensation torques, the pen's orientation and the null-space posture are
    still held), with every safety rule active. Pen-down comes from contact in simulation and
    from tip z < ``pen_down_below_m`` on a real robot."""
    if not duration_s > 0:
        raise TBError(f"duration {duration_s!r} s: must be positive")
    n = max(1, round(duration_s / robot.dt))
    ref = np.zeros((1, R_COLS))
    if hand is not None:
        hand.begin(char, key, [], robot.dt)
    try:
        return _run(robot, ref, n, hand, settings, True, time_ticks)
    finally:
        if hand is not None:
            hand.end()
