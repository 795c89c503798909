"""The FR3 backend's loop against franka-sim (limits enforced): how the client keeps the pace.

Starts a franka-sim server (its own cached venv, a 127.0.0.x address; stopped by its pid),
connects through pylibfranka, positions the arm and guides a writing of 十 at K_max. Figures:

- ``client_us``: the client's time per tick, from the robot's state arriving to the command
  leaving (state conversion, libfranka's model calls, the compiled tick): median, p99, p99.9
  (goal p99.9 ≤ 200 µs);
- ``ticks_per_robot_s``: executed ticks per second of the robot's clock (1000 when no cycle is
  missed) and ``skipped_ticks``; ``ticks_per_wall_s`` for comparison;
- ``load_avg_1min``: the machine's load while it ran (franka-sim's physics shares the cores).

Reported as skipped (with the reason) where franka-sim or pylibfranka cannot be installed.
"""

from __future__ import annotations

import os
import time

import numpy as np

GOALS = {"client_p999_us_max": 200.0}


def run(quick: bool) -> dict:
    try:
        import pylibfranka  # noqa: F401
    except ImportError as e:
        return {"skipped": f"pylibfranka not installed ({e})"}
    from teachingbot_cli.control.controller import run_guided_writing
    from teachingbot_cli.paths import PROJECT_ROOT
    from teachingbot_cli.robot.demo import reference_waypoints
    from teachingbot_cli.robot.evaluate import fixed_stiffness_reference, settings_with
    from teachingbot_cli.robot.franka import FrankaArm
    from teachingbot_cli.robot.franka_simulator import SimServer, SimUnavailable
    from teachingbot_cli.robot.lab import WorkspaceCalibration, load_lab
    from teachingbot_cli.robot.scene import WorkspaceFrame
    from teachingbot_cli.study.protocol import load_protocol

    protocol = load_protocol("quick")
    try:
        server = SimServer().start()
    except SimUnavailable as e:
        return {"skipped": f"franka-sim cannot run here: {e}"}
    try:
        lab = load_lab(PROJECT_ROOT / "labs" / "example-fr3.toml")
        frame = WorkspaceFrame.from_config(protocol.scene)
        ws = WorkspaceCalibration(origin_m=tuple(frame.origin), x_axis=tuple(frame.rot[:, 0]),
                                  y_axis=tuple(frame.rot[:, 1]), residual_m=0.0, tilt_deg=0.0,
                                  source="nominal")
        robot = lab.robot.model_copy(update={"connection": f"franka:{server.host}",
                                             "realtime": "ignore"})
        lab = lab.model_copy(update={"robot": robot, "workspace": ws})
        strokes, _ = reference_waypoints(protocol, "十")
        duration = 2.0 if quick else 6.0
        ref = fixed_stiffness_reference(protocol, strokes, protocol.impedance.k_max[0], duration,
                                        np.r_[strokes[0][0], protocol.trajectory.pen_up_height_m])
        with FrankaArm(lab, protocol) as arm:
            arm.move_to_tip(ref.x[0])
            t0 = time.perf_counter()
            gw = run_guided_writing(arm, ref, settings=settings_with(protocol))
            wall = time.perf_counter() - t0
        load = os.getloadavg()[0]
    finally:
        server.stop()
    c = gw.client_us
    span = float(gw.t[-1] - gw.t[0])
    periods = np.round(np.diff(gw.t) / gw.dt)
    p999 = float(np.percentile(c, 99.9))
    return {
        "ticks": int(gw.n), "stop_reason": gw.stop_reason,
        "client_us": {"median": round(float(np.median(c)), 1),
                      "p99": round(float(np.percentile(c, 99)), 1),
                      "p999": round(p999, 1), "max": round(float(c.max()), 1)},
        "ticks_per_robot_s": round((gw.n - 1) / span, 1) if span > 0 else None,
        "skipped_ticks": int(np.sum(periods - 1)),
        "ticks_per_wall_s": round(gw.n / wall, 1),
        "load_avg_1min": round(load, 2), "cpus": os.cpu_count(),
        "goals": GOALS, "client_p999_goal_met": p999 <= GOALS["client_p999_us_max"],
    }
