"""Usage mistakes are click's own errors (exit 2, naming the command or option), never an
"internal error"; help pages show values only for options that take one, and list choices."""

from __future__ import annotations

import re

import pytest


@pytest.mark.parametrize("args, needle", [
    (["sesion"], "sesion"),
    (["session", "run", "--protcol", "quick"], "--protcol"),
    (["session", "run", "--jobs", "0"], "--jobs"),
    (["analyze"], "runs"),
    (["participants", "new", "--id", "P9-9"], "--level"),
    (["participants", "new", "--id", "P9-9", "--level", "1", "--kind", "robot"], "--kind"),
])
def test_usage_errors_exit_2_and_name_what_is_wrong(tb, args, needle):
    res = tb(*args)
    assert res.exit_code == 2, (res.stdout, res.stderr)
    text = res.stderr + res.stdout
    assert "internal error" not in text
    assert "Traceback" not in text
    assert needle in text, text


def _option_rows(help_text: str) -> dict[str, str]:
    """Each option's row of a help page: the option's names → the rest of its first line."""
    rows = {}
    for line in help_text.splitlines():
        m = re.search(r"(--[a-z][a-z-]*)((?:\s+--[a-z][a-z-]*)*)(.*)", line)
        if m:
            rows[m.group(1)] = m.group(3)
    return rows


@pytest.mark.parametrize("args", [
    ["session", "run"], ["session", "plan"], ["analyze"], ["participants", "new"],
    ["participants", "list"], ["characters", "extract"], ["export"],
])
def test_flags_show_no_value_in_help(tb, args):
    res = tb(*args, "--help")
    assert res.exit_code == 0, res.stderr
    assert "<bool>" not in res.stdout, res.stdout
    rows = _option_rows(res.stdout)
    assert "--help" in rows


def test_an_option_with_choices_lists_them(tb):
    res = tb("participants", "new", "--help")
    rows = _option_rows(res.stdout)
    assert "simulated|human" in rows["--kind"], res.stdout


def test_each_command_is_built_from_the_module_that_registers_it():
    """A call builds only the group it invokes (``app_for``): the table of which module
    registers which command must be what the modules register."""
    import typer

    from teachingbot_cli import cli

    full = typer.main.get_command(cli.make_app())
    assert sorted(full.commands) == sorted(cli.COMMANDS)
    for module in cli.COMMAND_MODULES:
        built = typer.main.get_command(cli.make_app((module,)))
        assert sorted(built.commands) == sorted(n for n, m in cli.COMMANDS.items() if m == module)


@pytest.mark.parametrize("argv, command", [
    (["characters", "extract", "x.png"], "characters"),
    (["--data", "characters", "sheet", "make"], "sheet"),  # --data takes a value
    (["--data=d.tgz", "export", "runs"], "export"),
    (["--version"], None), ([], None), (["sesion"], None), (["--help"], None),
])
def test_the_invoked_command_is_found_past_the_root_options(argv, command):
    from teachingbot_cli import cli

    assert cli._invoked(argv) == command
    built = cli.app_for(argv)
    names = {c.name for c in built.registered_groups} | {c.name for c in built.registered_commands}
    assert names == ({n for n, m in cli.COMMANDS.items() if m == cli.COMMANDS[command]}
                     if command else set(cli.COMMANDS))


def test_the_root_help_lists_every_command(tb):
    res = tb("--help")
    assert res.exit_code == 0
    for name in ("characters", "session", "analyze", "export", "sweep", "bench"):
        assert name in res.stdout


@pytest.mark.parametrize("args, code, stream, needle", [
    (["--version"], 0, "stdout", "tb (teachingbot)"),
    (["sesion"], 2, "stderr", "sesion"),
    (["characters", "extract", "no-such-photo.jpg", "--char", "木"], 2, "stderr",
     "no-such-photo.jpg"),
])
def test_the_entry_point_exits_with_the_commands_code_and_its_output_whole(
        tmp_path, args, code, stream, needle):
    """The console script (which skips the interpreter's last collection) still exits with
    the command's code and leaves its output and messages complete."""
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-m", "teachingbot_cli", *args], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == code, (res.stdout, res.stderr)
    assert needle in getattr(res, stream)
    assert "Traceback" not in res.stderr


def test_consoles_are_made_on_first_use():
    from teachingbot_cli.cli.console import LazyConsole

    lazy = LazyConsole(stderr=True, width=77)
    assert lazy._console is None
    assert lazy.width == 77 and lazy.real.stderr
    assert lazy.real is lazy.real


def test_the_entry_point_runs_blas_on_one_thread_unless_told_otherwise(tmp_path):
    """NumPy is imported after the entry point has set one BLAS thread; a user's own setting
    is kept."""
    import os
    import subprocess
    import sys

    probe = ("import os, sys; sys.argv = ['tb', '--version']\n"
             "from teachingbot_cli.cli import main\n"
             "try:\n    main()\nexcept SystemExit:\n    pass\n"
             "import numpy  # noqa: F401\n"
             "from threadpoolctl import threadpool_info\n"
             "print(os.environ['OPENBLAS_NUM_THREADS'],"
             " max(i['num_threads'] for i in threadpool_info()))\n")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", probe], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-2:] == ["1", "1"], out.stdout
    env["OPENBLAS_NUM_THREADS"] = "2"
    out = subprocess.run([sys.executable, "-c", probe], env=env, cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.stdout.split()[-2] == "2", out.stdout
