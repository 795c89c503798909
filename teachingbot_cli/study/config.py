"""Protocol sections owned by ``study``: phases, methods, assignment, capture, questionnaire."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator, model_validator

from teachingbot_cli.config import Section

CaptureKind = Literal["simulated", "prompt", "folder", "camera", "robot-path"]

MIN_PRETEST_WRITINGS = 2
"""Usable pre-test writings a character needs: the style model (GMM/GMR, and K_r from its mean)
is fitted to at least two; a character with fewer is excluded by the session."""


class StudyConfig(Section):
    """The shape of a session (paper §IV-B "Experimental Protocol")."""

    repetitions: int = Field(description="L: unguided writings in pre-test and evaluation")
    iterations: int = Field(ge=1, description="M: teaching iterations per character")
    methods: list[str] = Field(min_length=1, description="methods compared (see study.methods)")
    group_by: Literal["stroke_count"] = Field(
        description="groups hold one character of each stroke count"
    )
    counterbalance: Literal["williams", "latin", "random"] = Field(
        description="how the order of method blocks is balanced across participants"
    )
    block_order: Literal["blocked", "interleaved"] = Field(
        description="blocked: a method's characters are taught together, blocks in the "
        "counterbalanced order; interleaved: all characters shuffled"
    )
    seed: int = Field(ge=0, description="study seed: group split, block order, character order")
    capture: CaptureKind = Field(
        description="default source of unguided writings: the simulated learner, images the "
        "operator is prompted for, images dropped into a watched folder, pictures taken with "
        "a camera (camera:N), or the pen path the robot records in transparent mode"
    )

    @field_validator("repetitions")
    @classmethod
    def _enough_pretest(cls, v: int) -> int:
        if v < MIN_PRETEST_WRITINGS:
            raise ValueError(f"the style model needs {MIN_PRETEST_WRITINGS} pre-test writings "
                             "per character (with fewer every character would be excluded): "
                             f"use at least {MIN_PRETEST_WRITINGS}")
        return v

    @field_validator("methods")
    @classmethod
    def _distinct_and_known(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError("a method is listed twice")
        from teachingbot_cli.study.methods import method_names

        known = method_names()
        unknown = [m for m in v if m not in known]
        if unknown:
            raise ValueError(f"unknown method {unknown[0]!r}; known: {', '.join(known)}")
        return v


class LikertItem(Section):
    id: str = Field(pattern=r"^[a-z0-9_]+$")
    text: str = Field(min_length=1)


class QuestionnaireConfig(Section):
    """Post-session questionnaire (the paper surveyed perceived improvement)."""

    scale: tuple[int, int] = Field(description="lowest and highest Likert point")
    anchors: tuple[str, str] = Field(description="what the lowest and highest points mean")
    per_method: bool = Field(description="ask every item once for each method's characters")
    items: list[LikertItem] = Field(min_length=1)

    @model_validator(mode="after")
    def _check(self) -> QuestionnaireConfig:
        lo, hi = self.scale
        if not 1 <= lo < hi <= 11:
            raise ValueError(f"scale {self.scale} must be two points 1 ≤ low < high ≤ 11")
        ids = [i.id for i in self.items]
        if len(set(ids)) != len(ids):
            raise ValueError("an item id is listed twice")
        return self


class CaptureConfig(Section):
    """How unguided writings are turned into waypoints, and how images are collected."""

    waypoints_from: Literal["image", "pen_path"] = Field(
        description="image: extract waypoints from the writing's image (the paper); pen_path: "
        "resample the recorded pen path"
    )
    image_frame: Literal["box", "ink", "auto", "markers"] = Field(
        description="box: the image is the character box (scan of the printed box, rendered "
        "trial); ink: crop to the ink (photo with an unknown box); auto: a photo or scan of "
        "the sheet (its markers, else the sheet and its printed box, else the ink); markers: "
        "the printed sheet's markers only"
    )
    max_retries: int = Field(
        ge=0, description="extra writings asked for when one cannot be split into strokes"
    )
    folder_poll_s: float = Field(gt=0, description="how often a watched folder is checked, s")
    folder_timeout_s: float = Field(gt=0, description="give up waiting for an image after, s")
    duration_per_stroke_s: float = Field(
        gt=0, description="writing duration assumed per stroke when no pen path times it, s"
    )
    match_labels: bool = Field(
        True, description="watched folder, camera and prompt: take the image whose sheet label "
        "names the writing asked for (images of other writings wait for theirs, or are asked "
        "for again at the prompt; another participant's sheet is refused); unlabelled images "
        "are taken in arrival order, or as the operator gives them")
    camera_min_sharpness: float = Field(
        0.4, gt=0, description="camera: retake when the sheet's sharpness (99.5th percentile "
        "of |Laplacian| over the grey range of the upright box) is below this")
    camera_attempts: int = Field(
        5, ge=1, description="camera: pictures tried per writing before giving up")
    camera_warmup_frames: int = Field(
        3, ge=0, description="camera: frames dropped before the kept one (stale buffers, "
        "exposure settling)")
