"""Unguided writings recorded by the robot itself: the person writes holding the handle while
the arm is transparent (zero translational stiffness; its weight and friction compensated), and
the pen path is read off the tip. Safety rules stay active; a stop ends the writing early and
what was written so far is returned."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from teachingbot_cli.study.capture import CapturedWriting, WritingRequest


class RobotPenPath:
    """A ``WritingSource`` that records the pen path in transparent mode."""

    def __init__(self, robot: Callable[[], Any], protocol, n_strokes: Callable[[str], int],
                 hand=None):
        self._robot = robot
        self.protocol = protocol
        self.n_strokes = n_strokes
        self.hand = hand  #: simulation only: a Hand that writes (tests, rehearsals)

    def write(self, request: WritingRequest) -> CapturedWriting:
        from teachingbot_cli.control.controller import ControlSettings, run_transparent_writing

        robot = self._robot()
        if hasattr(robot, "move_to_tip"):  # a real arm: pen up over the sheet's centre first
            robot.move_to_tip(np.array([0.0, 0.0, self.protocol.trajectory.pen_up_height_m]))
        window = 2.0 * self.protocol.capture.duration_per_stroke_s * self.n_strokes(request.char)
        gw = run_transparent_writing(robot, window, self.hand,
                                     settings=ControlSettings.from_protocol(self.protocol),
                                     char=request.char, key=request.key)
        if gw.stop is not None and gw.stop.rule == "robot_fault" and \
                getattr(robot, "fault_ends_session", False):
            from teachingbot_cli.errors import RobotFault

            raise RobotFault(f"the FR3 stopped recording {request.key}: {gw.stop.message} — "
                             "run `tb robot recover`, then `tb session run ... --resume`")
        notes = {"window_s": window, "stop_reason": gw.stop_reason}
        return CapturedWriting(None, gw.pen_path, float(gw.t[-1]) if gw.n else 0.0, notes)

    def snapshot(self) -> dict[str, Any]:
        return {}

    def restore(self, snapshot: dict[str, Any]) -> None:
        pass
