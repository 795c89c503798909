"""A simulated participant's session has no terminal operator: it must not pay for importing
rich (~40 ms of CPU), which only the console operator uses."""

from rich.markup import escape

from teachingbot_cli.study.operator import ConsoleOperator
from teachingbot_cli.study.operator import escape as operator_escape
from tests.conftest import imported_in_a_fresh_process


def test_keys_are_escaped_as_rich_escapes_them():
    assert ConsoleOperator.KEYS == escape("[Enter] go, [p]ause, [s]kip, [a]bort")
    for text in ("[bold]x[/]", "a [b] c", "C:\\path\\[x]", "plain"):
        assert operator_escape(text) == escape(text)


def test_the_session_and_its_automatic_operator_import_no_rich():
    code = ("from teachingbot_cli.study import session\n"
            "from teachingbot_cli.study.operator import AutoOperator\n"
            "AutoOperator()\n")
    assert imported_in_a_fresh_process(code, ("rich",)) == [False]
