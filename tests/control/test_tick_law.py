"""The controller's tick on hand-made states, against the law written out with numpy: a
redundant arm with a full Jacobian and mass matrix, the orientation hold, the null space, the
inertia feed-forward, the start ramp, the stop blend per axis, which stop wins, the saturation
count, and what each tick logs and returns.

No compiled code is needed (the mutation run executes the tick as plain Python,
``docs/mutation.md``); compiled, the same tests check the kernel numba builds.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from teachingbot_cli.control import controller as C
from teachingbot_cli.control import safety as sf
from teachingbot_cli.control.controller import ControlSettings
from teachingbot_cli.robot.interface import RobotState
from tests.control.analytic_arm import limits, rotation

RNG = np.random.default_rng(17)
J = RNG.normal(size=(6, 7))
A = RNG.normal(size=(7, 7))
M = A @ A.T + 7 * np.eye(7)
POSTURE = np.array([0.1, -0.3, 0.2, -1.8, 0.05, 1.6, 0.7])
K_MIN = np.array([150.0, 200.0, 250.0])
K_MAX = np.array([1100.0, 1200.0, 1300.0])


def params(protocol, *, start=0.0, transparent=False, gravity=False, ff=True, **over):
    base = ControlSettings.from_protocol(protocol)
    ctl = base.control.model_copy(update={"start_ramp_s": start, "inertia_feedforward": ff})
    imp = base.impedance.model_copy(update={"k_min": tuple(K_MIN), "k_max": tuple(K_MAX),
                                            "k_z": 1200.0})
    st = ControlSettings(ctl, base.safety, imp, base.workspace_m)
    robot = SimpleNamespace(dt=0.001, limits=limits(q_lim=3.0, dq_max=3.0),
                            gravity_compensated=not gravity)
    p = st.parameters(robot, POSTURE, transparent)
    p[C.P_DTAU_STEP] = 1e9  # no rate limit, no saturation: the law alone
    p[C.P_TAU_MAX:C.P_TAU_MAX + 7] = 1e9
    for k, v in over.items():
        p[getattr(C, k)] = v
    return p


def state(x=(0.006, -0.008, 0.03), phi=(0.0, 0.0, 0.0)) -> RobotState:
    s = RobotState()
    s.q[:] = POSTURE + [0.05, -0.04, 0.03, 0.02, -0.06, 0.01, 0.08]
    s.dq[:] = [0.1, -0.2, 0.05, 0.0, 0.3, -0.1, 0.2]
    s.tip_pos[:] = x
    s.tip_rot[:] = rotation(phi) @ np.diag([1.0, -1.0, -1.0])
    s.jacobian[:] = J
    s.tip_vel[:] = J @ s.dq
    s.coriolis[:] = [0.3, -0.2, 0.1, 0.05, -0.04, 0.02, 0.01]
    s.gravity[:] = [0.0, -3.0, 0.5, 2.0, 0.1, 0.3, 0.0]
    s.mass[:] = M
    s.tau_J[:] = s.gravity + [0.2, -0.1, 0.4, 0.0, 0.1, -0.2, 0.05]
    s.elapsed[0] = 0.001  # one period since the previous state
    return s


def reference(xd=(0.0, 0.0, 0.03), vd=(0.01, 0.02, -0.01), ad=(0.3, -0.2, 0.1),
              k=(800.0, 600.0, 1000.0), b=(40.0, 30.0, 50.0), n=1):
    ref = np.zeros((n, C.R_COLS))
    ref[:, C.R_X:C.R_X + 3] = xd
    ref[:, C.R_V:C.R_V + 3] = vd
    ref[:, C.R_A:C.R_A + 3] = ad
    ref[:, C.R_K:C.R_K + 3] = k
    ref[:, C.R_B:C.R_B + 3] = b
    ref[:, C.R_STROKE] = -1
    return ref


class Loop:
    """The tick's arrays for one trial."""

    def __init__(self, p, ref, n=2000):
        self.p, self.ref = p, ref
        self.mem = np.zeros(C.M_SIZE)
        self.mem[C.M_STOP_RULE] = self.mem[C.M_STOP_TICK] = -1.0
        self.events = sf.new_event_table()
        self.log = np.full((n, C.L_COLS), np.nan)
        self.tau = np.zeros(7)
        self.w = np.zeros(C.W_SIZE)

    def tick(self, k, s):
        return C.tick(k, s.buf, self.ref, self.p, self.mem, self.events, self.log, self.tau,
                      self.w)

    def at(self, r):
        """Make the next tick the robot's r-th (its clock ran r periods since tick 0)."""
        if r > 0:
            self.mem[C.M_CLOCK] = 1.0
            self.mem[C.M_R] = r - 1


def law(s, ref_row, p, rd, *, rho=1.0, add_g=False, ff=True, transparent=False):
    """Eq. 2 with the orientation hold, the null space and the feed-forward, by numpy."""
    x, v, w = s.tip_pos, s.tip_vel[:3], s.tip_vel[3:]
    if transparent:
        f = np.zeros(3)
    else:
        e = x - ref_row[C.R_X:C.R_X + 3]
        if np.linalg.norm(e) > p[C.P_E_MAX]:  # the bounded error
            e = e * p[C.P_E_MAX] / np.linalg.norm(e)
        f = -ref_row[C.R_K:C.R_K + 3] * e - ref_row[C.R_B:C.R_B + 3] * (v - ref_row[C.R_V:C.R_V + 3])
    e_o = 0.5 * sum(np.cross(s.tip_rot[:, i], rd[:, i]) for i in range(3))
    m = p[C.P_K_ROT] * e_o - p[C.P_D_ROT] * w
    t0 = p[C.P_K_NULL] * (POSTURE - s.q) - p[C.P_D_NULL] * s.dq
    jj = J @ J.T + 1e-9 * np.eye(6)
    null = t0 - J.T @ np.linalg.solve(jj, J @ t0)
    tau = J.T @ np.concatenate([f, m]) + null
    if ff and not transparent:
        tau = tau + M @ (J.T @ np.linalg.solve(jj, np.concatenate([ref_row[C.R_A:C.R_A + 3],
                                                                    np.zeros(3)])))
    return rho * tau + s.coriolis + (s.gravity if add_g else 0.0)


# ----------------------------------------------------------------------------- the law
@pytest.mark.parametrize("add_g", [False, True])
def test_the_law_on_a_redundant_arm(paper_protocol, add_g):
    p = params(paper_protocol, gravity=add_g)
    ref = reference()
    lp = Loop(p, ref)
    s = state()
    rd = s.tip_rot.copy()
    assert lp.tick(0, s) == C.RUNNING
    np.testing.assert_allclose(lp.tau, law(s, ref[0], p, rd, add_g=add_g), rtol=1e-9, atol=1e-9)
    # tilted by a few degrees about each axis in turn, both ways: the hold pulls it back
    for phi in ([0.05, 0, 0], [0, -0.04, 0], [0, 0, 0.06], [-0.03, 0.02, -0.05]):
        s1 = state(phi=phi)
        assert lp.tick(1, s1) == C.RUNNING
        np.testing.assert_allclose(lp.tau, law(s1, ref[0], p, rd, add_g=add_g), rtol=1e-9,
                                   atol=1e-9)
    assert np.all(lp.events[:, sf.EV_COUNT] == 0)


def test_the_orientation_error_points_back_to_the_held_orientation(paper_protocol):
    """e_o = ½ Σ r_i × r_d,i ≈ −φ for a small tilt φ: the moment K_o e_o opposes the tilt."""
    p = params(paper_protocol)
    s0 = state()
    rd = s0.tip_rot.copy()
    for phi in (np.array([0.02, 0.0, 0.0]), np.array([0.0, -0.03, 0.01])):
        s1 = state(phi=phi)
        e_o = 0.5 * sum(np.cross(s1.tip_rot[:, i], rd[:, i]) for i in range(3))
        np.testing.assert_allclose(e_o, -phi, atol=1e-4)
    lp = Loop(p, reference())
    lp.tick(0, s0)
    lp.tick(1, state(phi=[0.02, 0.0, 0.0]))
    with_tilt = lp.tau.copy()
    lp2 = Loop(p, reference())
    lp2.tick(0, s0)
    lp2.tick(1, s0)
    moment = np.linalg.lstsq(J.T, with_tilt - lp2.tau, rcond=None)[0]
    np.testing.assert_allclose(moment[:3], 0.0, atol=1e-9)
    assert moment[3] == pytest.approx(-p[C.P_K_ROT] * 0.02, rel=1e-3)


def test_the_held_orientation_is_the_first_ticks(paper_protocol):
    p = params(paper_protocol)
    lp = Loop(p, reference())
    s_start = state(phi=[0.0, 0.1, 0.0])
    lp.tick(0, s_start)
    np.testing.assert_array_equal(lp.mem[C.M_RD:C.M_RD + 9], s_start.tip_rot.ravel())
    lp.tick(1, state())
    np.testing.assert_allclose(lp.tau, law(state(), reference()[0], p, s_start.tip_rot),
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("ff, transparent", [(False, False), (True, True), (False, True)])
def test_feedforward_and_transparency(paper_protocol, ff, transparent):
    p = params(paper_protocol, ff=ff, transparent=transparent)
    ref = reference()
    lp = Loop(p, ref)
    s = state()
    lp.tick(0, s)
    np.testing.assert_allclose(lp.tau, law(s, ref[0], p, s.tip_rot, ff=ff,
                                           transparent=transparent), rtol=1e-9, atol=1e-9)
    row = lp.log[0]
    if transparent:
        np.testing.assert_array_equal(row[C.L_XD:C.L_XD + 3], s.tip_pos)
        np.testing.assert_array_equal(row[C.L_VD:C.L_VD + 3], s.tip_vel[:3])
        assert np.all(row[C.L_K:C.L_K + 6] == 0)


def test_the_start_ramp(paper_protocol):
    """ρ = smoothstep(k / n_start): the law fades in; c (and g) are there from the start."""
    p = params(paper_protocol, start=0.1, gravity=True)
    ref = reference()
    s = state()
    for k in (0, 10, 30, 50, 99, 100, 150):
        u = min(k / 100, 1.0)
        lp = Loop(p, ref)
        lp.at(k)
        lp.tick(k, s)
        want = law(s, ref[0], p, s.tip_rot, rho=u * u * (3 - 2 * u), add_g=True)
        np.testing.assert_allclose(lp.tau, want, rtol=1e-9, atol=1e-9)


def test_the_reference_row_is_the_ticks_and_then_the_last(paper_protocol):
    p = params(paper_protocol)
    ref = reference(n=3)
    ref[:, C.R_X] = [0.0, 0.01, 0.02]
    ref[:, C.R_K] = [700.0, 800.0, 900.0]
    lp = Loop(p, ref)
    s = state()
    for k in range(5):
        lp.tick(k, s)
        np.testing.assert_allclose(lp.tau, law(s, ref[min(k, 2)], p, s.tip_rot), rtol=1e-9,
                                   atol=1e-9)
        assert lp.log[k, C.L_XD] == ref[min(k, 2), C.R_X]
        assert lp.log[k, C.L_K] == ref[min(k, 2), C.R_K]


# ----------------------------------------------------------------------------- the estimate
def test_the_interaction_force_estimate_on_a_redundant_arm(paper_protocol):
    """F̂ = force part of (J Jᵀ)⁻¹ J (M q̈ + c + g − τ_J), q̈ = (q̇_k − q̇_{k−1}) / T_s."""
    p = params(paper_protocol, P_FILTER_ALPHA=1.0)
    lp = Loop(p, reference())
    s0 = state()
    lp.tick(0, s0)
    s1 = state()
    s1.dq[:] += [0.001, -0.002, 0.0005, 0.001, 0.0, -0.001, 0.002]
    s1.tau_J[:] += [0.5, 0.0, -0.3, 0.2, 0.0, 0.1, 0.0]
    lp.tick(1, s1)
    qdd = (s1.dq - s0.dq) / 0.001
    ext = M @ qdd + s1.coriolis + s1.gravity - s1.tau_J
    f = np.linalg.solve(J @ J.T + 1e-9 * np.eye(6), J @ ext)[:3]
    np.testing.assert_allclose(lp.mem[C.M_FHAT:C.M_FHAT + 3], f, rtol=1e-9)
    np.testing.assert_allclose(lp.log[1, C.L_F:C.L_F + 3], f, rtol=1e-9)
    # the first tick has no q̇ history: q̈ = 0
    f0 = np.linalg.solve(J @ J.T + 1e-9 * np.eye(6),
                         J @ (s0.coriolis + s0.gravity - s0.tau_J))[:3]
    np.testing.assert_allclose(lp.log[0, C.L_F:C.L_F + 3], f0, rtol=1e-9)


def test_the_estimate_is_low_passed(paper_protocol):
    p = params(paper_protocol, P_FILTER_ALPHA=0.25)
    lp = Loop(p, reference())
    s = state()
    f = np.zeros(3)
    raw = np.linalg.solve(J @ J.T + 1e-9 * np.eye(6), J @ (s.coriolis + s.gravity - s.tau_J))[:3]
    for k in range(4):
        lp.tick(k, s)
        f = f + 0.25 * (raw - f)
        np.testing.assert_allclose(lp.log[k, C.L_F:C.L_F + 3], f, rtol=1e-9)


# ----------------------------------------------------------------------------- stops
def test_the_stop_blend_per_axis(paper_protocol):
    """From the stop: x_d → x_stop, ẋ_d → 0, K → K_min (per axis), B → max(B_hold, B⁰)."""
    p = params(paper_protocol, P_RAMP_TICKS=10, P_HOLD_TICKS=4, P_B_HOLD=40.0)
    ref = reference(k=(800.0, 600.0, 1000.0), b=(30.0, 60.0, 45.0))
    lp = Loop(p, ref)
    s = state()
    assert lp.tick(0, s) == C.RUNNING
    out = state(x=(0.3, -0.02, 0.03))  # past the workspace's x face
    codes = [lp.tick(k, out) for k in range(1, 16)]
    assert codes == [C.STOPPING] * 14 + [C.DONE]
    assert lp.mem[C.M_STOP_RULE] == sf.WORKSPACE and lp.mem[C.M_STOP_TICK] == 1
    for j, k in enumerate(range(1, 16)):
        u = min(j / 10, 1.0)
        sm = u * u * (3 - 2 * u)
        row = lp.log[k]
        np.testing.assert_allclose(row[C.L_XD:C.L_XD + 3],
                                   (1 - sm) * ref[0, C.R_X:C.R_X + 3] + sm * out.tip_pos)
        np.testing.assert_allclose(row[C.L_VD:C.L_VD + 3], (1 - sm) * ref[0, C.R_V:C.R_V + 3])
        np.testing.assert_allclose(row[C.L_K:C.L_K + 3], (1 - sm) * ref[0, C.R_K:C.R_K + 3]
                                   + sm * K_MIN)
        np.testing.assert_allclose(row[C.L_B:C.L_B + 3], (1 - sm) * np.array([30.0, 60.0, 45.0])
                                   + sm * np.array([40.0, 60.0, 45.0]))
        assert row[C.L_MODE] == 1.0 and row[C.L_T] == pytest.approx(k * 0.001)
        blend = reference(xd=row[C.L_XD:C.L_XD + 3], vd=row[C.L_VD:C.L_VD + 3],
                          k=row[C.L_K:C.L_K + 3], b=row[C.L_B:C.L_B + 3])[0]
        np.testing.assert_allclose(row[C.L_TAU:C.L_TAU + 7], law(out, blend, p, s.tip_rot, ff=False),
                                   rtol=1e-9, atol=1e-9)
    assert lp.log[0, C.L_MODE] == 0.0


@pytest.mark.parametrize("bad, rule", [
    ({"q": 0, "x": 1}, sf.JOINT_POSITION),   # joint and box at once: the joint is checked first
    ({"dq": 0, "x": 1}, sf.JOINT_VELOCITY),
    ({"x": 1, "f": 0}, sf.WORKSPACE),
    ({"f": 0}, sf.FORCE_LIMIT),
])
def test_which_stop_is_reported_when_several_rules_break(paper_protocol, bad, rule):
    p = params(paper_protocol, P_FILTER_ALPHA=1.0)
    s = state()
    if "q" in bad:
        s.q[2] = 3.0
    if "dq" in bad:
        s.dq[5] = -3.5
    if "x" in bad:
        s.tip_pos[1] = -0.25
    if "f" in bad:
        s.tau_J[:] -= J.T @ [30.0, -20.0, 30.0, 0, 0, 0]  # 47 N on the handle
    lp = Loop(p, reference())
    assert lp.tick(0, s) == C.STOPPING
    assert lp.mem[C.M_STOP_RULE] == rule and lp.mem[C.M_STOP_TICK] == 0
    jj = J @ J.T + 1e-9 * np.eye(6)
    f = np.linalg.solve(jj, J @ (s.coriolis + s.gravity - s.tau_J))[:3]
    values = {sf.JOINT_POSITION: (3.0 - (3.0 - p[C.P_Q_MARGIN]), 0.0),
              sf.JOINT_VELOCITY: (3.5 / min(3.0, 3.3), 1.0),
              sf.WORKSPACE: (0.25 - (0.175 + 0.02), 0.0),
              sf.FORCE_LIMIT: (np.linalg.norm(f), 40.0)}
    assert lp.mem[C.M_STOP_VALUE] == pytest.approx(values[rule][0], rel=1e-6)
    assert lp.mem[C.M_STOP_LIMIT] == values[rule][1]


def test_torque_saturation_counts_consecutive_ticks(paper_protocol):
    p = params(paper_protocol, P_SAT_TICKS=5)
    p[C.P_TAU_MAX:C.P_TAU_MAX + 7] = 5.0
    far = reference(xd=(0.3, 0.0, 0.03))   # a 29 cm error, bounded to 2 cm: still > 5 N·m
    near = reference(xd=(0.006, -0.008, 0.03), vd=(0.0, 0.0, 0.0), ad=(0.0, 0.0, 0.0),
                     k=(200.0, 200.0, 200.0), b=(0.0, 0.0, 0.0))
    s = state()
    s.dq[:] = 0.0
    s.tip_vel[:] = 0.0
    lp = Loop(p, far)
    for k in range(5):
        assert lp.tick(k, s) == C.RUNNING
        assert np.abs(lp.tau).max() == 5.0
    lp.ref = near
    assert lp.tick(5, s) == C.RUNNING  # within the limit: the count starts again
    lp.ref = far
    for k in range(6, 11):
        assert lp.tick(k, s) == C.RUNNING
    assert lp.events[sf.TORQUE_LIMIT, sf.EV_COUNT] == 10
    assert lp.tick(11, s) == C.STOPPING  # the 6th in a row
    assert lp.mem[C.M_STOP_RULE] == sf.TORQUE_LIMIT and lp.mem[C.M_STOP_TICK] == 11
    assert lp.mem[C.M_STOP_VALUE] == lp.events[sf.TORQUE_LIMIT, sf.EV_WORST] > 5.0


def test_a_torque_limit_names_the_limit_of_the_joint_that_asked_most(paper_protocol):
    """Joints with limits of their own: the event and the stop carry the largest torque asked
    for and that joint's τ_max, not another joint's."""
    p = params(paper_protocol, P_SAT_TICKS=0)
    lim = np.array([9.0, 8.0, 7.0, 6.0, 5.0, 4.0, 3.0])
    p[C.P_TAU_MAX:C.P_TAU_MAX + 7] = lim
    ref = reference(xd=(0.3, 0.0, 0.03))
    s = state()
    asked = np.abs(law(s, ref[0], p, s.tip_rot))
    j = int(np.argmax(asked))
    assert asked[j] > lim[j] and lim[j] != lim.max()
    lp = Loop(p, ref)
    assert lp.tick(0, s) == C.STOPPING
    ev = lp.events[sf.TORQUE_LIMIT]
    assert ev[sf.EV_WORST] == pytest.approx(asked[j], rel=1e-12) and ev[sf.EV_LIMIT] == lim[j]
    assert lp.mem[C.M_STOP_VALUE] == ev[sf.EV_WORST] and lp.mem[C.M_STOP_LIMIT] == lim[j]
    np.testing.assert_allclose(np.abs(lp.tau), np.minimum(asked, lim), rtol=1e-12)


def test_the_rate_limit_records_the_rate_asked_for(paper_protocol):
    p = params(paper_protocol)
    p[C.P_DTAU_STEP] = 0.5
    lp = Loop(p, reference())
    s = state()
    lp.tick(0, s)
    asked = law(s, reference()[0], p, s.tip_rot)
    start = s.tau_J - s.gravity  # the first command starts from what the arm applies
    np.testing.assert_allclose(lp.tau, start + np.clip(asked - start, -0.5, 0.5))
    assert lp.events[sf.TORQUE_RATE, sf.EV_WORST] == pytest.approx(
        np.abs(asked - start).max() / 0.001)
    assert lp.events[sf.TORQUE_RATE, sf.EV_LIMIT] == p[C.P_DTAU_MAX]
    np.testing.assert_allclose(lp.mem[C.M_TAU_PREV:C.M_TAU_PREV + 7], lp.tau)


def test_a_fade_logs_mode_two_and_ends(paper_protocol):
    p = params(paper_protocol, gravity=True, P_RAMP_TICKS=3, P_HOLD_TICKS=2)
    p[C.P_DTAU_STEP] = 0.5
    lp = Loop(p, reference())
    s = state()
    lp.tick(0, s)
    bad = state()
    bad.mass[2, 2] = np.nan
    codes = [lp.tick(k, bad) for k in range(1, 7)]
    assert codes == [C.STOPPING] * 5 + [C.DONE]
    assert lp.mem[C.M_STOP_RULE] == sf.NONFINITE_STATE and lp.mem[C.M_FADE] == 1.0
    assert lp.events[sf.NONFINITE_STATE, sf.EV_COUNT] == 1  # recorded once, then it fades
    assert np.all(lp.log[1:7, C.L_MODE] == 2.0)
    np.testing.assert_array_equal(lp.log[1:7, C.L_XD:C.L_XD + 3], np.tile(bad.tip_pos, (6, 1)))
    prev = lp.log[0, C.L_TAU:C.L_TAU + 7]
    for k in range(1, 7):  # towards g at 0.5 N·m per tick
        prev = prev + np.clip(s.gravity - prev, -0.5, 0.5)
        np.testing.assert_allclose(lp.log[k, C.L_TAU:C.L_TAU + 7], prev)


def test_a_real_arms_jacobian_has_small_pivots(paper_protocol):
    """The FR3's tip Jacobian has entries of a few tenths (metres of lever): J Jᵀ has pivots
    below 1, and the law must come out the same."""
    global J, M
    saved = J, M
    try:
        J = 0.3 * saved[0]
        p = params(paper_protocol)
        s = state()
        s.jacobian[:] = J
        s.tip_vel[:] = J @ s.dq
        assert np.linalg.cholesky(J @ J.T + 1e-9 * np.eye(6)).diagonal().min() < 1.0
        lp = Loop(p, reference())
        lp.tick(0, s)
        np.testing.assert_allclose(lp.tau, law(s, reference()[0], p, s.tip_rot), rtol=1e-9,
                                   atol=1e-9)
    finally:
        J, M = saved


def test_a_nonfinite_state_during_a_torque_limit_stop_fades_from_then(paper_protocol):
    """Rule 0 (the torque limit) stopping, then a NaN in the state: the stop keeps its rule and
    the fade's ramp and hold count from the NaN."""
    p = params(paper_protocol, P_SAT_TICKS=0, P_RAMP_TICKS=3, P_HOLD_TICKS=2)
    p[C.P_TAU_MAX:C.P_TAU_MAX + 7] = 1.0
    lp = Loop(p, reference(xd=(0.3, 0.0, 0.03)))
    s = state()
    assert lp.tick(0, s) == C.STOPPING
    assert lp.mem[C.M_STOP_RULE] == sf.TORQUE_LIMIT == 0 and lp.mem[C.M_STOP_TICK] == 0
    assert lp.tick(1, s) == C.STOPPING
    assert lp.log[0, C.L_MODE] == lp.log[1, C.L_MODE] == 1.0  # logged as stopping, rule 0 too
    bad = state()
    bad.q[0] = np.nan
    codes = [lp.tick(k, bad) for k in range(2, 8)]
    assert lp.mem[C.M_STOP_RULE] == sf.TORQUE_LIMIT and lp.mem[C.M_STOP_TICK] == 2
    assert codes == [C.STOPPING] * 5 + [C.DONE]


@pytest.mark.parametrize("what", ["q_max", "q_min", "dq", "x_hi", "z_lo"])
def test_exactly_at_a_limit_is_inside(paper_protocol, what):
    """The stop rules act past their limits: a joint at its limit minus the margin, a joint
    velocity at its limit, the tip on a face of the box all run on."""
    p = params(paper_protocol)
    s = state()
    m = p[C.P_Q_MARGIN]
    if what == "q_max":
        s.q[3] = p[C.P_Q_MAX + 3] - m
    elif what == "q_min":
        s.q[1] = p[C.P_Q_MIN + 1] + m
    elif what == "dq":
        s.dq[4] = -p[C.P_DQ_MAX + 4]
        s.tip_vel[:] = J @ s.dq
    elif what == "x_hi":
        s.tip_pos[0] = p[C.P_BOX + 1]
    else:
        s.tip_pos[2] = p[C.P_BOX + 4]
    lp = Loop(p, reference(xd=s.tip_pos.copy()))
    assert lp.tick(0, s) == C.RUNNING and lp.mem[C.M_STOP_RULE] == -1
    nudge = {"q_max": (s.q, 3, 1e-9), "q_min": (s.q, 1, -1e-9), "dq": (s.dq, 4, -1e-9),
             "x_hi": (s.tip_pos, 0, 1e-9), "z_lo": (s.tip_pos, 2, -1e-9)}[what]
    nudge[0][nudge[1]] += nudge[2]
    assert Loop(p, reference(xd=s.tip_pos.copy())).tick(0, s) == C.STOPPING


def test_one_tick_ramps(paper_protocol):
    """A start ramp of one tick starts from nothing; a stop ramp of one tick is at the hold
    in the tick after the stop."""
    p = params(paper_protocol, P_START_TICKS=1.0)
    s = state()
    lp = Loop(p, reference())
    lp.tick(0, s)
    np.testing.assert_allclose(lp.tau, law(s, reference()[0], p, s.tip_rot, rho=0.0),
                               rtol=1e-9, atol=1e-9)
    p = params(paper_protocol, P_RAMP_TICKS=1.0, P_HOLD_TICKS=2.0, P_B_HOLD=40.0)
    lp = Loop(p, reference(k=(800.0, 600.0, 1000.0), b=(30.0, 60.0, 45.0)))
    lp.tick(0, s)
    out = state(x=(0.3, -0.02, 0.03))
    assert [lp.tick(k, out) for k in (1, 2, 3, 4)] == [C.STOPPING] * 3 + [C.DONE]
    np.testing.assert_allclose(lp.log[2, C.L_XD:C.L_XD + 3], out.tip_pos)
    np.testing.assert_allclose(lp.log[2, C.L_K:C.L_K + 3], K_MIN)
    np.testing.assert_allclose(lp.log[2, C.L_B:C.L_B + 3], [40.0, 60.0, 45.0])


def test_an_error_of_exactly_the_bound_is_not_recorded(paper_protocol):
    p = params(paper_protocol)
    s = state(x=(p[C.P_E_MAX], 0.0, 0.03))
    lp = Loop(p, reference(xd=(0.0, 0.0, 0.03)))
    lp.tick(0, s)
    assert lp.events[sf.TRACKING_ERROR, sf.EV_COUNT] == 0
    s = state(x=(p[C.P_E_MAX] * (1 + 1e-9), 0.0, 0.03))
    lp.tick(1, s)
    assert lp.events[sf.TRACKING_ERROR, sf.EV_COUNT] == 1


# ----------------------------------------------------------------------------- the robot's clock
def clocked(elapsed, x=(0.006, -0.008, 0.03)) -> RobotState:
    s = state(x=x)
    s.elapsed[0] = elapsed
    return s


def test_the_robots_clock_advances_the_reference_and_the_logged_time(paper_protocol):
    """Whole periods of the robot's clock, rounded (its jitter is not a skipped tick); the first
    state of a control is not counted, however old; a repeated state counts one period."""
    p = params(paper_protocol, P_GAP_MAX=0.015)
    ref = reference(n=8)
    ref[:, C.R_X] = np.arange(8) * 1e-3
    lp = Loop(p, ref)
    times, rows = [], []
    for k, elapsed in enumerate([0.5, 0.00297, 0.00304, 0.0, 0.0006, 0.001]):
        assert lp.tick(k, clocked(elapsed)) == C.RUNNING
        times.append(lp.log[k, C.L_T])
        rows.append(lp.log[k, C.L_XD])
    np.testing.assert_allclose(times, np.array([0, 3, 6, 7, 8, 9]) * 1e-3, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rows, ref[[0, 3, 6, 7, 7, 7], C.R_X])  # then the last row
    assert np.all(lp.events[:, sf.EV_COUNT] == 0)


def test_the_acceleration_estimate_divides_by_the_robots_time(paper_protocol):
    """Three periods between two states: q̈ = Δq̇ / 3 T_s."""
    p = params(paper_protocol, P_FILTER_ALPHA=1.0)
    lp = Loop(p, reference())
    s0 = clocked(0.0)
    lp.tick(0, s0)
    s1 = clocked(0.003)
    s1.dq[:] += [0.003, -0.006, 0.0015, 0.003, 0.0, -0.003, 0.006]
    lp.tick(1, s1)
    ext = M @ ((s1.dq - s0.dq) / 0.003) + s1.coriolis + s1.gravity - s1.tau_J
    f = np.linalg.solve(J @ J.T + 1e-9 * np.eye(6), J @ ext)[:3]
    np.testing.assert_allclose(lp.log[1, C.L_F:C.L_F + 3], f, rtol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_nonfinite_clock_counts_one_period_and_fades(paper_protocol, bad):
    p = params(paper_protocol, P_RAMP_TICKS=3, P_HOLD_TICKS=2)
    lp = Loop(p, reference())
    lp.tick(0, clocked(0.0))
    codes = [lp.tick(k, clocked(bad if k == 1 else 0.001)) for k in range(1, 7)]
    assert codes == [C.STOPPING] * 5 + [C.DONE]
    assert lp.mem[C.M_STOP_RULE] == sf.NONFINITE_STATE and lp.mem[C.M_STOP_TICK] == 1
    np.testing.assert_allclose(lp.log[:7, C.L_T], np.arange(7) * 1e-3, rtol=0, atol=1e-15)


def test_a_gap_in_the_robots_clock_stops_where_the_tip_is(paper_protocol):
    """A state later than the robot allows (P_GAP_MAX) begins a safe stop on that tick, with
    the gap against its limit; exactly the limit runs on; the stop's ramp and hold run on the
    robot's clock, towards the tip where the gap was seen."""
    p = params(paper_protocol, P_GAP_MAX=0.015, P_RAMP_TICKS=10, P_HOLD_TICKS=4)
    lp = Loop(p, reference(n=100))
    assert lp.tick(0, clocked(0.0)) == C.RUNNING
    assert lp.tick(1, clocked(0.015)) == C.RUNNING
    where = (0.01, 0.02, 0.031)
    assert lp.tick(2, clocked(0.0151, x=where)) == C.STOPPING
    assert lp.mem[C.M_STOP_RULE] == sf.TICK_GAP and lp.mem[C.M_STOP_TICK] == 2
    assert lp.mem[C.M_STOP_VALUE] == 0.0151 and lp.mem[C.M_STOP_LIMIT] == 0.015
    assert lp.tick(3, clocked(0.005, x=where)) == C.STOPPING  # 5 of the 10 ramp periods
    codes = [lp.tick(k, clocked(0.001, x=where)) for k in range(4, 14)]
    assert codes == [C.STOPPING] * 8 + [C.DONE] + [C.DONE]  # 14 periods after the stop
    np.testing.assert_allclose(lp.log[13, C.L_XD:C.L_XD + 3], where, rtol=0, atol=1e-15)
    # a robot that allows less than one period: the first late state stops
    lp = Loop(params(paper_protocol, P_GAP_MAX=0.0005), reference())
    assert lp.tick(0, clocked(0.0)) == C.RUNNING
    assert lp.tick(1, clocked(0.001)) == C.STOPPING
    assert lp.mem[C.M_STOP_RULE] == sf.TICK_GAP and lp.mem[C.M_STOP_VALUE] == 0.001


def test_the_first_command_starts_from_the_measured_torque(paper_protocol):
    """τ_J less gravity where the robot adds gravity itself, τ_J itself where the command
    carries it; a measured torque that is not a number (an overflow) starts from zero."""
    for gravity in (False, True):
        p = params(paper_protocol, gravity=gravity, P_DTAU_STEP=0.5)
        s = state()
        lp = Loop(p, reference())
        lp.tick(0, s)
        start = s.tau_J - (0.0 if gravity else s.gravity)
        asked = law(s, reference()[0], p, s.tip_rot, add_g=gravity)
        np.testing.assert_allclose(lp.tau, start + np.clip(asked - start, -0.5, 0.5), rtol=1e-12)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_a_measured_torque_that_overflows_is_not_a_starting_point(paper_protocol):
    p = params(paper_protocol, P_DTAU_STEP=0.5)
    s = state()
    s.tau_J[3], s.gravity[3] = 1e308, -1e308  # finite, but τ_J − g is not
    lp = Loop(p, reference())
    lp.tick(0, s)
    asked = law(s, reference()[0], p, s.tip_rot)
    assert np.isfinite(lp.tau[3]) and lp.tau[3] == pytest.approx(np.clip(asked[3], -0.5, 0.5))


def test_a_rate_limit_below_one_newton_metre_is_recorded(paper_protocol):
    """Asked 0.3 N·m more than the arm applies, allowed 0.1 per tick: limited and recorded."""
    p = params(paper_protocol, P_DTAU_STEP=0.1)
    s = state()
    asked = law(s, reference()[0], p, s.tip_rot)
    s.tau_J[:] = s.gravity + asked - [0.3, -0.2, 0.0, 0.05, 0.0, 0.0, 0.0]
    lp = Loop(p, reference())
    lp.tick(0, s)
    assert lp.events[sf.TORQUE_RATE, sf.EV_COUNT] == 1
    assert lp.events[sf.TORQUE_RATE, sf.EV_WORST] == pytest.approx(0.3 / 0.001)
    np.testing.assert_allclose(lp.tau - (s.tau_J - s.gravity), [0.1, -0.1, 0, 0.05, 0, 0, 0],
                               atol=1e-12)


def test_a_force_of_exactly_the_limit_is_inside(paper_protocol):
    p = params(paper_protocol, P_FILTER_ALPHA=1.0)
    s = state()
    s.tau_J[:] -= J.T @ [20.0, -15.0, 25.0, 0, 0, 0]  # some 36 N on the handle
    lp = Loop(p, reference())
    lp.tick(0, s)
    f = lp.log[0, C.L_F:C.L_F + 3]
    norm = np.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    assert 30.0 < norm < p[C.P_F_MAX]
    assert Loop(params(paper_protocol, P_FILTER_ALPHA=1.0, P_F_MAX=norm),
                reference()).tick(0, s) == C.RUNNING
    lp = Loop(params(paper_protocol, P_FILTER_ALPHA=1.0, P_F_MAX=np.nextafter(norm, 0.0)),
              reference())
    assert lp.tick(0, s) == C.STOPPING and lp.mem[C.M_STOP_RULE] == sf.FORCE_LIMIT
