"""The 1 kHz loop on the screen: its log rows, decimated, published from a thread of their own.

The controller hands a :class:`~teachingbot_cli.control.controller.LoopWatch` its
preallocated ``LoopArrays`` before the first tick (a loop in the robot's own process, through
``run_loop``'s ``watch``, in shared memory); nothing happens in a tick for the viewer.
:class:`ControlStream` is that watcher: a thread wakes ``wake_hz`` times a second, finds the rows
finished since it last looked (the log is NaN until a tick writes its row, the time first)
and publishes every ``1/rate_hz`` s *of the robot's time* as a ``teachingbot.ControlSample``
(the file's schema; the bytes of a row are those the file holds for the same tick), then moves
the pen tip on ``/scene/pen``. A safety rule that acts, or a stop, is announced on ``/log`` at
the next wake (name ``teachingbot.live``; the writing's file gets the full account, with counts
and worst values, when the loop ends — and so does the live view).

What "live" means: on the real robot the loop runs at the robot's 1 kHz, so the screen gets
``rate_hz`` samples per second of wall time, at most ``1/wake_hz`` s late. In simulation the loop
runs ~100× faster than real time and is never held back for a viewer: the stream keeps the same
``rate_hz`` per second of *simulated* time, published as fast as the loop produces it, with the
files' time stamps (a writing appears within a few of the viewer's frames, at full plotting
resolution) — but the thread then wakes only ``WAKE_HZ_FAST`` times a second, and a wake sends
at most ``PER_WAKE_MAX`` samples, thinned evenly, so that the viewer's cost does not grow with the
loop's speed (on the robot a wake has 2–3 samples; ``tb view`` replays a simulated writing whole).
wake): the live view drops samples, the recording never does.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teachingbot_cli.control import controller as ctl
from teachingbot_cli.control import safety as sf
from teachingbot_cli.live import scene
from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import schemas, topics

DEFAULT_RATE_HZ = 50.0
WAKE_HZ = 20.0
WAKE_HZ_FAST = 5.0  #: wakes per second while the loop runs faster than real time (simulation)
FAST = 2.0  #: robot seconds per wall second above which a loop counts as fast
PER_WAKE_MAX = 100  #: samples published per wake at most, thinned evenly
PEN_HZ = 10.0  #: pen updates per second of wall time at most
LIVE_LOG_NAME = "teachingbot.live"  #: /log lines the live view adds (the files' are teachingbot)


def decimation(dt: float, rate_hz: float) -> int:
    """Ticks between published samples: ``1/rate_hz`` s of robot time (at least 1)."""
    if not rate_hz > 0:
        raise ValueError(f"live rate {rate_hz!r} Hz: must be positive")
    return max(1, int(round(1.0 / (rate_hz * dt))))


def fields_from_log(rows: np.ndarray, truth: np.ndarray | None,
                    stroke: np.ndarray) -> dict[str, np.ndarray]:
    """ControlSample fields of controller log rows (``controller.L_*`` columns), as
    ``study.session`` records them: the truth columns give pen contact, hand and contact force."""
    out = {
        "t": rows[:, ctl.L_T], "x": rows[:, ctl.L_X:ctl.L_X + 3],
        "v": rows[:, ctl.L_V:ctl.L_V + 3], "x_d": rows[:, ctl.L_XD:ctl.L_XD + 3],
        "v_d": rows[:, ctl.L_VD:ctl.L_VD + 3], "k_d": rows[:, ctl.L_K:ctl.L_K + 3],
        "b_d": rows[:, ctl.L_B:ctl.L_B + 3], "f_h": rows[:, ctl.L_F:ctl.L_F + 3],
        "tau": rows[:, ctl.L_TAU:ctl.L_TAU + ctl.N_JOINTS], "stroke": stroke,
    }
    if truth is not None:
        out["pen_contact"] = truth[:, 6] > 0.5
        out["f_hand"] = truth[:, 0:3]
        out["f_contact"] = truth[:, 3:6]
    return out


class SampleEncoder:
    """``record.samples.encode_rows`` for many small batches of one field set: the layout and
    the field prefixes are worked out once (from a one-row message encode_rows makes), each
    batch only fills in the values — the same bytes (the tests compare them with the files)."""

    def __init__(self, fields: dict[str, np.ndarray]):
        one = {k: np.asarray(v)[:1] for k, v in fields.items()}
        self.layout = sample_codec.layout_for(list(one))
        self.dtype = self.layout.dtype
        self.template = sample_codec.encode_rows(one).view(self.dtype)

    def matches(self, fields: dict[str, np.ndarray]) -> bool:
        return set(fields) == set(self.layout.names)

    def rows(self, fields: dict[str, np.ndarray]) -> np.ndarray:
        n = len(fields["t"])
        rec = np.repeat(self.template, n)
        for f in self.layout.fields:
            rec[f.name] = fields[f.name]
        return rec.view(np.uint8).reshape(n, self.dtype.itemsize)


def publish_samples(server, fields: dict[str, np.ndarray], start_ns: int,
                    encoder: SampleEncoder | None = None) -> int:
    """Publish per-tick arrays as ControlSample messages at ``start_ns + t``; returns how many."""
    rows = encoder.rows(fields) if encoder is not None else sample_codec.encode_rows(fields)
    ns = start_ns + np.rint(np.asarray(fields["t"], dtype=float) * 1e9).astype(np.int64)
    raw, size = rows.tobytes(), rows.shape[1]
    server.publish_many(topics.CONTROL, schemas.CONTROL_SAMPLE,
                        [raw[i:i + size] for i in range(0, len(raw), size)], ns.tolist())
    return len(rows)


@dataclass
class PenTrail:
    """The pen of one writing on ``/scene/pen``: each update moves the tip and adds an
    ``ink/<n>`` entity with the path since the last. Updates are sent at most ``PEN_HZ`` times a
    second of wall time (the samples in between are kept for the next), so that the pen costs
    the same however fast the loop runs."""

    batch: int = 0
    previous: np.ndarray | None = None
    pending: list = field(default_factory=list)
    sent_at: float = float("-inf")

    def update(self, server, x: np.ndarray, contact: np.ndarray | None, ns: int, *,
               final: bool = False) -> None:
        if len(x):
            self.pending.append((x, contact, ns))
        now = time.monotonic()
        if not self.pending or (not final and now - self.sent_at < 1.0 / PEN_HZ):
            return
        xs = np.concatenate([p[0] for p in self.pending])
        cs = None if self.pending[0][1] is None else np.concatenate([p[1] for p in self.pending])
        ns = self.pending[-1][2]
        self.pending.clear()
        server.publish_json(scene.PEN, "foxglove.SceneUpdate",
                            scene.pen(xs, cs, ns, self.batch, self.previous), ns)
        self.batch += 1
        self.previous = np.asarray(xs[-1], dtype=float)
        self.sent_at = now


@dataclass
class _Run:
    """One run of the loop being watched: its ``controller.LoopArrays`` and what was sent."""

    arrays: Any
    truth: np.ndarray | None
    stroke: np.ndarray | None  #: the reference's stroke per reference tick (guided), else −1
    start_ns: int
    step: int
    dt: float
    announced: set = field(default_factory=set)
    next: int = 0
    pen: PenTrail = field(default_factory=PenTrail)
    encoder: SampleEncoder | None = None

    def finished(self) -> int:
        """Rows the loop has finished: all once it has ended; before that, those above the
        newest row that has a time (the log is NaN until a tick writes its row, time first)."""
        progress = self.arrays.progress
        if progress[1] == 1.0:
            return int(progress[0])
        t = self.arrays.log[:, ctl.L_T]
        lo, hi = self.next, len(t)  # rows below self.next are known to be written
        while lo < hi:  # the first NaN time: rows fill from the top
            mid = (lo + hi) // 2
            if np.isnan(t[mid]):
                hi = mid
            else:
                lo = mid + 1
        return max(self.next, lo - 1)


class ControlStream:
    """The loop's watcher (``controller.LOOP_WATCH``) that publishes to a ``LiveServer``."""

    def __init__(self, server, rate_hz: float = DEFAULT_RATE_HZ, wake_hz: float = WAKE_HZ,
                 per_wake_max: int = PER_WAKE_MAX):
        if not rate_hz > 0 or not wake_hz > 0 or per_wake_max < 1:
            raise ValueError("live rates must be positive")
        self.per_wake_max = int(per_wake_max)
        self.server = server
        self.rate_hz = float(rate_hz)
        self._period = 1.0 / wake_hz
        self._fast_period = max(self._period, 1.0 / WAKE_HZ_FAST)
        self._fast = False  # the last loop ran faster than real time
        self._clock: tuple[float, float] | None = None  # (wall, robot time) at the last wake
        self._runs: list[_Run] = []
        self._lock = threading.Lock()
        self._publishing = threading.Lock()
        self._start_ns = 0
        self._guided = True
        self.published = 0
        self.thinned = 0  #: decimated samples left out because a wake had more than the maximum
        self.thread_cpu_s = 0.0  #: CPU time the publishing thread spent (the benchmark's figure)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="tb-live-control", daemon=True)
        self._thread.start()

    # -- the session's side -----------------------------------------------------------------
    def writing(self, start_ns: int, guided: bool) -> None:
        """The next loop runs for the writing that started at ``start_ns`` (its file's clock);
        a guided one follows a reference (its stroke index is published)."""
        self.flush()
        self._start_ns, self._guided = int(start_ns), bool(guided)

    # -- the loop's side (controller.LoopWatch) ---------------------------------------------
    def watch(self, dt: float, arrays, truth: np.ndarray | None, ref: np.ndarray) -> None:
        """A loop is about to run on ``arrays`` (``controller.LoopArrays``)."""
        try:
            stroke = ref[:, ctl.R_STROKE].astype(np.int32) if self._guided else None
            run = _Run(arrays, truth, stroke, self._start_ns, decimation(dt, self.rate_hz),
                       float(dt))
        except Exception:  # whatever goes wrong here, the loop runs unwatched
            return
        with self._lock:
            self._runs.append(run)

    def external(self, dt: float, ref: np.ndarray) -> Callable[[Any], bool]:
        """For a loop in the robot's own process (``ExternalLoop.run_loop(watch=…)``): called
        every few ms with its arrays in shared memory; takes them the first time, never asks
        the loop to end."""
        seen: list[bool] = []

        def watch(arrays) -> bool:
            if not seen:
                seen.append(True)
                self.watch(dt, arrays, None, ref)
            return False

        return watch

    # -- the publishing thread --------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.wait(self._fast_period if self._fast else self._period):
            t0 = time.thread_time()
            try:
                self._drain()
            except Exception:  # the view must never stop on its own: try again next wake
                pass
            self.thread_cpu_s += time.thread_time() - t0

    def flush(self) -> None:
        """Publish what every loop watched so far has finished (between writings: the loops
        have ended)."""
        self._drain(final=True)

    def _drain(self, final: bool = False) -> None:
        with self._publishing:
            with self._lock:
                runs = list(self._runs)
            for i, run in enumerate(runs):
                ended = final or i < len(runs) - 1  # a newer loop started: this one has ended
                self._publish(run, ended)
                if i < len(runs) - 1:
                    with self._lock:
                        self._runs.remove(run)

    def _publish(self, run: _Run, ended: bool = False) -> None:
        self._announce(run)
        n = run.finished()
        if n <= run.next:
            if ended:
                run.pen.update(self.server, np.zeros((0, 3)), None, 0, final=True)
            return
        # every `step` ticks of the robot's clock (rows are ticks unless the robot skipped some)
        ticks = np.rint(run.arrays.log[run.next:n, ctl.L_T] / run.dt).astype(np.int64)
        keep = np.flatnonzero(ticks % run.step == 0)
        idx, ticks = run.next + keep, ticks[keep]
        run.next = n
        if len(idx) > self.per_wake_max:  # faster than real time: evenly fewer
            pick = np.unique(np.rint(np.linspace(0, len(idx) - 1, self.per_wake_max)).astype(int))
            self.thinned += len(idx) - len(pick)
            idx, ticks = idx[pick], ticks[pick]
        if len(idx) == 0:
            if ended:
                run.pen.update(self.server, np.zeros((0, 3)), None, 0, final=True)
            return
        if run.stroke is not None:  # as the session records it: the reference tick's stroke
            stroke = run.stroke[np.minimum(ticks, len(run.stroke) - 1)]
        else:
            stroke = np.full(len(idx), -1, dtype=np.int32)
        truth = run.truth[idx] if run.truth is not None else None
        fields = fields_from_log(run.arrays.log[idx], truth, stroke)
        self._pace(float(fields["t"][-1]))
        if run.encoder is None or not run.encoder.matches(fields):
            run.encoder = SampleEncoder(fields)
        self.published += publish_samples(self.server, fields, run.start_ns, run.encoder)
        last_ns = run.start_ns + int(round(float(fields["t"][-1]) * 1e9))
        run.pen.update(self.server, fields["x"], fields.get("pen_contact"), last_ns, final=ended)

    def _pace(self, robot_t: float) -> None:
        """Is the loop faster than real time? (robot seconds per wall second since last time)"""
        now = time.monotonic()
        if self._clock is not None and robot_t > self._clock[1] and now > self._clock[0]:
            self._fast = (robot_t - self._clock[1]) / (now - self._clock[0]) > FAST
        self._clock = (now, robot_t)

    def _announce(self, run: _Run) -> None:
        """A /log line for each safety rule that started acting, and for a stop."""
        acted = []
        mem, events = run.arrays.mem, run.arrays.events
        if mem[ctl.M_STOP_RULE] >= 0 and "stop" not in run.announced:
            run.announced.add("stop")
            acted.append((int(mem[ctl.M_STOP_RULE]), int(mem[ctl.M_STOP_TICK]), True))
            run.announced.add(acted[-1][0])  # the rule that stopped is said once, as the stop
        for code in np.flatnonzero(events[:, sf.EV_COUNT] > 0).tolist():
            if code not in run.announced:
                acted.append((code, int(events[code, sf.EV_FIRST]), False))
        for code, tick, stop in acted:
            run.announced.add(code)
            name, kind, _ = sf.RULES.get(code, (f"rule {code}", "", ""))
            row = run.arrays.log[tick, ctl.L_T] if 0 <= tick < len(run.arrays.log) else np.nan
            t = float(row) if np.isfinite(row) else max(tick, 0) * run.dt  # the robot's clock
            ns = run.start_ns + int(round(t * 1e9))
            text = (f"safety stop: {name} at t = {t:.3f} s" if stop
                    else f"safety {name} ({kind}) from t = {t:.3f} s")
            self.server.publish_json(topics.LOG, "foxglove.Log", {
                "timestamp": scene.stamp(ns), "level": schemas.LOG_LEVELS["ERROR" if stop
                                                                          else "WARNING"],
                "message": text, "name": LIVE_LOG_NAME, "file": "", "line": 0}, ns)

    def stop(self) -> None:
        """Stop the thread after publishing what is finished."""
        self._stop.set()
        self._thread.join(timeout=5)
        self.flush()
