"""The lab file: what a particular FR3 installation adds to a protocol.

A protocol says how a study runs; a lab file says on which arm and where its paper is (TOML,
validated like a protocol, one-line errors). Sections:

- ``[lab]`` its name;
- ``[robot]`` the connection (``franka:HOST``) and whether libfranka enforces real-time
  scheduling (``enforce``; ``ignore`` is for simulators and kernels without PREEMPT_RT);
- ``[franka]`` the pen holder (mass, centre of mass, inertia: ``set_load``), the pen tip in the
  flange frame (``set_EE``; the controlled point), the arm's collision thresholds (set above
  the protocol's own stops, so that the graceful stop acts first), the torque step per tick on
  the arm (≤ 1 N·m, where the FR3 aborts) and the watchdog times;
- ``[positioning]`` the rest pose and the fractions of the FR3's joint velocity, acceleration
  and jerk limits that positioning moves use;
- ``[calibration]`` the marks printed on the writing sheet (workspace frame) and the limits of
  an acceptable fit;
- ``[workspace]`` the sheet's frame in the robot's base frame, written by
  ``tb robot calibrate`` (origin, axes, the fit's residual and tilt).
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from teachingbot_cli import config
from teachingbot_cli.config import Section
from teachingbot_cli.errors import ConfigError

Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Fraction = Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]
Vec3 = tuple[Finite, Finite, Finite]
Joints7 = tuple[Finite, Finite, Finite, Finite, Finite, Finite, Finite]
Positive7 = tuple[Positive, Positive, Positive, Positive, Positive, Positive, Positive]
Positive6 = tuple[Positive, Positive, Positive, Positive, Positive, Positive]


class LabInfo(Section):
    name: str = Field(min_length=1, description="the lab or installation")
    description: str = ""


class LabRobot(Section):
    connection: str = Field(pattern=r"^franka:\S+$", description="franka:HOST of the arm's FCI")
    realtime: Literal["enforce", "ignore"] = Field(
        "enforce", description="libfranka's real-time check: enforce on the lab PC (PREEMPT_RT "
        "kernel); ignore only for simulators")


class FrankaConfig(Section):
    load_mass_kg: Annotated[float, Field(ge=0, le=3, allow_inf_nan=False)] = Field(
        description="pen holder mass on the flange (set_load), kg")
    load_com_m: Vec3 = Field(description="its centre of mass in the flange frame, m")
    load_inertia_kgm2: Vec3 = Field(description="its principal inertias about the centre, kg·m²")
    tip_offset_m: Vec3 = Field(description="the pen tip in the flange frame (set_EE), m")
    collision_torque_nm: Positive7 = Field(
        description="joint torque thresholds of the arm's collision reflex, N·m")
    collision_force_n: Positive6 = Field(
        description="Cartesian force/torque thresholds of the reflex, N and N·m")
    torque_step_nm: Annotated[float, Field(gt=0, le=1.0, allow_inf_nan=False)] = Field(
        0.9, description="largest torque change per tick sent to the arm, N·m (the FR3 aborts "
        "above 1)")
    max_gap_s: Annotated[float, Field(ge=0.002, lt=0.02, allow_inf_nan=False)] = Field(
        0.015, description="a writing stops safely when the robot's clock jumps by more than "
        "this between two states (the FCI aborts after 20 ms)")
    stall_timeout_s: Annotated[float, Field(ge=0.1, le=60, allow_inf_nan=False)] = Field(
        2.0, description="the watchdog ends the robot process when no state arrives for this "
        "long")
    connect_timeout_s: Annotated[float, Field(ge=1, le=300, allow_inf_nan=False)] = Field(
        30.0, description="how long connecting may take (the FCI serves one client)")


class PositioningConfig(Section):
    rest_rad: Joints7 = Field(description="rest pose of `tb robot home`, rad")
    speed_fraction: Fraction = Field(description="of the FR3's joint velocity limits")
    accel_fraction: Fraction = Field(description="of the FR3's 10 rad/s² joint acceleration")
    jerk_fraction: Fraction = Field(description="of the FR3's 5000 rad/s³ joint jerk")
    margin_rad: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        description="targets must lie this far inside the joint limits, rad")
    settle_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        description="hold after a move before torque control takes over, s")


class CalibrationConfig(Section):
    marks_m: list[tuple[Finite, Finite]] = Field(
        min_length=3, max_length=4,
        description="the marks printed on the sheet, workspace-frame x, y, m (3 or 4)")
    max_residual_m: Positive = Field(description="largest RMS distance of the fit, m")
    max_tilt_deg: Positive = Field(description="largest tilt of the sheet from the base's "
                                               "horizontal, degrees")
    settle_speed_m_s: Positive = Field(description="the tip counts as held still below this")

    @field_validator("marks_m")
    @classmethod
    def _not_collinear(cls, v):
        pts = np.asarray(v, dtype=float)
        c = pts - pts.mean(axis=0)
        if np.linalg.svd(c, compute_uv=False)[-1] < 1e-3:
            raise ValueError("the marks must not lie on one line")
        return v


class WorkspaceCalibration(Section):
    origin_m: Vec3 = Field(description="workspace origin (sheet centre, paper surface) in the "
                                       "base frame, m")
    x_axis: Vec3 = Field(description="workspace x (writer's right) in the base frame")
    y_axis: Vec3 = Field(description="workspace y (away from the writer) in the base frame")
    residual_m: Annotated[float, Field(ge=0)] = Field(description="RMS distance of the fit, m")
    tilt_deg: Annotated[float, Field(ge=0)] = Field(description="normal's angle from base z")
    points_m: list[Vec3] = Field(default_factory=list, description="the measured tip points")
    source: str = Field(description="how it was obtained (calibration date, or 'nominal')")

    @model_validator(mode="after")
    def _orthonormal(self):
        x, y = np.asarray(self.x_axis), np.asarray(self.y_axis)
        if abs(np.linalg.norm(x) - 1) > 1e-6 or abs(np.linalg.norm(y) - 1) > 1e-6 \
                or abs(x @ y) > 1e-6:
            raise ValueError("x_axis and y_axis must be orthonormal")
        return self

    def rotation(self) -> np.ndarray:
        """Workspace → base rotation (columns: x, y, normal)."""
        x, y = np.asarray(self.x_axis, float), np.asarray(self.y_axis, float)
        return np.column_stack([x, y, np.cross(x, y)])


class Lab(Section):
    lab: LabInfo
    robot: LabRobot
    franka: FrankaConfig
    positioning: PositioningConfig
    calibration: CalibrationConfig
    workspace: WorkspaceCalibration | None = None

    @property
    def host(self) -> str:
        return self.robot.connection.partition(":")[2]

    def with_workspace(self, ws: WorkspaceCalibration) -> Lab:
        return self.model_copy(update={"workspace": ws})

    def check_against(self, protocol) -> None:
        """The arm's collision reflex must sit above the protocol's own stops, and the
        protocol's control loop must run at the arm's own rate (the FCI's 1 kHz)."""
        from teachingbot_cli.robot.franka import DT

        period = protocol.control.period_s
        if abs(period - DT) > 1e-12:
            raise ConfigError(f"control.period_s = {period:g}: the FR3 ticks every {DT:g} s "
                              f"(lab {self.lab.name}); make them equal")
        f_stop = protocol.safety.force_max_n
        if min(self.franka.collision_force_n[:3]) < 1.5 * f_stop:
            raise ConfigError(
                f"lab {self.lab.name}: [franka] collision_force_n = "
                f"{list(self.franka.collision_force_n[:3])} N must be at least 1.5 × the "
                f"protocol's force_max_n = {f_stop:g} N, so that the graceful stop acts first")


def load_lab(path: str | os.PathLike[str]) -> Lab:
    return config.load(Lab, Path(path))


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(float(v))
    return str(v)


def dump_lab(lab: Lab) -> str:
    """The lab as TOML (what ``tb robot calibrate`` writes)."""
    lines = [f"# lab file written {_dt.datetime.now(_dt.UTC).isoformat(timespec='seconds')}"]
    for section, values in lab.model_dump(mode="json", exclude_none=True).items():
        lines += ["", f"[{section}]"]
        lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def save_lab(lab: Lab, path: str | os.PathLike[str]) -> None:
    config.atomic_write_text(path, dump_lab(lab))
