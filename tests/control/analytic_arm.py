"""An arm whose dynamics are known in closed form, for controller and safety tests that need no
compiled code: the mutation run (``docs/mutation.md``) executes the 1 kHz kernels as plain
Python, where the MuJoCo scene, which calls MuJoCo from compiled code, cannot run.

Seven joints: joints 1–3 move the pen tip along workspace x, y, z (metres), joints 4–6 turn it
about those axes (rad), joint 7 moves nothing (the null space). So J = [I₆ | 0] everywhere,
M = m I₇, c = C q̇ (``coriolis`` gives the constant 7×7 C), and a constant gravity load G that the
robot compensates itself (like the FR3) or not. One tick is a semi-implicit Euler step of
M q̈ = τ_motor − G − c + Jᵀ (F_hand; 0), with τ_motor = τ + G on a compensating robot; the
torque sensor reads τ_J = τ_motor, so the controller's estimate τ̂_ext = M q̈ + c + g − τ_J is
Jᵀ F_hand exactly, one tick late (q̈ from consecutive q̇).
"""

from __future__ import annotations

import numpy as np

from teachingbot_cli.robot.interface import JointLimits, RobotState

N = 7


def rotation(phi: np.ndarray) -> np.ndarray:
    """exp([φ]×): the rotation by |φ| about φ (Rodrigues)."""
    phi = np.asarray(phi, dtype=float)
    th = float(np.linalg.norm(phi))
    k = np.array([[0.0, -phi[2], phi[1]], [phi[2], 0.0, -phi[0]], [-phi[1], phi[0], 0.0]])
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th**2 * (k @ k)


def limits(q_lim: float = 1.0, dq_max: float = 2.0, tau_max=(87.0,) * 4 + (12.0,) * 3,
           dtau_max: float = 1000.0) -> JointLimits:
    """Limits of the arm; its position-based velocity envelope (no offset, a deceleration of
    10⁶ rad/s²) stays at dq_max until a few µrad from a position limit."""
    return JointLimits(q_min=np.full(N, -q_lim), q_max=np.full(N, q_lim),
                       dq_max=np.full(N, dq_max), tau_max=np.asarray(tau_max, dtype=float),
                       dtau_max=np.full(N, dtau_max), dq_offset=np.zeros(N),
                       dq_decel=np.full(N, 1e6))


class AnalyticArm:
    """The arm above, behind the Robot protocol (``read``/``write``, with a hand and truth)."""

    def __init__(self, *, mass: float = 2.0, gravity=None, gravity_compensated: bool = True,
                 coriolis=None, joint_limits: JointLimits | None = None, dt: float = 0.001,
                 report_truth: bool = True):
        self.dt = dt
        self.limits = joint_limits or limits()
        self.gravity_compensated = gravity_compensated
        self.mass = mass
        self.g = np.zeros(N) if gravity is None else np.asarray(gravity, dtype=float)
        self.coriolis = np.zeros((N, N)) if coriolis is None else np.asarray(coriolis, float)
        self._truth = np.zeros(7)
        self.truth = self._truth if report_truth else None  # None: like a real robot
        self.state = RobotState()
        self.q = np.zeros(N)
        self.dq = np.zeros(N)
        self.hand = np.zeros(3)
        self.sent: list[np.ndarray] = []
        self.stopped = False
        self._publish(np.zeros(N))

    def reset_to_tip(self, x, q7: float = 0.0) -> None:
        self.q[:] = 0.0
        self.q[:3] = x
        self.q[6] = q7
        self.dq[:] = 0.0
        self.sent.clear()
        self.stopped = False
        self._publish(self.g.copy())  # at rest: held against gravity

    def _publish(self, tau_motor: np.ndarray) -> None:
        s = self.state
        s.q[:] = self.q
        s.dq[:] = self.dq
        s.tau_J[:] = tau_motor
        s.tip_pos[:] = self.q[:3]
        s.tip_rot[:] = rotation(self.q[3:6])
        s.tip_vel[:] = self.dq[:6]
        s.jacobian[:] = 0.0
        s.jacobian[:, :6] = np.eye(6)
        s.coriolis[:] = self.c
        s.gravity[:] = self.g
        s.mass[:] = self.mass * np.eye(N)
        s.elapsed[0] = self.dt  # the robot's clock: one period per tick, never a skipped one
        self._truth[6] = 1.0 if self.q[2] <= 0.0 else 0.0

    @property
    def c(self) -> np.ndarray:
        return self.coriolis @ self.dq

    def read(self) -> RobotState:
        return self.state

    def set_handle_force(self, f) -> None:
        self.hand = np.asarray(f, dtype=float).copy()

    def write(self, tau) -> None:
        tau = np.asarray(tau, dtype=float)
        self.sent.append(tau.copy())
        motor = tau + (self.g if self.gravity_compensated else 0.0)
        ext = np.zeros(N)
        ext[:3] = self.hand
        qdd = (motor - self.g - self.c + ext) / self.mass  # c of the state the step starts in
        self.dq += self.dt * qdd
        self.q += self.dt * self.dq
        self._truth[:3] = self.hand
        self._publish(motor)

    def stop(self) -> None:
        self.stopped = True


class FaultyArm(AnalyticArm):
    """From tick ``at`` on, reports a NaN joint position (``mode="nan"``) or raises
    RobotFault from ``write`` (``mode="raise"``)."""

    def __init__(self, at: int, mode: str, **kw):
        super().__init__(**kw)
        self.at, self.mode = at, mode

    def read(self) -> RobotState:
        if self.mode == "nan" and len(self.sent) >= self.at:
            self.state.q[3] = np.nan
        return self.state

    def write(self, tau) -> None:
        from teachingbot_cli.errors import RobotFault

        if self.mode == "raise" and len(self.sent) >= self.at:
            raise RobotFault("communication_constraints_violation")
        super().write(tau)
