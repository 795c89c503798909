"""``/session/progress``: the next writing follows the protocol's order, messages fit the schema."""

from __future__ import annotations

import jsonschema

from teachingbot_cli.live.progress import SCHEMA, ProgressTracker, split_key

START = {"kind": "start", "participant": "P0-1", "total": 10, "done": 0,
         "characters": ["一", "乙"], "methods": {"一": "TeachingBot", "乙": "FC"},
         "repetitions": 2, "iterations": 1}


def test_the_next_writing_walks_pretest_teaching_evaluation_then_the_next_character():
    t = ProgressTracker()
    t.start(START)
    first = t.message()
    assert first["state"] == "starting" and first["next"]["key"] == "一/pretest/1"
    order = []
    key = "一/pretest/1"
    while key is not None:
        t.writing_opened(key, START["methods"][split_key(key)[0]], guided=False)
        msg = t.message()
        jsonschema.validate(msg, SCHEMA)
        order.append(key)
        t.writing_done(key, "completed", len(order))
        nxt = msg["next"]
        key = nxt["key"] if nxt else None
    assert order == ["一/pretest/1", "一/pretest/2", "一/teaching/1", "一/evaluation/1",
                     "一/evaluation/2", "乙/pretest/1", "乙/pretest/2", "乙/teaching/1",
                     "乙/evaluation/1", "乙/evaluation/2"]
    t.finished()
    done = t.message()
    jsonschema.validate(done, SCHEMA)
    assert done["state"] == "done" and done["next"] is None and done["done"] == 10
    assert "session done (10/10)" in done["text"]


def test_a_guided_writing_is_named_so_and_a_retry_continues_the_plan():
    t = ProgressTracker()
    t.start(START)
    t.writing_opened("一/pretest/2", "TeachingBot", guided=False)
    nxt = t.message()["next"]
    assert nxt == {"key": "一/teaching/1", "char": "一", "phase": "teaching", "trial": 1,
                   "method": "TeachingBot", "guided": True}
    t.writing_opened("乙/pretest/1/retry1", "FC", guided=False)
    msg = t.message()
    assert msg["next"]["key"] == "乙/pretest/2" and msg["next"]["guided"] is False
    assert msg["character_index"] == 1 and "character 2/2 乙 (FC)" in msg["text"]
