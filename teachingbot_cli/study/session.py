"""One participant's session: paper Algorithm 1 for every character, recorded, resumable.

Per character, in the order of the participant's assignment (``study.assignment``):

1. **pre-test** — L unguided writings; their waypoints (``study.writings``) and durations;
2. the character's **method** (``study.methods``) is set up from them: style encoding, K_r, B_r;
3. **teaching** — M iterations; each is an unguided practice writing (FC) or a guided writing
   (the robot follows the method's targets with its K_d, B_d, the learner's recorded writing
   goes back to the method);
4. **evaluation** — L unguided writings.

Every writing is one MCAP file (``record``), listed in the session manifest right after it is
closed, with the writing source's snapshot. ``resume`` replays the recorded writings into the
methods (recomputing their plans, which are pure functions of the recorded data and of random
streams derived from the seed and each writing's key), restores the source's snapshot, and goes
on with the first writing not recorded — so a resumed session gives exactly the writings of an
uninterrupted one. The session never looks inside the participant: it asks a
:class:`~teachingbot_cli.study.capture.WritingSource` for writings and, on a guided writing,
passes the :class:`~teachingbot_cli.robot.interface.Hand` (simulation only) to the controller.
"""

from __future__ import annotations

import contextlib
import json
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.characters.sheet import WritingKey
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.config import atomic_write_text
from teachingbot_cli.errors import DataError, StorageError, TBError, describe_os_error
from teachingbot_cli.record import topics
from teachingbot_cli.seeding import stream
from teachingbot_cli.study.capture import CapturedWriting, WritingRequest, WritingSource
from teachingbot_cli.study.config import MIN_PRETEST_WRITINGS
from teachingbot_cli.study.lock import LOCK_NAME, SessionLock
from teachingbot_cli.study.methods import Guidance, Method, Practice, get_method
from teachingbot_cli.study.operator import Action, AutoOperator, Operator, SessionAborted
from teachingbot_cli.study.participants import Participant
from teachingbot_cli.study.protocol import Protocol
from teachingbot_cli.study.writings import Measured, measure

if typing.TYPE_CHECKING:
    from teachingbot_cli.record.writer import WritingRecorder

SIM_EPOCH_NS = 946_684_800 * 10**9
"""Simulated sessions time their files from 2000-01-01 UTC, one 100 s slot per writing, so that
the files do not depend on when the simulation ran (resumed runs are byte-identical)."""
SIM_SLOT_NS = 100 * 10**9

Progress = Callable[[dict[str, Any]], None]


class SessionObserver(typing.Protocol):
    """Follows a session from outside the teaching system (the live view, ``live``): it gets the
    progress events and each writing's recorder as it opens, to tap what the file gets. What it
    raises is dropped: an observer never costs a writing."""

    def progress(self, event: dict[str, Any]) -> None: ...

    def writing(self, recorder: Any) -> None: ...


@dataclass
class WritingOutcome:
    """What the study keeps of one writing while the session runs (or replays)."""

    key: str
    status: str
    measured: Measured | None = None
    guided_summary: dict[str, Any] = field(default_factory=dict)


@dataclass
class SessionResult:
    participant: str
    folder: Path
    status: str
    writings: int
    resumed: int
    seconds: float
    stops: list[str] = field(default_factory=list)


def session_folder(out: Path, protocol: Protocol, participant: Participant) -> Path:
    """``<out>/<protocol name>/<participant id>``: one folder per session."""
    return Path(out) / protocol.protocol.name / participant.id


def writings_per_character(protocol: Protocol) -> int:
    s = protocol.study
    return 2 * s.repetitions + s.iterations


class Session:
    """Runs (or resumes) one participant's session into ``folder``."""

    def __init__(
        self,
        protocol: Protocol,
        participant: Participant,
        folder: Path,
        source: WritingSource,
        *,
        slot: int,
        hand=None,
        robot_factory: Callable[[], Any] | None = None,
        operator: Operator | None = None,
        resume: bool = False,
        progress: Progress | None = None,
        char_source=None,
        simulated_clock: bool | None = None,
        observer: SessionObserver | None = None,
    ):
        self.protocol = protocol
        self.protocol_digest = protocol.digest()  #: in every writing's file: hashed once
        self.participant = participant
        self.folder = Path(folder)
        self.source = source
        self.hand = hand
        self.robot_factory = robot_factory
        self.operator = operator or AutoOperator()
        self.resume = resume
        self.progress = progress or (lambda _e: None)
        self.observer = observer
        if observer is not None:
            self.progress = _and_tell(self.progress, observer)
        self.char_source = char_source
        self.slot = slot
        self.simulated_clock = (participant.kind == "simulated") if simulated_clock is None \
            else simulated_clock
        self._robot = None
        self._settings = None
        self.seed = participant.seed if participant.seed is not None else protocol.study.seed
        self.manifest = None
        self._n_recorded_before = 0
        self._writing_path: Path | None = None  #: the file being recorded (error messages)
        self._lock = None
        self.stops: list[str] = []

    # ------------------------------------------------------------------------------ setup
    def _plan(self):
        from teachingbot_cli.characters.reference import reference_for
        from teachingbot_cli.study.assignment import assign

        chars = self.protocol.characters.set
        counts = {c: reference_for(self.protocol, c, self.char_source).n_strokes for c in chars}
        s = self.protocol.study
        for m in s.methods:
            get_method(m)
        return assign(self.participant.id, self.slot, chars, counts, s.methods, s.seed,
                      s.counterbalance, s.block_order)

    def _open_manifest(self, assignment):
        from teachingbot_cli.record.manifest import (
            MANIFEST_NAME,
            check_files,
            load_manifest,
            new_manifest,
        )

        digest = self.protocol_digest
        path = self.folder / MANIFEST_NAME
        if path.exists():
            if not self.resume:
                raise TBError(f"{self.folder} already holds a session of {self.participant.id}: "
                              "use --resume to continue it, or choose another --out")
            manifest = load_manifest(self.folder)
            manifest.check_protocol(self.protocol.protocol.name, digest)
            if manifest.participant.id != self.participant.id:
                raise DataError(f"{path} is the session of {manifest.participant.id}, not "
                                f"{self.participant.id}")
            problems = check_files(self.folder, manifest)
            if problems:
                raise DataError(f"{path}: {problems[0]} — the session folder was changed; "
                                "restore the file or start a new session")
            if manifest.plan.extra.get("assignment") != assignment.to_json():
                raise DataError(f"{path}: the recorded plan differs from this run's plan "
                                "(the participant's slot or seed, or the protocol's characters, "
                                "changed); resume it with the files it started with")
            for stale in sorted(self.folder.glob("*.partial")):  # kept, never overwritten
                stale.rename(_unused(stale.with_name(stale.name + ".interrupted")))
            if manifest.source_snapshot:
                self.source.restore(manifest.source_snapshot)
            return manifest
        if self.folder.exists() and any(f.name != LOCK_NAME for f in self.folder.iterdir()):
            raise TBError(f"{self.folder} is not empty but holds no session manifest: choose "
                          "another --out")
        self.folder.mkdir(parents=True, exist_ok=True)
        manifest = new_manifest(
            protocol_name=self.protocol.protocol.name, protocol_digest=digest,
            participant_id=self.participant.id, participant_kind=self.participant.kind,
            participant_level=self.participant.level,
            plan_characters=[c for c, _ in assignment.schedule],
            plan_methods={c: m for c, m in assignment.schedule},
            plan_extra={"assignment": assignment.to_json(), "seed": self.seed,
                        "page": self._page_json()},
        )
        atomic_write_text(self.folder / "protocol.json", json.dumps(
            self.protocol.model_dump(mode="json"), ensure_ascii=False, indent=1) + "\n")
        manifest.save(self.folder)
        return manifest

    def _log_lock_takeover(self) -> None:
        """The lock file named a runner that no longer holds it: said in the manifest."""
        prev = self._lock.previous if self._lock is not None else None
        if prev is None:
            return
        state = {False: "no longer running", True: "its pid is in use again, but it held no "
                 "lock", None: "on another host; it held no lock"}[prev.alive()]
        self.manifest.add_operator_event(
            "lock_taken_over", reason=f"the session's lock was left by {prev.describe()} "
            f"({state}): taken over", data=prev.to_json())
        self.manifest.save(self.folder)

    def _page_json(self) -> dict[str, Any]:
        p = self.protocol.page
        return {"image_size": self.protocol.characters.image_size, "char_box_m": p.char_box_m,
                "centre_m": list(p.centre_m), "workspace_m": list(p.workspace_m)}

    @property
    def robot(self):
        if self._robot is None:
            if self.robot_factory is None:
                raise TBError("this protocol guides writings with the robot, but no robot "
                              "backend was given (use --robot sim)")
            from teachingbot_cli.control.controller import ControlSettings

            self._robot = self.robot_factory()
            self._settings = ControlSettings.from_protocol(self.protocol)
        return self._robot

    # ------------------------------------------------------------------------------ run
    def run(self) -> SessionResult:
        """Run (or resume) the session. A file-system failure (read-only, permission, disk
        full, file too large) stops it with a :class:`StorageError` naming the file; what was
        recorded before stays listed in the manifest, and ``--resume`` continues from there."""
        try:
            with SessionLock(self.folder) as lock:  # one runner per session folder
                self._lock = lock
                return self._run()
        except OSError as e:
            n = len(self.manifest.writings) if self.manifest is not None else 0
            kept = (f"the {n} writing(s) recorded before are kept: fix it and run again with "
                    "--resume") if n else "nothing of this session was recorded yet"
            raise StorageError(describe_os_error(e, self._writing_path or self.folder,
                                                 then=kept)) from None

    def _run(self) -> SessionResult:
        from teachingbot_cli.characters.reference import page_for

        t0 = time.monotonic()
        assignment = self._plan()
        self.manifest = self._open_manifest(assignment)
        self._log_lock_takeover()
        self._n_recorded_before = len(self.manifest.writings)
        self.page = page_for(self.protocol)
        total = len(assignment.schedule) * writings_per_character(self.protocol)
        self.progress({"kind": "start", "participant": self.participant.id, "total": total,
                       "done": self._n_recorded_before,
                       "characters": [c for c, _ in assignment.schedule],
                       "methods": dict(assignment.schedule),
                       "repetitions": self.protocol.study.repetitions,
                       "iterations": self.protocol.study.iterations})
        try:
            for index, (char, method_name) in enumerate(assignment.schedule):
                self.progress({"kind": "character", "participant": self.participant.id,
                               "char": char, "method": method_name, "index": index})
                self._character(char, method_name)
            questionnaire = self._questionnaire(assignment)
            self.manifest.status = "complete"
            if questionnaire is not None:
                self.manifest.plan.extra["questionnaire"] = questionnaire
            self.manifest.save(self.folder)
        except SessionAborted as e:
            self.manifest.status = "aborted"
            self.manifest.add_operator_event("abort", reason=str(e))
            self.manifest.save(self.folder)
            raise
        finally:
            if self._robot is not None:
                self._robot.stop()
        self.progress({"kind": "done", "participant": self.participant.id})
        return SessionResult(self.participant.id, self.folder, self.manifest.status,
                             len(self.manifest.writings),
                             self._n_recorded_before, time.monotonic() - t0, self.stops)

    # ------------------------------------------------------------------------------ Algorithm 1
    def _character(self, char: str, method_name: str) -> None:
        from teachingbot_cli.characters.reference import reference_for

        reference = reference_for(self.protocol, char, self.char_source)
        reference_m = reference.waypoints_m(self.page)
        L, M = self.protocol.study.repetitions, self.protocol.study.iterations
        method_cls = get_method(method_name)
        ctx = _CharacterContext(char, method_name, reference, reference_m)

        pretest = [self._unguided(ctx, "pretest", trial, sees_reference=False)
                   for trial in range(1, L + 1)]
        usable = [o.measured for o in pretest if o.measured is not None and o.measured.usable]
        if len(usable) < MIN_PRETEST_WRITINGS:
            self._exclude(ctx, f"only {len(usable)} usable pre-test writing(s); the style model "
                          f"needs {MIN_PRETEST_WRITINGS}")
            return
        ctx.duration_s = float(np.mean([m.duration_s for m in usable]))
        method: Method = method_cls(self.protocol, reference_m, [m.waypoints for m in usable])
        for m in range(1, M + 1):
            rng = stream(self.seed, "teach", char, m)
            teaching = method.teach(m, rng)
            if isinstance(teaching, Practice):
                out = self._unguided(ctx, "teaching", m, teaching.sees_reference, iteration=m)
            else:
                out = self._guided(ctx, m, teaching)
            readable = out.measured is not None and out.measured.usable
            method.observe(m, teaching, out.measured.waypoints if readable else None)
        for trial in range(1, L + 1):
            self._unguided(ctx, "evaluation", trial, sees_reference=False)

    def _exclude(self, ctx: _CharacterContext, reason: str) -> None:
        self.manifest.add_operator_event("character_excluded", key=ctx.char, reason=reason)
        self.manifest.save(self.folder)
        self.stops.append(f"{ctx.char}: excluded ({reason})")

    # ------------------------------------------------------------------------------ writings
    def _key(self, char: str, phase: str, trial: int, attempt: int = 0) -> str:
        return str(WritingKey(char, phase, trial, attempt))

    def _unguided(self, ctx: _CharacterContext, phase: str, trial: int, sees_reference: bool,
                  iteration: int | None = None) -> WritingOutcome:
        retries = self.protocol.capture.max_retries if phase != "teaching" else 0
        out = None
        for attempt in range(retries + 1):
            key = self._key(ctx.char, phase, trial, attempt)
            out = self._recorded(key) or self._write_unguided(
                ctx, phase, trial, key, sees_reference, iteration)
            if out.status != "completed" or (out.measured is not None and out.measured.usable):
                break
        return out

    def _guided(self, ctx: _CharacterContext, m: int, teaching: Guidance) -> WritingOutcome:
        key = self._key(ctx.char, "teaching", m)
        return self._recorded(key, guided=True) or self._write_guided(ctx, m, key, teaching)

    def _before(self, request: WritingRequest, guided: bool) -> Action:
        action = self.operator.before_writing(request, guided)
        if action.paused_s > 0:
            self.manifest.add_operator_event("pause", key=request.key,
                                             data={"seconds": round(action.paused_s, 1)})
        if action.kind == "abort":
            raise SessionAborted(f"session aborted by the operator before {request.key}: "
                                 f"{action.reason}")
        return action

    def _request(self, ctx, phase, trial, key, sees_reference) -> WritingRequest:
        return WritingRequest(self.participant.id, ctx.char, phase, trial, ctx.method,
                              sees_reference, key)

    def _write_unguided(self, ctx, phase, trial, key, sees_reference, iteration) -> WritingOutcome:
        from teachingbot_cli.record import topics

        request = self._request(ctx, phase, trial, key, sees_reference)
        action = self._before(request, guided=False)
        rec, path = self._recorder(ctx, phase, trial, key, iteration, guided=False)
        if action.kind == "skip":
            return self._skipped(rec, path, key, action)
        with rec:
            rec.event("writing_start", t=0.0, phase=phase, trial=trial,
                      data={"sees_reference": sees_reference})
            rec.waypoints(topics.REFERENCE, ctx.reference_m)
            captured: CapturedWriting = self.source.write(request)
            try:
                measured = measure(captured, ctx.reference, self.page,
                                   self.protocol.capture.waypoints_from,
                                   self.protocol.capture.image_frame)
            except DataError as e:
                measured = None
                rec.event("unreadable", t=captured.duration_s, reason=str(e), log_level="WARNING")
            if captured.image is not None:
                rec.image(captured.image, t=captured.duration_s)
            if measured is not None:
                rec.waypoints(topics.WRITTEN, _recordable(measured.waypoints),
                              t=captured.duration_s, status=list(measured.statuses))
            # duration_s: the recording's length (its /writing message says the same);
            # writing_s (in measured.summary()): the writing's own time, Δt_c
            summary = {"duration_s": float(captured.duration_s),
                       **(measured.summary() if measured else {"usable": False})}
            rec.close("completed", end_t=captured.duration_s, extra={"measured": summary,
                                                                     "notes": captured.notes})
        self._commit(key, path, "completed", summary, rec)
        return WritingOutcome(key, "completed", measured)

    def _write_guided(self, ctx, m, key, teaching: Guidance) -> WritingOutcome:
        from teachingbot_cli.control.controller import run_guided_writing
        from teachingbot_cli.control.reference import (
            build_reference,
            recorded_pen_path,
            sample_written_waypoints,
        )
        from teachingbot_cli.record import topics

        request = self._request(ctx, "teaching", m, key, False)
        action = self._before(request, guided=True)
        rec, path = self._recorder(ctx, "teaching", m, key, m, guided=True)
        if action.kind == "skip":
            return self._skipped(rec, path, key, action)
        robot = self.robot
        start = self._start_position(teaching.targets)
        reference = build_reference(teaching.targets, teaching.gains, duration_s=ctx.duration_s,
                                    start_m=start, trajectory=self.protocol.trajectory,
                                    impedance=self.protocol.impedance)
        if hasattr(robot, "reset_to_tip"):  # a simulated arm is placed there
            robot.reset_to_tip(reference.x[0])
        elif hasattr(robot, "move_to_tip"):  # a real one moves there (the operator said go)
            robot.move_to_tip(reference.x[0])
        with rec:
            rec.event("writing_start", t=0.0, phase="teaching", trial=m)
            rec.waypoints(topics.REFERENCE, ctx.reference_m)
            rec.waypoints(topics.TRAINING, teaching.targets)
            self._record_plan(rec, teaching, m)
            gw = run_guided_writing(robot, reference, self.hand, settings=self._settings,
                                    char=ctx.char, key=key)
            n = gw.n
            # the reference tick of each executed tick (the robot's clock may skip ticks)
            ticks = np.minimum(np.rint(gw.t / reference.dt).astype(int), reference.n - 1)
            stroke = reference.stroke[ticks]
            fields = {"x": gw.x, "v": gw.v, "x_d": gw.x_d, "v_d": gw.v_d, "k_d": gw.stiffness,
                      "b_d": gw.damping, "f_h": gw.force_est, "tau": gw.tau,
                      "stroke": stroke, "pen_contact": gw.pen_down}
            if gw.hand_force is not None:
                fields["f_hand"] = gw.hand_force
            if gw.contact_force is not None:
                fields["f_contact"] = gw.contact_force
            rec.samples(gw.t, fields)
            if gw.events:
                rec.safety(gw.events)
            if gw.client_us is not None:  # a real robot: how the loop kept the robot's pace
                _record_loop_timing(rec, gw)
            measured = None
            if gw.completed:
                x_ref = gw.x if n == reference.n else np.column_stack(
                    [np.interp(np.arange(reference.n) * reference.dt, gw.t, gw.x[:, a])
                     for a in range(3)])
                path_written = recorded_pen_path(reference, x_ref)
                wp = sample_written_waypoints(path_written, ctx.reference.counts)
                measured = Measured(wp, ("found",) * len(wp), (1.0,) * len(wp), "robot",
                                    float(sum(w.t_end - w.t_start for w in reference.windows())))
                rec.waypoints(topics.WRITTEN, wp, t=float(gw.t[-1]))
            else:
                self.stops.append(f"{key}: {gw.stop_reason}")
            status = "completed" if gw.completed else "stopped"
            summary = {"duration_s": float(gw.t[-1]) if n else 0.0,  # the recording's length
                       "writing_s": measured.duration_s if measured else None,  # pen-down time
                       "usable": measured is not None, "stop_reason": gw.stop_reason,
                       "ticks": int(n), "mean_force_n": _mean_force(gw, stroke),
                       "stretch": round(reference.stretch, 6)}
            rec.close(status, stop_reason="" if gw.completed else gw.stop_reason,
                      end_t=float(gw.t[-1]) if n else 0.0,
                      extra={"guided": summary, "timing": reference.timing_summary()})
        self._commit(key, path, status, summary, rec)
        _end_on_arm_fault(robot, key, gw)
        return WritingOutcome(key, status, measured, summary)

    def _record_plan(self, rec, teaching: Guidance, m: int) -> None:
        d = teaching.details
        gains = teaching.gains
        rec.stiffness(gains.stiffness, gains.damping, k_r=d.get("k_r"), k_s=d.get("k_s"),
                      iteration=m, damping_law=self.protocol.impedance.damping_law)
        if "via_indices" in d:
            via = Waypoints(tuple(np.asarray(v).reshape(-1, 2) for v in d["via_values"]), "m")
            counts = teaching.targets.counts
            rec.waypoints(topics.VIAPOINTS, via,
                          phase=[np.asarray(i, dtype=float) / max(n - 1, 1)
                                 for i, n in zip(d["via_indices"], counts, strict=True)])
            post = Waypoints(tuple(d["posterior_mean"]), "m")
            rec.waypoints(topics.POSTERIOR, post,
                          variance=[np.asarray(s) ** 2 for s in d["posterior_std"]])
            rec.waypoints(topics.STYLE_MEAN, Waypoints(tuple(d["gmr_mean"]), "m"))

    def _start_position(self, targets: Waypoints) -> np.ndarray:
        """Where a guided writing starts: at the pen-up height above the first stroke's start,
        as after a pen-up transfer (the simulated arm is placed there; a real arm is brought
        there by the operator's positioning move before the learner takes the handle)."""
        first = targets.strokes[0][0]
        return np.array([first[0], first[1], self.protocol.trajectory.pen_up_height_m])

    # ------------------------------------------------------------------------------ records
    def _recorder(self, ctx, phase, trial, key, iteration, guided):
        from teachingbot_cli.record.writer import WritingMeta, WritingRecorder, writing_filename

        index = len(self.manifest.writings) + 1
        path = self.folder / writing_filename(index, key)
        meta = WritingMeta(
            participant=self.participant.id, char=ctx.char, method=ctx.method, phase=phase,
            trial=trial, key=key, protocol_name=self.protocol.protocol.name,
            protocol_digest=self.protocol_digest, iteration=iteration, guided=guided,
            extra={"level": self.participant.level, "kind": self.participant.kind,
                   "page": self._page_json()},
        )
        start_ns = SIM_EPOCH_NS + index * SIM_SLOT_NS if self.simulated_clock else None
        self._writing_path = path
        return self._observed(WritingRecorder(path, meta, start_ns=start_ns)), path

    def _observed(self, rec):
        if self.observer is not None:
            with contextlib.suppress(Exception):
                self.observer.writing(rec)
        return rec

    def _skipped(self, rec, path, key, action: Action) -> WritingOutcome:
        with rec:
            rec.event("skip", t=0.0, actor="operator", reason=action.reason)
            rec.close("skipped", stop_reason=action.reason, end_t=0.0)
        self.manifest.add_operator_event("skip", key=key, reason=action.reason)
        self._commit(key, path, "skipped", {"reason": action.reason, "usable": False}, rec)
        return WritingOutcome(key, "skipped")

    def _commit(self, key: str, path: Path, status: str, summary: dict[str, Any],
                rec: WritingRecorder) -> None:
        """List the closed recording ``rec`` (its hash taken as it was written) in the
        manifest."""
        from teachingbot_cli.record.manifest import commit_writing

        commit_writing(self.folder, self.manifest, key, path.name, status, summary,
                       self.source.snapshot(), rec.sha256)
        self.progress({"kind": "writing", "participant": self.participant.id, "key": key,
                       "status": status, "done": len(self.manifest.writings)})

    def _recorded(self, key: str, guided: bool = False) -> WritingOutcome | None:
        """A writing already in the manifest (resume): its outcome, read back from its file."""
        entry = self.manifest.entry(key)
        if entry is None:
            return None
        from teachingbot_cli.record.reader import read_writing

        data = read_writing(self.folder / entry.file)
        if not data.finished:
            raise DataError(f"{self.folder / entry.file}: listed as recorded but cannot be read "
                            f"back ({'; '.join(data.problems) or 'no /writing message'})")
        measured = None
        msgs = data.topic(topics.WRITTEN)
        if msgs:
            wp = Waypoints.from_list([s["points"] for s in msgs[-1]["strokes"]], "m")
            statuses = tuple(s.get("status", "found") for s in msgs[-1]["strokes"])
            s = entry.summary
            measured = Measured(wp, statuses, tuple(s.get("scores", [1.0] * len(wp))),
                                s.get("source", "robot"),
                                float(s.get("writing_s", s.get("duration_s")) or 0.0))
        return WritingOutcome(key, entry.status, measured, dict(entry.summary))

    # ------------------------------------------------------------------------------ end
    def _questionnaire(self, assignment) -> dict | None:
        cfg = self.protocol.questionnaire
        if self.participant.kind != "human":
            return None
        labels = [f"{m} ({' '.join(assignment.groups[m])})" for m in assignment.method_order]
        answers = self.operator.questionnaire(cfg, labels)
        if not answers:
            return None
        from teachingbot_cli.record.writer import WritingMeta, WritingRecorder

        path = self.folder / "questionnaire.mcap"
        meta = WritingMeta(participant=self.participant.id, char="", method="", phase="questionnaire",
                           trial=0, key="questionnaire", protocol_name=self.protocol.protocol.name,
                           protocol_digest=self.protocol_digest)
        with self._observed(WritingRecorder(path, meta)) as rec:
            rec.questionnaire(answers, scale=cfg.scale, anchors=cfg.anchors, t=0.0)
        self._commit("questionnaire", path, "completed", {"answers": answers}, rec)
        return answers


@dataclass
class _CharacterContext:
    char: str
    method: str
    reference: Any
    reference_m: Waypoints
    duration_s: float = 0.0


def _unused(path: Path) -> Path:
    """``path``, or ``path-2``, ``path-3`` … if it is taken (a writing killed again keeps the
    file of its earlier interruption)."""
    candidate, n = path, 1
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.name}-{n}")
    return candidate


def _and_tell(progress: Progress, observer: SessionObserver) -> Progress:
    def both(event: dict[str, Any]) -> None:
        progress(event)
        with contextlib.suppress(Exception):
            observer.progress(event)

    return both


def _recordable(wp: Waypoints) -> Waypoints:
    """Missing strokes (NaN) are recorded as empty point lists; their status says why."""
    return Waypoints(tuple(s if np.all(np.isfinite(s)) else np.zeros((0, 2)) for s in wp), wp.unit)


def _record_loop_timing(rec, gw) -> None:
    """The client's time per tick and the robot's clock, as an attachment (``loop_timing.npy``:
    columns t, robot period, client µs) and summary metadata."""
    import io

    period = np.diff(gw.t, prepend=gw.t[0] - gw.dt) if gw.n else np.zeros(0)
    table = np.column_stack([gw.t, period, gw.client_us[:gw.n]]) if gw.n else np.zeros((0, 3))
    blob = io.BytesIO()
    np.save(blob, table)
    rec.attach("loop_timing.npy", blob.getvalue(), "application/x-npy")
    c = gw.client_us[:gw.n]
    span = float(gw.t[-1] - gw.t[0]) if gw.n > 1 else 0.0
    rec.metadata("robot_loop", {
        "ticks": str(gw.n),
        "client_us_median": f"{np.median(c):.1f}" if c.size else "",
        "client_us_p99": f"{np.percentile(c, 99):.1f}" if c.size else "",
        "client_us_p999": f"{np.percentile(c, 99.9):.1f}" if c.size else "",
        "skipped_ticks": str(int(np.sum(np.round(period[1:] / gw.dt) - 1))) if gw.n > 1 else "0",
        "ticks_per_robot_s": f"{(gw.n - 1) / span:.1f}" if span > 0 else "",
    })


def _end_on_arm_fault(robot, key: str, gw) -> None:
    """A real arm that faulted (reflex, lost connection, stall) cannot go on: the writing is
    recorded, the session stops with one line saying what libfranka reported and what to do.
    So does an arm whose torque control did not end cleanly after a writing that completed."""
    raised = next((e for e in gw.events if e.rule == "robot_fault"), None)
    if not getattr(robot, "fault_ends_session", False) or raised is None:
        return
    from teachingbot_cli.errors import RobotFault

    reason = raised.message or raised.describe()
    raise RobotFault(f"the FR3 stopped writing {key}: {reason} — check the arm, run "
                     "`tb robot recover`, then continue with `tb session run ... --resume` "
                     "(everything recorded is kept)")


def _mean_force(gw, stroke: np.ndarray) -> float:
    """Mean |F̂_h| over the pen-down ticks of a guided writing (a quick summary; the analysis
    computes the paper's force per waypoint from the samples)."""
    down = stroke >= 0
    if not np.any(down):
        return 0.0
    return round(float(np.linalg.norm(gw.force_est[down], axis=1).mean()), 6)
