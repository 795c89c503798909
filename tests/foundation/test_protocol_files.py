"""Protocol files load, extend, and reject bad values with one-line errors."""

from __future__ import annotations

import pytest

from teachingbot_cli.errors import ConfigError
from teachingbot_cli.study.protocol import load_protocol


def test_paper_protocol_holds_the_papers_values(paper_protocol):
    assert paper_protocol.characters.n_waypoints == 200
    assert paper_protocol.characters.image_size == 128
    assert paper_protocol.page.workspace_m == (0.35, 0.35)
    assert len(paper_protocol.characters.set) == 15


def test_quick_extends_paper(quick_protocol, paper_protocol):
    assert quick_protocol.protocol.name == "quick"
    assert quick_protocol.characters.n_waypoints == paper_protocol.characters.n_waypoints
    assert quick_protocol.digest() != paper_protocol.digest()


def test_bare_name_finds_protocols_dir():
    assert load_protocol("paper").protocol.name == "paper"


@pytest.mark.parametrize(
    "body, needles",
    [
        ('extends = "paper.toml"\n[characters]\nn_waypoints = 1\n', ["characters.n_waypoints = 1"]),
        ('extends = "paper.toml"\n[characters]\nn_wayponts = 5\n', ["characters.n_wayponts", "unknown key"]),
        ('extends = "paper.toml"\n[page]\nchar_box_m = -0.1\n', ["page.char_box_m = -0.1"]),
        ("[characters\n", ["not valid TOML"]),
        ('extends = "missing.toml"\n', ["missing.toml", "not found"]),
        ('extends = "paper.toml"\n[characters]\nset = ["木", "木"]\n', ["twice"]),
    ],
)
def test_bad_protocol_is_a_one_line_error(tmp_path, body, needles):
    from teachingbot_cli.paths import PROTOCOLS_DIR

    f = tmp_path / "bad.toml"
    f.write_text(body.replace('"paper.toml"', f'"{PROTOCOLS_DIR / "paper.toml"}"'), encoding="utf-8")
    with pytest.raises(ConfigError) as e:
        load_protocol(f)
    msg = str(e.value)
    assert "\n" not in msg
    assert str(f) in msg or "missing.toml" in msg
    for n in needles:
        assert n in msg, msg


def _quick_with(tmp_path, body: str, name: str = "bad.toml"):
    from teachingbot_cli.paths import PROTOCOLS_DIR

    f = tmp_path / name
    f.write_text(f'extends = "{(PROTOCOLS_DIR / "quick.toml").as_posix()}"\n{body}',
                 encoding="utf-8")
    return f


@pytest.mark.parametrize("body, needles", [
    # L: the style model needs two usable pre-test writings; with one every character is excluded
    ("[study]\nrepetitions = 1\n", ["study.repetitions = 1", "2"]),
    # booleans are never read as numbers
    ("[study]\nrepetitions = true\n", ["study.repetitions = true", "number"]),
    ("[study]\niterations = false\n", ["study.iterations = false"]),
    ("[page]\nchar_box_m = true\n", ["page.char_box_m = true"]),
    ("[page]\nworkspace_m = [true, 0.35]\n", ["page.workspace_m.0 = true"]),
    ("[capture]\nmax_retries = true\n", ["capture.max_retries = true"]),
    # the control period must be what the robot ticks at (the simulation steps every 1 ms)
    ("[control]\nperiod_s = 0.002\n", ["control.period_s = 0.002", "0.001", "scene.timestep_s"]),
    ("[trajectory]\nsample_period_s = 0.002\n",
     ["trajectory.sample_period_s = 0.002", "control.period_s"]),
    # every method is known
    ('[study]\nmethods = ["TeachingBot", "FC", "XYZ"]\n', ["study.methods", "XYZ", "known"]),
])
def test_what_would_fail_later_fails_at_load(tmp_path, body, needles):
    f = _quick_with(tmp_path, body)
    with pytest.raises(ConfigError) as e:
        load_protocol(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg, msg
    for n in needles:
        assert n in msg, msg


def test_a_utf8_bom_is_accepted(tmp_path, quick_protocol):
    f = _quick_with(tmp_path, "")
    f.write_bytes(b"\xef\xbb\xbf" + f.read_bytes())
    assert load_protocol(f).digest() == quick_protocol.digest()


def test_plan_refuses_an_unknown_method(tb, tmp_path):
    from tests.conftest import assert_one_line_error

    f = _quick_with(tmp_path, '[study]\nmethods = ["TeachingBot", "FC", "XYZ"]\n')
    res = tb("session", "plan", "--protocol", str(f), "--participants", "participants")
    assert_one_line_error(res, "XYZ", str(f))
