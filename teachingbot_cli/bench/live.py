"""The closed loop with and without a live viewer: the cost per tick, in one run.

The loop of ``bench/control`` (a guided writing of 木, simulated FR3, a hand on the handle) runs
in blocks of writings, in turn:

- ``none``: nobody watches (no live view);
- ``viewer``: ``tb session run --live`` as it runs — the live server, the control stream
  watching the loop and publishing from its thread, and a WebSocket client in another process
  (``live.client``, standing in for Foxglove) subscribed to every channel and reading.

Figures are per tick of the loop alone (``run_guided_writing``; what the stream publishes after
the loop ended is ``publish_after_ms``). ``overhead`` = viewer / none − 1 from the fastest block
of each (goal ≤ 5 %), with the median blocks' ratio beside it; blocks are interleaved so that
load on a shared machine hits both alike. In simulation the loop runs ~100× faster than real
time, so the stream publishes ~100× more per second of wall time than on the robot: this is
the worst case.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

GOALS = {"overhead_max": 0.05}


def _client(url: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "teachingbot_cli.live.client", url],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)


def run(quick: bool) -> dict:
    from teachingbot_cli.bench.control import _SwayingHand, writing_scene
    from teachingbot_cli.control.controller import LOOP_WATCH, run_guided_writing
    from teachingbot_cli.live.stream import ControlStream
    from teachingbot_cli.live.view import SESSION_CHANNELS

    try:
        import websockets  # noqa: F401  (the client process needs it)

        from teachingbot_cli.live.server import LiveServer, sdk
        sdk()
    except ImportError as e:
        return {"error": f"needs foxglove-sdk and websockets (pip install -e '.[dev]'): {e}"}

    robot, settings, reference = writing_scene(8.0)
    pairs = 4 if quick else 16

    def writing(stream=None) -> tuple[float, float, float, float]:
        """One writing, per tick: the loop's wall µs and its thread's CPU µs, the publishing
        thread's CPU µs during the loop; and the ms to publish what was left after it."""
        robot.reset_to_tip(reference.x[0])
        token = None
        if stream is not None:
            stream.writing(10**18, guided=True)
            pub0 = stream.thread_cpu_s
            token = LOOP_WATCH.set(stream)
        c0, t0 = time.thread_time(), time.perf_counter()
        try:
            g = run_guided_writing(robot, reference, _SwayingHand(), settings=settings)
        finally:
            if token is not None:
                LOOP_WATCH.reset(token)
        wall_us = (time.perf_counter() - t0) / g.n * 1e6
        cpu_us = (time.thread_time() - c0) / g.n * 1e6
        if stream is None:
            return wall_us, cpu_us, 0.0, 0.0
        pub_us = (stream.thread_cpu_s - pub0) / g.n * 1e6
        t1 = time.perf_counter()
        stream.flush()
        return wall_us, cpu_us, pub_us, (time.perf_counter() - t1) * 1e3

    writing()  # compile (or load the cached kernels) and warm up
    server = LiveServer(port=0)
    for topic, schema_name in SESSION_CHANNELS.items():
        server.channel(topic, schema_name)
    stream = ControlStream(server)
    client = _client(server.url)
    try:
        deadline = time.monotonic() + 30
        while server.subscriptions < len(SESSION_CHANNELS) and time.monotonic() < deadline:
            time.sleep(0.05)
        if server.subscriptions < len(SESSION_CHANNELS):
            raise RuntimeError("the viewer process did not subscribe within 30 s")
        none, viewer = [], []
        for i in range(pairs):  # alternating which goes first
            for watched in ((False, True) if i % 2 == 0 else (True, False)):
                (viewer if watched else none).append(writing(stream if watched else None))
        published = stream.published
    finally:
        stream.stop()
        server.stop()
        try:
            out, _ = client.communicate(timeout=30)
            received = json.loads(out.strip().splitlines()[-1])["messages"]
        except Exception:
            client.kill()
            received = {}
    none_a, viewer_a = np.asarray(none), np.asarray(viewer)  # columns: wall, cpu, pub, after
    wall_ratio = viewer_a[:, 0] / none_a[:, 0]
    # the publisher and the loop share the GIL: its CPU time is added to the loop's timeline
    cpu_ratio = (viewer_a[:, 1] + viewer_a[:, 2]) / none_a[:, 1]
    overhead = float(np.median(cpu_ratio)) - 1.0

    def med(a, col):
        return round(float(np.median(a[:, col])), 3)

    return {
        "writing": f"木, {reference.n} ticks, guided, hand on the handle; {pairs} pairs of "
                   "writings (none, viewer), alternating order",
        "loop_cpu_us_per_tick": {"none": med(none_a, 1), "viewer": med(viewer_a, 1)},
        "publisher_cpu_us_per_tick": med(viewer_a, 2),
        "overhead": round(overhead, 4),
        "overhead_quartiles": [round(float(q) - 1.0, 4) for q in np.percentile(cpu_ratio, [25, 75])],
        "loop_wall_us_per_tick": {"none": med(none_a, 0), "viewer": med(viewer_a, 0),
                                  "none_min": round(float(none_a[:, 0].min()), 3),
                                  "viewer_min": round(float(viewer_a[:, 0].min()), 3)},
        "overhead_wall": round(float(np.median(wall_ratio)) - 1.0, 4),
        "overhead_wall_quartiles": [round(float(q) - 1.0, 4)
                                    for q in np.percentile(wall_ratio, [25, 75])],
        "publish_after_ms": med(viewer_a, 3),
        "samples_published": int(published),
        "viewer_received": received,
        "goals": GOALS,
        "meets_goals": bool(overhead <= GOALS["overhead_max"]),
    }
