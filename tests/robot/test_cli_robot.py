"""``tb robot demo`` / ``tb robot check``: thin commands, one-line errors."""

from __future__ import annotations

import json

import pytest

from tests.conftest import assert_one_line_error


def test_demo_traces_a_character_and_writes_the_figure(tb, tmp_path):
    out = tmp_path / "demo.png"
    res = tb("robot", "demo", "--char", "十", "--stiffness", "800", "--out", str(out), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["stop_reason"] == "completed" and doc["strokes"] == 2
    assert doc["tracking"]["rms_xy_mm"] < 3.0
    assert doc["tracking"]["contact_fraction"] > 0.95
    assert out.stat().st_size > 10_000 and out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, needles", [
    (["--char", "木", "--stiffness", "5000"], ["stiffness 5000", "[200, 1200]"]),
    (["--char", "龘"], ["龘"]),
    (["--char", "木", "--duration", "-1"], ["--duration"]),
])
def test_demo_bad_input_is_one_line(tb, tmp_path, args, needles):
    res = tb("robot", "demo", *args, "--out", str(tmp_path / "d.png"))
    assert_one_line_error(res, *needles)


def test_demo_bad_output_is_one_line(tb, tmp_path):
    assert_one_line_error(tb("robot", "demo", "--char", "木", "--out", str(tmp_path / "d.txt")),
                          ".png")
    assert_one_line_error(tb("robot", "demo", "--char", "木", "--out",
                             str(tmp_path / "missing" / "d.png")), "does not exist")


def test_check_reports_tracking_and_free_response(tb):
    res = tb("robot", "check", "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert [r["stiffness"] for r in doc["tracking"]] == [200, 1200]
    assert all(r["stop_reason"] == "completed" for r in doc["tracking"])
    assert all(r["growth"] < 1.0 for r in doc["free_response"])


def test_a_faulting_robot_is_a_one_line_error(tb, tmp_path, monkeypatch):
    from teachingbot_cli.errors import RobotFault
    from teachingbot_cli.robot.mujoco_sim import MujocoRobot

    real_write = MujocoRobot.write
    calls = {"n": 0}

    def write(self, tau):
        calls["n"] += 1
        if calls["n"] > 500:
            raise RobotFault("reflex: cartesian_reflex")
        real_write(self, tau)

    monkeypatch.setattr(MujocoRobot, "write", write)
    monkeypatch.setattr(MujocoRobot, "fused_stepper", lambda self, *a, **kw: None)  # use write()
    res = tb("robot", "demo", "--char", "一", "--out", str(tmp_path / "d.png"))
    assert_one_line_error(res, "robot faulted", "cartesian_reflex")
    assert res.exit_code == RobotFault.exit_code


def test_calibrate_in_simulation_recovers_the_scene_frame(tb, tmp_path):
    from teachingbot_cli.robot.lab import load_lab
    from tests.conftest import ROOT

    out = tmp_path / "lab.toml"
    res = tb("robot", "calibrate", "--robot", "sim", "--lab", str(ROOT / "labs" / "example-fr3.toml"),
             "--out", str(out), "--protocol", "quick", "--json")
    assert res.exit_code == 0, res.stderr
    ws = load_lab(out).workspace
    assert ws is not None and len(ws.points_m) == 4
    import numpy as np

    np.testing.assert_allclose(ws.origin_m, [0.60, 0.0, 0.10], atol=2e-3)  # [scene] placement
    np.testing.assert_allclose(ws.x_axis, [0.0, 1.0, 0.0], atol=5e-3)  # yaw 90°
    assert ws.residual_m < 2e-3 and ws.tilt_deg < 0.5


def test_franka_without_lab_is_a_one_line_error(tb, tmp_path):
    from tests.conftest import assert_one_line_error

    assert_one_line_error(tb("robot", "home", "--robot", "franka:127.0.0.1"), "--lab")
    res = tb("session", "run", "--protocol", "quick", "--participant", "participants/P0-1.toml",
             "--robot", "franka:127.0.0.1", "--out", str(tmp_path))
    assert_one_line_error(res, "lab file")
    res = tb("session", "run", "--protocol", "quick", "--participant", "participants/P0-1.toml",
             "--robot", "kuka:1", "--out", str(tmp_path))
    assert_one_line_error(res, "franka:HOST")


def test_a_protocol_period_the_arm_cannot_tick_is_refused_before_connecting(tb, tmp_path):
    """A protocol whose simulation steps at 2 ms is valid for --robot sim, but the FR3 ticks
    at 1 kHz: a session on the arm is refused at once, naming the key (nothing connects)."""
    from teachingbot_cli.paths import PROJECT_ROOT as ROOT

    proto = tmp_path / "slow.toml"
    proto.write_text(f'extends = "{ROOT / "protocols" / "quick.toml"}"\n'
                     '[protocol]\nname = "slow"\n[control]\nperiod_s = 0.002\n'
                     '[trajectory]\nsample_period_s = 0.002\n[scene]\ntimestep_s = 0.002\n')
    lab = tmp_path / "lab.toml"
    lab.write_text((ROOT / "labs" / "example-fr3.toml").read_text()
                   + "\n[workspace]\norigin_m = [0.6, 0.0, 0.1]\nx_axis = [0.0, 1.0, 0.0]\n"
                     "y_axis = [-1.0, 0.0, 0.0]\nresidual_m = 0.0\ntilt_deg = 0.0\n"
                     'source = "nominal"\n')
    res = tb("session", "run", "--protocol", str(proto), "--participant",
             "participants/P0-1.toml", "--robot", "franka:127.0.0.9", "--lab", str(lab),
             "--out", str(tmp_path / "runs"))
    assert_one_line_error(res, "period_s")
