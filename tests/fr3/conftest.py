"""The FR3 backend against franka-sim: its own venv (cached under .cache/), one server on a
127.0.0.x address with the arm's limits enforced, started here and stopped by its pid."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
TINY = HERE / "fr3_tiny.toml"


def _need_pylibfranka() -> None:
    try:
        import pylibfranka  # noqa: F401
    except ImportError as e:
        pytest.skip(f"pylibfranka is not installed in this environment ({e}); it is in the "
                    "dev extra for Linux x86-64")


@pytest.fixture(scope="session")
def sim_server():
    _need_pylibfranka()
    from teachingbot_cli.robot.franka_simulator import SimServer, SimUnavailable

    try:
        server = SimServer().start()
    except SimUnavailable as e:
        pytest.skip(f"franka-sim cannot run here: {e}")
    yield server
    server.stop()
    assert server.proc.poll() is not None  # stopped by its pid


@pytest.fixture(scope="session")
def tiny_protocol():
    from teachingbot_cli.study.protocol import load_protocol

    return load_protocol(TINY)


def write_lab(path: Path, host: str, protocol) -> Path:
    """The example lab for the simulator: its address, no real-time kernel, the sheet where
    the protocol's scene puts it (franka-sim has no table to calibrate against)."""
    from teachingbot_cli.robot.lab import WorkspaceCalibration, load_lab, save_lab
    from teachingbot_cli.robot.scene import WorkspaceFrame

    root = HERE.parents[1]
    lab = load_lab(root / "labs" / "example-fr3.toml")
    frame = WorkspaceFrame.from_config(protocol.scene)
    ws = WorkspaceCalibration(origin_m=tuple(frame.origin), x_axis=tuple(frame.rot[:, 0]),
                              y_axis=tuple(frame.rot[:, 1]), residual_m=0.0, tilt_deg=0.0,
                              source="nominal (the protocol's scene)")
    robot = lab.robot.model_copy(update={"connection": f"franka:{host}", "realtime": "ignore"})
    save_lab(lab.model_copy(update={"robot": robot, "workspace": ws}), path)
    return path


@pytest.fixture(scope="session")
def lab_file(sim_server, tiny_protocol, tmp_path_factory):
    return write_lab(tmp_path_factory.mktemp("lab") / "lab.toml", sim_server.host, tiny_protocol)


def torque_steps(tau: np.ndarray, tau_start: np.ndarray | None = None) -> np.ndarray:
    """|Δτ| per tick of the recorded commands, the first against the torque before tick 0
    (franka-sim judges the first command against zero)."""
    start = np.zeros((1, tau.shape[1])) if tau_start is None else tau_start[None]
    return np.abs(np.diff(np.vstack([start, tau]), axis=0))
