"""The real FR3 through ``pylibfranka``, behind the same controller and safety layer.

libfranka's calls block without timeouts (a reflex can leave ``readOnce`` waiting for ever, a
second client's connect waits for minutes) and pylibfranka keeps the GIL while they wait, so no
thread of the calling process could end them. The arm is therefore driven from a **robot
process** of its own, one per session (one connection: the FCI serves one client):

- :class:`FrankaArm` (this process) starts it, sends it commands over a pipe and watches it:
  every wait has a deadline, and during a writing the loop's tick counter must move — when it
  stops for ``stall_timeout_s`` the robot process is killed (the OS closes the connection; the
  arm stops on its own after 20 missed cycles) and the writing ends as a ``robot_fault`` stop
  with what was recorded so far. Nothing the arm does can hang the runner.
- :class:`FrankaRobot` (the robot process) is the ``Robot`` adapter: ``begin`` starts torque
  control and returns the first state (tick 0 never sees a stale one), ``read`` is
  ``readOnce`` (paced by the robot; its elapsed time goes into the state), ``write`` is
  ``writeOnce``. The state conversion is one compiled call (:func:`robot.fr3.convert_state`);
  nothing is allocated per tick besides the lists pylibfranka returns. The 1 kHz loop itself is
  ``control.controller._run``, run in the robot process on arrays that live in a shared file,
  so the watchdog can read what was recorded even after a kill.

After libfranka raised on an active control, that control is never touched again.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from teachingbot_cli.errors import RobotFault, TBError
from teachingbot_cli.robot import fr3
from teachingbot_cli.robot.interface import N_JOINTS, RobotState
from teachingbot_cli.robot.model import fr3_limits

DT = 0.001
"""The FCI's period (s)."""


@dataclass(frozen=True)
class FaultPlan:
    """Faults to inject into the robot process (tests and rehearsals of the fault paths):
    before reading the state of tick ``pause_tick`` of the ``pause_loop``-th writing, sleep
    ``pause_s`` — the client missing the robot's deadline."""

    pause_loop: int = 1
    pause_tick: int = -1
    pause_s: float = 0.0


def arm_limits(torque_step_nm: float):
    """The FR3's limits with the torque rate the project allows on the arm (per 1 ms tick)."""
    return dataclasses.replace(fr3_limits(), dtau_max=np.full(N_JOINTS, torque_step_nm / DT))


def describe(e: BaseException) -> str:
    """One line for what libfranka (or anything else) raised."""
    text = " ".join(str(e).split()) or type(e).__name__
    return f"{type(e).__name__}: {text}"


# ============================================================================ robot process
class FrankaRobot:
    """The ``Robot`` adapter of the arm, living in the robot process."""

    dt = DT
    gravity_compensated = True

    def __init__(self, robot, model, frame_rot: np.ndarray, frame_origin: np.ndarray,
                 tip_offset: np.ndarray, torque_step_nm: float, max_gap_s: float,
                 faults: FaultPlan | None = None):
        import pylibfranka

        self._lf = pylibfranka
        self._robot = robot
        self._model = model
        self.limits = arm_limits(torque_step_nm)
        self.max_gap_s = max_gap_s
        self.state = RobotState()
        self._raw = np.zeros(fr3.RAW_SIZE)
        self._consts = np.zeros(fr3.K_SIZE)
        self._consts[fr3.K_ROT:fr3.K_ROT + 9] = np.asarray(frame_rot, dtype=float).ravel()
        self._consts[fr3.K_ORIGIN:fr3.K_ORIGIN + 3] = frame_origin
        self._consts[fr3.K_TIP:fr3.K_TIP + 3] = tip_offset
        self._pos, self._rot = np.zeros(3), np.zeros((3, 3))
        self._jac, self._frames = np.zeros((6, N_JOINTS)), np.zeros((8, 12))
        self._torques = pylibfranka.Torques([0.0] * N_JOINTS)
        self._ctl = None
        self._t_state = 0
        self._n = 0
        self._reads = 0
        self._loops = 0
        self.client_us = np.zeros(0)
        self._faults = faults or FaultPlan()
        self._perf = time.perf_counter_ns
        # compile the conversion now, not on the first tick
        fr3.convert_state(self._raw, self._consts, self.state.buf, self._pos, self._rot,
                          self._jac, self._frames)

    def prepare(self, n_max: int) -> None:
        """Buffers for a loop of at most ``n_max`` ticks (before its begin step)."""
        self.client_us = np.zeros(n_max)
        self._n = 0
        self._reads = 0
        self._loops += 1

    def begin(self) -> RobotState:
        self._ctl = self._robot.start_torque_control()
        return self.read()

    def read(self) -> RobotState:
        ctl = self._ctl
        if ctl is None:
            raise RobotFault("the arm's torque control is not running")
        f = self._faults
        if self._reads == f.pause_tick and self._loops == f.pause_loop and f.pause_s > 0:
            time.sleep(f.pause_s)
        self._reads += 1
        try:
            st, elapsed = ctl.readOnce()
        except BaseException:
            self._ctl = None  # never touched again
            raise
        self._t_state = self._perf()
        raw, model = self._raw, self._model
        raw[fr3.RAW_Q:fr3.RAW_Q + 7] = st.q
        raw[fr3.RAW_DQ:fr3.RAW_DQ + 7] = st.dq
        raw[fr3.RAW_TAU:fr3.RAW_TAU + 7] = st.tau_J
        raw[fr3.RAW_COR:fr3.RAW_COR + 7] = model.coriolis(st)
        raw[fr3.RAW_GRAV:fr3.RAW_GRAV + 7] = model.gravity(st)
        raw[fr3.RAW_MASS:fr3.RAW_MASS + 49] = model.mass(st)
        raw[fr3.RAW_ELAPSED] = elapsed.to_sec()
        fr3.convert_state(raw, self._consts, self.state.buf, self._pos, self._rot, self._jac,
                          self._frames)
        self.state.t += raw[fr3.RAW_ELAPSED]
        return self.state

    def write(self, tau: np.ndarray) -> None:
        ctl = self._ctl
        if ctl is None:
            raise RobotFault("the arm's torque control is not running")
        self._torques.tau_J = tau
        try:
            ctl.writeOnce(self._torques)
        except BaseException:
            self._ctl = None
            raise
        if self._n < self.client_us.shape[0]:
            self.client_us[self._n] = (self._perf() - self._t_state) * 1e-3
        self._n += 1

    def stop(self) -> None:
        """End torque control with the last torque held (unless libfranka raised on it)."""
        ctl, self._ctl = self._ctl, None
        if ctl is None:
            return
        finish = self._lf.Torques(list(self._torques.tau_J))
        finish.motion_finished = True
        ctl.writeOnce(finish)


class _RobotProcess:
    """What the robot process does with each command of :class:`FrankaArm`."""

    def __init__(self, spec: dict[str, Any], heartbeat):
        import pylibfranka

        self.lf = pylibfranka
        self.spec = spec
        self.heartbeat = heartbeat
        mode = (pylibfranka.RealtimeConfig.kEnforce if spec["realtime"] == "enforce"
                else pylibfranka.RealtimeConfig.kIgnore)
        self.robot = pylibfranka.Robot(spec["host"], mode)
        fk = spec["franka"]
        tq, fc = list(fk["collision_torque_nm"]), list(fk["collision_force_n"])
        self.robot.set_collision_behavior(tq, tq, fc, fc)
        inertia = np.diag(np.asarray(fk["load_inertia_kgm2"], dtype=float))
        self.robot.set_load(float(fk["load_mass_kg"]), list(fk["load_com_m"]),
                            inertia.ravel(order="F").tolist())
        ne_t_ee = np.eye(4)
        ne_t_ee[:3, 3] = fk["tip_offset_m"]
        self.robot.set_EE(ne_t_ee.ravel(order="F").tolist())
        self.model = self.robot.load_model()
        self.adapter = FrankaRobot(self.robot, self.model, spec["frame_rot"], spec["frame_origin"],
                                   np.asarray(fk["tip_offset_m"], dtype=float),
                                   fk["torque_step_nm"], fk["max_gap_s"], spec.get("faults"))

    def state(self) -> dict[str, Any]:
        st = self.robot.read_once()
        q = np.array(st.q)
        pos, rot = np.zeros(3), np.zeros((3, 3))
        fr3.tip_kinematics(q, np.asarray(self.spec["franka"]["tip_offset_m"], float), pos, rot,
                           np.zeros((6, N_JOINTS)), np.zeros((8, 12)))
        return {
            "q": q, "dq": np.array(st.dq), "tau_J": np.array(st.tau_J),
            "mode": str(st.robot_mode.name), "current_errors": str(st.current_errors),
            "last_motion_errors": str(st.last_motion_errors),
            "has_errors": bool(st.current_errors),
            "O_T_EE": np.array(st.O_T_EE).reshape(4, 4, order="F"),
            "O_ddP_O": np.array(st.O_ddP_O),
            "tip_base": pos, "tip_rot_base": rot,
            "gravity": np.array(self.model.gravity(st)),
            "coriolis": np.array(self.model.coriolis(st)),
            "mass": np.array(self.model.mass(st)).reshape(7, 7, order="F"),
            "success_rate": float(st.control_command_success_rate),
        }

    def loop(self, path: str, n_max: int, ref, n_ticks: int, settings, transparent: bool):
        from teachingbot_cli.control.controller import LoopArrays, _run

        size = sum(LoopArrays.sizes(n_max))
        buf = np.memmap(path, dtype=np.float64, mode="r+", shape=(size,))
        arrays = LoopArrays.within(buf, n_max)
        self.adapter.prepare(n_max)
        gw = _run(self.adapter, ref, n_ticks, None, settings, transparent, False, arrays)
        buf.flush()
        fault = next((e.message for e in gw.events if e.rule == "robot_fault"), "")
        return {"ticks": gw.n, "robot_fault": fault, "client_us": gw.client_us,
                "tau_start": gw.tau_start}

    def move(self, q_goal, speed: float, accel: float, jerk: float, margin: float,
             settle_s: float) -> dict[str, Any]:
        lf, hb = self.lf, self.heartbeat
        # planned before the motion starts: the first command is due within 1 ms of the state
        plan = fr3.plan_move(np.array(self.robot.read_once().q), q_goal, self.adapter.limits,
                             speed, accel, jerk, margin)
        ctl = self.robot.start_joint_position_control(lf.ControllerMode.JointImpedance)
        try:
            st, _ = ctl.readOnce()
            q0 = np.array(st.q)  # the move starts exactly where the arm is
            move = fr3.JointMove(q0, np.asarray(q_goal, dtype=float), plan.duration_s)
            cmd = lf.JointPositions(q0.tolist())
            t = 0.0
            while True:
                hb[0] += 1.0
                q, _ = move.at(t)
                cmd.q = q.tolist()
                done = t >= move.duration_s + settle_s
                cmd.motion_finished = done
                ctl.writeOnce(cmd)
                if done:
                    break
                st, elapsed = ctl.readOnce()
                t += elapsed.to_sec()
        except BaseException:
            ctl = None  # never touched again
            raise
        final = self.robot.read_once()
        return {"duration_s": move.duration_s, "q": np.array(final.q)}

    def recover(self) -> str:
        self.robot.automatic_error_recovery()
        return str(self.robot.read_once().robot_mode.name)


def _robot_process_main(fd: int, heartbeat_path: str) -> None:
    """Entry point of the robot process (``python -m teachingbot_cli.robot.franka FD FILE``):
    connect, then serve commands from the pipe ``FD`` until ``close``."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    conn = Connection(fd)
    heartbeat = np.memmap(heartbeat_path, dtype=np.float64, mode="r+", shape=(2,))
    spec = conn.recv()
    try:
        proc = _RobotProcess(spec, heartbeat)
    except BaseException as e:
        conn.send(("error", describe(e)))
        return
    conn.send(("ok", None))
    while True:
        try:
            msg = conn.recv()
        except EOFError:  # the runner went away
            return
        if msg[0] == "close":
            conn.send(("ok", None))
            return
        try:
            conn.send(("ok", getattr(proc, msg[0])(*msg[1:])))
        except BaseException as e:
            conn.send(("error", describe(e)))


# ============================================================================ this process
class FrankaArm:
    """The FR3 as the runner sees it: one robot process per session, watched.

    It offers what the controller and the study need of a robot — ``dt``, ``limits``,
    ``gravity_compensated``, the optional ``run_loop`` (``robot.interface.ExternalLoop``),
    ``move_to_tip`` (positioning before a guided writing) and ``stop`` — plus ``state``,
    ``move_joints``, ``home`` and ``recover`` for ``tb robot``. After a fault of the arm
    (``fault`` is set) it refuses to move until ``recover`` and a new connection."""

    dt = DT
    gravity_compensated = True
    fault_ends_session = True  # after a reflex the arm needs an operator before it moves again

    def __init__(self, lab, protocol, *, host: str | None = None, faults: FaultPlan | None = None,
                 need_workspace: bool = True):
        from teachingbot_cli.robot.scene import WorkspaceFrame

        self.lab = lab
        self.protocol = protocol
        self.host = host or lab.host
        fk = lab.franka
        self.limits = arm_limits(fk.torque_step_nm)
        self.max_gap_s = fk.max_gap_s
        if lab.workspace is not None:
            self.frame = WorkspaceFrame(np.asarray(lab.workspace.origin_m, dtype=float),
                                        lab.workspace.rotation())
        elif need_workspace:
            raise TBError(f"lab {lab.lab.name}: no [workspace]: calibrate the writing sheet first "
                          "(tb robot calibrate --robot franka:HOST --lab LABFILE --out LABFILE)")
        else:
            self.frame = WorkspaceFrame.from_config(protocol.scene)
        self.tip_offset = np.asarray(fk.tip_offset_m, dtype=float)
        self.fault: str | None = None
        self._ik = None
        spec = {"host": self.host, "realtime": lab.robot.realtime,
                "franka": fk.model_dump(mode="json"), "frame_rot": self.frame.rot,
                "frame_origin": self.frame.origin, "faults": faults}
        # a process of its own (not multiprocessing's spawn, which re-imports the caller's
        # main script): a socket pair for commands, a small shared file for the heartbeat
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
        fd, self._hb_path = tempfile.mkstemp(prefix="tb-fr3-heartbeat-", suffix=".f64",
                                             dir=folder)
        os.ftruncate(fd, 16)
        os.close(fd)
        self._heartbeat = np.memmap(self._hb_path, dtype=np.float64, mode="r+", shape=(2,))
        ours, theirs = socket.socketpair()
        quiet = None if os.environ.get("TB_DEBUG") else subprocess.DEVNULL
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "teachingbot_cli.robot.franka", str(theirs.fileno()),
             self._hb_path], pass_fds=(theirs.fileno(),), stdin=subprocess.DEVNULL,
            stdout=quiet, stderr=quiet, close_fds=True)
        theirs.close()
        self._conn = Connection(ours.detach())
        self._conn.send(spec)
        try:
            self._wait(fk.connect_timeout_s, "connecting")
        except RobotFault as e:
            self.close()
            hint = ("; libfranka needs a PREEMPT_RT kernel for real-time scheduling (docs/"
                    "lab-guide.md) — for a simulator set [robot] realtime = \"ignore\""
                    if "RealtimeException" in str(e) else
                    "; is the arm on, FCI activated in Desk and no other program connected?")
            raise RobotFault(f"cannot connect to the FR3 at {self.host}: {e}{hint}") from None

    # ------------------------------------------------------------------ plumbing
    def _wait(self, timeout_s: float, what: str, progress=None) -> Any:
        """The robot process's answer; a deadline on silence (``progress`` must move)."""
        stall = self.lab.franka.stall_timeout_s
        t_last, last = time.monotonic(), None
        deadline = time.monotonic() + timeout_s
        while True:
            if self._conn.poll(0.02):
                try:
                    kind, payload = self._conn.recv()
                except (EOFError, OSError):
                    self._kill()
                    raise RobotFault(f"the robot process ended while {what}") from None
                if kind == "error":
                    raise RobotFault(payload)
                return payload
            now = time.monotonic()
            if self._proc.poll() is not None:
                code = self._proc.returncode
                self._kill()
                raise RobotFault(f"the robot process ended while {what} (exit code {code})")
            if progress is not None:
                value = progress()
                if value != last:
                    t_last, last = now, value
                elif now - t_last > stall:
                    self._kill()
                    raise RobotFault(f"no state from the FR3 for {stall:g} s while {what} "
                                     "(libfranka's call did not return; the arm stops on its own "
                                     "after 20 missed cycles)")
            elif now > deadline:
                self._kill()
                raise RobotFault(f"the FR3 did not answer within {timeout_s:g} s while {what}")

    def _call(self, what: str, *args, timeout_s: float = 10.0, progress=None) -> Any:
        if self._proc.poll() is not None:
            raise RobotFault(f"the connection to the FR3 is closed ({self.fault or 'ended'})")
        self._conn.send((what, *args))
        return self._wait(timeout_s, what, progress)

    def _kill(self) -> None:
        self.fault = self.fault or "the robot process was ended"
        with contextlib.suppress(Exception):
            self._proc.kill()
            self._proc.wait(2.0)

    def close(self) -> None:
        """Disconnect (ends the robot process)."""
        if self._proc.poll() is None:
            with contextlib.suppress(Exception):
                self._conn.send(("close",))
                if self._conn.poll(5.0):
                    self._conn.recv()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(5.0)
            if self._proc.poll() is None:
                self._kill()
        with contextlib.suppress(Exception):
            self._conn.close()
        Path(self._hb_path).unlink(missing_ok=True)

    def stop(self) -> None:  # the session's end: one connection per session
        self.close()

    def __enter__(self) -> FrankaArm:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ state, moves
    def state(self) -> dict[str, Any]:
        """The arm's state now (mode, errors, joints, model quantities, tip pose)."""
        s = self._call("state")
        s["tip_ws"] = self.frame.to_workspace(s["tip_base"])
        return s

    def _refuse_after_fault(self) -> None:
        if self.fault:
            raise RobotFault(f"the FR3 stopped earlier ({self.fault}): recover it with tb robot "
                             "recover, then start again (tb session run ... --resume)")

    def move_joints(self, q_goal, confirm=None) -> dict[str, Any]:
        """A positioning move to ``q_goal`` within the FR3's velocity, acceleration and jerk
        limits (the lab's fractions), after ``confirm(text)`` returned true."""
        self._refuse_after_fault()
        pos = self.lab.positioning
        q_goal = np.asarray(q_goal, dtype=float)
        now = self.state()
        if now["has_errors"]:
            raise RobotFault(f"the FR3 reports {now['current_errors']}: recover first (tb "
                             "robot recover)")
        plan = fr3.plan_move(now["q"], q_goal, self.limits, pos.speed_fraction,
                             pos.accel_fraction, pos.jerk_fraction, pos.margin_rad)
        if confirm is not None and not confirm(
                f"move the arm for {plan.duration_s:.1f} s (largest joint change "
                f"{np.max(np.abs(q_goal - now['q'])):.2f} rad)"):
            raise TBError("the operator did not confirm the move; the arm did not move")
        hb = self._heartbeat
        try:
            return self._call("move", q_goal, pos.speed_fraction, pos.accel_fraction,
                              pos.jerk_fraction, pos.margin_rad, pos.settle_s,
                              progress=lambda: hb[0])
        except RobotFault as e:
            self.fault = str(e)
            raise RobotFault(f"the FR3 stopped a positioning move: {e} — check the arm, run "
                             "`tb robot recover`, then start again (sessions: --resume)") from None

    def tip_ik(self, p_ws: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray:
        """Joint angles with the pen tip at ``p_ws`` (workspace frame), pointing down."""
        from teachingbot_cli.robot.model import PinocchioArm
        from teachingbot_cli.robot.mujoco_sim import PEN_DOWN_ROT

        if self._ik is None:
            self._ik = PinocchioArm(tip_offset=self.tip_offset)
        posture = np.asarray(self.protocol.robot.posture_rad, dtype=float)
        for q0 in ([posture] if seed is None else [seed, posture]):
            try:
                return self._ik.inverse_kinematics(self.frame.to_base(p_ws),
                                                   self.frame.rot @ PEN_DOWN_ROT, q0, self.limits)
            except TBError:
                continue
        raise TBError(f"the pen tip cannot reach {np.round(p_ws, 4).tolist()} m of the workspace")

    def move_to_tip(self, p_ws: np.ndarray, confirm=None) -> np.ndarray:
        """Position the pen at ``p_ws`` (pen down) before a writing; returns the joint angles."""
        q = self.tip_ik(p_ws)
        self.move_joints(q, confirm)
        return q

    def home(self, confirm=None) -> dict[str, Any]:
        return self.move_joints(self.lab.positioning.rest_rad, confirm)

    def recover(self) -> str:
        """libfranka's automatic error recovery; returns the robot mode after it."""
        mode = self._call("recover", timeout_s=20.0)
        self.fault = None
        return mode

    # ------------------------------------------------------------------ the 1 kHz loop
    def run_loop(self, ref: np.ndarray, n_ticks: int, settings, transparent: bool,
                 watch=None):
        """``control.controller._run`` in the robot process, watched (ExternalLoop).
        ``watch(arrays)``, if given, is called every 20 ms with the live ``LoopArrays``
        (read only); when it returns true the loop is asked to end."""
        from teachingbot_cli.control import safety as sf
        from teachingbot_cli.control.controller import (
            M_STOP_LIMIT,
            M_STOP_RULE,
            M_STOP_TICK,
            M_STOP_VALUE,
            LoopArrays,
            _result,
            loop_length,
        )

        self._refuse_after_fault()
        n_max = loop_length(settings, self, n_ticks)
        size = sum(LoopArrays.sizes(n_max))
        folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
        fd, path = tempfile.mkstemp(prefix="tb-fr3-loop-", suffix=".f64", dir=folder)
        try:
            os.ftruncate(fd, size * 8)
            os.close(fd)
            buf = np.memmap(path, dtype=np.float64, mode="r+", shape=(size,))
            arrays = LoopArrays.within(buf, n_max)
            arrays.reset()
            buf.flush()
            fault, client, tau_start = "", None, None
            try:
                def progress():
                    if watch is not None and not arrays.progress[2] and watch(arrays):
                        arrays.progress[2] = 1.0
                    return arrays.progress[0]

                out = self._call("loop", path, n_max, ref, n_ticks, settings, transparent,
                                 progress=progress)
                k, fault = int(out["ticks"]), out["robot_fault"]
                client, tau_start = out["client_us"], out["tau_start"]
            except RobotFault as e:  # stalled, died or could not start: what was recorded stays
                k = int(arrays.progress[0])
                fault = str(e)
                self.fault = fault
                mem = arrays.mem
                sf.record(arrays.events, sf.ROBOT_FAULT, k, np.nan, np.nan)
                if mem[M_STOP_RULE] < 0:
                    mem[M_STOP_RULE], mem[M_STOP_TICK] = sf.ROBOT_FAULT, k
                    mem[M_STOP_VALUE] = mem[M_STOP_LIMIT] = np.nan
            gw = _result(self, settings, np.array(arrays.log[:k]), None, None,
                         np.array(arrays.events), np.array(arrays.mem), "",
                         client_us=client, tau_start=tau_start, robot_fault=fault)
        finally:  # (a mapped file can be unlinked; the mapping goes with the arrays)
            Path(path).unlink(missing_ok=True)
        # libfranka raised: control died, or did not end cleanly after the writing
        raised = next((e for e in gw.events if e.rule == "robot_fault"), None)
        if raised is not None:
            self.fault = self.fault or raised.message or "libfranka raised"
        return gw


def check_report(arm: FrankaArm, gravity_tol_nm: float = 3.0) -> dict[str, Any]:
    """``tb robot check`` on the arm: mode and errors, the model (mass matrix symmetric
    positive definite; gravity consistent with the measured τ_J while the arm rests), the tip
    pose in the workspace frame, and how far the arm's own ``O_T_EE`` is from the kinematics
    the controller uses."""
    s = arm.state()
    m = s["mass"]
    asym = float(np.max(np.abs(m - m.T)))
    eig = np.linalg.eigvalsh(0.5 * (m + m.T))
    at_rest = float(np.max(np.abs(s["dq"]))) < 0.01
    g_err = float(np.max(np.abs(s["tau_J"] - s["gravity"])))
    o_t_ee = s["O_T_EE"]
    flange = np.asarray(s["tip_base"]) - s["tip_rot_base"] @ arm.tip_offset
    checks = {
        "mode_ok": s["mode"] in ("Idle", "Move"),
        "no_errors": not s["has_errors"],
        "mass_spd": bool(asym < 1e-6 and eig.min() > 0.0),
        "gravity_consistent": bool(at_rest and g_err < gravity_tol_nm),
    }
    return {
        "host": arm.host, "mode": s["mode"], "current_errors": s["current_errors"],
        "last_motion_errors": s["last_motion_errors"], "q_rad": s["q"].tolist(),
        "mass_asymmetry": asym, "mass_eigen_min": float(eig.min()),
        "mass_eigen_max": float(eig.max()), "at_rest": at_rest,
        "gravity_vs_tau_J_nm": g_err, "gravity_norm_nm": float(np.linalg.norm(s["gravity"])),
        "gravity_from_O_ddP_O": s["O_ddP_O"].tolist(),
        "tip_ws_m": np.asarray(s["tip_ws"]).tolist(), "tip_base_m": s["tip_base"].tolist(),
        "O_T_EE_vs_kinematics_m": {
            "tip": float(np.linalg.norm(o_t_ee[:3, 3] - s["tip_base"])),
            "flange": float(np.linalg.norm(o_t_ee[:3, 3] - flange))},
        "workspace": "calibrated" if arm.lab.workspace is not None else "nominal (protocol)",
        "checks": checks, "ok": all(checks.values()),
    }


if __name__ == "__main__":
    _robot_process_main(int(sys.argv[1]), sys.argv[2])
