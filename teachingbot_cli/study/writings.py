"""From what a participant gave to the waypoints the study works with.

An unguided writing arrives as an image and/or a pen path (``study.capture``); the protocol's
``[capture] waypoints_from`` says which one is measured. Images go through the same pipeline
whether they come from a camera, a scanner or the simulated learner: the reference-guided
segmentation of ``characters.segment`` splits the ink into the reference's strokes and
resamples each to the reference's per-stroke counts (pixels), and the page mapping turns
pixels into workspace metres. A pen path is resampled per stroke in arc length.

A writing is *usable* when every stroke was found (or found with doubt): the style model and
the impedance law need all strokes; a writing with a missing stroke is recorded and flagged,
and the study asks for another one (``[capture] max_retries``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from teachingbot_cli.characters.page import Page
from teachingbot_cli.characters.reference import ReferenceCharacter
from teachingbot_cli.characters.types import PenPath, Waypoints
from teachingbot_cli.errors import DataError
from teachingbot_cli.study.capture import CapturedWriting


@dataclass(frozen=True)
class Measured:
    """The waypoints of one writing (workspace metres, reference counts; NaN where missing)."""

    waypoints: Waypoints
    statuses: tuple[str, ...]
    scores: tuple[float, ...]
    source: str  #: "image" or "pen_path"
    duration_s: float  #: Δt_c: how long the writing took (not the recording's length)
    issues: tuple[str, ...] = ()
    normalised_image: np.ndarray | None = field(default=None, repr=False)

    @property
    def usable(self) -> bool:
        return all(s != "missing" for s in self.statuses) and all(
            np.all(np.isfinite(s)) for s in self.waypoints
        )

    def summary(self) -> dict:
        return {
            "source": self.source,
            "usable": self.usable,
            # the writing's own time Δt_c (exact: a resumed session re-reads it); the
            # recording's length is the summary's ``duration_s``, set by the session
            "writing_s": float(self.duration_s),
            "strokes": list(self.statuses),
            "scores": [round(s, 4) for s in self.scores],
            "issues": list(self.issues),
        }


def writing_duration(captured: CapturedWriting) -> float:
    """Δt_c of a writing: the pen-down time of its pen path when there is one (what the
    reference builder spreads over the strokes), else the duration the source measured."""
    if captured.pen_path is not None and len(captured.pen_path):
        from teachingbot_cli.control.reference import pen_down_duration

        return float(pen_down_duration(captured.pen_path))
    return float(captured.duration_s)


def measure(captured: CapturedWriting, reference: ReferenceCharacter, page: Page,
            waypoints_from: str, image_frame: str) -> Measured:
    """The waypoints of an unguided writing, from its image or its pen path."""
    duration = writing_duration(captured)
    if waypoints_from == "pen_path" and captured.pen_path is not None:
        return from_pen_path(captured.pen_path, reference, duration)
    if captured.image is None:
        if captured.pen_path is not None:
            return from_pen_path(captured.pen_path, reference, duration)
        raise DataError("the writing came with neither an image nor a pen path")
    from teachingbot_cli.characters.photo import extract

    ex = extract(captured.image, reference, frame=image_frame, box_mm=page.char_box_m * 1000.0)
    metres = ex.waypoints.map(page.to_metres, unit="m")
    return Measured(
        metres,
        tuple(s.status for s in ex.statuses),
        tuple(float(s.score) for s in ex.statuses),
        "image",
        duration,
        tuple(ex.issues) + tuple(f"stroke {i + 1}: {s.reason}" for i, s in enumerate(ex.statuses)
                                 if s.status != "found" and s.reason),
        ex.normalised_image,
    )


def from_pen_path(path: PenPath, reference: ReferenceCharacter, duration: float) -> Measured:
    """Resample a recorded pen path to the reference's per-stroke counts."""
    from teachingbot_cli.control.reference import sample_written_waypoints

    n = reference.n_strokes
    if len(path) != n:
        nan = Waypoints(tuple(np.full((c, 2), np.nan) for c in reference.counts), "m")
        return Measured(nan, ("missing",) * n, (0.0,) * n, "pen_path", duration,
                        (f"the pen path has {len(path)} strokes, the character {n}",))
    wp = sample_written_waypoints(path, reference.counts)
    return Measured(wp, ("found",) * n, (1.0,) * n, "pen_path", duration)
