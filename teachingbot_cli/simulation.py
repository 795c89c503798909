"""Who takes part in a session: the glue between participant files and the study.

The study (``study.session``) talks to a participant only through a writing source, a hand on
the handle (simulation) and an operator. This module builds them: a simulated participant
becomes the simulated learner (``learner``) with the MuJoCo robot; a person gets the prompted
images, scanner-folder, camera or robot-pen-path capture and the console operator. It is the
one place outside ``learner`` that imports the learner, so that the teaching system never
does.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teachingbot_cli.errors import TBError

FACTORY = "teachingbot_cli.simulation:make_participant"


@dataclass
class ParticipantParts:
    source: Any
    hand: Any
    robot_factory: Callable[[], Any] | None
    operator: Any


def robot_spec(robot: str | None, lab: str | None) -> str:
    """Which robot a session uses: ``--robot``, else the lab file's connection, else ``sim``."""
    if robot:
        return robot
    if lab:
        from teachingbot_cli.robot.lab import load_lab

        return load_lab(lab).robot.connection
    return "sim"


def robot_factory(protocol, robot: str | None = "sim", lab: str | None = None,
                  faults=None) -> Callable[[], Any]:
    """A factory that connects to (or builds) the robot once and then returns the same one: the
    study and a robot-pen-path source share one arm.

    ``robot`` is ``sim`` (the MuJoCo scene of the protocol) or ``franka:HOST`` (the FR3 through
    pylibfranka, which needs the ``lab`` file: pen holder, tip, collision thresholds and the
    calibrated sheet); without ``robot`` the lab file's ``[robot] connection`` is used, and
    without either the simulation. Everything is checked here, before anything connects."""
    lab_cfg = None
    if lab:  # the lab file's models are built on import: a simulated session needs none
        from teachingbot_cli.robot.lab import load_lab

        lab_cfg = load_lab(lab)
    spec = robot_spec(robot, lab)
    made: list[Any] = []
    if spec == "sim":
        def make():
            if not made:
                from teachingbot_cli.robot.mujoco_sim import MujocoRobot

                made.append(MujocoRobot(protocol.scene, protocol.robot))
            return made[0]

        return make
    kind, _, host = spec.partition(":")
    if kind != "franka" or not host:
        raise TBError(f"--robot {spec!r}: use sim, or franka:HOST for the FR3")
    if lab_cfg is None:
        raise TBError(f"--robot {spec} needs a lab file (--lab FILE) with the pen holder, the "
                      "tip and the calibrated writing sheet; labs/example-fr3.toml is a template")
    lab_cfg.check_against(protocol)
    if lab_cfg.workspace is None:
        raise TBError(f"{lab}: no [workspace] yet: calibrate the sheet first (tb robot calibrate "
                      f"--robot {spec} --lab {lab} --out {lab})")

    def make_arm():
        if not made:
            from teachingbot_cli.robot.franka import FrankaArm

            made.append(FrankaArm(lab_cfg, protocol, host=host, faults=faults))
        return made[0]

    return make_arm


def make_participant(participant, protocol, *, capture: str | None = None,
                     robot: str | None = "sim", operator=None,
                     lab: str | None = None) -> ParticipantParts:
    """The source, hand, robot and operator of one participant's session. A simulated
    participant's hand acts only on the simulated arm: on the FR3 its guided writings run
    without a hand (nobody holds the handle)."""
    kind = capture or protocol.study.capture
    if participant.kind == "simulated":
        if kind != "simulated":
            raise TBError(f"participant {participant.id} is simulated: its writings come from "
                          f"the simulated learner, not from --capture {kind}")
        from teachingbot_cli.learner.learner import SimulatedLearner
        from teachingbot_cli.study.operator import AutoOperator

        learner = SimulatedLearner.from_participant(participant, protocol)
        factory = robot_factory(protocol, robot, lab)
        hand = learner.hand if robot_spec(robot, lab) == "sim" else None
        return ParticipantParts(learner, hand, factory, operator or AutoOperator())
    return human_parts(participant, protocol, kind, robot, operator, lab)


def human_parts(participant, protocol, kind: str, robot: str | None, operator=None,
                lab: str | None = None) -> ParticipantParts:
    """A person: images the operator gives, images in a watched folder, or the robot's pen."""
    from teachingbot_cli.characters.reference import stroke_counts
    from teachingbot_cli.study.operator import ConsoleOperator
    from teachingbot_cli.study.sources import PromptedImages, WatchedFolder

    op = operator or ConsoleOperator()
    factory = robot_factory(protocol, robot, lab)

    def n_strokes(char: str) -> int:
        return stroke_counts(char)[char]

    if kind == "simulated":
        raise TBError(f"participant {participant.id} is a person: choose how writings are "
                      "captured with --capture prompt, --capture folder:DIR, --capture camera:N "
                      "or --capture robot-path")
    tell = getattr(op, "tell", None)
    if kind == "prompt":
        source = PromptedImages(op, protocol.capture, n_strokes, announce=tell,
                                matcher=_label_matcher(participant, protocol))
    elif kind.startswith("folder"):
        _, _, folder = kind.partition(":")
        if not folder:
            raise TBError("--capture folder needs the folder: --capture folder:DIR")
        source = WatchedFolder(Path(folder), protocol.capture, n_strokes, announce=tell,
                               matcher=_label_matcher(participant, protocol))
    elif kind.startswith("camera"):
        from teachingbot_cli.study.sources import CameraSource, console_confirm

        _, _, device = kind.partition(":")
        if device and not device.isdigit():
            raise TBError(f"--capture {kind}: the camera is a number, e.g. --capture camera:0")
        confirm = getattr(op, "confirm_capture", None) or console_confirm
        source = CameraSource(int(device or 0), protocol.capture, n_strokes, confirm,
                              protocol.page.char_box_m * 1000.0, participant.id, announce=tell)
    elif kind == "robot-path":
        from teachingbot_cli.study.robot_capture import RobotPenPath

        source = RobotPenPath(factory, protocol, n_strokes)
    else:
        raise TBError(f"--capture {kind!r}: use simulated, prompt, folder:DIR, camera:N or "
                      "robot-path")
    return ParticipantParts(source, None, factory, op)


def check_participant(participant_path, population_path) -> None:
    """Validate a simulated participant's learner parameters (the population's level merged with
    its ``[learner]`` table) without building the learner: a one-line ``ConfigError`` names the
    file and key. Sweeps call it on every variant's files before anything runs."""
    from teachingbot_cli.learner.config import params_for
    from teachingbot_cli.study.participants import load_participant

    participant = load_participant(participant_path, warn=False)
    if participant.kind == "simulated":
        params_for(participant.level, population_path, participant.learner,
                   source=participant.path)


def _label_matcher(participant, protocol):
    """Sheet-label matching for a watched folder (``[capture] match_labels``)."""
    if not protocol.capture.match_labels:
        return None
    from teachingbot_cli.study.sources import LabelMatcher

    return LabelMatcher(participant.id, protocol.page.char_box_m * 1000.0)
