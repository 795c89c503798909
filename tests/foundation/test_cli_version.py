"""`tb --version` names the version a session records in its manifest."""

from __future__ import annotations

from teachingbot_cli import __version__


def test_version_is_printed_and_matches_the_package(tb):
    res = tb("--version")
    assert res.exit_code == 0
    assert res.stdout.strip() == f"tb (teachingbot) {__version__}"
