"""Each safety rule of the 1 kHz path on its own, against values worked out by hand: every
workspace face and joint, both signs, the edges of each bound, and what gets recorded.

The closed-loop consequences (the force after a bounded error, the stop ramp, the events of a
trial) are in ``test_safety_behaviour.py``; both files need no compiled code, so the mutation
run can execute the kernels as plain Python (``docs/mutation.md``).
"""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.control import safety as sf

BOX = np.array([-0.2, 0.2, -0.1, 0.3, -0.01, 0.15])
INSIDE = np.array([0.05, 0.1, 0.02])
FACES = [(axis, side) for axis in range(3) for side in (0, 1)]


# ----------------------------------------------------------------------------- workspace box
@pytest.mark.parametrize("axis, side", FACES)
def test_box_violation_on_every_face(axis, side):
    """Past a face by 7 mm: +0.007 whichever face; 3 mm inside it: −0.003 (the nearest face
    decides when all are farther)."""
    bound = BOX[2 * axis + side]
    outward = 1.0 if side == 1 else -1.0
    x = INSIDE.copy()
    x[axis] = bound + outward * 0.007
    assert sf.box_violation(x, BOX) == pytest.approx(0.007)
    x[axis] = bound - outward * 0.003
    assert sf.box_violation(x, BOX) == pytest.approx(-0.003)


def test_box_violation_inside_is_the_distance_to_the_nearest_face():
    # distances to the faces: x 0.25 / 0.15, y 0.2 / 0.2, z 0.03 / 0.13 → nearest 0.03 (z low)
    assert sf.box_violation(INSIDE, BOX) == pytest.approx(-0.03)
    assert sf.box_violation(np.array([0.0, 0.1, 0.07]), BOX) == pytest.approx(-0.08)


def test_box_violation_takes_the_worst_axis():
    x = np.array([0.23, -0.105, 0.02])  # 30 mm past x_hi, 5 mm past y_lo
    assert sf.box_violation(x, BOX) == pytest.approx(0.03)
    x = np.array([-0.201, 0.31, 0.2])  # 1 mm past x_lo, 10 mm past y_hi, 50 mm past z_hi
    assert sf.box_violation(x, BOX) == pytest.approx(0.05)


# ----------------------------------------------------------------------------- joints
Q_MIN = np.array([-2.0, -1.5, -2.5, -3.0, -2.8, 0.5, -2.9])
Q_MAX = np.array([2.0, 1.5, 2.5, -0.1, 2.8, 3.7, 2.9])


@pytest.mark.parametrize("joint", range(7))
@pytest.mark.parametrize("side", ["min", "max"])
def test_joint_position_violation_on_every_joint_and_side(joint, side):
    q = (Q_MIN + Q_MAX) / 2
    margin = 0.05
    if side == "min":
        q[joint] = Q_MIN[joint] + margin - 0.02  # 2 cm rad past the margin
    else:
        q[joint] = Q_MAX[joint] - margin + 0.02
    assert sf.joint_position_violation(q, Q_MIN, Q_MAX, margin) == pytest.approx(0.02)
    q[joint] += 0.03 if side == "min" else -0.03  # now 1 cm rad inside the margin
    v = sf.joint_position_violation(q, Q_MIN, Q_MAX, margin)
    assert v == pytest.approx(-0.01)


def test_joint_position_violation_is_the_worst_joint():
    q = (Q_MIN + Q_MAX) / 2
    q[1] = Q_MAX[1] - 0.01      # 0.04 past the 0.05 margin
    q[5] = Q_MIN[5] + 0.06      # 0.01 inside it
    assert sf.joint_position_violation(q, Q_MIN, Q_MAX, 0.05) == pytest.approx(0.04)
    mid = (Q_MIN + Q_MAX) / 2
    half = (Q_MAX - Q_MIN) / 2
    assert sf.joint_position_violation(mid, Q_MIN, Q_MAX, 0.0) == pytest.approx(-half.min())


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_joint_velocity_ratio_both_signs(sign):
    dq_max = np.array([2.0, 2.0, 2.0, 2.0, 4.0, 4.0, 4.0])
    dq = np.array([0.5, -1.0, 0.2, 0.0, 1.0, -2.0, 0.4]) * sign
    assert sf.joint_velocity_ratio(dq, dq_max) == pytest.approx(0.5)
    dq[4] = 6.0 * sign  # 1.5 × its limit
    assert sf.joint_velocity_ratio(dq, dq_max) == pytest.approx(1.5)
    assert sf.joint_velocity_ratio(np.zeros(7), dq_max) == 0.0


# ----------------------------------------------------------------------------- torque
TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])


def test_saturate_clips_both_signs_and_reports_the_worst_request_and_its_limit():
    tau = np.array([90.0, -100.0, 10.0, -87.0, 12.0, -13.0, 0.5])
    worst, limit = sf.saturate(tau, TAU_MAX)
    np.testing.assert_array_equal(tau, [87.0, -87.0, 10.0, -87.0, 12.0, -12.0, 0.5])
    assert (worst, limit) == (100.0, 87.0)
    tau = np.array([0.0, 0.0, 0.0, 0.0, 12.5, 0.0, 0.0])
    assert sf.saturate(tau, TAU_MAX) == (12.5, 12.0) and tau[4] == 12.0
    tau = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -12.25, 0.0])
    assert sf.saturate(tau, TAU_MAX) == (12.25, 12.0) and tau[5] == -12.0
    # the limit is the worst joint's, whichever sign and order: 20 N·m on a 12 N·m wrist joint
    # beats 88 N·m on an 87 N·m shoulder joint only when it asks for more
    tau = np.array([88.0, 0.0, 0.0, 0.0, 0.0, 0.0, -90.0])
    assert sf.saturate(tau, TAU_MAX) == (90.0, 12.0)
    tau = np.array([0.0, -95.0, 0.0, 0.0, 40.0, 0.0, 0.0])
    assert sf.saturate(tau, TAU_MAX) == (95.0, 87.0)
    tau = np.array([0.0, 0.0, 0.0, -95.0, 95.0, 0.0, 0.0])  # a tie: the first joint's
    assert sf.saturate(tau, TAU_MAX) == (95.0, 87.0)
    tau = np.array([0.0, 0.0, 0.0, 95.0, -95.0, 0.0, 0.0])  # the same tie, signs swapped
    assert sf.saturate(tau, TAU_MAX) == (95.0, 87.0)


def test_saturate_leaves_torques_at_or_inside_the_limit_alone():
    tau = np.array([87.0, -87.0, 0.0, 50.0, -12.0, 12.0, 3.0])
    before = tau.copy()
    assert sf.saturate(tau, TAU_MAX) == (0.0, 0.0)
    np.testing.assert_array_equal(tau, before)


def test_rate_limit_both_signs():
    prev = np.array([1.0, 1.0, -2.0, 0.0, 5.0, -5.0, 0.0])
    tau = np.array([3.0, -0.5, -2.5, 0.0, 5.9, -7.0, 1.0])
    worst = sf.rate_limit(tau, prev, 1.0)
    np.testing.assert_allclose(tau, [2.0, 0.0, -2.5, 0.0, 5.9, -6.0, 1.0])
    assert worst == pytest.approx(2.0)  # joint 1 asked for +2 (joint 6 for −2, not larger)
    tau = np.array([1.0, -0.75, -2.0, 0.0, 5.0, -5.0, 0.0])
    assert sf.rate_limit(tau, prev, 1.0) == pytest.approx(1.75)  # a fall of 1.75 on joint 2
    np.testing.assert_allclose(tau[1], 0.0)


def test_rate_limit_leaves_steps_at_or_inside_the_limit_alone():
    prev = np.zeros(7)
    tau = np.array([1.0, -1.0, 0.5, -0.5, 0.0, 0.999, -0.999])
    before = tau.copy()
    assert sf.rate_limit(tau, prev, 1.0) == 0.0
    np.testing.assert_array_equal(tau, before)


# ----------------------------------------------------------------------------- impedance bounds
K_MIN = np.array([200.0, 200.0, 100.0])
K_MAX = np.array([1200.0, 1200.0, 1500.0])


def test_clamp_stiffness_within_bounds_changes_nothing():
    out = np.zeros(3)
    k = np.array([200.0, 1200.0, 700.0])  # the bounds themselves are inside
    assert sf.clamp_stiffness(k, K_MIN, K_MAX, out) == -1
    np.testing.assert_array_equal(out, k)


@pytest.mark.parametrize("k, axis, clamped", [
    ([1300.0, 150.0, 700.0], 0, [1200.0, 200.0, 700.0]),   # +100 over K_max on x, −50 on y
    ([1250.0, 20.0, 1500.0], 1, [1200.0, 200.0, 1500.0]),  # +50 on x, −180 under K_min on y
    ([700.0, 700.0, 50.0], 2, [700.0, 700.0, 100.0]),      # z under its own K_min (100)
    ([100.0, 1400.0, 700.0], 1, [200.0, 1200.0, 700.0]),   # −100 on x, then +200 on y
    ([0.0, 1210.0, 700.0], 0, [200.0, 1200.0, 700.0]),     # −200 on x (K = 0), then +10 on y
    ([700.0, 1000.0, 1600.0], 2, [700.0, 1000.0, 1500.0]),  # z over its own K_max (1500)
    ([250.0, 1250.0, 50.0], 1, [250.0, 1200.0, 100.0]),    # +50 on y, −50 on z: the first
    ([1200.5, 700.0, 700.0], 0, [1200.0, 700.0, 700.0]),   # half a N/m over is a clamp too
    ([700.0, 199.75, 700.0], 1, [700.0, 200.0, 700.0]),
])
def test_clamp_stiffness_clamps_both_ways_and_names_the_axis_clamped_most(k, axis, clamped):
    out = np.zeros(3)
    assert sf.clamp_stiffness(np.array(k), K_MIN, K_MAX, out) == axis
    np.testing.assert_array_equal(out, clamped)


def test_clamp_stiffness_passes_nan_through_for_the_finite_check():
    out = np.zeros(3)
    assert sf.clamp_stiffness(np.array([np.nan, 700.0, 700.0]), K_MIN, K_MAX, out) == -1
    assert np.isnan(out[0]) and out[1] == 700.0


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_bound_error_scales_the_vector_keeping_its_direction(sign):
    e = sign * np.array([0.03, 0.04, 0.0])  # |e| = 5 cm
    n = sf.bound_error(e, 0.02)
    assert n == pytest.approx(0.05)
    np.testing.assert_allclose(e, sign * np.array([0.012, 0.016, 0.0]))
    e = sign * np.array([0.0, 0.0, 0.1])
    assert sf.bound_error(e, 0.02) == pytest.approx(0.1)
    np.testing.assert_allclose(e, [0.0, 0.0, sign * 0.02])


def test_bound_error_leaves_errors_at_or_inside_the_bound_alone():
    e = np.array([0.012, -0.016, 0.0])  # exactly 2 cm
    assert sf.bound_error(e, 0.02) == pytest.approx(0.02)
    np.testing.assert_array_equal(e, [0.012, -0.016, 0.0])
    e = np.array([0.001, 0.002, -0.002])
    assert sf.bound_error(e, 0.02) == pytest.approx(0.003)
    np.testing.assert_array_equal(e, [0.001, 0.002, -0.002])


# ----------------------------------------------------------------------------- ramps, checks
def test_smoothstep_values():
    assert sf.smoothstep(-0.5) == 0.0 and sf.smoothstep(0.0) == 0.0
    assert sf.smoothstep(1.0) == 1.0 and sf.smoothstep(3.0) == 1.0
    for u in (0.1, 0.25, 0.5, 0.8, 0.999):
        assert sf.smoothstep(u) == pytest.approx(3 * u**2 - 2 * u**3, rel=1e-15)
    assert sf.smoothstep(0.5) == 0.5


def test_all_finite():
    assert sf.all_finite(np.zeros(4))
    assert sf.all_finite(np.zeros((2, 3)))
    for bad in (np.nan, np.inf, -np.inf):
        a = np.ones((2, 3))
        a[1, 2] = bad
        assert not sf.all_finite(a)
        b = np.ones(5)
        b[0] = bad
        assert not sf.all_finite(b)


# ----------------------------------------------------------------------------- the event table
def test_record_keeps_count_first_tick_and_the_worst_value_by_magnitude():
    t = sf.new_event_table()
    assert t.shape == (sf.N_RULES, 4)
    assert np.all(t[:, sf.EV_COUNT] == 0) and np.all(t[:, sf.EV_FIRST] == -1)
    assert np.all(np.isnan(t[:, sf.EV_WORST])) and np.all(np.isnan(t[:, sf.EV_LIMIT]))
    sf.record(t, sf.STIFFNESS_CLAMP, 7, 1300.0, 1200.0)
    sf.record(t, sf.STIFFNESS_CLAMP, 8, -1400.0, 1100.0)  # larger magnitude: new worst
    sf.record(t, sf.STIFFNESS_CLAMP, 9, 1350.0, 1000.0)   # smaller: kept
    sf.record(t, sf.STIFFNESS_CLAMP, 10, 1400.0, 900.0)   # equal magnitude: kept
    row = t[sf.STIFFNESS_CLAMP]
    assert row[sf.EV_COUNT] == 4 and row[sf.EV_FIRST] == 7
    assert row[sf.EV_WORST] == -1400.0 and row[sf.EV_LIMIT] == 1100.0
    others = np.delete(t, sf.STIFFNESS_CLAMP, axis=0)
    assert np.all(others[:, sf.EV_COUNT] == 0)


def test_events_from_table():
    t = sf.new_event_table()
    sf.record(t, sf.TORQUE_RATE, 40, 2500.0, 1000.0)
    sf.record(t, sf.TORQUE_RATE, 41, 1500.0, 1000.0)
    sf.record(t, sf.TRACKING_ERROR, 12, 0.05, 0.02)
    events = sf.events_from_table(t, 0.001, sf.WORKSPACE, 90, 0.004, 0.0, "ignored")
    assert [e.rule for e in events] == ["tracking_error", "torque_rate", "workspace"]  # by tick
    err, rate, stop = events
    assert (err.kind, err.tick, err.t, err.count) == ("limit", 12, 0.012, 1)
    assert (err.value, err.limit, err.unit, err.message) == (0.05, 0.02, "m", "")
    assert (rate.count, rate.tick, rate.value, rate.unit) == (2, 40, 2500.0, "N·m/s")
    assert (stop.kind, stop.tick, stop.count, stop.value, stop.limit) == ("stop", 90, 1, 0.004, 0.0)
    assert stop.message == "ignored" and stop.t == pytest.approx(0.09)
    assert all(isinstance(e.value, float) and isinstance(e.tick, int) for e in events)


def test_a_limit_rule_that_stops_is_reported_as_the_stop():
    t = sf.new_event_table()
    for k in range(5, 12):
        sf.record(t, sf.TORQUE_LIMIT, k, 90.0 + k, 0.0)
    events = sf.events_from_table(t, 0.002, sf.TORQUE_LIMIT, 11, 101.0, 87.0, "held too long")
    assert len(events) == 1
    e = events[0]
    assert (e.rule, e.kind, e.tick, e.count, e.value, e.limit) == \
        ("torque_limit", "stop", 11, 7, 101.0, 87.0)
    assert e.t == pytest.approx(0.022) and e.message == "held too long"


def test_a_stop_without_a_message_has_none():
    (stop,) = sf.events_from_table(sf.new_event_table(), 0.001, sf.FORCE_LIMIT, 3, 41.0, 40.0)
    assert stop.message == "" and stop.describe() == \
        "force_limit at t = 0.003 s (tick 3): 41 N vs limit 40 N"


def test_no_events_and_no_stop():
    assert sf.events_from_table(sf.new_event_table(), 0.001, -1, -1, np.nan, np.nan, "x") == []


def test_describe():
    e = sf.SafetyEvent("workspace", "stop", 1234, 1.234, 1, 0.0041, 0.0, "m")
    assert e.describe() == "workspace at t = 1.234 s (tick 1234): 0.0041 m vs limit 0 m"
    e = sf.SafetyEvent("robot_fault", "stop", 7, 0.007, 1, np.nan, np.nan, "", "link lost")
    assert e.describe() == "robot_fault at t = 0.007 s (tick 7): link lost"
    e = sf.SafetyEvent("x", "stop", 7, 0.007, 1, 1.0, np.inf, "N")
    assert e.describe() == "x at t = 0.007 s (tick 7)"
    e = sf.SafetyEvent("x", "stop", 7, 0.007, 1, np.nan, 2.0, "N")
    assert e.describe() == "x at t = 0.007 s (tick 7)"


def test_rule_table_is_consistent():
    assert len(sf.RULES) == sf.N_RULES == len(sf.RULE_CODES)
    assert {sf.RULES[c][1] for c in sf.RULES} == {"limit", "stop"}
    assert [sf.RULE_CODES[n] for n in ("torque_limit", "workspace", "hand_fault")] == \
        [sf.TORQUE_LIMIT, sf.WORKSPACE, sf.HAND_FAULT]


# ----------------------------------------------------------------------------- the FR3's rules
def test_events_are_dated_by_the_robots_clock():
    """With the log's times (a skipped tick shows as a 2 ms step) an event is at its tick's
    time; a tick past the log (a fault after the last row) falls back to k·T_s."""
    t = sf.new_event_table()
    sf.record(t, sf.TORQUE_RATE, 0, 1500.0, 1000.0)
    sf.record(t, sf.TRACKING_ERROR, 2, 0.03, 0.02)
    times = np.array([0.0, 0.002, 0.005])
    events = sf.events_from_table(t, 0.001, sf.ROBOT_FAULT, 3, np.nan, np.nan, "", times)
    assert [(e.rule, e.t) for e in events] == \
        [("torque_rate", 0.0), ("tracking_error", 0.005), ("robot_fault", 0.003)]
    shifted = sf.events_from_table(t, 0.001, -1, -1, np.nan, np.nan, "", times + 0.5)
    assert [e.t for e in shifted] == [0.5, 0.505]


def test_the_envelope_far_from_the_limits_is_exactly_the_constant_limit():
    v_max = np.array([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])
    dq_max = 0.8 * v_max
    q = np.zeros(7)
    dq = np.array([0.3, -0.7, 0.1, -1.9, 2.0, -0.4, 0.05])
    r = sf.joint_velocity_envelope_ratio(q, dq, dq_max, v_max, np.zeros(7), np.full(7, 1e6),
                                         np.full(7, -3.0), np.full(7, 3.0))
    assert r == float(np.max(np.abs(dq) / dq_max))  # the same numbers as the constant rule


def test_a_joint_at_its_limit_moving_on_is_far_over_the_envelope():
    q_max = np.full(7, 2.0)
    q = np.zeros(7)
    q[2] = 2.0  # at the limit: the envelope there is 0
    dq = np.zeros(7)
    dq[2] = 0.25
    args = (np.full(7, 2.0), np.full(7, 2.5), np.full(7, 0.3), np.full(7, 6.0),
            np.full(7, -2.0), q_max)
    assert sf.joint_velocity_envelope_ratio(q, dq, *args) == 0.25 * 1e12
    dq[2] = -0.25  # moving away from it: the lower limit's envelope (4 rad away) applies
    assert sf.joint_velocity_envelope_ratio(q, dq, *args) == pytest.approx(0.25 / 2.0)
