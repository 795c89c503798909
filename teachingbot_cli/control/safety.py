"""The safety rules of the 1 kHz loop, executed inside the controller's tick — not around it.

Two kinds of rule (``docs/robot.md``):

- **limits** keep every command inside bounds and are recorded when they act: the stiffness
  clamp K_d ∈ [K_min, K_max], the bound on the tracking error |x − x_d| the law sees, per-joint
  torque saturation and the torque-rate limit |Δτ| ≤ τ̇_max T_s (1 N·m per tick on the FR3);
  a torque held at its limit for longer than ``max_saturation_s`` becomes a stop;
- **stops** end the trial: the workspace box, the interaction-force limit, joint position
  limits, the joint velocity limit (the FR3's position-dependent envelope, scaled like the
  protocol's constant limit), a gap in the robot's clock longer than the robot allows,
  non-finite state or command, and a faulting robot backend.

A stop never steps the torque. From the stop tick the law blends, with a smoothstep s(t) over
``stop_ramp_s``, from the last commanded impedance to a hold at the stop position:
x_h = (1 − s) x_d⁰ + s x_stop, ẋ_h = (1 − s) ẋ_d⁰, K_h = (1 − s) K⁰ + s K_min,
B_h = (1 − s) B⁰ + s B_hold; it holds for ``stop_hold_s`` and the trial ends. When the state
itself is not finite the law cannot be evaluated, so the torque fades to the compensation
torque instead. The rate limit acts on every tick in every mode, so the command never jumps.
The functions here are compiled (numba) and allocate nothing; the tick compiles them into itself
(``inline="always"``: no call and no reference counts per rule and tick).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

# Rule codes (rows of the event table): name, kind, unit of the measured value.
TORQUE_LIMIT = 0
TORQUE_RATE = 1
STIFFNESS_CLAMP = 2
TRACKING_ERROR = 3
WORKSPACE = 4
FORCE_LIMIT = 5
JOINT_POSITION = 6
JOINT_VELOCITY = 7
NONFINITE_STATE = 8
NONFINITE_COMMAND = 9
ROBOT_FAULT = 10
HAND_FAULT = 11
TICK_GAP = 12
N_RULES = 13

RULES: dict[int, tuple[str, str, str]] = {
    TORQUE_LIMIT: ("torque_limit", "limit", "N·m"),
    TORQUE_RATE: ("torque_rate", "limit", "N·m/s"),
    STIFFNESS_CLAMP: ("stiffness_clamp", "limit", "N/m"),
    TRACKING_ERROR: ("tracking_error", "limit", "m"),
    WORKSPACE: ("workspace", "stop", "m"),
    FORCE_LIMIT: ("force_limit", "stop", "N"),
    JOINT_POSITION: ("joint_position", "stop", "rad"),
    JOINT_VELOCITY: ("joint_velocity", "stop", "rad/s"),
    NONFINITE_STATE: ("nonfinite_state", "stop", ""),
    NONFINITE_COMMAND: ("nonfinite_command", "stop", ""),
    ROBOT_FAULT: ("robot_fault", "stop", ""),
    HAND_FAULT: ("hand_fault", "stop", ""),
    TICK_GAP: ("tick_gap", "stop", "s"),
}
RULE_CODES = {name: code for code, (name, _, _) in RULES.items()}

# Columns of the event table (N_RULES × 4): how often, first tick, worst value, its limit.
EV_COUNT, EV_FIRST, EV_WORST, EV_LIMIT = 0, 1, 2, 3


@dataclass(frozen=True)
class SafetyEvent:
    """One rule that acted during a trial: ``count`` ticks, first at ``tick``; ``value`` is the
    worst measured value (for a stop: the value at the stop) against ``limit``."""

    rule: str
    kind: str
    tick: int
    t: float
    count: int
    value: float
    limit: float
    unit: str
    message: str = ""

    def describe(self) -> str:
        text = f"{self.rule} at t = {self.t:.3f} s (tick {self.tick})"
        if np.isfinite(self.value) and np.isfinite(self.limit):
            text += f": {self.value:.4g} {self.unit} vs limit {self.limit:.4g} {self.unit}"
        if self.message:
            text += f": {self.message}"
        return text


def new_event_table() -> np.ndarray:
    table = np.zeros((N_RULES, 4))
    table[:, EV_FIRST] = -1
    table[:, EV_WORST] = np.nan
    table[:, EV_LIMIT] = np.nan
    return table


def events_from_table(table: np.ndarray, dt: float, stop_rule: int, stop_tick: int,
                      stop_value: float, stop_limit: float, message: str = "",
                      times: np.ndarray | None = None) -> list[SafetyEvent]:
    """The event table of a trial as :class:`SafetyEvent` s; a stop carries its own value.
    ``times`` (the log's time per executed tick) dates the events when the robot's clock
    skipped ticks; without it an event at tick k is at k·dt."""
    out = []
    for code in range(N_RULES):
        count = int(table[code, EV_COUNT])
        if count == 0 and code != stop_rule:
            continue
        name, kind, unit = RULES[code]
        if code == stop_rule:
            tick, value, limit = stop_tick, stop_value, stop_limit
            count = max(count, 1)
        else:
            tick, value, limit = int(table[code, EV_FIRST]), table[code, EV_WORST], table[code, EV_LIMIT]
        if code == stop_rule:
            kind = "stop"
        t = float(times[tick]) if times is not None and 0 <= tick < len(times) else tick * dt
        out.append(SafetyEvent(name, kind, tick, t, count, float(value), float(limit),
                               unit, message if code == stop_rule else ""))
    return sorted(out, key=lambda e: e.tick)


# ----------------------------------------------------------------------------- compiled rules
@njit(cache=True, inline="always")
def record(events, rule, tick, value, limit):
    """Count one activation of ``rule``; keep the first tick and the worst value."""
    if events[rule, EV_COUNT] == 0:
        events[rule, EV_FIRST] = tick
        events[rule, EV_WORST] = value
        events[rule, EV_LIMIT] = limit
    elif abs(value) > abs(events[rule, EV_WORST]):
        events[rule, EV_WORST] = value
        events[rule, EV_LIMIT] = limit
    events[rule, EV_COUNT] += 1


@njit(cache=True, inline="always")
def smoothstep(u):
    """3u² − 2u³ on [0, 1]: C¹, zero slope at both ends."""
    if u <= 0.0:
        return 0.0
    if u >= 1.0:
        return 1.0
    return u * u * (3.0 - 2.0 * u)


@njit(cache=True, inline="always")
def all_finite(a):
    # .flat, not .ravel(): numba's ravel reshapes through a C helper on every call
    for v in a.flat:
        if not np.isfinite(v):
            return False
    return True


@njit(cache=True, inline="always")
def clamp_stiffness(k, k_min, k_max, out):
    """out ← clamp(k, k_min, k_max) per axis; returns the axis clamped by the most (−1 if none)."""
    worst = -1
    excess = 0.0
    for a in range(k.shape[0]):
        v = k[a]
        if v < k_min[a]:
            out[a] = k_min[a]
            d = k_min[a] - v
        elif v > k_max[a]:
            out[a] = k_max[a]
            d = v - k_max[a]
        else:
            out[a] = v
            continue
        if d > excess:
            excess = d
            worst = a
    return worst


@njit(cache=True, inline="always")
def bound_error(e, e_max):
    """Scale the error vector e (in place) to length ≤ e_max; returns its length before."""
    n = np.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    if n > e_max:
        f = e_max / n
        for a in range(3):
            e[a] *= f
    return n


@njit(cache=True, inline="always")
def saturate(tau, tau_max):
    """Clip τ to ±τ_max per joint, in place; returns the largest |τ| that was clipped and that
    joint's τ_max (on a tie the first joint's), or (0, 0) if none was."""
    worst = 0.0
    limit = 0.0
    for i in range(tau.shape[0]):
        if tau[i] > tau_max[i]:
            if tau[i] > worst:
                worst, limit = tau[i], tau_max[i]
            tau[i] = tau_max[i]
        elif tau[i] < -tau_max[i]:
            if -tau[i] > worst:
                worst, limit = -tau[i], tau_max[i]
            tau[i] = -tau_max[i]
    return worst, limit


@njit(cache=True, inline="always")
def rate_limit(tau, tau_prev, step):
    """Keep |τ − τ_prev| ≤ step per joint, in place; returns the largest |Δτ| asked for."""
    worst = 0.0
    for i in range(tau.shape[0]):
        d = tau[i] - tau_prev[i]
        if d > step:
            worst = max(worst, d)
            tau[i] = tau_prev[i] + step
        elif d < -step:
            worst = max(worst, -d)
            tau[i] = tau_prev[i] - step
    return worst


@njit(cache=True, inline="always")
def joint_position_violation(q, q_min, q_max, margin):
    """How far (rad) the worst joint is past its limit minus margin (≤ 0: inside)."""
    worst = -np.inf
    for i in range(q.shape[0]):
        worst = max(worst, q_min[i] + margin - q[i], q[i] - (q_max[i] - margin))
    return worst


@njit(cache=True)
def joint_velocity_ratio(dq, dq_max):
    """max_i |q̇_i| / q̇_max,i (> 1: violated)."""
    worst = 0.0
    for i in range(dq.shape[0]):
        worst = max(worst, abs(dq[i]) / dq_max[i])
    return worst


@njit(cache=True, inline="always")
def velocity_envelope(dist, v_max, offset, decel):
    """The FR3's speed limit towards a position limit ``dist`` rad away:
    min(v_max, max(0, −offset + √(2 decel dist))) (rad/s; 0 at and past the limit)."""
    if dist <= 0.0:
        return 0.0
    v = -offset + np.sqrt(2.0 * decel * dist)
    if v < 0.0:
        return 0.0
    return v if v < v_max else v_max


@njit(cache=True, inline="always")
def joint_velocity_envelope_ratio(q, dq, dq_max, v_max, offset, decel, q_min, q_max):
    """max_i of q̇_i over its limit in its direction of motion (> 1: violated).

    The limit is the FR3's position-dependent envelope (:func:`velocity_envelope` towards the
    limit the joint moves to), scaled by ``dq_max / v_max`` so that far from the limits it is
    the constant ``dq_max`` (a fraction of the arm's ``v_max``) and near them it falls like the
    arm's own. A joint moving towards a limit it is already at gives a huge ratio (limit 0)."""
    worst = 0.0
    for i in range(dq.shape[0]):
        v = dq[i]
        if v > 0.0:
            lim = velocity_envelope(q_max[i] - q[i], v_max[i], offset[i], decel[i])
        elif v < 0.0:
            lim = velocity_envelope(q[i] - q_min[i], v_max[i], offset[i], decel[i])
            v = -v
        else:
            continue
        # far from the limits exactly the constant limit (the same numbers as a constant rule)
        lim = dq_max[i] if lim >= v_max[i] else lim * (dq_max[i] / v_max[i])
        r = v / lim if lim > 1e-12 else v * 1e12
        if r > worst:
            worst = r
    return worst


@njit(cache=True, inline="always")
def box_violation(x, box):
    """How far (m) x is outside box = [x_lo, x_hi, y_lo, y_hi, z_lo, z_hi] (≤ 0: inside)."""
    worst = -np.inf
    for a in range(3):
        worst = max(worst, box[2 * a] - x[a], x[a] - box[2 * a + 1])
    return worst
