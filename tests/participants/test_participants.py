"""Participant files: the default participants, every bad input as one line, personal data."""

from __future__ import annotations

import warnings

import pytest

from teachingbot_cli.errors import ConfigError
from teachingbot_cli.paths import PARTICIPANTS_DIR
from teachingbot_cli.study.participants import (
    PersonalDataWarning,
    id_problem,
    load_participant,
    load_participants,
    personal_data_findings,
)
from tests.conftest import assert_one_line_error, assert_usage_error

GOOD = 'id = "P9-1"\nlevel = 1\nkind = "simulated"\nseed = 7\nnotes = "pilot run"\n'


def write(tmp_path, text, name="p.toml"):
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    return f


def test_default_participants_are_15_simulated_5_per_level_with_distinct_seeds():
    with warnings.catch_warnings():
        warnings.simplefilter("error", PersonalDataWarning)  # none of them may warn
        people = load_participants(PARTICIPANTS_DIR)
    assert [p.id for p in people] == [f"P{lv}-{j}" for lv in range(3) for j in range(1, 6)]
    assert all(p.kind == "simulated" for p in people)
    assert [p.level for p in people] == [lv for lv in range(3) for _ in range(5)]
    assert len({p.seed for p in people}) == 15
    for p in people:
        assert p.path.name == f"{p.id}.toml"


def test_a_good_file_and_the_learner_table_passes_through_untouched(tmp_path):
    f = write(tmp_path, GOOD + "[learner]\nmotor.speed_m_s = 0.05\nanything = {x = [1, 2]}\n")
    p = load_participant(f)
    assert (p.id, p.level, p.kind, p.seed, p.notes) == ("P9-1", 1, "simulated", 7, "pilot run")
    assert p.learner == {"motor": {"speed_m_s": 0.05}, "anything": {"x": [1, 2]}}
    assert p.path == f


def test_a_human_participant_has_no_seed(tmp_path):
    p = load_participant(write(tmp_path, 'id = "H01"\nlevel = 2\nkind = "human"\n'))
    assert p.kind == "human" and p.seed is None and p.learner == {}


@pytest.mark.parametrize("text, needles", [
    ('id = "P9-1"\nlevel = \n', ["not valid TOML"]),
    (GOOD + "colour = 3\n", ["colour", "unknown key"]),
    (GOOD.replace("level = 1", "level = 3"), ["level = 3", "0, 1 or 2"]),
    (GOOD.replace("level = 1", 'level = "one"'), ["level"]),
    (GOOD.replace("level = 1", "level = true"), ["level = true", "number"]),
    (GOOD.replace("seed = 7", "seed = false"), ["seed = false"]),
    (GOOD.replace('kind = "simulated"', 'kind = "robot"'), ["kind"]),
    (GOOD.replace("seed = 7\n", ""), ["needs seed"]),
    ('id = "H01"\nlevel = 2\nkind = "human"\nseed = 3\n', ["only for simulated"]),
    ('id = "H01"\nlevel = 2\nkind = "human"\n[learner]\nx = 1\n', ["only for simulated"]),
    (GOOD.replace('"P9-1"', '"Alice"'), ["looks like a name"]),
    (GOOD.replace('"P9-1"', '"wang_wei"'), ["looks like a name"]),
    (GOOD.replace('"P9-1"', '"P 1"'), ["1-32 characters"]),
    (GOOD.replace("id = \"P9-1\"\n", ""), ["id: missing"]),
])
def test_bad_files_are_one_line_errors(tmp_path, text, needles):
    f = write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_participant(f)
    msg = str(e.value)
    assert "\n" not in msg and str(f) in msg
    for n in needles:
        assert n in msg, msg


def test_a_duplicate_id_in_a_folder_is_an_error(tmp_path):
    write(tmp_path, GOOD, "a.toml")
    write(tmp_path, GOOD.replace("seed = 7", "seed = 8"), "b.toml")
    with pytest.raises(ConfigError, match="already used by"):
        load_participants(tmp_path)


def test_the_population_file_is_not_a_participant_and_an_empty_folder_is_an_error(tmp_path):
    write(tmp_path, "[all]\n", "population.toml")
    with pytest.raises(ConfigError, match="no participant files"):
        load_participants(tmp_path)


@pytest.mark.parametrize("pid", ["P0-1", "P12-3", "S01", "SIM-7", "H01", "p2.4"])
def test_pseudonymous_codes_are_accepted(pid):
    assert id_problem(pid) is None


@pytest.mark.parametrize("pid", ["Alice", "JohnSmith", "Li_Wei", "anna3", "pilot-x", "P"])
def test_name_like_ids_are_rejected(pid):
    assert "looks like a name" in id_problem(pid)


@pytest.mark.parametrize("notes, kind", [
    ("reach me at someone@example.org", "an e-mail address"),
    ("phone +65 9123 4567", "a phone number"),
    ("born 1999-04-12", "a date"),
    ("date of birth: 12/04/1999", "a birth date"),
    ("Name: see the sheet", "a name"),
    ("Ms. Tan, left-handed", "a name"),
    ("Maria Lopez came at 10", "a name"),
])
def test_personal_data_in_notes_is_a_warning_not_an_error(tmp_path, notes, kind):
    assert kind in personal_data_findings(notes)
    f = write(tmp_path, GOOD.replace('"pilot run"', f'"{notes}"'))
    with pytest.warns(PersonalDataWarning, match="personal data"):
        p = load_participant(f)
    assert p.notes == notes


@pytest.mark.parametrize("notes", ["", "pilot run", "left-handed, level 1 (basic familiarity)",
                                   "simulated participant, level 0 (no prior experience)"])
def test_plain_notes_do_not_warn(notes):
    assert personal_data_findings(notes) == []


# ---------------------------------------------------------------------------------- CLI
def test_cli_new_writes_a_loadable_file_and_refuses_to_overwrite(tb, tmp_path):
    res = tb("participants", "new", "--id", "P3-1", "--level", "1", "--out", str(tmp_path))
    assert res.exit_code == 0, res.stderr
    p = load_participant(tmp_path / "P3-1.toml")
    assert (p.id, p.level, p.kind) == ("P3-1", 1, "simulated") and p.seed is not None
    again = tb("participants", "new", "--id", "P3-1", "--level", "1", "--out", str(tmp_path))
    assert_one_line_error(again, "already exists")
    same_seed = tb("participants", "new", "--id", "P3-2", "--level", "0", "--seed",
                   str(p.seed), "--out", str(tmp_path))
    assert_one_line_error(same_seed, "seed", "already used")


def test_cli_new_human_and_bad_inputs(tb, tmp_path):
    res = tb("participants", "new", "--id", "H07", "--level", "2", "--kind", "human",
             "--out", str(tmp_path))
    assert res.exit_code == 0, res.stderr
    assert load_participant(tmp_path / "H07.toml").kind == "human"
    assert_one_line_error(tb("participants", "new", "--id", "Alice", "--level", "1",
                             "--out", str(tmp_path)), "looks like a name")
    assert_one_line_error(tb("participants", "new", "--id", "P3-3", "--level", "5",
                             "--out", str(tmp_path)), "level = 5")
    assert_usage_error(tb("participants", "new", "--id", "P3-4", "--level", "1",
                          "--kind", "robot", "--out", str(tmp_path)), "--kind")
    warned = tb("participants", "new", "--id", "P3-5", "--level", "1", "--notes",
                "mail x@y.org", "--out", str(tmp_path))
    assert warned.exit_code == 0 and "warning:" in warned.stderr


def test_cli_list_shows_the_default_participants(tb):
    res = tb("participants", "list")
    assert res.exit_code == 0, res.stderr
    for pid in ("P0-1", "P1-3", "P2-5"):
        assert pid in res.stdout
    js = tb("participants", "list", "--json")
    import json

    doc = json.loads(js.stdout)
    assert len(doc) == 15 and doc[0]["id"] == "P0-1" and doc[0]["seed"] == 1001


def test_cli_list_bad_folder_is_one_line(tb, tmp_path):
    assert_one_line_error(tb("participants", "list", str(tmp_path / "nope")), "not a folder")
    write(tmp_path, GOOD, "a.toml")
    write(tmp_path, GOOD.replace("seed = 7", "seed = 9"), "b.toml")
    assert_one_line_error(tb("participants", "list", str(tmp_path)), "already used")
