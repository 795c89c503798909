"""Counterbalancing belongs to the study: a participant's slot is fixed when the participant is
enrolled (``tb participants new`` writes it into the file), so the plan of a person does not
depend on who else is run in the same command, in which order, or who is enrolled later."""

from __future__ import annotations

import json
import random

from teachingbot_cli.study.operator import SessionAborted
from teachingbot_cli.study.participants import load_participant, participant_files
from teachingbot_cli.study.runner import plan_jobs, run_session
from tests.conftest import assert_one_line_error
from tests.study.factories import PLAN_ONLY


def _enrol(tb, folder, pid):
    res = tb("participants", "new", "--id", pid, "--level", "1", "--out", str(folder))
    assert res.exit_code == 0, res.stderr
    return folder / f"{pid}.toml"


def _start(protocol, paths, out, resume=False):
    """Run the sessions up to their first writing; returns each participant's recorded plan."""
    for job in plan_jobs(protocol, paths, out, resume=resume, robot="sim", capture=None,
                         factory=PLAN_ONLY):
        try:
            run_session(job)
        except SessionAborted:
            pass
    return {p.stem: json.loads((out / "tiny" / p.stem / "manifest.json").read_text(
        encoding="utf-8"))["plan"]["extra"]["assignment"] for p in paths}


def test_plans_do_not_depend_on_who_runs_together_or_who_comes_later(tb, tmp_path,
                                                                     tiny_protocol_path):
    people = tmp_path / "people"
    paths = [_enrol(tb, people, pid) for pid in ("P5-1", "P5-2", "P5-3")]
    assert [load_participant(p).slot for p in paths] == [0, 1, 2]

    one_by_one = {}
    for p in random.Random(3).sample(paths, len(paths)):
        one_by_one |= _start(tiny_protocol_path, [p], tmp_path / "alone")
    together = _start(tiny_protocol_path, participant_files(people), tmp_path / "together")
    assert one_by_one == together
    assert len({tuple(a["method_order"]) for a in together.values()}) == 3  # three orders

    fourth = _enrol(tb, people, "P5-4")
    assert load_participant(fourth).slot == 3
    again = _start(tiny_protocol_path, participant_files(people), tmp_path / "alone",
                   resume=True)  # the first three resume: their recorded plans still hold
    assert {k: again[k] for k in one_by_one} == one_by_one
    assert again["P5-4"]["slot"] == 3


def test_plan_shows_the_balance_and_warns_when_an_enrolment_unbalances_it(tb, tmp_path,
                                                                          tiny_protocol_path):
    people = tmp_path / "people"
    for pid in ("P5-1", "P5-2", "P5-3"):
        _enrol(tb, people, pid)
    res = tb("session", "plan", "--protocol", str(tiny_protocol_path), "--participants",
             str(people))
    assert res.exit_code == 0, res.stderr
    assert "participants per block order" in res.stdout
    assert "warning" not in res.stderr
    # a fourth enrolled by hand with an order already taken: 2, 1, 1, 0, 0, 0 over the cycle
    (people / "P5-4.toml").write_text('id = "P5-4"\nlevel = 1\nkind = "simulated"\nseed = 54\n'
                                      'slot = 6\n', encoding="utf-8")
    res = tb("session", "plan", "--protocol", str(tiny_protocol_path), "--participants",
             str(people), "--json")
    assert res.exit_code == 0, res.stderr
    doc = json.loads(res.stdout)
    counts = sorted(row["participants"] for row in doc["balance"]["orders"])
    assert counts == [0, 0, 0, 1, 1, 2]
    assert doc["balance"]["next_slot"] == 3
    assert "warning" in res.stderr and "unbalanced" in res.stderr and "slot 3" in res.stderr


def test_a_participant_without_a_slot_or_sharing_one_is_refused(tb, tmp_path, tiny_protocol_path):
    people = tmp_path / "people"
    a = _enrol(tb, people, "P5-1")
    b = people / "P5-2.toml"
    b.write_text(a.read_text(encoding="utf-8").replace("P5-1", "P5-2")
                 .replace(f"seed = {load_participant(a).seed}", "seed = 77"), encoding="utf-8")
    args = ("session", "run", "--protocol", str(tiny_protocol_path), "--out", str(tmp_path / "o"))
    # a copied file keeps the slot of the one it was copied from: refused, even run alone
    assert_one_line_error(tb(*args, "--participant", str(b)), "slot 0", "P5-1", "slot 1")
    b.write_text('id = "P5-2"\nlevel = 1\nkind = "simulated"\nseed = 77\n', encoding="utf-8")
    assert_one_line_error(tb(*args, "--participant", str(b)), "no counterbalancing slot",
                          "slot = 1")


def test_the_shipped_participants_keep_their_slots(participants_dir):
    people = sorted((load_participant(p) for p in participant_files(participants_dir)),
                    key=lambda p: p.id)
    assert [p.slot for p in people] == list(range(15))
