"""The loop watcher: a watched loop computes exactly what an unwatched one does, and what it
streams are the recorded samples of every 20th tick."""

from __future__ import annotations

import numpy as np
import pytest

from teachingbot_cli.control.controller import (
    LOOP_WATCH,
    ControlSettings,
    run_guided_writing,
    run_transparent_writing,
)
from teachingbot_cli.live.stream import ControlStream, decimation
from teachingbot_cli.record import samples, schemas
from teachingbot_cli.robot import evaluate as ev
from teachingbot_cli.robot.mujoco_sim import MujocoRobot
from tests.control.test_controller import PushingHand
from tests.control.test_fused_step import assert_identical

START_NS = 946_684_800 * 10**9 + 7 * 10**9


class Published:
    """Stands in for the server: keeps what is published."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, str, bytes, int]] = []

    def publish(self, topic, schema, payload, ns) -> None:
        self.messages.append((topic, schema, payload, ns))

    def publish_many(self, topic, schema, payloads, times) -> None:
        for payload, ns in zip(payloads, times, strict=True):
            self.publish(topic, schema, payload, ns)

    def publish_json(self, topic, schema, message, ns) -> None:
        self.publish(topic, schema, schemas.encode_json(message), ns)

    def topic(self, name):
        return [(p, ns) for t, _, p, ns in self.messages if t == name]


@pytest.fixture(scope="module")
def robot(paper_protocol):
    return MujocoRobot(paper_protocol.scene, paper_protocol.robot)


@pytest.fixture(scope="module")
def reference(paper_protocol, char_source):
    from teachingbot_cli.characters.page import Page

    page = Page.from_config(paper_protocol.page, paper_protocol.characters.image_size)
    strokes = ev.medians_in_metres(char_source.get("十"), page)
    start = np.r_[strokes[0][0], paper_protocol.trajectory.pen_up_height_m]
    return ev.fixed_stiffness_reference(paper_protocol, strokes, 800.0, 1.5, start)


def watched(stream, fn):
    token = LOOP_WATCH.set(stream)
    try:
        return fn()
    finally:
        LOOP_WATCH.reset(token)


def test_a_watched_loop_is_unchanged_and_streams_the_recorded_rows(paper_protocol, robot,
                                                                   reference):
    settings = ControlSettings.from_protocol(paper_protocol)
    robot.reset_to_tip(reference.x[0])
    plain = run_guided_writing(robot, reference, PushingHand(), settings=settings)
    out = Published()
    stream = ControlStream(out, rate_hz=50, wake_hz=500, per_wake_max=10_000)  # all, mid-loop
    stream.writing(START_NS, guided=True)
    robot.reset_to_tip(reference.x[0])
    seen = watched(stream, lambda: run_guided_writing(robot, reference, PushingHand(),
                                                      settings=settings))
    stream.stop()
    assert_identical(plain, seen)

    fields = samples.from_guided_writing(seen, reference.stroke)
    every = samples.encode_rows(fields)[::20]
    ns = START_NS + np.rint(seen.t[::20] * 1e9).astype(np.int64)
    got = out.topic("/control/state")
    assert [p for p, _ in got] == [r.tobytes() for r in every]
    assert [n for _, n in got] == ns.tolist()
    assert stream.published == len(every) and stream.thinned == 0
    pens = out.topic("/scene/pen")
    assert pens and pens[-1][1] == ns[-1]  # the pen ends where the last sample is


def test_an_unguided_loop_streams_no_stroke(paper_protocol, robot, reference):
    settings = ControlSettings.from_protocol(paper_protocol)
    out = Published()
    stream = ControlStream(out)
    stream.writing(START_NS, guided=False)
    robot.reset_to_tip(reference.x[0])
    g = watched(stream, lambda: run_transparent_writing(robot, 0.3, None, settings=settings))
    stream.stop()
    decoded = samples.decode([p for p, _ in out.topic("/control/state")])
    assert len(decoded["t"]) == len(g.t[::20]) and np.all(decoded["stroke"] == -1)
    np.testing.assert_array_equal(decoded["x"], g.x[::20])


def test_a_loop_faster_than_real_time_is_thinned_evenly(paper_protocol, robot, reference):
    settings = ControlSettings.from_protocol(paper_protocol)
    out = Published()
    stream = ControlStream(out, wake_hz=0.001, per_wake_max=30)  # one drain: the final one
    stream.writing(START_NS, guided=True)
    robot.reset_to_tip(reference.x[0])
    g = watched(stream, lambda: run_guided_writing(robot, reference, PushingHand(),
                                                   settings=settings))
    stream.stop()
    every = samples.encode_rows(samples.from_guided_writing(g, reference.stroke))[::20]
    got = [p for p, _ in out.topic("/control/state")]
    assert len(got) == 30 and stream.thinned == len(every) - 30
    positions = [next(i for i, r in enumerate(every) if r.tobytes() == p) for p in got]
    assert positions[0] == 0 and positions[-1] == len(every) - 1  # the whole writing, evenly
    assert max(np.diff(positions)) - min(np.diff(positions)) <= 1


def test_decimation_is_in_robot_time():
    assert decimation(0.001, 50) == 20
    assert decimation(0.001, 2000) == 1
    with pytest.raises(ValueError):
        decimation(0.001, 0)


def test_safety_rules_are_announced_as_they_act(paper_protocol, robot, char_source):
    import json

    from teachingbot_cli.characters.page import Page
    from tests.control.test_safety import BrokenHand

    settings = ControlSettings.from_protocol(paper_protocol)
    page = Page.from_config(paper_protocol.page, paper_protocol.characters.image_size)
    strokes = ev.medians_in_metres(char_source.get("十"), page)
    start = np.r_[strokes[0][0], paper_protocol.trajectory.pen_up_height_m]
    stiff = ev.fixed_stiffness_reference(paper_protocol, strokes, 5000.0, 1.0, start)
    out = Published()
    stream = ControlStream(out)
    stream.writing(START_NS, guided=True)
    robot.reset_to_tip(stiff.x[0])
    hand = BrokenHand([0.0, 2.0, 0.0], 0.1, 1.0)  # raises at 0.3 s: a hand fault stops
    g = watched(stream, lambda: run_guided_writing(robot, stiff, hand, settings=settings))
    stream.stop()
    assert g.stop_reason == "hand_fault"
    lines = [json.loads(p) for p, _ in out.topic("/log")]
    assert lines and all(m["name"] == "teachingbot.live" for m in lines)
    said = {m["message"].split(" at t")[0].split(" from t")[0]: m for m in lines}
    assert said["safety stiffness_clamp (limit)"]["level"] == 3  # WARNING; 5000 N/m > K_max
    stop = said["safety stop: hand_fault"]
    assert stop["level"] == 4  # ERROR
    assert f"t = {g.stop.t:.3f} s" in stop["message"]
    assert len(lines) == len({e.rule for e in g.events})  # each rule once


class _LoopElsewhere:
    """An ``ExternalLoop`` as ``robot.franka`` is one: the loop runs on arrays of its own (there
    in a robot process and shared memory, here in a thread) while the caller's ``watch`` is
    called every few ms."""

    def __init__(self, robot):
        self.robot, self.dt = robot, robot.dt

    def run_loop(self, ref, n_ticks, settings, transparent, watch=None):
        import threading
        import time

        from teachingbot_cli.control.controller import LoopArrays, _run, loop_length

        arrays = LoopArrays.allocate(loop_length(settings, self.robot, n_ticks))
        arrays.reset()  # before anyone watches, as robot.franka does: no row written yet
        out = {}
        loop = threading.Thread(target=lambda: out.update(g=_run(
            self.robot, ref, n_ticks, None, settings, transparent, False, arrays)))
        loop.start()
        while loop.is_alive():
            if watch is not None:
                watch(arrays)
            time.sleep(0.002)
        loop.join()
        return out["g"]


def test_a_loop_in_the_robots_own_process_is_watched_through_run_loop(paper_protocol, robot,
                                                                      reference):
    from teachingbot_cli.live.stream import fields_from_log

    settings = ControlSettings.from_protocol(paper_protocol)
    out = Published()
    stream = ControlStream(out, wake_hz=200, per_wake_max=10_000)
    stream.writing(START_NS, guided=True)
    robot.reset_to_tip(reference.x[0])
    g = watched(stream, lambda: run_guided_writing(_LoopElsewhere(robot), reference, None,
                                                   settings=settings))
    stream.stop()
    assert g.completed and g.n == reference.n
    rows = np.column_stack([g.t, g.x, g.v, g.x_d, g.v_d, g.stiffness, g.damping, g.force_est,
                            g.tau, np.zeros(g.n)])[::20]  # the log's L_* columns
    expected = samples.encode_rows(fields_from_log(rows, None, reference.stroke[::20]))
    got = out.topic("/control/state")
    assert [p for p, _ in got] == [r.tobytes() for r in expected]  # no truth on a real robot
