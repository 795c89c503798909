"""``tb robot``: the FR3 (simulated, or real through pylibfranka) under the impedance controller:
demo, check, positioning, recovery, workspace calibration."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from teachingbot_cli.cli.console import console, err_console, print_json

ProtocolOpt = Annotated[str, typer.Option("--protocol", help="protocol file or name")]
JsonOpt = Annotated[bool, typer.Option("--json", help="print JSON instead of a summary")]
RobotOpt = Annotated[str | None, typer.Option(
    "--robot", help="sim, or franka:HOST for the FR3 (default: the lab file's connection)")]
LabOpt = Annotated[Path | None, typer.Option("--lab", help="lab file of the FR3 (labs/)")]
YesOpt = Annotated[bool, typer.Option("--yes", help="do not ask before the arm moves")]


def _arm(protocol: str, robot: str | None, lab: Path | None):
    """Connect to the FR3 named by --robot/--lab (for commands that work before calibration)."""
    from teachingbot_cli.errors import TBError
    from teachingbot_cli.robot.franka import FrankaArm
    from teachingbot_cli.robot.lab import load_lab
    from teachingbot_cli.simulation import robot_spec
    from teachingbot_cli.study.protocol import load_protocol

    spec = robot_spec(robot, str(lab) if lab else None)
    if not spec.startswith("franka:") or not spec.partition(":")[2]:
        raise TBError(f"--robot {spec!r}: this command drives the FR3: --robot franka:HOST")
    if lab is None:
        raise TBError("the FR3 needs its lab file: --lab FILE (labs/example-fr3.toml is a "
                      "template)")
    proto = load_protocol(protocol)
    lab_cfg = load_lab(lab)
    lab_cfg.check_against(proto)
    return FrankaArm(lab_cfg, proto, host=spec.partition(":")[2], need_workspace=False)


def _confirm(yes: bool):
    def ask(text: str) -> bool:
        return yes or typer.confirm(f"{text} — the arm will move. Go?", default=False,
                                    err=True)
    return ask


def register(root: typer.Typer) -> None:
    app = typer.Typer(help="The FR3 simulation and the 1 kHz impedance controller.",
                      no_args_is_help=True)
    root.add_typer(app, name="robot")

    @app.command("demo")
    def demo_cmd(
        char: Annotated[str, typer.Option("--char", help="character to trace")],
        out: Annotated[Path, typer.Option("--out", help="figure to write (.png, .pdf, .svg)")],
        stiffness: Annotated[float | None, typer.Option(
            help="fixed K_d in the plane, N/m (default: the protocol's K_max)")] = None,
        duration: Annotated[float | None, typer.Option(
            help="pen-down writing time, s (default: 1.5 s per stroke)")] = None,
        protocol: ProtocolOpt = "paper",
        as_json: JsonOpt = False,
    ) -> None:
        """Trace a character in simulation at a fixed stiffness; plot reference, tip path,
        stiffness and force."""
        from teachingbot_cli.robot.demo import run_demo
        from teachingbot_cli.study.protocol import load_protocol

        result = run_demo(load_protocol(protocol), char, out, stiffness=stiffness,
                          duration_s=duration)
        if as_json:
            print_json(result)
            return
        t = result["tracking"]
        console.print(
            f"{char}: {result['strokes']} strokes at K = {result['stiffness_n_m']:g} N/m, "
            f"{result['ticks']} ticks ({result['sim_s']:.2f} s simulated), "
            f"{result['stop_reason']}; "
            f"tracking {t['rms_xy_mm']:.2f} mm RMS ({t['peak_xy_mm']:.2f} mm peak), "
            f"pen on the paper {100 * t['contact_fraction']:.1f} % of pen-down time, "
            f"normal force {t['force_mean_n']:.2f} N (commanded {t['force_commanded_n']:.2f} N); "
            f"reference from {result['waypoints_from']}; figure {result['figure']}",
            highlight=False, soft_wrap=True)

    @app.command("check")
    def check_cmd(protocol: ProtocolOpt = "paper", robot: RobotOpt = None, lab: LabOpt = None,
                  as_json: JsonOpt = False) -> None:
        """Simulation: measure the protocol's robot settings (tracking and contact at K_min and
        K_max, the damped free response). The FR3 (--robot franka:HOST --lab FILE): connect,
        read mode and errors, check the model, print the tip pose in the workspace frame."""
        from teachingbot_cli.robot.demo import run_check
        from teachingbot_cli.simulation import robot_spec
        from teachingbot_cli.study.protocol import load_protocol

        if robot_spec(robot, str(lab) if lab else None) != "sim":
            _check_arm(protocol, robot, lab, as_json)
            return

        result = run_check(load_protocol(protocol))
        if as_json:
            print_json(result)
            return
        from rich.table import Table

        table = Table(title=f"tracking ({result['char']}, {result['damping_law']} damping law)")
        for col in ("K N/m", "RMS mm", "peak mm", "contact %", "force ok %", "f_n N", "stop"):
            table.add_column(col)
        for row in result["tracking"]:
            table.add_row(f"{row['stiffness']:g}", f"{row['rms_xy_mm']:.2f}",
                          f"{row['peak_xy_mm']:.2f}", f"{100 * row['contact_fraction']:.1f}",
                          f"{100 * row['force_within_50pct']:.1f}", f"{row['force_mean_n']:.2f}",
                          row["stop_reason"])
        console.print(table)
        table = Table(title="free response after a 5 N push (x axis)")
        for col in ("K N/m", "B N·s/m", "ζ nominal", "ζ measured", "overshoot", "growth"):
            table.add_column(col)
        for row in result["free_response"]:
            table.add_row(f"{row['stiffness']:g}", f"{row['damping']:.1f}",
                          f"{row['zeta_nominal']:.2f}", f"{row['zeta_measured']:.2f}",
                          f"{row['overshoot']:.2f}", f"{row['growth']:.3f}")
        console.print(table)


    @app.command("home")
    def home_cmd(robot: RobotOpt = None, lab: LabOpt = None, protocol: ProtocolOpt = "paper",
                 yes: YesOpt = False) -> None:
        """Move the FR3 to the lab's rest pose within its joint velocity, acceleration and
        jerk limits (asks first)."""
        with _arm(protocol, robot, lab) as arm:
            out = arm.home(_confirm(yes))
        console.print(f"at the rest pose after {out['duration_s']:.1f} s", highlight=False)

    @app.command("recover")
    def recover_cmd(robot: RobotOpt = None, lab: LabOpt = None, protocol: ProtocolOpt = "paper",
                    yes: YesOpt = False) -> None:
        """After a reflex: show what the FR3 reports, then run libfranka's automatic error
        recovery (asks first; the arm may move slightly as its brakes release)."""
        from teachingbot_cli.errors import TBError

        with _arm(protocol, robot, lab) as arm:
            s = arm.state()
            console.print(f"mode {s['mode']}; errors {s['current_errors']}; last motion "
                          f"{s['last_motion_errors']}", highlight=False)
            if not yes and not typer.confirm("run automatic error recovery?", default=False,
                                             err=True):
                raise TBError("recovery not confirmed; nothing was done")
            mode = arm.recover()
        console.print(f"recovered: mode {mode}", highlight=False)

    @app.command("calibrate")
    def calibrate_cmd(
        out: Annotated[Path, typer.Option("--out", help="lab file to write (may be --lab)")],
        robot: RobotOpt = None, lab: LabOpt = None, protocol: ProtocolOpt = "paper",
        as_json: JsonOpt = False,
    ) -> None:
        """Find the writing sheet: in transparent mode guide the pen tip onto each mark of
        the sheet and confirm; the sheet's frame and residual go to the lab file. In
        simulation (--robot sim) a scripted hand does the guiding in the writing scene."""
        from teachingbot_cli.errors import TBError
        from teachingbot_cli.robot import calibration as cal
        from teachingbot_cli.robot.lab import load_lab, save_lab
        from teachingbot_cli.simulation import robot_spec
        from teachingbot_cli.study.protocol import load_protocol

        if lab is None:
            raise TBError("calibration needs the lab file with the sheet's marks: --lab FILE")
        lab_cfg = load_lab(lab)
        if not out.parent.is_dir():
            raise TBError(f"--out {out}: folder {out.parent} does not exist")
        proto = load_protocol(protocol)
        if robot_spec(robot, str(lab)) == "sim":
            fit, points = cal.calibrate_simulated(proto, lab_cfg)
            source = "simulated calibration in the writing scene"
        else:
            import queue
            import threading

            presses: queue.Queue = queue.Queue()

            def read_enter() -> None:
                import sys

                for _ in sys.stdin:
                    presses.put(1)

            threading.Thread(target=read_enter, daemon=True).start()
            with _arm(protocol, robot, lab) as arm:
                fit, points = cal.calibrate_arm(arm, lab_cfg, proto,
                                                lambda t: err_console.print(t, highlight=False),
                                                presses)
            source = None
        cal.accept(fit, lab_cfg.calibration)
        ws = cal.workspace_from(fit, points, source)
        save_lab(lab_cfg.with_workspace(ws), out)
        doc = {"out": str(out), "origin_m": list(ws.origin_m), "x_axis": list(ws.x_axis),
               "y_axis": list(ws.y_axis), "residual_mm": 1000 * fit.residual_m,
               "tilt_deg": fit.tilt_deg, "points": len(points)}
        if as_json:
            print_json(doc)
            return
        import numpy as np

        console.print(f"sheet at {np.round(fit.origin, 4).tolist()} m, x axis "
                      f"{np.round(fit.rot[:, 0], 4).tolist()}, residual "
                      f"{1000 * fit.residual_m:.2f} mm, tilt {fit.tilt_deg:.2f}°; written to {out}",
                      highlight=False)


def _check_arm(protocol: str, robot: str | None, lab: Path | None, as_json: bool) -> None:
    from teachingbot_cli.errors import RobotFault
    from teachingbot_cli.robot.franka import check_report

    with _arm(protocol, robot, lab) as arm:
        report = check_report(arm)
    if as_json:
        print_json(report)
    else:
        tip = report["tip_ws_m"]
        console.print(
            f"FR3 at {report['host']}: mode {report['mode']}, errors {report['current_errors']}; "
            f"mass matrix eigenvalues {report['mass_eigen_min']:.3g}..{report['mass_eigen_max']:.3g}"
            f" (asymmetry {report['mass_asymmetry']:.1e}); |τ_J − g| "
            f"{report['gravity_vs_tau_J_nm']:.2f} N·m at rest; tip in the workspace "
            f"({report['workspace']}) [{tip[0]:+.4f}, {tip[1]:+.4f}, {tip[2]:+.4f}] m",
            highlight=False, soft_wrap=True)
    failed = [k for k, v in report["checks"].items() if not v]
    if failed:
        raise RobotFault(f"FR3 check failed: {', '.join(failed)}")
