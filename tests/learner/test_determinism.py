"""Same seed, same learner and writings, bit for bit; snapshot/restore continues exactly."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from teachingbot_cli.errors import DataError
from teachingbot_cli.learner.rng import stable_hash
from tests.conftest import ROOT
from tests.learner.conftest import request
from tests.learner.scripted import rigid_guide, run_guided


def digest(w) -> str:
    h = hashlib.sha256(w.image.tobytes())
    for s in w.pen_path.strokes:
        h.update(np.ascontiguousarray(s).tobytes())
    h.update(repr(w.duration_s).encode())
    return h.hexdigest()


def test_the_same_seed_gives_the_same_learner_and_writings(make_learner):
    a, b = make_learner("P1-4"), make_learner("P1-4")
    for pa, pb in zip(a.plan("木"), b.plan("木"), strict=True):
        assert np.array_equal(pa, pb)
    for k in range(3):
        assert digest(a.write(request("P1-4", "木", trial=k))) == \
            digest(b.write(request("P1-4", "木", trial=k)))
    # ... and another seed, another learner; another key, another writing
    c = make_learner("P1-5")
    assert not np.array_equal(a.plan("木")[0], c.plan("木")[0])
    w1, w2 = a.produce("木", "木/pretest/0"), a.produce("木", "木/pretest/1")
    assert not np.array_equal(w1.image, w2.image)


def test_a_writing_does_not_depend_on_what_came_before(make_learner):
    """Randomness is keyed by the writing: the same plan gives the same writing whatever was
    drawn before (a fresh learner vs one that wrote other characters first)."""
    a, b = make_learner("P0-5"), make_learner("P0-5")
    for k in range(3):
        b.write(request("P0-5", "口", trial=k))
    assert digest(a.write(request("P0-5", "木"))) == digest(b.write(request("P0-5", "木")))


def test_writings_are_identical_across_processes_with_different_hash_seeds():
    code = ("import hashlib, sys; sys.path.insert(0, {!r})\n"
            "from tests.learner.conftest import build_learner, request\n"
            "from teachingbot_cli.study.protocol import load_protocol\n"
            "from teachingbot_cli.characters.source import DirectorySource\n"
            "lr = build_learner('P2-3', load_protocol('paper'), DirectorySource({!r}))\n"
            "w = lr.write(request('P2-3', '田'))\n"
            "print(hashlib.sha256(w.image.tobytes() + w.pen_path.strokes[0].tobytes())"
            ".hexdigest())\n").format(str(ROOT), str(ROOT / "tests/data/hanzi-writer-data-2.0.1"))
    outs = set()
    for seed in ("1", "12345"):
        env = {**os.environ, "PYTHONHASHSEED": seed}
        outs.add(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                text=True, check=True, cwd=ROOT).stdout.strip())
    assert len(outs) == 1
    assert stable_hash("木/pretest/0") == stable_hash("木/pretest/0")


def _session(lr, protocol, steps):
    """Run writings ``steps`` of a small session; return what a recorder would keep."""
    out = []
    for kind, char, trial in steps:
        if kind == "guided":
            st = lr.character(char)
            r = run_guided(protocol, lr.hand, char, f"{char}/teaching/{trial}",
                           rigid_guide(st.model), 3.0)
            out.append(("guided", [f.tobytes() for f in r["felt"]], repr(r["force_xy"])))
        else:
            w = lr.write(request(lr.participant_id, char, kind, trial, "FC",
                                 sees_reference=kind == "teaching"))
            out.append((kind, digest(w)))
    return out


STEPS = [("pretest", "口", 0), ("pretest", "口", 1), ("guided", "口", 0), ("teaching", "田", 0),
         ("guided", "口", 1), ("evaluation", "口", 0), ("guided", "口", 2),
         ("evaluation", "田", 0), ("evaluation", "口", 1)]


def test_snapshot_and_restore_continue_bit_for_bit(make_learner, paper_protocol):
    whole = make_learner("P0-2")
    expect = _session(whole, paper_protocol, STEPS)
    first = make_learner("P0-2")
    _session(first, paper_protocol, STEPS[:4])
    snap = json.loads(json.dumps(first.snapshot()))       # stored as JSON by the study
    resumed = make_learner("P0-2")
    resumed.restore(snap)
    assert _session(resumed, paper_protocol, STEPS[4:]) == expect[4:]
    assert json.dumps(resumed.snapshot(), sort_keys=True) == \
        json.dumps(whole.snapshot(), sort_keys=True)


def test_every_snapshot_holds_the_deviations_of_that_moment(make_learner, paper_protocol):
    """Taken after each writing (as a session does), each snapshot's deviations are the
    learner's current ones, the changed character's and the others' alike."""
    lr = make_learner("P0-2")
    lr.character("田")
    seen = []
    for step in STEPS:
        _session(lr, paper_protocol, [step])
        snap = json.loads(json.dumps(lr.snapshot()))
        for c, doc in snap["characters"].items():
            assert doc["deviation"] == [d.tolist() for d in lr.character(c).deviation], (step, c)
        seen.append(json.dumps(snap["characters"]["口"]["deviation"]))
    assert len(set(seen)) > 3  # the deviations did move between snapshots


def test_restore_refuses_a_snapshot_of_someone_else_or_other_parameters(make_learner):
    snap = make_learner("P0-2").snapshot()
    with pytest.raises(DataError, match="made for participant P0-2"):
        make_learner("P0-3").restore(snap)
    with pytest.raises(DataError, match="parameters changed"):
        make_learner("P0-2", {"motor": {"speed_m_s": 0.5}}).restore(snap)
    with pytest.raises(DataError, match="format"):
        make_learner("P0-2").restore({**snap, "format": "something else"})


def test_the_parameters_digest_is_made_again_for_other_parameters(make_learner):
    """The digest is kept between snapshots; a learner given other parameters digests them."""
    lr, other = make_learner("P0-2"), make_learner("P0-2", {"motor": {"speed_m_s": 0.5}})
    before = lr.params_digest()
    assert lr.params_digest() == before == lr.snapshot()["params"]
    lr.params = other.params
    assert lr.params_digest() == other.params_digest() != before
