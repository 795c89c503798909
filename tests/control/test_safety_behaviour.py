"""The safety layer's consequences in the closed loop, on an arm whose dynamics are known in
closed form (``analytic_arm``): the torque the law commands after a bounded error, tick by
tick; no event on an in-bounds writing; the values of the stop ramp; every workspace face; both
signs of every joint rule; faults of the robot and of the hand.

Every commanded torque of a trial is recomputed here from the logged state and targets (Eq. 2
with J = [I₆ | 0], then saturation, then the rate limit) and must match. No compiled code is
needed, so the mutation run executes the kernels as plain Python (``docs/mutation.md``); the
MuJoCo closed loop checks the same rules on the real arm model in ``test_safety.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.control import safety as sf
from teachingbot_cli.control.controller import (
    ControlSettings,
    run_guided_writing,
    run_transparent_writing,
)
from teachingbot_cli.control.reference import Reference
from teachingbot_cli.errors import DataError, TBError
from teachingbot_cli.robot.evaluate import ForcePulse
from tests.control.analytic_arm import AnalyticArm, FaultyArm, limits

HOME = np.array([0.0, 0.0, 0.03])


def settings(protocol, **safety) -> ControlSettings:
    base = ControlSettings.from_protocol(protocol)
    sa = {"stop_ramp_s": 0.04, "stop_hold_s": 0.02, **safety}  # short stops: short trials
    return ControlSettings(base.control, base.safety.model_copy(update=sa), base.impedance,
                           base.workspace_m)


def line(p0, p1, move_s, k=(800.0, 600.0, 1000.0), b=(60.0, 50.0, 70.0), hold_s=0.05,
         start_s=0.0, dt=0.001) -> Reference:
    """Rest at p0 (``start_s``), a minimum-jerk move to p1 over ``move_s``, rest (``hold_s``);
    with the reference acceleration."""
    n0, n1, n2 = round(start_s / dt), round(move_s / dt), round(hold_s / dt)
    u = np.linspace(0.0, 1.0, n1)
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    sd = (30 * u**2 - 60 * u**3 + 30 * u**4) / move_s
    sdd = (60 * u - 180 * u**2 + 120 * u**3) / move_s**2
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    x = np.vstack([np.tile(p0, (n0, 1)), p0 + np.outer(s, d), np.tile(p1, (n2, 1))])
    v = np.vstack([np.zeros((n0, 3)), np.outer(sd, d), np.zeros((n2, 3))])
    a = np.vstack([np.zeros((n0, 3)), np.outer(sdd, d), np.zeros((n2, 3))])
    n = len(x)
    return Reference(dt, x, v, np.tile(np.asarray(k, float), (n, 1)),
                     np.tile(np.asarray(b, float), (n, 1)), np.full(n, -1), a=a)


def hold(p, duration_s, k=(1000.0, 1000.0, 1000.0), b=(60.0, 60.0, 60.0)) -> Reference:
    return line(p, p, 0.001, k, b, hold_s=duration_s - 0.001)


def run(arm, ref, st, hand=None, start=None):
    arm.reset_to_tip(ref.x[0] if start is None else start)
    return run_guided_writing(arm, ref, hand, settings=st)


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


# ----------------------------------------------------------------------------- the law, recomputed
def expected_torque(g, ref, arm, st, stop_tick=None, unlimited=False):
    """τ per tick from the logs: ρ(F + m ẍ_d) + c (+ G), F = −K b(x − x_d) − B(ẋ − ẋ_d) with b
    the error bound, then saturation and the rate limit (joints 1–3; 4–7 carry c, G only)."""
    dt = arm.dt
    start = round(st.control.start_ramp_s / dt)
    e_max = st.safety.max_error_m
    step = min(st.safety.dtau_max_nm_s, arm.limits.dtau_max.min()) * dt
    tau_max = np.minimum(st.safety.tau_max_nm, arm.limits.tau_max)
    g_comp = 0.0 if arm.gravity_compensated else arm.g
    stop = g.stop.tick if stop_tick is None and g.stop is not None else stop_tick
    prev = np.zeros(7) if g.tau_start is None else g.tau_start.copy()  # what the arm applied
    out = np.empty((g.n, 7))
    for k in range(g.n):
        rho = smoothstep(k / start) if start > 0 else 1.0
        e = g.x[k] - g.x_d[k]
        n = np.linalg.norm(e)
        if n > e_max:
            e = e * (e_max / n)
        f = -g.stiffness[k] * e - g.damping[k] * (g.v[k] - g.v_d[k])
        running = stop is None or k < stop
        if running and st.control.inertia_feedforward:
            f = f + arm.mass * ref.a[min(k, ref.n - 1)]
        tau = arm.coriolis[:, :3] @ g.v[k] + g_comp
        tau[:3] += rho * f
        if unlimited:  # what the law asked for
            out[k] = tau
            continue
        tau = np.clip(tau, -tau_max, tau_max)
        tau = prev + np.clip(tau - prev, -step, step)
        out[k] = tau
        prev = tau
    return out


def assert_follows_the_law(g, ref, arm, st, stop_tick=None):
    np.testing.assert_allclose(g.tau, expected_torque(g, ref, arm, st, stop_tick), rtol=0,
                               atol=1e-7)
    np.testing.assert_allclose(np.array(arm.sent), g.tau, rtol=0, atol=0)  # what was sent


def assert_stop_ramp(g, st, arm):
    """From the stop tick k₀: x_h = (1 − s) x_d⁰ + s x_stop, ẋ_h = (1 − s) ẋ_d⁰,
    K_h = (1 − s) K⁰ + s K_min, B_h = (1 − s) B⁰ + s max(B_hold, B⁰), s = smoothstep over
    the ramp; held for stop_hold_s, then the trial ends."""
    k0 = g.stop.tick
    ramp = max(1, round(st.safety.stop_ramp_s / arm.dt))
    n_hold = round(st.safety.stop_hold_s / arm.dt)
    assert g.n == k0 + ramp + n_hold + 1
    j = np.arange(g.n - k0)
    s = smoothstep(j / ramp)[:, None]
    x0, v0, k_0, b0 = g.x_d[k0 - 1], g.v_d[k0 - 1], g.stiffness[k0 - 1], g.damping[k0 - 1]
    k_min = np.asarray(st.impedance.k_min)
    np.testing.assert_allclose(g.x_d[k0:], (1 - s) * x0 + s * g.x[k0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.v_d[k0:], (1 - s) * v0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.stiffness[k0:], (1 - s) * k_0 + s * k_min, rtol=1e-12)
    b_hold = np.maximum(st.safety.hold_damping_ns_m, b0)
    np.testing.assert_allclose(g.damping[k0:], (1 - s) * b0 + s * b_hold, rtol=1e-12)
    assert 0.0 < s[1, 0] < s[ramp - 1, 0] < 1.0 and s[ramp // 2, 0] == pytest.approx(0.5)


def assert_stopped(g, rule, value=None, limit=None):
    assert g.stop is not None and g.stop.rule == rule and g.stop.kind == "stop", g.events
    assert not g.completed and g.stop_reason == rule
    assert sum(e.kind == "stop" and e.rule == rule for e in g.events) == 1
    if value is not None:
        assert g.stop.value == pytest.approx(value, rel=1e-9, abs=1e-12)
    if limit is not None:
        assert g.stop.limit == limit


@pytest.fixture
def arm():
    c = np.zeros((7, 7))
    c[:, :3] = [[0.5, -0.2, 0.1], [0.3, 0.4, 0.0], [-0.2, 0.1, 0.6], [0.1, 0.0, 0.2],
                [0.0, 0.3, -0.1], [0.2, 0.0, 0.0], [-0.1, 0.2, 0.3]]
    return AnalyticArm(coriolis=c)  # c = C q̇: joints 1–3 (the tip's motion) load every joint


# ----------------------------------------------------------------------------- in bounds
def test_an_in_bounds_writing_records_no_event_and_follows_the_law(paper_protocol, arm):
    st = settings(paper_protocol)
    ref = line(HOME, HOME + [0.03, -0.02, -0.005], 0.3, hold_s=0.05, start_s=0.1)
    hand = ForcePulse([3.0, -4.0, 2.0], 0.12, 0.3)
    g = run(arm, ref, st, hand)
    assert g.completed and g.stop is None and g.stop_reason == "completed"
    assert g.events == []
    assert g.n == ref.n
    np.testing.assert_allclose(g.t, np.arange(ref.n) * arm.dt)
    assert_follows_the_law(g, ref, arm, st)
    np.testing.assert_array_equal(g.x_d, ref.x)
    np.testing.assert_array_equal(g.v_d, ref.v)
    np.testing.assert_array_equal(g.stiffness, ref.stiffness)
    np.testing.assert_array_equal(g.damping, ref.damping)
    np.testing.assert_allclose(g.hand_force, [hand.force(k * arm.dt, None, None)
                                              for k in range(ref.n)])
    assert arm.stopped
    np.testing.assert_allclose(g.x[-1], ref.x[-1], atol=2e-3)


def test_the_force_estimate_is_the_hand_force_low_passed(paper_protocol):
    """F̂_k = F̂_{k−1} + α (F_{k−1} − F̂_{k−1}), α = 1 − e^{−2π f_c T_s}: the hand's force of
    the previous tick (q̈ comes from consecutive q̇), in its direction and sign."""
    st = settings(paper_protocol)
    arm = AnalyticArm(gravity=[0.5, -0.8, 0.9, 0.0, 0.2, 0.0, 0.3], gravity_compensated=False)
    ref = hold(HOME, 0.25)
    push = np.array([-6.0, 2.5, -4.0])
    g = run(arm, ref, st, ForcePulse(push, 0.02, 0.2))
    assert g.completed and g.events == []
    alpha = 1 - np.exp(-2 * np.pi * st.control.force_filter_hz * arm.dt)
    f = np.zeros(3)
    want = []
    applied = [push if 0.02 <= k * arm.dt < 0.2 else np.zeros(3) for k in range(g.n)]
    for k in range(g.n):
        if k > 0:
            f = f + alpha * (applied[k - 1] - f)
        want.append(f.copy())
    np.testing.assert_allclose(g.force_est, want, rtol=1e-8, atol=1e-12)  # λ² = 1e-9 in (J Jᵀ + λ²I)
    assert np.sign(g.force_est[150]).tolist() == np.sign(push).tolist()


# ----------------------------------------------------------------------------- error bound
@pytest.mark.parametrize("jump", [(-0.04, 0.03, 0.0), (0.0, -0.03, 0.04)])
def test_the_error_the_law_sees_is_bounded_and_the_force_follows(paper_protocol, arm, jump):
    """x_d jumps 5 cm at tick 150: the law sees 2 cm along the same direction, so the force
    is K · 2 cm (not K · 5 cm) until the arm has caught up; recorded, and the trial goes on."""
    st = settings(paper_protocol)
    ref = hold(HOME, 0.5, k=(1000.0, 1000.0, 1000.0), b=(70.0, 70.0, 70.0))
    x = ref.x.copy()
    x[150:] += jump
    ref = Reference(ref.dt, x, ref.v, ref.stiffness, ref.damping, ref.stroke, a=ref.a)
    g = run(arm, ref, st)
    assert g.completed
    assert_follows_the_law(g, ref, arm, st)
    rules = {e.rule: e for e in g.events}
    assert set(rules) == {"tracking_error", "torque_rate"}
    err = rules["tracking_error"]
    dist = np.linalg.norm(g.x - g.x_d, axis=1)
    assert err.kind == "limit" and err.tick == 150 and err.limit == st.safety.max_error_m
    assert err.value == pytest.approx(dist.max()) and err.value == pytest.approx(0.05, abs=1e-4)
    assert err.count == int(np.sum(dist > st.safety.max_error_m)) > 10
    # the law's force right after the jump, before the rate limit: K · 2 cm along the jump
    f = -g.stiffness[150] * (g.x[150] - g.x_d[150]) * (0.02 / dist[150])
    np.testing.assert_allclose(np.linalg.norm(f), 20.0, rtol=1e-3)
    assert np.all(np.sign(f[np.abs(jump) > 0]) == np.sign(np.array(jump)[np.abs(jump) > 0]))
    rate = rules["torque_rate"]
    asked = np.abs(np.diff(np.vstack([np.zeros(7), g.tau]), axis=0)).max(axis=1)
    assert rate.tick == 150 and rate.limit == st.safety.dtau_max_nm_s
    assert rate.value > st.safety.dtau_max_nm_s
    assert asked.max() == pytest.approx(1.0)  # 1 N·m per tick: the command never jumps
    np.testing.assert_allclose(g.x[-1], HOME + jump, atol=2e-3)


# ----------------------------------------------------------------------------- stops
FACES = [(axis, side) for axis in range(3) for side in (0, 1)]


@pytest.mark.parametrize("axis, side", FACES)
def test_every_workspace_face_stops_the_trial(paper_protocol, arm, axis, side):
    st = settings(paper_protocol)
    half = [st.workspace_m[0] / 2 + st.safety.workspace_margin_m,
            st.workspace_m[1] / 2 + st.safety.workspace_margin_m]
    box = [-half[0], half[0], -half[1], half[1], st.safety.z_min_m, st.safety.z_max_m]
    face = box[2 * axis + side]
    out = 1.0 if side == 1 else -1.0
    p0, p1 = HOME.copy(), HOME.copy()
    p0[axis], p1[axis] = face - out * 0.005, face + out * 0.02
    ref = line(p0, p1, 0.1, k=(1000.0,) * 3, start_s=0.1, hold_s=0.1)
    g = run(arm, ref, st)
    k0 = g.stop.tick if g.stop else -1
    assert_stopped(g, "workspace", value=out * (g.x[k0, axis] - face), limit=0.0)
    assert out * (g.x[k0 - 1, axis] - face) <= 0.0 < out * (g.x[k0, axis] - face)
    assert_stop_ramp(g, st, arm)
    assert_follows_the_law(g, ref, arm, st)


def test_the_interaction_force_limit(paper_protocol, arm):
    st = settings(paper_protocol)
    push = np.array([-30.0, 25.0, -20.0])  # |F| = 43.9 N > 40 N
    g = run(arm, hold(HOME, 0.6), st, ForcePulse(push, 0.1, 1.0))
    f = np.linalg.norm(g.force_est, axis=1)
    k0 = g.stop.tick if g.stop else -1
    assert_stopped(g, "force_limit", value=f[k0], limit=st.safety.force_max_n)
    assert f[k0 - 1] <= st.safety.force_max_n < f[k0]
    assert_stop_ramp(g, st, arm)
    assert_follows_the_law(g, hold(HOME, 0.6), arm, st)


@pytest.mark.parametrize("axis, sign", [(0, 1.0), (1, -1.0), (2, 1.0)])
def test_joint_position_limit_both_sides(paper_protocol, axis, sign):
    """Joint limits ±0.1 and a 0.05 margin: joint `axis` (the tip's coordinate) may go 0.05."""
    arm = AnalyticArm(joint_limits=limits(q_lim=0.1))
    st = settings(paper_protocol)
    p1 = HOME.copy()
    p1[axis] = sign * 0.08
    ref = line(HOME * (axis != 2), p1, 0.2, start_s=0.1)
    g = run(arm, ref, st)
    k0 = g.stop.tick if g.stop else -1
    past = sign * g.x[k0, axis] - 0.05
    assert_stopped(g, "joint_position", value=past, limit=0.0)
    assert sign * g.x[k0 - 1, axis] - 0.05 <= 0.0 < past
    assert_stop_ramp(g, st, arm)


def test_joint_position_outside_at_the_start_stops_at_once(paper_protocol):
    """A stop in the very first tick holds where the tip is: no command came before it, so
    the blend starts from no impedance at the start position (not at the frame's origin)."""
    arm = AnalyticArm(joint_limits=limits(q_lim=0.1))
    st = settings(paper_protocol)
    start = np.array([0.02, -0.07, 0.03])
    g = run(arm, hold(start, 0.1), st)
    assert_stopped(g, "joint_position", value=0.02, limit=0.0)
    assert g.stop.tick == 0
    np.testing.assert_allclose(g.x_d, np.tile(start, (g.n, 1)), atol=1e-12)
    np.testing.assert_allclose(g.x, np.tile(start, (g.n, 1)), atol=1e-9)  # nothing pulls it
    np.testing.assert_allclose(g.tau, 0.0, atol=1e-9)
    ramp = round(st.safety.stop_ramp_s / arm.dt)
    s = smoothstep(np.arange(g.n) / ramp)[:, None]
    np.testing.assert_allclose(g.stiffness, s * np.asarray(st.impedance.k_min), rtol=1e-12)
    np.testing.assert_allclose(g.damping, s * np.full(3, st.safety.hold_damping_ns_m), rtol=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_joint_velocity_limit_both_signs(paper_protocol, arm, sign):
    st = settings(paper_protocol, dq_max_rad_s=(0.1,) * 7)
    ref = line(HOME, HOME + [sign * 0.03, 0.0, 0.0], 0.15, start_s=0.1)
    g = run(arm, ref, st)
    ratio = np.abs(g.v).max(axis=1) / 0.1
    k0 = g.stop.tick if g.stop else -1
    assert_stopped(g, "joint_velocity", value=ratio[k0], limit=1.0)
    assert ratio[k0 - 1] <= 1.0 < ratio[k0]
    assert_stop_ramp(g, st, arm)


def test_joint_velocity_limit_is_the_smaller_of_the_protocols_and_the_robots(paper_protocol):
    arm = AnalyticArm(joint_limits=limits(dq_max=0.1))
    st = settings(paper_protocol)  # the protocol allows 2.1 rad/s; this robot 0.1
    g = run(arm, line(HOME, HOME + [0.0, 0.03, 0.0], 0.15, start_s=0.1), st)
    assert_stopped(g, "joint_velocity")


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_torque_held_at_its_limit_too_long_stops(paper_protocol, sign):
    arm = AnalyticArm()
    st = settings(paper_protocol, tau_max_nm=(0.3,) * 7, max_saturation_s=0.05)
    ref = hold(HOME, 0.6)
    g = run(arm, ref, st, ForcePulse([sign * 8.0, 0.0, 0.0], 0.12, 2.0))
    assert_stopped(g, "torque_limit", limit=0.3)  # against the joint's τ_max
    at_limit = np.isclose(np.abs(g.tau[:, 0]), 0.3, rtol=0, atol=1e-12)
    first = int(np.argmax(at_limit))
    assert g.stop.tick == first + 50  # the 51st saturated tick in a row
    assert np.all(at_limit[first:g.stop.tick + 1])
    assert np.all(sign * g.tau[first:g.stop.tick + 1, 0] < 0)  # it resisted the push
    assert np.all(np.abs(g.tau) <= 0.3 + 1e-12)
    asked = np.abs(expected_torque(g, ref, arm, st, unlimited=True)[g.stop.tick]).max()
    assert g.stop.value == pytest.approx(asked, rel=1e-9) and g.stop.value > 0.3
    assert g.stop.count > 51
    assert_follows_the_law(g, ref, arm, st)
    assert_stop_ramp(g, st, arm)  # rule 0 stops like any other


def test_a_torque_limit_held_briefly_is_only_recorded(paper_protocol):
    """Two stretches at the limit shorter than max_saturation_s, longer together: recorded,
    no stop (the count starts again after a tick within the limit)."""
    arm = AnalyticArm()
    st = settings(paper_protocol, tau_max_nm=(3.0,) * 7, max_saturation_s=0.04)
    ref = hold(HOME, 0.7)
    x = ref.x.copy()
    x[100:, 0] += 0.006
    x[350:, 0] -= 0.006
    ref = Reference(ref.dt, x, ref.v, ref.stiffness, ref.damping, ref.stroke, a=ref.a)
    g = run(arm, ref, st)
    assert g.completed
    asked = np.abs(expected_torque(g, ref, arm, st, unlimited=True)).max(axis=1)
    over = asked > 3.0
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], over.astype(int), [0]]))))[::2]
    assert over.sum() > 40 and runs.max() <= 40 and len(runs) >= 2
    sat = [e for e in g.events if e.rule == "torque_limit"]
    assert len(sat) == 1 and sat[0].kind == "limit" and sat[0].count == over.sum()
    assert sat[0].tick == int(np.argmax(over)) and sat[0].value == pytest.approx(asked.max())
    assert sat[0].limit == 3.0
    assert_follows_the_law(g, ref, arm, st)


# ----------------------------------------------------------------------------- limits
@pytest.mark.parametrize("k, value, limit", [
    ((5000.0, 700.0, 700.0), 5000.0, 1200.0),
    ((700.0, 0.0, 700.0), 0.0, 200.0),        # K = 0 is clamped up to K_min, and recorded
    ((1300.0, 700.0, 50.0), 50.0, 200.0),     # 150 under on z beats 100 over on x
])
def test_the_stiffness_clamp_acts_and_is_recorded(paper_protocol, arm, k, value, limit):
    st = settings(paper_protocol)
    ref = hold(HOME, 0.2, k=k)
    g = run(arm, ref, st)
    assert g.completed
    clamp = [e for e in g.events if e.rule == "stiffness_clamp"]
    assert len(clamp) == 1
    c = clamp[0]
    assert (c.kind, c.tick, c.count, c.value, c.limit, c.unit) == \
        ("limit", 0, ref.n, value, limit, "N/m")
    np.testing.assert_array_equal(
        g.stiffness, np.tile(np.clip(k, st.impedance.k_min, st.impedance.k_max), (ref.n, 1)))
    assert_follows_the_law(g, ref, arm, st)


# ----------------------------------------------------------------------------- non-finite
@pytest.mark.parametrize("field, value", [("x", np.nan), ("v", np.inf), ("stiffness", np.nan),
                                          ("damping", -1.0), ("damping", np.nan)])
def test_a_nonfinite_or_negative_command_stops_from_the_last_good_one(paper_protocol, arm,
                                                                      field, value):
    st = settings(paper_protocol)
    ref = line(HOME, HOME + [0.02, 0.01, 0.0], 0.2, start_s=0.1)
    arrays = {f: getattr(ref, f).copy() for f in ("x", "v", "stiffness", "damping")}
    arrays[field][150, 1] = value
    bad = Reference(ref.dt, arrays["x"], arrays["v"], arrays["stiffness"], arrays["damping"],
                    ref.stroke, a=ref.a)
    g = run(arm, bad, st)
    assert_stopped(g, "nonfinite_command")
    assert g.stop.tick == 150 and np.isnan(g.stop.value)
    assert_stop_ramp(g, st, arm)
    assert_follows_the_law(g, ref, arm, st)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_a_nonfinite_torque_fades_to_the_compensation_torque(paper_protocol):
    arm = AnalyticArm(gravity=[0.5, -0.8, 0.9, 0.0, 0.2, 0.0, 0.3], gravity_compensated=False)
    st = settings(paper_protocol)
    ref = hold(HOME, 0.3)
    a = ref.a.copy()
    a[150, 0] = 1e308  # finite, but M ẍ_d overflows
    g = run(arm, Reference(ref.dt, ref.x, ref.v, ref.stiffness, ref.damping, ref.stroke, a=a),
            st, ForcePulse([6.0, 0.0, 0.0], 0.05, 1.0))
    assert_stopped(g, "nonfinite_command")
    assert g.stop.tick == 150
    assert_fades(g, arm, 150, st, logged_from=151)  # tick 150 still logs its law


def assert_fades(g, arm, k0, st, logged_from=None):
    """From k₀ the torque moves to the compensation torque at the rate limit, and the log shows
    the hold point with zero reference velocity, stiffness and damping."""
    comp = 0.0 if arm.gravity_compensated else arm.g
    comp = comp + np.zeros(7)
    prev = g.tau[k0 - 1]
    for k in range(k0, g.n):
        want = prev + np.clip(comp - prev, -1.0, 1.0)
        np.testing.assert_allclose(g.tau[k], want, rtol=0, atol=1e-12)
        prev = want
    np.testing.assert_allclose(g.tau[-1], comp, atol=1e-12)
    np.testing.assert_allclose(g.t, np.arange(g.n) * arm.dt, rtol=0, atol=1e-12)
    assert np.abs(g.tau[k0 - 1] - comp).max() > 3.0  # there was something to fade
    k1 = k0 if logged_from is None else logged_from
    assert np.all(g.v_d[k1:] == 0) and np.all(g.stiffness[k1:] == 0)
    assert np.all(g.damping[k1:] == 0)
    ramp = max(1, round(st.safety.stop_ramp_s / arm.dt))
    assert g.n == k0 + ramp + round(st.safety.stop_hold_s / arm.dt) + 1


@pytest.mark.parametrize("compensated", [True, False])
def test_a_nonfinite_state_fades_the_torque(paper_protocol, compensated):
    arm = FaultyArm(150, "nan", gravity=[0.5, -0.8, 0.9, 0.0, 0.2, 0.0, 0.3],
                    gravity_compensated=compensated)
    st = settings(paper_protocol)
    g = run(arm, hold(HOME, 0.3), st, ForcePulse([-6.0, 0.0, 0.0], 0.05, 1.0))
    assert_stopped(g, "nonfinite_state")
    assert g.stop.tick == 150
    assert_fades(g, arm, 150, st)
    np.testing.assert_allclose(g.x_d[150:], np.tile(g.x[150], (g.n - 150, 1)))  # x was finite


def test_a_nonfinite_tip_position_holds_the_last_good_target(paper_protocol):
    class NanTip(FaultyArm):
        def read(self):
            if len(self.sent) >= self.at:
                self.state.tip_pos[1] = np.nan
            return self.state

    arm = NanTip(150, "tip")
    st = settings(paper_protocol)
    ref = line(HOME, HOME + [0.0, 0.02, 0.0], 0.2, start_s=0.05)
    g = run(arm, ref, st, ForcePulse([0.0, 0.0, 5.0], 0.05, 1.0))
    assert_stopped(g, "nonfinite_state")
    np.testing.assert_array_equal(g.x_d[150:], np.tile(ref.x[149], (g.n - 150, 1)))


def test_a_nonfinite_state_during_a_stop_keeps_the_stops_reason(paper_protocol):
    st = settings(paper_protocol, stop_ramp_s=0.1)
    half = st.workspace_m[0] / 2 + st.safety.workspace_margin_m
    ref = line([half - 0.005, 0.0, 0.03], [half + 0.02, 0.0, 0.03], 0.1, start_s=0.1)

    class LateNan(AnalyticArm):
        at = None

        def read(self):
            if self.at is not None and len(self.sent) >= self.at:
                self.state.q[6] = np.nan
            return self.state

    first = run(AnalyticArm(), ref, st)
    arm = LateNan()
    arm.at = first.stop.tick + 30  # within the 100-tick stop ramp
    g = run(arm, ref, st)
    assert g.stop.rule == "workspace"
    assert {e.rule for e in g.events} >= {"workspace", "nonfinite_state"}
    assert g.stop.tick == arm.at  # the fade starts its own ramp and hold
    assert g.n == arm.at + 100 + round(st.safety.stop_hold_s / arm.dt) + 1


# ----------------------------------------------------------------------------- faults
def test_a_robot_fault_ends_the_trial_at_once(paper_protocol):
    arm = FaultyArm(100, "raise")
    st = settings(paper_protocol)
    g = run(arm, hold(HOME, 0.3), st)
    assert_stopped(g, "robot_fault")
    assert g.stop.tick == 100 and g.n == 101 and arm.stopped
    assert "communication_constraints_violation" in g.stop.message
    assert np.isnan(g.stop.value) and np.isnan(g.stop.limit)


def test_a_robot_that_cannot_report_its_state(paper_protocol):
    class Dead(AnalyticArm):
        def read(self):
            raise OSError("no connection")

    g = run_guided_writing(Dead(), hold(HOME, 0.1), settings=settings(paper_protocol))
    assert g.stop.rule == "robot_fault" and g.n == 0 and "no connection" in g.stop.message
    assert g.events == [g.stop]


class BrokenHand(ForcePulse):
    def force(self, t, x, v):
        if t >= 0.1:
            raise ValueError("the learner model failed")
        return super().force(t, x, v)


class BadShapeHand(ForcePulse):
    def force(self, t, x, v):
        return np.zeros(2) if t >= 0.1 else super().force(t, x, v)


@pytest.mark.parametrize("hand, text", [(BrokenHand, "the learner model failed"),
                                        (BadShapeHand, "shape (2,)")])
def test_a_hand_fault_is_a_recorded_stop(paper_protocol, hand, text):
    arm = AnalyticArm()
    st = settings(paper_protocol)
    g = run(arm, hold(HOME, 0.4), st, hand([0.0, 3.0, 0.0], 0.0, 1.0))
    assert_stopped(g, "hand_fault")
    assert g.stop.tick == 100 and text in g.stop.message
    np.testing.assert_array_equal(arm.hand, 0.0)  # the hand's force is withdrawn
    np.testing.assert_array_equal(g.hand_force[101:], 0.0)
    assert_stop_ramp(g, st, arm)


# ----------------------------------------------------------------------------- transparent
def test_transparent_writing_leaves_the_arm_free_and_keeps_the_rules(paper_protocol):
    arm = AnalyticArm()
    st = settings(paper_protocol)
    arm.reset_to_tip(HOME)
    f = np.array([0.0, 4.0, 0.0])
    g = run_transparent_writing(arm, 0.8, ForcePulse(f, 0.0, 1.0), settings=st)
    k0 = g.stop.tick if g.stop else -1
    assert_stopped(g, "workspace")  # pushed out of the box at 2 m/s²
    assert np.all(g.stiffness[:k0] == 0) and np.all(g.damping[:k0] == 0)
    np.testing.assert_array_equal(g.x_d[:k0], g.x[:k0])
    np.testing.assert_array_equal(g.v_d[:k0], g.v[:k0])
    np.testing.assert_allclose(g.tau[:k0], 0.0, atol=1e-8)  # the law's share is zero
    # free motion under the hand: y(t) = ½ (F/m) t² (semi-implicit Euler: ½ a T² k (k + 1))
    k = np.arange(1, k0)
    np.testing.assert_allclose(g.x[1:k0, 1], 0.5 * 2.0 * arm.dt**2 * k * (k + 1), rtol=1e-9)
    assert_stop_ramp(g, st, arm)


def test_transparent_writing_of_a_duration(paper_protocol):
    arm = AnalyticArm()
    st = settings(paper_protocol)
    arm.reset_to_tip(HOME)
    g = run_transparent_writing(arm, 0.05, settings=st)
    assert g.completed and g.n == 50 and g.events == []
    with pytest.raises(TBError, match="duration"):
        run_transparent_writing(arm, 0.0, settings=st)


# ----------------------------------------------------------------------------- refusals
def test_bad_arguments_are_refused_before_any_torque(paper_protocol):
    st = settings(paper_protocol)
    arm = AnalyticArm(dt=0.002)
    ref = hold(HOME, 0.1)
    with pytest.raises(TBError, match="0.001 s but the robot ticks every 0.002 s"):
        run_guided_writing(arm, ref, settings=st)
    with pytest.raises(TBError, match=r"period_s = 0.001"):
        run_guided_writing(arm, Reference(0.002, ref.x, ref.v, ref.stiffness, ref.damping,
                                          ref.stroke), settings=st)
    arm = AnalyticArm()
    bad = Reference(ref.dt, ref.x[:, :2], ref.v, ref.stiffness, ref.damping, ref.stroke)
    with pytest.raises(DataError, match=r"reference.x has shape \(100, 2\), expected \(100, 3\)"):
        run_guided_writing(arm, bad, settings=st)
    empty = Reference(ref.dt, np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                      np.zeros((0, 3)), np.zeros(0))
    with pytest.raises(DataError, match="empty"):
        run_guided_writing(arm, empty, settings=st)
    assert arm.sent == []


def test_the_rules_are_the_stricter_of_the_protocols_and_the_robots(paper_protocol):
    st = settings(paper_protocol, dtau_max_nm_s=600.0)
    arm = AnalyticArm(joint_limits=limits(tau_max=(50.0,) * 7))
    p = st.parameters(arm, np.zeros(7), False)
    from teachingbot_cli.control import controller as C

    assert p[C.P_DTAU_STEP] == pytest.approx(0.6)
    assert p[C.P_DTAU_MAX] == 600.0
    np.testing.assert_array_equal(p[C.P_TAU_MAX:C.P_TAU_MAX + 7], [50.0] * 4 + [12.0] * 3)
    arm = AnalyticArm(joint_limits=limits(dtau_max=300.0))
    assert st.parameters(arm, np.zeros(7), False)[C.P_DTAU_STEP] == pytest.approx(0.3)
    sa = st.safety
    half_x = st.workspace_m[0] / 2 + sa.workspace_margin_m
    half_y = st.workspace_m[1] / 2 + sa.workspace_margin_m
    np.testing.assert_allclose(p[C.P_BOX:C.P_BOX + 6],
                               [-half_x, half_x, -half_y, half_y, sa.z_min_m, sa.z_max_m])
    assert p[C.P_RAMP_TICKS] == 40 and p[C.P_HOLD_TICKS] == 20 and p[C.P_SAT_TICKS] == 100
    assert p[C.P_START_TICKS] == 100 and p[C.P_TRANSPARENT] == 0.0
    assert p[C.P_ADD_GRAVITY] == 0.0
    q = st.parameters(AnalyticArm(gravity_compensated=False), np.zeros(7), True)
    assert q[C.P_ADD_GRAVITY] == 1.0 and q[C.P_TRANSPARENT] == 1.0
    np.testing.assert_array_equal(p[C.P_K_MIN:C.P_K_MIN + 3], st.impedance.k_min)
    np.testing.assert_array_equal(p[C.P_K_MAX:C.P_K_MAX + 3], st.impedance.k_max)


def test_timed_ticks(paper_protocol):
    arm = AnalyticArm()
    arm.reset_to_tip(HOME)
    g = run_guided_writing(arm, hold(HOME, 0.02), settings=settings(paper_protocol),
                           time_ticks=True)
    assert g.compute_us is not None and len(g.compute_us) == g.n == 20
    assert np.all(g.compute_us > 0)


def test_events_of_a_trial_count_and_order(paper_protocol, arm):
    """Limits that acted are listed with the stop, by first tick; a rule is one event."""
    st = settings(paper_protocol)
    ref = hold(HOME, 0.4, k=(5000.0, 700.0, 700.0))
    x = ref.x.copy()
    x[200:, 0] += 0.05
    ref = Reference(ref.dt, x, ref.v, ref.stiffness, ref.damping, ref.stroke, a=ref.a)
    g = run(arm, ref, st)
    assert [(e.rule, e.tick) for e in g.events] == \
        [("stiffness_clamp", 0), ("torque_rate", 200), ("tracking_error", 200)]
    assert g.completed and all(e.kind == "limit" for e in g.events)
    assert sf.RULES[sf.RULE_CODES[g.events[0].rule]][1] == "limit"
