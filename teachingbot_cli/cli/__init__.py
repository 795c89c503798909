"""The ``tb`` command line: thin commands that parse, call the library, and print with rich.

Every command is also a library call; nothing here computes anything a notebook could not.
Errors the user can fix (:class:`~teachingbot_cli.errors.TBError`) are printed as one line
``error: …`` on stderr with a non-zero exit code, never as a traceback; set ``TB_DEBUG=1`` to
see the traceback of an unexpected failure.
"""

from __future__ import annotations

import errno
import gc
import importlib
import os
import sys

import typer
from typer.core import TyperGroup

from teachingbot_cli.cli.console import err_console, escape
from teachingbot_cli.errors import StorageError, TBError, describe_os_error
from teachingbot_cli.threads import default_one_thread

# The top-level commands and the module that registers each (one module per command group;
# each defines ``register(app)``). A call builds only the group it invokes.
COMMANDS = {
    "data": "data",
    "characters": "characters",
    "sheet": "sheet",
    "style": "style",
    "robot": "robot",
    "learner": "learner",
    "participants": "participants",
    "session": "session",
    "analyze": "analyze",
    "export": "analyze",
    "view": "view",
    "plan": "plan",
    "sweep": "sweep",
    "bench": "bench",
}
COMMAND_MODULES = tuple(dict.fromkeys(COMMANDS.values()))


def _usage_error_types() -> tuple[type[BaseException], ...]:
    """The exceptions click (typer's own copy, or the click package under older typer) raises
    for usage mistakes: its main loop prints them with the usage line and exits 2."""
    base = getattr(typer, "TyperException", None)  # typer ≥ 0.26 vendors click under it
    if isinstance(base, type):
        return (base,)
    from click.exceptions import ClickException  # older typer: click's own

    return (ClickException,)


_USAGE_ERRORS = _usage_error_types()


def _tidy_help(command) -> None:  # noqa: ANN001 - a click command or group
    """Help pages show a value only after options that take one: a flag (``--json``,
    ``--resume/--no-resume``, ``--help``) gets an empty metavar, which is what the help
    renderer prints in the value column."""
    for param in getattr(command, "params", ()):
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""
    make_help = command.get_help_option

    def get_help_option(ctx, _make=make_help):  # noqa: ANN001, ANN202
        option = _make(ctx)
        if option is not None and option.metavar is None:
            option.metavar = ""
        return option

    command.get_help_option = get_help_option
    for sub in getattr(command, "commands", {}).values():
        _tidy_help(sub)


class _Group(TyperGroup):
    """Root group that turns user errors into one-line messages and exit codes; usage mistakes
    are left to click (exit 2, naming the command or option)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        _tidy_help(self)

    def invoke(self, ctx):  # noqa: ANN001 - click's signature
        try:
            return super().invoke(ctx)
        except _USAGE_ERRORS:
            raise
        except TBError as e:
            err_console.print(f"[bold red]error:[/] {escape(str(e))}", highlight=False,
                              soft_wrap=True)
            raise typer.Exit(e.exit_code) from None
        except KeyboardInterrupt:
            err_console.print("interrupted", highlight=False)
            raise typer.Exit(130) from None
        except (typer.Exit, typer.Abort):
            raise
        except OSError as e:  # the file system refused: say where and what to do
            if e.errno == errno.EPIPE:  # the reader of our output went away (`| head`)
                raise typer.Exit(141) from None
            err_console.print(f"[bold red]error:[/] {escape(describe_os_error(e))}",
                              highlight=False, soft_wrap=True)
            raise typer.Exit(StorageError.exit_code) from None
        except Exception as e:  # a bug, not the user's fault: still one line unless debugging
            if os.environ.get("TB_DEBUG"):
                raise
            err_console.print(
                f"[bold red]internal error:[/] {type(e).__name__}: {escape(str(e))} "
                "(set TB_DEBUG=1 for the traceback)",
                highlight=False,
                soft_wrap=True,
            )
            raise typer.Exit(1) from None


def _print_version(value: bool) -> None:
    if value:
        from teachingbot_cli import __version__

        typer.echo(f"tb (teachingbot) {__version__}")
        raise typer.Exit()


def _root(
    data: str | None = typer.Option(
        None,
        "--data",
        envvar="TB_CHARACTER_DATA",
        help="character data: a hanzi-writer-data tarball, a Make Me a Hanzi graphics.txt "
        "or a folder of <char>.json (default: the fetched tarball)",
    ),
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True,
        help="print the version (sessions record it in their manifest) and exit",
    ),
) -> None:
    """TeachingBot: teach Chinese handwriting with a Franka FR3, and run the study around it."""
    if data:
        os.environ["TB_CHARACTER_DATA"] = data


def make_app(modules: tuple[str, ...] = COMMAND_MODULES) -> typer.Typer:
    """The ``tb`` application with the commands of ``modules`` (by default all of them)."""
    root = typer.Typer(
        cls=_Group,
        name="tb",
        help="TeachingBot: teach Chinese handwriting with a Franka FR3, and run the study "
        "around it.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
        rich_markup_mode="rich",
    )
    root.callback()(_root)
    for name in modules:
        importlib.import_module(f"teachingbot_cli.cli.{name}").register(root)
    return root


def _invoked(argv: list[str]) -> str | None:
    """The top-level command a command line invokes (None if it names none: the root's own
    help, its version, or a mistyped command, for which click lists or suggests them all)."""
    k = 0
    while k < len(argv):
        arg = argv[k]
        if arg == "--data":
            k += 2
        elif arg.startswith("-"):
            k += 1
        else:
            return arg if arg in COMMANDS else None
    return None


def app_for(argv: list[str]) -> typer.Typer:
    """The application for the command line ``argv``: the invoked command's group only
    (importing and building all thirteen costs a tenth of a second of every call), or all of
    them when it names none."""
    command = _invoked(argv)
    return make_app((COMMANDS[command],) if command else COMMAND_MODULES)


def main() -> None:
    """Console-script entry point."""
    default_one_thread()  # before anything imports NumPy
    try:
        sys.exit(app_for(sys.argv[1:])())
    finally:
        # Everything is written and closed by now. The interpreter's last garbage collection
        # would walk every object the imports made (numpy, OpenCV, pydantic's schemas) to find
        # cycles that no longer matter: ~0.05–0.1 s of a short call. Frozen objects are
        # skipped; exit handlers and module teardown still run.
        gc.freeze()
