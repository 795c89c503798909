"""The 1 kHz loop on the screen: its log rows, decimated, published from a thread of their own.

The controller hands a :class:`~teachingbot_cli.control.controller.LoopWatch` its
preallocated log before the first tick and stores the number of finished ticks in a list after
each one — nothing else happens in the loop for the viewer. :class:`ControlStream` is that
watcher: a thread wakes ``wake_hz`` times a second, reads the rows finished since it last looked
and publishes every ``1/rate_hz`` s *of the robot's time* as a ``teachingbot.ControlSample``
(the file's schema; the bytes of a row are those the file holds for the same tick), then moves
the pen tip on ``/scene/pen``.

What "live" means: on the real robot the loop runs at the robot's 1 kHz, so the screen gets
``rate_hz`` samples per second of wall time, at most ``1/wake_hz`` s late. In simulation the loop
runs ~100× faster than real time and is never held back for a viewer: the stream keeps the same
``rate_hz`` per second of *simulated* time, published as fast as the loop produces it, with the
files' time stamps (a writing appears within a few of the viewer's frames, at full plotting
resolution). If the thread falls behind, it skips to the newest rows (at most ``MAX_BATCH`` per
wake): the live view drops samples, the recording never does.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

import numpy as np

from teachingbot_cli.control import controller as ctl
from teachingbot_cli.live import scene
from teachingbot_cli.record import samples as sample_codec
from teachingbot_cli.record import schemas, topics

DEFAULT_RATE_HZ = 50.0
WAKE_HZ = 30.0
MAX_BATCH = 2_000  #: samples published per wake at most (the newest ones)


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


def publish_samples(server, fields: dict[str, np.ndarray], start_ns: int) -> int:
    """Publish per-tick arrays as ControlSample messages at ``start_ns + t``; returns how many."""
    rows = sample_codec.encode_rows(fields)
    ns = start_ns + np.rint(np.asarray(fields["t"], dtype=float) * 1e9).astype(np.int64)
    for row, t_ns in zip(rows, ns.tolist(), strict=True):
        server.publish(topics.CONTROL, schemas.CONTROL_SAMPLE, row.tobytes(), t_ns)
    return len(rows)


@dataclass
class PenTrail:
    """The pen of one writing on ``/scene/pen``: each update adds an ``ink/<n>`` entity."""

    batch: int = 0
    previous: np.ndarray | None = None

    def update(self, server, x: np.ndarray, contact: np.ndarray | None, ns: int) -> None:
        if len(x) == 0:
            return
        msg = scene.pen(x, contact, ns, self.batch, self.previous)
        server.publish_json(scene.PEN, "foxglove.SceneUpdate", msg, ns)
        self.batch += 1
        self.previous = np.asarray(x[-1], dtype=float)


@dataclass
class _Run:
    """One run of the loop being watched."""

    log: np.ndarray
    truth: np.ndarray | None
    stroke: np.ndarray | None  #: the reference's stroke per tick (guided), else None: −1
    start_ns: int
    step: int
    done: list[int] = field(default_factory=lambda: [0])
    next: int = 0
    pen: PenTrail = field(default_factory=PenTrail)


class ControlStream:
    """The loop's watcher (``controller.LOOP_WATCH``) that publishes to a ``LiveServer``."""

    def __init__(self, server, rate_hz: float = DEFAULT_RATE_HZ, wake_hz: float = WAKE_HZ):
        if not rate_hz > 0 or not wake_hz > 0:
            raise ValueError("live rates must be positive")
        self.server = server
        self.rate_hz = float(rate_hz)
        self._period = 1.0 / wake_hz
        self._runs: list[_Run] = []
        self._lock = threading.Lock()
        self._publishing = threading.Lock()
        self._start_ns = 0
        self._guided = True
        self.published = 0
        self.skipped = 0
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
    def watch(self, dt: float, log: np.ndarray, truth: np.ndarray | None,
              ref: np.ndarray) -> list[int]:
        try:
            stroke = ref[:, ctl.R_STROKE].astype(np.int32) if self._guided else None
            run = _Run(log, truth, stroke, self._start_ns, decimation(dt, self.rate_hz))
        except Exception:  # whatever goes wrong here, the loop runs unwatched
            return [0]
        with self._lock:
            self._runs.append(run)
        return run.done

    # -- the publishing thread --------------------------------------------------------------
    def _serve(self) -> None:
        while not self._stop.wait(self._period):
            try:
                self._drain()
            except Exception:  # the view must never stop on its own: try again next wake
                pass

    def flush(self) -> None:
        """Publish what every loop watched so far has finished (between writings)."""
        self._drain()

    def _drain(self) -> None:
        with self._publishing:
            with self._lock:
                runs = list(self._runs)
            for i, run in enumerate(runs):
                self._publish(run)
                if i < len(runs) - 1:  # a newer loop started: this one has ended
                    with self._lock:
                        self._runs.remove(run)

    def _publish(self, run: _Run) -> None:
        n = run.done[0]
        if n <= run.next:
            return
        first = -(-run.next // run.step) * run.step
        idx = np.arange(first, n, run.step)
        run.next = n
        if len(idx) > MAX_BATCH:
            self.skipped += len(idx) - MAX_BATCH
            idx = idx[-MAX_BATCH:]
        if len(idx) == 0:
            return
        stroke = np.full(len(idx), -1, dtype=np.int32)
        if run.stroke is not None:
            inside = idx < len(run.stroke)
            stroke[inside] = run.stroke[idx[inside]]
        truth = run.truth[idx] if run.truth is not None else None
        fields = fields_from_log(run.log[idx], truth, stroke)
        self.published += publish_samples(self.server, fields, run.start_ns)
        last_ns = run.start_ns + int(round(float(fields["t"][-1]) * 1e9))
        run.pen.update(self.server, fields["x"], fields.get("pen_contact"), last_ns)

    def stop(self) -> None:
        """Stop the thread after publishing what is finished."""
        self._stop.set()
        self._thread.join(timeout=5)
        self.flush()
