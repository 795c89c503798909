"""Per writing and per participant × character: M1, M2, D, improvement and force.

**Which writings count.**

- *D_pre / D_eval* (paper: "D = mean over the L writings"): for each pre-test and evaluation
  trial 1..L, the attempt that was usable — the session asks again (``…/retry1``, ``…/retry2``)
  when a writing cannot be split into the reference's strokes, and the first usable attempt
  replaces the unusable ones. A trial counts when that attempt completed, every stroke was found
  and its written waypoints can be read. A trial without a usable attempt, or whose usable
  attempt cannot be read, is left out (flagged): D is the mean over the trials that count, and
  ``n_pre`` / ``n_eval`` say how many that was.
- *Force*: every guided teaching writing that completed with all its control samples; a stopped
  writing (safety stop, operator) is flagged and left out, as is one whose samples are
  incomplete (a damaged file). The force of a character is the mean over its counted writings
  of each writing's mean ``|F̂_h|`` per waypoint (``metrics.mean_interaction_force``; pen-down
  ticks are those of a reference stroke, stroke index ≥ 0).
- A character is counted for its improvements and its force alike: one whose improvement is
  undefined because no pre-test or no evaluation trial counts (e.g. a session stopped before
  its evaluation) is left out of the force as well (flag ``force_uncounted``), so Table III's
  three columns describe the same cells. One with fewer than L trials in a phase counts for
  all three, with ``n_pre`` / ``n_eval`` saying how many trials D is the mean over.
- Teaching writings are not part of D (they are practice, guided or by font copy); their M1
  and M2 are still computed for the writings table.

**Unit.** Waypoints are recorded in workspace metres (camera images are mapped through the
session's page mapping; the robot's pen path is metric already). Distances are reported in
**workspace millimetres** by default, or in **pixels of the 128 × 128 images** with
``unit="px"`` — the waypoints are then mapped back through each session's page
(``characters.page.Page.to_pixels``; with the paper's 200 mm box 1 px = 1.5625 mm). The
mapping is a similarity, so D in px is D in mm divided by mm per px, and improvements are the
same in both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from teachingbot_cli.analysis import metrics as M
from teachingbot_cli.analysis.records import Flag, SessionRecords, WaypointSet, WritingRecord
from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.errors import DataError

DistanceUnit = Literal["mm", "px"]
METRICS = ("m1", "m2")
DEFAULT_METRICS = {"centre": "mean", "stroke_weight": "length"}


@dataclass
class SessionSettings:
    """What a session's protocol says about its analysis (``protocol.json``)."""

    metrics: M.MetricsConfig
    repetitions: int | None  #: L
    iterations: int | None  #: M
    methods: list[str]

    @classmethod
    def of(cls, session: SessionRecords) -> SessionSettings:
        p = session.protocol or {}
        try:
            cfg = M.MetricsConfig.model_validate(p.get("metrics") or DEFAULT_METRICS)
        except ValueError:
            cfg = M.MetricsConfig.model_validate(DEFAULT_METRICS)
        study = p.get("study") or {}
        methods = list(study.get("methods") or dict.fromkeys(session.plan_methods.values()))
        return cls(cfg, study.get("repetitions"), study.get("iterations"), methods)


@dataclass
class WritingMetrics:
    """What the analysis adds to a recorded writing."""

    m1: float = float("nan")
    m2: float = float("nan")
    counted: str = ""  #: "D_pre", "D_eval", "force" or "" (not counted)


@dataclass
class Cell:
    """One participant × character."""

    participant: str
    level: Any
    kind: str
    char: str
    strokes: int | None
    method: str
    status: str  #: ok, excluded, incomplete
    n_pre: int = 0
    n_eval: int = 0
    d_pre: dict[str, float] = field(default_factory=lambda: dict.fromkeys(METRICS, np.nan))
    d_eval: dict[str, float] = field(default_factory=lambda: dict.fromkeys(METRICS, np.nan))
    improvement: dict[str, float] = field(default_factory=lambda: dict.fromkeys(METRICS, np.nan))
    n_guided: int = 0
    n_guided_counted: int = 0
    n_guided_stopped: int = 0
    force_n: float = float("nan")
    force_true_n: float = float("nan")
    notes: list[str] = field(default_factory=list)

    def row(self) -> dict[str, Any]:
        """A flat row (``cells`` table)."""
        out: dict[str, Any] = {"participant": self.participant, "level": self.level,
                               "kind": self.kind, "char": self.char, "strokes": self.strokes,
                               "method": self.method, "status": self.status,
                               "n_pre": self.n_pre, "n_eval": self.n_eval}
        for m in METRICS:
            out[f"d_pre_{m}"] = self.d_pre[m]
            out[f"d_eval_{m}"] = self.d_eval[m]
            out[f"improvement_{m}"] = self.improvement[m]
        out.update({"n_guided": self.n_guided, "n_guided_counted": self.n_guided_counted,
                    "n_guided_stopped": self.n_guided_stopped, "force_n": self.force_n,
                    "force_true_n": self.force_true_n, "notes": "; ".join(self.notes)})
        return out


# ---------------------------------------------------------------------------------------------
# Units


def to_unit(ws: WaypointSet, unit: DistanceUnit, page: dict[str, Any]) -> Waypoints:
    """A recorded waypoint set (metres) as :class:`Waypoints` in mm or image pixels."""
    strokes = [np.asarray(s, dtype=float) for s in ws.strokes]
    if ws.unit == "px":  # not written by the study, but a set in pixels is read as such
        strokes = [_page(page).to_metres(s) for s in strokes]
    elif ws.unit != "m":
        raise DataError(f"waypoints in unit {ws.unit!r}: expected 'm' or 'px'")
    if unit == "mm":
        return Waypoints(tuple(1000.0 * s for s in strokes), "m")
    if unit == "px":
        p = _page(page)
        return Waypoints(tuple(p.to_pixels(s) for s in strokes), "px")
    raise ValueError(f"unit {unit!r}: use 'mm' or 'px'")


def _page(page: dict[str, Any]):
    from teachingbot_cli.characters.page import Page

    try:
        return Page(int(page["image_size"]), float(page["char_box_m"]),
                    tuple(page["centre_m"]), tuple(page["workspace_m"]))
    except (KeyError, TypeError, ValueError):
        raise DataError("the session manifest has no page mapping (plan.extra.page): "
                        "distances in px need it; use unit mm") from None


def mm_per_px(page: dict[str, Any]) -> float | None:
    try:
        return 1000.0 * float(page["char_box_m"]) / int(page["image_size"])
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None


# ---------------------------------------------------------------------------------------------
# Per session


def reference_of(session: SessionRecords, char: str) -> WaypointSet | None:
    """The character's reference waypoints, from the first writing of it that recorded them."""
    for w in session.writings:
        if w.char == char and "reference" in w.waypoints and w.waypoints["reference"].complete:
            return w.waypoints["reference"]
    return None


def writing_metrics(w: WritingRecord, reference: WaypointSet | None, unit: DistanceUnit,
                    page: dict[str, Any], cfg: M.MetricsConfig) -> tuple[float, float]:
    """M1 and M2 of one writing against its reference (NaN when either is incomplete)."""
    ref = w.waypoints.get("reference") or reference
    written = w.waypoints.get("written")
    if ref is None or written is None or not ref.complete or not written.complete:
        return float("nan"), float("nan")
    if len(written.strokes) != len(ref.strokes):
        return float("nan"), float("nan")
    r, x = to_unit(ref, unit, page), to_unit(written, unit, page)
    return M.metric("m1", x, r, cfg), M.metric("m2", x, r, cfg)


def session_cells(session: SessionRecords, unit: DistanceUnit = "mm"
                  ) -> tuple[list[Cell], dict[str, WritingMetrics], list[Flag]]:
    """Every character of a session: its cell, each writing's metrics, and what was left out."""
    settings = SessionSettings.of(session)
    pid = session.participant
    flags: list[Flag] = []
    per_writing: dict[str, WritingMetrics] = {}
    refs = {c: reference_of(session, c) for c in session.plan_characters}
    cache = session.metric_cache.setdefault(unit, {})
    for w in session.writings:
        if w.key not in cache:
            cache[w.key] = writing_metrics(w, refs.get(w.char), unit, session.page,
                                           settings.metrics)
        per_writing[w.key] = WritingMetrics(*cache[w.key])

    cells = []
    for char in session.plan_characters:
        ref = refs.get(char)
        cell = Cell(pid, session.level, session.kind, char,
                    len(ref.strokes) if ref is not None else None,
                    session.plan_methods.get(char, ""), "ok")
        mine = [w for w in session.writings if w.char == char]
        for phase in ("pretest", "evaluation"):
            counted = _phase_trials(session, char, phase, mine, per_writing,
                                    settings.repetitions, flags)
            label = "D_pre" if phase == "pretest" else "D_eval"
            for key in counted:
                per_writing[key].counted = label
            n = len(counted)
            if phase == "pretest":
                cell.n_pre = n
            else:
                cell.n_eval = n
            for m in METRICS:
                vals = [getattr(per_writing[k], m) for k in counted]
                d = float(np.mean(vals)) if vals else float("nan")
                (cell.d_pre if phase == "pretest" else cell.d_eval)[m] = d
        for m in METRICS:
            if cell.n_pre and cell.n_eval:
                try:
                    cell.improvement[m] = M.improvement(cell.d_pre[m], cell.d_eval[m])
                except DataError as e:
                    flags.append(Flag("improvement_undefined", f"{m.upper()}: {e}", pid, char))
        _force(cell, mine, per_writing, flags)
        if cell.n_guided_counted and not (cell.n_pre and cell.n_eval):
            _uncount_force(cell, mine, per_writing, flags)
        if char in session.excluded:
            cell.status = "excluded"
            cell.notes.append(f"excluded: {session.excluded[char]}")
        elif not cell.n_eval or not cell.n_pre or (
                settings.repetitions and min(cell.n_pre, cell.n_eval) < settings.repetitions):
            cell.status = "incomplete"
            cell.notes.append(f"{cell.n_pre} pre-test and {cell.n_eval} evaluation trial(s) "
                              "count")
        cells.append(cell)
    return cells, per_writing, flags


def _phase_trials(session: SessionRecords, char: str, phase: str, mine: list[WritingRecord],
                  per_writing: dict[str, WritingMetrics], repetitions: int | None,
                  flags: list[Flag]) -> list[str]:
    """Keys of the writings that count for D of one phase: one per trial (see the module)."""
    pid = session.participant
    writings = [w for w in mine if w.phase == phase and w.trial is not None]
    trials = sorted({w.trial for w in writings})
    if repetitions and writings:
        trials = sorted(set(trials) | set(range(1, int(repetitions) + 1)))
    counted = []
    for t in trials:
        attempts = sorted((w for w in writings if w.trial == t), key=lambda w: w.attempt)
        if not attempts:
            if not (phase == "evaluation" and char in session.excluded):
                flags.append(Flag("trial_missing", f"{phase} trial {t} was not recorded", pid,
                                  char, f"{char}/{phase}/{t}"))
            continue
        usable = [w for w in attempts if w.status == "completed" and w.usable]
        if not usable:
            flags.append(Flag("trial_missing", f"{phase} trial {t}: no usable attempt among "
                              f"{len(attempts)} (strokes not found): not counted", pid, char,
                              attempts[-1].key))
            continue
        chosen = usable[0]
        wm = per_writing[chosen.key]
        if not (np.isfinite(wm.m1) and np.isfinite(wm.m2)):
            flags.append(Flag("trial_unreadable", f"{phase} trial {t}: the usable attempt's "
                              f"waypoints cannot be read from {chosen.file}: not counted", pid,
                              char, chosen.key, chosen.file))
            continue
        counted.append(chosen.key)
    return counted


def _uncount_force(cell: Cell, mine: list[WritingRecord],
                   per_writing: dict[str, WritingMetrics], flags: list[Flag]) -> None:
    """A cell without an improvement (no pre-test or no evaluation trial counts) is left out of
    the force too: Table III's improvement and force then describe the same cells."""
    missing = "evaluation" if cell.n_pre else "pre-test"
    flags.append(Flag("force_uncounted", f"{cell.n_guided_counted} guided writing(s) left out "
                      f"of the force: no {missing} trial counts, so the character has no "
                      "improvement either", cell.participant, cell.char))
    for w in mine:
        if per_writing[w.key].counted == "force":
            per_writing[w.key].counted = ""
    cell.n_guided_counted = 0
    cell.force_n = cell.force_true_n = float("nan")
    cell.notes.append(f"force not counted: no {missing} trial counts")


def _force(cell: Cell, mine: list[WritingRecord], per_writing: dict[str, WritingMetrics],
           flags: list[Flag]) -> None:
    guided = [w for w in mine if w.phase == "teaching" and w.guided]
    cell.n_guided = len(guided)
    forces, true = [], []
    for w in guided:
        if w.status != "completed":
            cell.n_guided_stopped += 1
            flags.append(Flag("guided_stopped", f"guided writing {w.status} "
                              f"({w.stop_reason or 'no reason'}): left out of the force",
                              w.participant, w.char, w.key, w.file))
            continue
        if w.force_n is None:
            why = ("its control samples are incomplete" if not w.samples_complete
                   else "no force could be computed")
            flags.append(Flag("samples_incomplete", f"guided writing left out of the force: "
                              f"{why} ({w.file})", w.participant, w.char, w.key, w.file))
            continue
        per_writing[w.key].counted = "force"
        forces.append(w.force_n)
        if w.force_true_n is not None:
            true.append(w.force_true_n)
    cell.n_guided_counted = len(forces)
    if forces:
        cell.force_n = float(np.mean(forces))
    if true and len(true) == len(forces):
        cell.force_true_n = float(np.mean(true))
