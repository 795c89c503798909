"""The robot behind a small interface, and the person's hand on its handle.

The controller (``control``) talks to any :class:`Robot`; the MuJoCo simulation
(:mod:`teachingbot_cli.robot.mujoco_sim`) and, later, libfranka implement it. The interface is
the FR3's own (``readOnce`` / ``writeOnce(Torques)`` with ``zero_jacobian``, ``coriolis``,
``mass``, ``gravity``), so a libfranka backend is a thin adapter: one :class:`RobotState` filled
in place per tick, one torque vector out.

A person reaches the robot only through the handle: in simulation a :class:`Hand` supplies the
force the learner applies each tick, and a :class:`SimulatedRobot` applies it at the handle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from teachingbot_cli.control.reference import StrokeWindow

N_JOINTS = 7


@runtime_checkable
class Hand(Protocol):
    """A learner's hand on the handle during a guided writing (simulation only).

    ``begin`` says which character is written and which strokes when (the learner follows the
    robot's phase; ``key`` identifies the writing as in ``study.capture.WritingRequest``);
    ``force`` is called every control tick with the tip position and velocity in the workspace
    frame and returns the force (N, workspace frame) the hand applies to the handle; ``end``
    closes the writing.
    """

    def begin(self, char: str, key: str, windows: list[StrokeWindow], dt: float) -> None: ...

    def force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray: ...

    def end(self) -> None: ...


@runtime_checkable
class CompiledHand(Protocol):
    """Optional: a hand whose ``force`` is also a compiled C function (the simulated learner's).

    ``compiled_force()``, called between ``begin`` and ``end``, returns the address of
    ``int64 force(double t, const double *x, const double *v, double *data, int64 n,
    double *out)`` and its ``data`` (C-contiguous float64, ``n`` long, owned by the hand and
    valid until ``end``). A robot whose step is compiled (``FusedStepping``) calls it every tick
    in place of ``Hand.force(t, x, v)`` — the same arguments, the force written to ``out`` —
    and must get the same force; a non-zero result is a failure of the hand (as an exception
    from ``force`` is). Nothing of the hand's model crosses the interface: a pointer and an
    array.
    """

    def compiled_force(self) -> tuple[int, np.ndarray]: ...


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the arm (FR3 specification): rad, rad/s, N·m, N·m/s.

    The FR3's joint velocity limit depends on the position: towards the upper limit
    q̇ ≤ min(dq_max, −dq_offset + √(2 dq_decel (q_max − q))), towards the lower one the mirror
    image (Franka's "position-based velocity limits", rad/s and rad/s²); the arm's reflex checks
    the measured velocity against it.
    """

    q_min: np.ndarray
    q_max: np.ndarray
    dq_max: np.ndarray
    tau_max: np.ndarray
    dtau_max: np.ndarray
    dq_offset: np.ndarray
    dq_decel: np.ndarray


# Layout of RobotState.buf: name -> (offset, shape). One flat float64 buffer, so that the 1 kHz
# kernels receive the whole state as a single array and the fields below are views into it.
_FIELDS: tuple[tuple[str, tuple[int, ...]], ...] = (
    ("q", (N_JOINTS,)),
    ("dq", (N_JOINTS,)),
    ("tau_J", (N_JOINTS,)),
    ("tip_pos", (3,)),
    ("tip_rot", (3, 3)),
    ("tip_vel", (6,)),
    ("jacobian", (6, N_JOINTS)),
    ("coriolis", (N_JOINTS,)),
    ("gravity", (N_JOINTS,)),
    ("mass", (N_JOINTS, N_JOINTS)),
    ("elapsed", (1,)),
)


def _layout() -> dict[str, tuple[int, tuple[int, ...]]]:
    out, offset = {}, 0
    for name, shape in _FIELDS:
        out[name] = (offset, shape)
        offset += int(np.prod(shape))
    return out


STATE_LAYOUT = _layout()
STATE_SIZE = sum(int(np.prod(s)) for _, s in _FIELDS)


class RobotState:
    """One tick of robot state and model quantities, updated in place by :meth:`Robot.read`.

    Everything Cartesian is in the **workspace frame** (``docs/architecture.md``) at the pen tip:
    ``tip_pos`` (m), ``tip_rot`` (3×3, columns = tip axes), ``tip_vel`` (linear m/s, then angular
    rad/s), ``jacobian`` (6×7, linear rows first: ``tip_vel = jacobian @ dq``). Joint-space:
    ``q`` (rad), ``dq`` (rad/s), ``tau_J`` (measured link-side joint torques, N·m, including the
    gravity load, as the FR3 reports them), ``coriolis`` (c(q, q̇) = C(q, q̇)q̇, N·m), ``gravity``
    (g(q), N·m), ``mass`` (M(q), kg·m²). ``elapsed`` (one value) is the robot's time since the
    previous state, seconds: exactly ``dt`` in simulation; on the FR3 what ``readOnce`` reports
    (0 for the first state of a control, a multiple of 1 ms after missed cycles). ``t`` is the
    robot's time of this state, seconds.

    All fields are views into one preallocated buffer ``buf``; nothing is allocated per tick.
    """

    __slots__ = ("buf", "t", *(name for name, _ in _FIELDS))

    def __init__(self) -> None:
        self.buf = np.zeros(STATE_SIZE)
        self.t = 0.0
        for name, (offset, shape) in STATE_LAYOUT.items():
            size = int(np.prod(shape))
            setattr(self, name, self.buf[offset:offset + size].reshape(shape))


@runtime_checkable
class Robot(Protocol):
    """A torque-controlled 7-joint arm with a pen, ticking every ``dt`` seconds.

    A control loop starts with ``state = begin()``: the state right before tick 0 (on the FR3
    torque control starts there, so tick 0 never sees a stale state). Then per tick the caller
    computes on ``state`` and calls ``write(tau)`` then ``read()``: ``write`` sends the joint
    torque command for this tick, ``read`` waits for the robot's next state (paced by the robot,
    which may have advanced by more than ``dt``: ``state.elapsed``). ``read`` and ``begin``
    return the same :class:`RobotState` object every tick, updated in place (the 1 kHz loop
    holds on to its buffer). A robot without ``begin`` is read instead. ``tau`` excludes
    gravity when ``gravity_compensated`` (the FR3 adds g(q) itself). A backend that fails raises
    :class:`teachingbot_cli.errors.RobotFault` from ``read``/``write``; the controller records
    that as a stop. ``stop`` ends torque control (the robot holds still on its own).
    """

    dt: float
    limits: JointLimits
    gravity_compensated: bool

    def begin(self) -> RobotState: ...

    def read(self) -> RobotState: ...

    def write(self, tau: np.ndarray) -> None: ...

    def stop(self) -> None: ...


@runtime_checkable
class SimulatedRobot(Robot, Protocol):
    """A simulated robot also takes the learner's hand force and reports the physical truth.

    ``set_handle_force(f)`` sets the force (N, workspace frame) the hand applies at the handle
    during the coming tick. After each ``write``, ``truth`` holds what no real sensor gives:
    ``[f_hand (3), f_contact (3), in_contact]`` — the hand force that acted, the paper's force on
    the pen tip (workspace frame, N) and 1.0 while the tip touches the paper.
    """

    truth: np.ndarray

    def set_handle_force(self, f: np.ndarray) -> None: ...


@runtime_checkable
class FusedStepping(Protocol):
    """Optional: a simulated robot that runs the controller's compiled tick and its own step
    in one native call per tick (``MujocoRobot``).

    ``fused_stepper(ref, p, mem, events, logs, tau, w, truth_log, hand=None)`` takes the
    controller's arrays (as ``control.controller.tick`` does) and returns
    ``step(k, hand_force) -> code``, which ticks, steps and writes truth row ``k``; or ``None``
    when this configuration cannot fuse. With ``hand`` (a ``CompiledHand.compiled_force()``)
    the step first calls the hand's function on the state of tick ``k`` and writes its force
    into ``hand_force`` (returning ``HAND_FAILED`` before the tick if the hand fails);
    ``step.hand_off()`` stops calling it. ``step.run(k, k_end, r_last, hand_force) -> (k, code)``
    makes ticks ``k``, ``k + 1``, … in one call until one returns DONE, RUNNING with the
    reference index (``mem[M_R]``) at ``r_last``, or HAND_FAILED (that tick not made), or tick
    ``k_end - 1`` is made; it returns the last tick's index and code (a divergence raises
    as ``step`` does, the exception's ``tick`` naming the tick). The results must equal
    those of ``read``/``write`` exactly; a real robot does not offer it (its loop is paced by
    the robot, not by the CPU).
    """

    def fused_stepper(self, ref: np.ndarray, p: np.ndarray, mem: np.ndarray,
                      events: np.ndarray, logs: np.ndarray, tau: np.ndarray, w: np.ndarray,
                      truth_log: np.ndarray, hand: tuple[int, np.ndarray] | None = None,
                      ) -> Callable[[int, np.ndarray], int] | None: ...


HAND_FAILED = -2
"""A fused step's result when the compiled hand failed (the tick was not made)."""


@runtime_checkable
class ExternalLoop(Protocol):
    """Optional: a robot whose 1 kHz loop runs in a process of its own (the FR3 through
    libfranka, whose calls block without timeouts: only a watchdog outside that process can
    end a loop that stopped answering). ``run_loop`` takes what ``control.controller._run``
    takes and returns its ``GuidedWriting``; nothing of the loop happens in the caller.
    ``watch(arrays)``, if given, is called every few ms with the loop's live ``LoopArrays``
    (read only); when it returns true the loop is asked to end."""

    def run_loop(self, ref: np.ndarray, n_ticks: int, settings, transparent: bool,
                 watch=None): ...
