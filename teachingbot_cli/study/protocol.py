"""The protocol file: every parameter of a study, validated, in one object.

A protocol is a TOML file in ``protocols/`` with one table per concern; each table's schema is
owned by the package that uses it (``characters.config``, ``style.config``, ``control.config``,
``study.config``). ``protocols/paper.toml`` holds the paper's values; other protocols
``extends`` it and override what differs.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path

from pydantic import Field

from teachingbot_cli import config
from teachingbot_cli.analysis.config import MetricsConfig
from teachingbot_cli.characters.config import CharactersConfig, PageConfig
from teachingbot_cli.config import Section
from teachingbot_cli.control.config import (
    ControlConfig,
    ImpedanceConfig,
    RobotConfig,
    SafetyConfig,
    SceneConfig,
    TrajectoryConfig,
)
from teachingbot_cli.errors import ConfigError
from teachingbot_cli.paths import PROTOCOLS_DIR
from teachingbot_cli.study.config import CaptureConfig, QuestionnaireConfig, StudyConfig
from teachingbot_cli.style.config import GPConfig, StyleConfig, ViapointsConfig


class ProtocolInfo(Section):
    name: str = Field(min_length=1, pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""


class Protocol(Section):
    protocol: ProtocolInfo
    characters: CharactersConfig
    page: PageConfig
    study: StudyConfig
    capture: CaptureConfig
    questionnaire: QuestionnaireConfig
    impedance: ImpedanceConfig
    trajectory: TrajectoryConfig
    style: StyleConfig
    viapoints: ViapointsConfig
    gp: GPConfig
    metrics: MetricsConfig
    control: ControlConfig
    safety: SafetyConfig
    robot: RobotConfig
    scene: SceneConfig

    def digest(self) -> str:
        """A short hash of every value: studies with different digests are not pooled."""
        blob = json.dumps(self.model_dump(mode="json"), sort_keys=True, ensure_ascii=False)
        return hashlib.sha256(blob.encode()).hexdigest()[:12]


#: How often each robot backend runs the control loop, seconds, and where that comes from:
#: ``[control] period_s`` must be this. The simulation steps at ``[scene] timestep_s``; a
#: backend for the real arm adds its fixed rate here (the FR3's loop runs at 1 kHz).
ROBOT_TICK_S: dict[str, Callable[[Protocol], tuple[float, str]]] = {
    "mujoco": lambda p: (p.scene.timestep_s, "scene.timestep_s"),
}


def check_consistency(protocol: Protocol, source: str | os.PathLike[str]) -> None:
    """What the sections require of each other, checked at load (not minutes into a session):
    the control loop runs at the robot's rate, and the reference is sampled at that rate."""
    backend = protocol.robot.backend
    if backend in ROBOT_TICK_S:
        tick, why = ROBOT_TICK_S[backend](protocol)
        if abs(protocol.control.period_s - tick) > 1e-12:
            raise ConfigError(f"{source}: control.period_s = {protocol.control.period_s:g}: the "
                              f"{backend} robot ticks every {tick:g} s ({why}); make them equal")
    period = protocol.control.period_s
    if abs(protocol.trajectory.sample_period_s - period) > 1e-12:
        raise ConfigError(f"{source}: trajectory.sample_period_s = "
                          f"{protocol.trajectory.sample_period_s:g}: the reference is followed "
                          f"one sample per control tick (control.period_s = {period:g}); make "
                          "them equal")


def protocol_path(path: str | os.PathLike[str]) -> Path:
    """A protocol file's path; a bare name (``paper``) that is no file means
    ``protocols/<name>.toml`` when that exists."""
    p = Path(path)
    if not p.suffix and not p.exists() and (PROTOCOLS_DIR / f"{p}.toml").exists():
        return PROTOCOLS_DIR / f"{p}.toml"
    return p


def load_protocol(path: str | os.PathLike[str]) -> Protocol:
    """Load a protocol file; a bare name (``paper``) means ``protocols/<name>.toml``."""
    p = protocol_path(path)
    protocol = config.load(Protocol, p)
    check_consistency(protocol, p)
    return protocol
