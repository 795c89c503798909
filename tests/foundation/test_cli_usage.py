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
