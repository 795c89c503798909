"""Closed-loop speed: raw MuJoCo stepping of the writing scene vs sim + controller + safety.

Figures (one process, one core; ratios are measured within the run):

- ``raw_step_us``: ``mj_step`` of the same scene in MuJoCo's own C loop (``nstep``), pen
  pressing on the paper;
- ``closed_loop_us``: one tick of a guided writing of 木 with a hand on the handle — robot
  read, compiled controller + safety tick, hand force, write (``mj_step2`` + ``mj_step1`` + the
  state kernels), filling the logged buffers;
- ``ratio`` = closed_loop_us / raw_step_us (goal ≤ 2) and ``realtime_factor`` (goal ≥ 40);
- ``controller_us``: the compiled tick alone (median, p99; goal p99 ≤ 50 µs).
"""

from __future__ import annotations

import time

import numpy as np

GOALS = {"realtime_factor_min": 40.0, "ratio_max": 2.0, "controller_p99_us_max": 50.0}


class _SwayingHand:
    """A hand pushing gently while the character is written (a cheap Python call per tick)."""

    def __init__(self) -> None:
        self.f = np.zeros(3)

    def begin(self, char, key, windows, dt):
        pass

    def force(self, t, x, v):
        self.f[0] = 2.0 * np.sin(2.0 * t)
        self.f[1] = 1.5
        self.f[2] = -1.0
        return self.f

    def end(self):
        pass


def _raw_step_us(robot, n: int) -> float:
    import mujoco

    m, d = robot.model, robot.data
    robot.reset_to_tip([0.0, 0.0, -0.0002])
    s = robot.read()
    d.ctrl[:] = s.jacobian[:3].T @ np.array([0.0, 0.0, -2.4])  # press the pen on the paper
    mujoco.mj_step(m, d, nstep=200)
    if d.sensordata[m.sensor("pen_touch").adr[0]] <= 0.0:
        raise RuntimeError("the pen does not touch the paper in the raw-step benchmark")
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n)
    return (time.perf_counter() - t0) / n * 1e6


def writing_scene(seconds: float):
    """The paper protocol's writing scene and a guided writing of 木 at K_max lasting
    ``seconds``: (robot, settings, reference), for this benchmark and the live view's."""
    from teachingbot_cli.characters.page import Page
    from teachingbot_cli.characters.source import DirectorySource, open_source
    from teachingbot_cli.control.controller import ControlSettings
    from teachingbot_cli.paths import PROJECT_ROOT
    from teachingbot_cli.robot import evaluate as ev
    from teachingbot_cli.robot.mujoco_sim import MujocoRobot
    from teachingbot_cli.study.protocol import load_protocol

    protocol = load_protocol("paper")
    robot = MujocoRobot(protocol.scene, protocol.robot)
    settings = ControlSettings.from_protocol(protocol)
    try:
        source = open_source()
    except Exception:  # no fetched data: the vendored study characters
        source = DirectorySource(PROJECT_ROOT / "tests" / "data" / "hanzi-writer-data-2.0.1")
    page = Page.from_config(protocol.page, protocol.characters.image_size)
    strokes = ev.medians_in_metres(source.get("木"), page)
    start = np.r_[strokes[0][0], protocol.trajectory.pen_up_height_m]
    reference = ev.fixed_stiffness_reference(protocol, strokes, protocol.impedance.k_max[0],
                                             seconds, start)
    return robot, settings, reference


def run(quick: bool) -> dict:
    from teachingbot_cli.control.controller import run_guided_writing

    robot, settings, reference = writing_scene(4.0)
    repeats = 2 if quick else 7
    raws, loop = [], []
    g = None
    for _ in range(repeats):  # interleaved, so that load on a shared machine hits both alike
        raws.append(_raw_step_us(robot, 2000 if quick else reference.n))
        robot.reset_to_tip(reference.x[0])
        t0 = time.perf_counter()
        g = run_guided_writing(robot, reference, _SwayingHand(), settings=settings)
        loop.append((time.perf_counter() - t0) / g.n * 1e6)
    robot.reset_to_tip(reference.x[0])
    timed = run_guided_writing(robot, reference, _SwayingHand(), settings=settings,
                               time_ticks=True)
    closed, raw = min(loop), min(raws)
    c = timed.compute_us
    return {
        "scene": "FR3 + pen, writing scene, 1 ms step, pen pressing on the paper",
        "ticks_per_writing": int(g.n),
        "writing_completed": bool(g.completed),
        "raw_step_us": round(raw, 2),
        "raw_step_us_median_of_runs": round(float(np.median(raws)), 2),
        "closed_loop_us": round(closed, 2),
        "closed_loop_us_median_of_runs": round(float(np.median(loop)), 2),
        "ratio": round(closed / raw, 3),
        "realtime_factor": round(1e3 / closed, 1),
        "raw_realtime_factor": round(1e3 / raw, 1),
        "controller_us": {"median": round(float(np.median(c)), 3),
                          "p99": round(float(np.percentile(c, 99)), 3),
                          "max": round(float(c.max()), 3)},
        "goals": GOALS,
        "meets_goals": bool(1e3 / closed >= GOALS["realtime_factor_min"]
                            and closed / raw <= GOALS["ratio_max"]
                            and np.percentile(c, 99) <= GOALS["controller_p99_us_max"]),
    }
