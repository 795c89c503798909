"""The FR3 backend through pylibfranka against franka-sim with the arm's limits enforced:
connect, position, trace a study character, a session; faults end in recorded stops."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import FIXTURE_DATA, ROOT
from tests.fr3.conftest import TINY, torque_steps

STEP_NM = 0.9 + 1e-9

# franka-sim keeps real time (a command late by 20 ticks is a reflex): `make test` runs these
# alone, after the rest of the suite, not beside another worker
pytestmark = pytest.mark.realtime


@pytest.fixture
def arm(lab_file, tiny_protocol):
    from teachingbot_cli.robot.franka import FrankaArm
    from teachingbot_cli.robot.lab import load_lab

    with FrankaArm(load_lab(lab_file), tiny_protocol) as a:
        yield a


def test_check_connects_reads_the_model_and_the_tip(tb, lab_file, sim_server):
    res = tb("robot", "check", "--robot", f"franka:{sim_server.host}", "--lab", str(lab_file),
             "--protocol", str(TINY), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["ok"] and doc["mode"] == "Idle" and doc["checks"]["mass_spd"]
    assert doc["mass_eigen_min"] > 0 and doc["mass_asymmetry"] < 1e-9
    assert len(doc["tip_ws_m"]) == 3
    # franka-sim composes O_T_EE from the joint-7 frame, leaving out the flange's 0.107 m
    assert doc["O_T_EE_vs_kinematics_m"]["tip"] == pytest.approx(0.107, abs=1e-3)


def test_position_and_trace_a_study_character(arm, tiny_protocol):
    from teachingbot_cli.control.controller import run_guided_writing
    from teachingbot_cli.robot.demo import reference_waypoints
    from teachingbot_cli.robot.evaluate import (
        fixed_stiffness_reference,
        settings_with,
        tracking_figures,
    )

    p = tiny_protocol
    strokes, _ = reference_waypoints(p, "十")
    ref = fixed_stiffness_reference(p, strokes, p.impedance.k_max[0], 3.0,
                                    np.r_[strokes[0][0], p.trajectory.pen_up_height_m])
    q = arm.move_to_tip(ref.x[0])
    s = arm.state()
    np.testing.assert_allclose(s["q"], q, atol=2e-3)  # positioned
    assert np.linalg.norm(s["tip_ws"] - ref.x[0]) < 2e-3
    gw = run_guided_writing(arm, ref, settings=settings_with(p))
    assert gw.completed, gw.stop
    fig = tracking_figures(gw, ref)
    print(f"\n十 on franka-sim at K = {p.impedance.k_max[0]:g} N/m: tracking "
          f"{fig.rms_xy_mm:.2f} mm RMS, {fig.peak_xy_mm:.2f} mm peak (the simulator keeps the "
          "Menagerie's full joint friction); client time per tick median "
          f"{np.median(gw.client_us):.0f} µs, p99 {np.percentile(gw.client_us, 99):.0f} µs")
    assert fig.rms_xy_mm < 20.0
    assert torque_steps(gw.tau, gw.tau_start).max() <= STEP_NM
    np.testing.assert_allclose(gw.tau_start, 0.0, atol=1e-9)  # franka-sim: τ_J = last command
    assert torque_steps(gw.tau).max() <= STEP_NM  # and against zero, as franka-sim judges
    after = arm.state()
    assert after["mode"] == "Idle" and not after["has_errors"]  # no reflex fired


def _guided_files(folder: Path) -> list[Path]:
    from teachingbot_cli.record.manifest import load_manifest

    m = load_manifest(folder)
    return [folder / w.file for w in m.writings if "/teaching/" in w.key]


def _session(args, **kw):
    cmd = [sys.executable, "-m", "teachingbot_cli", "session", "run", "--protocol", str(TINY),
           "--participant", str(ROOT / "participants" / "P0-1.toml"), *args]
    env = {**__import__("os").environ, "TB_CHARACTER_DATA": str(FIXTURE_DATA)}
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, **kw)


def _maps_loop_file(pid: int) -> bool:
    """Whether process ``pid`` has a guided writing's loop arrays mapped (``robot.franka``'s
    ``tb-fr3-loop-*`` file): this session's loop, not another program's on the same machine."""
    try:
        return "tb-fr3-loop-" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _check_guided(path: Path) -> None:
    from teachingbot_cli.record.reader import read_writing

    data = read_writing(path)
    assert data.finished, data.report()
    tau = data.samples["tau"]
    assert torque_steps(tau).max() <= STEP_NM, path.name  # first command included
    timing = np.load(io.BytesIO(data.attachments["loop_timing.npy"].data))
    assert timing.shape == (len(tau), 3) and np.all(timing[:, 2] > 0)
    assert "client_us_p999" in data.metadata["robot_loop"]


def test_kill_the_simulator_mid_writing_then_resume(sim_server, lab_file, tmp_path):
    """A session through the backend; the simulator killed during a guided writing: a safe
    stop, one line, the data kept; restarted, ``--resume`` completes the session."""
    out = tmp_path / "runs"
    args = ["--robot", f"franka:{sim_server.host}", "--lab", str(lab_file), "--out", str(out)]
    proc = _session(args)
    folder = out / "fr3-tiny" / "P0-1"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if _maps_loop_file(proc.pid):  # a guided writing's 1 kHz loop started
            break
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()
    time.sleep(0.5)  # inside the writing
    sim_server.kill()
    _, err = proc.communicate(timeout=120)
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert proc.returncode == 3, err
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert "tb robot recover" in lines[0] and "--resume" in lines[0]
    from teachingbot_cli.record.manifest import load_manifest
    from teachingbot_cli.record.reader import read_writing

    m = load_manifest(folder)
    assert m.status != "complete"
    for w in m.writings:  # everything recorded so far reads back
        assert read_writing(folder / w.file).finished
    stopped = [w for w in m.writings if w.status == "stopped"]
    assert stopped and "robot_fault" in json.dumps(stopped[-1].summary)

    sim_server.start()
    proc = _session([*args, "--resume", "--json"])
    doc_text, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    doc = json.loads(doc_text)
    assert doc["sessions"][0]["status"] == "complete"
    guided = _guided_files(folder)
    assert len(guided) == 4
    for path in guided:
        if path.name != (folder / stopped[-1].file).name:
            _check_guided(path)


def test_an_injected_30_ms_pause_is_a_recorded_stop(lab_file, tiny_protocol, sim_server):
    from teachingbot_cli.control.controller import ControlSettings, run_guided_writing
    from teachingbot_cli.robot.evaluate import hold_reference
    from teachingbot_cli.robot.franka import FaultPlan, FrankaArm
    from teachingbot_cli.robot.lab import load_lab

    st = ControlSettings.from_protocol(tiny_protocol)
    start = np.array([0.0, 0.0, 0.01])
    ref = hold_reference(start, [1200.0] * 3, [70.0] * 3, 1.0, 0.001)
    with FrankaArm(load_lab(lab_file), tiny_protocol,
                   faults=FaultPlan(pause_loop=1, pause_tick=300, pause_s=0.03)) as arm:
        arm.move_to_tip(start)
        t0 = time.monotonic()
        gw = run_guided_writing(arm, ref, settings=st)
        assert time.monotonic() - t0 < 15.0  # no hang
        if gw.stop is None and gw.n > 301:
            # the pause only counts when the simulator's own clock ran through it: a loaded
            # machine may suspend the server for as long as the client, and then no robot
            # deadline was missed (the writing's robot clock shows no gap)
            jump = float(np.diff(gw.t[295:305]).max())
            if jump < 0.015:
                pytest.skip(f"the simulator did not keep real time through the pause (largest "
                            f"robot-clock step {jump * 1e3:.0f} ms): machine too loaded")
        assert gw.stop is not None and gw.stop.rule in ("robot_fault", "tick_gap"), gw.events
        # the pause is before the state of tick 300: either that state comes 30 ms late (our
        # gap stop) or libfranka raises on reading it (the simulator's reflex) after tick 299
        assert gw.stop.tick in (299, 300) and gw.n <= 301 + 500
        if gw.stop.rule == "robot_fault":  # the simulator's reflex, reported by libfranka
            assert "communication_constraints_violation" in gw.stop.message
        assert torque_steps(gw.tau, gw.tau_start).max() <= STEP_NM
        now = arm.state()
        if gw.stop.rule == "robot_fault" or arm.fault or now["has_errors"]:
            # the simulator's reflex (at once, or on the first command after our own stop)
            with pytest.raises(Exception, match="recover"):
                arm.move_to_tip(start)  # refused until recovered
            assert arm.recover() == "Idle"
        else:
            # our own gap stop acted and ramped the torque down, and the simulator let it (a
            # stall just at its deadline does not always trip it): nothing to recover
            assert gw.stop.rule == "tick_gap" and gw.n > 301, (gw.n, gw.events)
            assert now["mode"] == "Idle", now["mode"]
            arm.move_to_tip(start)
        gw = run_guided_writing(arm, ref, settings=st)  # and it writes again
        assert gw.completed, gw.stop
