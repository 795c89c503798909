"""Where the writing sheet is: the workspace frame from three or four marked points.

In transparent mode (zero stiffness, the arm's weight compensated, every safety rule active)
the operator guides the pen tip onto each mark printed on the sheet and confirms; the tip's
position (base frame, averaged while it rests) is recorded. The rigid transform that takes the
marks' sheet coordinates (x, y, 0) onto those points — Kabsch's least-squares rotation — gives
the sheet's origin, axes and normal; its RMS distance is the residual. A fit with a residual
above ``max_residual_m``, a sheet tilted more than ``max_tilt_deg`` from the base's horizontal,
or a normal pointing down (marks taken in the wrong order) is refused.

In simulation a scripted operator's hand does the guiding (:class:`MarkGuide`), so the same
procedure recovers the scene's known placement (``tests/robot/test_calibration.py``).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

import numpy as np

from teachingbot_cli.errors import TBError


@dataclass(frozen=True)
class SheetFit:
    origin: np.ndarray  #: workspace origin in the base frame, m
    rot: np.ndarray  #: workspace → base rotation (columns x, y, normal)
    residual_m: float  #: RMS distance between the fitted marks and the points
    tilt_deg: float  #: angle between the normal and the base's z axis

    def to_base(self, p_ws: np.ndarray) -> np.ndarray:
        return np.asarray(p_ws, dtype=float) @ self.rot.T + self.origin


def fit_sheet(marks_ws, points_base) -> SheetFit:
    """Least-squares rigid transform from the marks (sheet x, y; z = 0) to the tip points."""
    a = np.column_stack([np.asarray(marks_ws, dtype=float), np.zeros(len(marks_ws))])
    b = np.asarray(points_base, dtype=float)
    if a.shape != b.shape or len(a) < 3:
        raise TBError(f"calibration needs one tip point per mark (3 or 4), got {len(b)} for "
                      f"{len(a)} marks")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    h = (a - ca).T @ (b - cb)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    origin = cb - rot @ ca
    fitted = a @ rot.T + origin
    residual = float(np.sqrt(np.mean(np.sum((fitted - b) ** 2, axis=1))))
    tilt = float(np.degrees(np.arccos(np.clip(rot[2, 2], -1.0, 1.0))))
    return SheetFit(origin, rot, residual, tilt)


def accept(fit: SheetFit, cal) -> None:
    """Refuse a fit the study could not trust (one line saying what and what to do)."""
    if fit.residual_m > cal.max_residual_m:
        raise TBError(f"calibration refused: the points lie {1000 * fit.residual_m:.1f} mm (RMS) "
                      f"from the marks, more than {1000 * cal.max_residual_m:.1f} mm — take the "
                      "marks again, in the listed order, with the tip resting on each")
    if fit.tilt_deg > cal.max_tilt_deg:
        raise TBError(f"calibration refused: the sheet is tilted {fit.tilt_deg:.1f}° from the "
                      f"robot's horizontal (limit {cal.max_tilt_deg:g}°) — lay it flat, or check "
                      "that the marks were taken in the listed order")


def workspace_from(fit: SheetFit, points_base, source: str | None = None):
    from teachingbot_cli.robot.lab import WorkspaceCalibration

    stamp = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    return WorkspaceCalibration(
        origin_m=tuple(float(v) for v in fit.origin),
        x_axis=tuple(float(v) for v in fit.rot[:, 0]),
        y_axis=tuple(float(v) for v in fit.rot[:, 1]),
        residual_m=round(fit.residual_m, 9), tilt_deg=round(fit.tilt_deg, 6),
        points_m=[tuple(float(v) for v in p) for p in np.asarray(points_base)],
        source=source or f"calibrated {stamp}")


class MarkGuide:
    """A simulated operator's hand (a ``robot.interface.Hand``): leads the handle so that the
    pen tip goes to each mark in turn — towards a point above the mark, then down onto it —
    at a calm speed (a damper around a desired velocity pointing at the goal, at most
    ``speed`` m/s), and records the tip once it rests there for ``rest_s``. ``targets_ws`` are
    the marks in the frame the robot reports."""

    def __init__(self, targets_ws, *, damping=40.0, gain=4.0, speed=0.08, rest_s=0.3,
                 settle_speed=0.002, hover_m=0.01, reach_m=0.003, max_force=15.0):
        self.targets = np.asarray(targets_ws, dtype=float)
        self.b, self.gain, self.speed, self.rest_s = damping, gain, speed, rest_s
        self.settle_speed, self.hover, self.reach = settle_speed, hover_m, reach_m
        self.max_force = max_force
        self.points: list[np.ndarray] = []
        self._i, self._phase, self._still = 0, 0, 0.0
        self._dt = 0.001
        self._force = np.zeros(3)

    @property
    def done(self) -> bool:
        return self._i >= len(self.targets)

    def begin(self, char, key, windows, dt) -> None:
        self._dt = dt

    def end(self) -> None:
        pass

    def force(self, t, x, v) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if self.done:
            self._force[:] = -self.b * v  # hold still
            return self._force
        goal = self.targets[self._i].copy()
        if self._phase == 0:
            goal[2] += self.hover
        err = goal - np.asarray(x, dtype=float)
        v_des = self.gain * err
        n = np.linalg.norm(v_des)
        if n > self.speed:
            v_des *= self.speed / n
        f = self.b * (v_des - v)
        n = np.linalg.norm(f)
        if n > self.max_force:
            f *= self.max_force / n
        resting = np.linalg.norm(v) < self.settle_speed and np.linalg.norm(err) < self.reach
        self._still = self._still + self._dt if resting else 0.0
        if self._still >= self.rest_s:
            if self._phase == 0:
                self._phase = 1
            else:
                self.points.append(np.array(x, dtype=float))
                self._i += 1
                self._phase = 0
            self._still = 0.0
        self._force[:] = f
        return self._force


def calibrate_simulated(protocol, lab):
    """The calibration in the MuJoCo scene: a scripted hand guides the tip onto the lab's marks
    (pressing them onto the paper); returns (fit, points in the base frame)."""
    from teachingbot_cli.control.controller import ControlSettings, run_transparent_writing
    from teachingbot_cli.robot.mujoco_sim import MujocoRobot

    robot = MujocoRobot(protocol.scene, protocol.robot)
    marks = np.asarray(lab.calibration.marks_m, dtype=float)
    targets = np.column_stack([marks, np.full(len(marks), -0.002)])  # pressed onto the paper
    robot.reset_to_tip(np.array([marks[0, 0], marks[0, 1], 0.02]))
    guide = MarkGuide(targets, settle_speed=lab.calibration.settle_speed_m_s)
    settings = ControlSettings.from_protocol(protocol)
    gw = run_transparent_writing(robot, 8.0 * len(marks), guide, settings=settings)
    if not guide.done:
        raise TBError(f"simulated calibration: the guide reached {len(guide.points)} of "
                      f"{len(marks)} marks ({gw.stop_reason})")
    points = robot.frame.to_base(np.array(guide.points))
    return fit_sheet(marks, points), points


def calibrate_arm(arm, lab, protocol, say, presses, max_s: float = 120.0):
    """The calibration on the FR3: transparent mode; ``say(text)`` tells the operator which
    mark to guide the tip onto, ``presses`` (a queue) receives one item per confirmation. The
    tip position is averaged over the last 0.1 s and must be resting. The workspace box is
    widened for this (the sheet's frame is what is being found); every other rule is active."""
    import queue

    from teachingbot_cli.control.controller import L_V, L_X, R_COLS, ControlSettings

    base = ControlSettings.from_protocol(protocol)
    safety = base.safety.model_copy(update={"z_min_m": -0.3, "z_max_m": 0.6})
    settings = ControlSettings(base.control, safety, base.impedance, (1.5, 1.5))
    marks = np.asarray(lab.calibration.marks_m, dtype=float)
    points: list[np.ndarray] = []
    say(f"mark 1 of {len(marks)} at ({marks[0, 0]:+.3f}, {marks[0, 1]:+.3f}) m: guide the pen "
        "tip onto it, hold it there and press Enter")

    def watch(arrays) -> bool:
        try:
            presses.get_nowait()
        except queue.Empty:
            return False
        k = int(arrays.progress[0])
        rows = arrays.log[max(0, k - 100):k]
        if len(rows) == 0:
            return False
        speed = float(np.max(np.linalg.norm(rows[:, L_V:L_V + 3], axis=1)))
        if speed > lab.calibration.settle_speed_m_s:
            say(f"the tip is moving ({1000 * speed:.0f} mm/s): hold it still on the mark and "
                "press Enter again")
            return False
        points.append(arm.frame.to_base(rows[:, L_X:L_X + 3].mean(axis=0)))
        if len(points) < len(marks):
            i = len(points)
            say(f"mark {i + 1} of {len(marks)} at ({marks[i, 0]:+.3f}, {marks[i, 1]:+.3f}) m: "
                "guide the tip onto it and press Enter")
            return False
        return True

    gw = arm.run_loop(np.zeros((1, R_COLS)), round(max_s / arm.dt), settings, True, watch=watch)
    if len(points) < len(marks):
        raise TBError(f"calibration ended after {len(points)} of {len(marks)} marks "
                      f"({gw.stop_reason}); nothing was saved")
    return fit_sheet(marks, np.array(points)), np.array(points)
