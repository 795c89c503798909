"""The Foxglove schemas TeachingBot stores are the official ones (``@foxglove/schemas``), and
the messages it writes on them are valid — checked on a synthetic writing of every topic here,
and on the quick study's files in ``tests/study/test_dry_run.py``."""

from __future__ import annotations

from teachingbot_cli.record import schemas
from tests.foxglove import check_foxglove_messages, official_schemas

FOXGLOVE = ("foxglove.CompressedImage", "foxglove.Log", "foxglove.SceneUpdate")


def test_stored_schemas_equal_the_official_ones():
    official = official_schemas()
    for name in FOXGLOVE:
        assert schemas.SCHEMAS[name] == official[name], name


def test_every_foxglove_message_of_a_full_writing_is_valid(full_writing):
    seen = check_foxglove_messages(full_writing.path.parent)
    assert set(seen) == set(FOXGLOVE), seen
