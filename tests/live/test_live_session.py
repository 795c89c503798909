"""``tb session run --live``: a short simulated session watched by two WebSocket clients, one of
which vanishes mid-writing; checked against the files and against a run without ``--live``."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from tests.live.conftest import LiveRun

LIVE_ONLY = {"/scene/pen", "/scene/workspace", "/session/progress"}


def clearing(payload: bytes) -> bool:
    """The live view's own scene update at a writing's start: delete every entity."""
    return payload.startswith(b'{"deletions":[{') and payload.endswith(b'"entities":[]}')


def file_messages(folder: Path) -> dict[str, dict]:
    """Per topic of the session's files: schema record and every (log time, payload)."""
    from mcap.reader import make_reader

    out: dict[str, dict] = defaultdict(lambda: {"messages": []})
    for path in sorted(folder.glob("*.mcap")):
        with open(path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages():
                entry = out[channel.topic]
                entry["schema"] = (schema.name, schema.encoding, schema.data,
                                   channel.message_encoding)
                entry["messages"].append((message.log_time, bytes(message.data)))
    return out


def test_every_advertised_channel_carries_messages(live_run: LiveRun):
    got = live_run.watcher
    assert got.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
    assert got.closed_by == "server"  # the session ended and took the server down
    counts = got.counts()
    assert counts and all(n > 0 for n in counts.values()), sorted(counts.items())
    recorded = set(file_messages(live_run.live_folder))
    assert recorded <= set(counts), recorded - set(counts)  # every file topic is streamed
    assert LIVE_ONLY <= set(counts)
    # what the 3D panel and plots of the layout need is there
    assert {"/control/state", "/scene/waypoints", "/plan/training", "/plan/viapoints",
            "/plan/stiffness", "/log", "/camera/writing"} <= set(counts)


def test_channels_have_the_files_schemas(live_run: LiveRun):
    files = file_messages(live_run.live_folder)
    for topic, ch in live_run.watcher.by_topic().items():
        if topic in LIVE_ONLY:
            continue
        name, encoding, data, message_encoding = files[topic]["schema"]
        assert (ch.schema_name, ch.schema_encoding, ch.encoding) == \
            (name, encoding, message_encoding), topic
        assert ch.schema == data, topic


def test_live_messages_are_the_recorded_ones(live_run: LiveRun):
    from teachingbot_cli.record import samples

    files = file_messages(live_run.live_folder)
    live_lines = []
    for topic, ch in live_run.watcher.by_topic().items():
        if topic in LIVE_ONLY:
            continue
        recorded = dict(files[topic]["messages"]) if topic == "/control/state" else None
        payloads = {p for _, p in files[topic]["messages"]}
        for log_time, payload in ch.messages:
            if recorded is not None:  # a control sample: the file's message of that tick
                assert recorded.get(log_time) == payload, (topic, log_time)
            elif topic == "/log" and json.loads(payload)["name"] == "teachingbot.live":
                live_lines.append(json.loads(payload))  # a safety rule, said as it acted
            else:
                assert payload in payloads or clearing(payload), (topic, payload[:80])
    # every rule the files record acting was said live, before the writing's record of it
    rules = {json.loads(p)["rule"] for _, p in files.get("/control/safety", {"messages": []})
             ["messages"]}
    assert {m["message"].split()[1] if not m["message"].startswith("safety stop")
            else m["message"].split()[2] for m in live_lines} == rules
    # decimated to 50 per second of robot time, the files keep every tick
    ch = live_run.watcher.by_topic()["/control/state"]
    t = samples.decode([p for _, p in ch.messages])["t"]
    ticks = np.rint(t * 1000).astype(int)
    assert np.all(ticks % 20 == 0)
    assert len(files["/control/state"]["messages"]) > 15 * len(ch.messages)


def test_live_only_topics_fit_their_schemas(live_run: LiveRun):
    import jsonschema

    from teachingbot_cli.live import progress
    from teachingbot_cli.record import schemas

    by_topic = live_run.watcher.by_topic()
    for topic, ch in by_topic.items():  # the live view's own messages too (clearing, the pen …)
        if ch.encoding == "json" and ch.schema_name in schemas.SCHEMAS:
            for _, payload in ch.messages:
                errors = schemas.validation_errors(ch.schema_name, json.loads(payload))
                assert not errors, (topic, errors[:1])
    ch = by_topic["/session/progress"]
    assert ch.schema == progress.schema_bytes()
    messages = [json.loads(p) for _, p in ch.messages]
    for m in messages:
        jsonschema.validate(m, progress.SCHEMA)
    last = messages[-1]
    assert last["state"] == "done" and last["done"] == last["total"] == 15, last
    # while writing, the next writing is named; its key is the one recorded next
    manifest = json.loads((live_run.live_folder / "manifest.json").read_text(encoding="utf-8"))
    keys = [w["key"] for w in manifest["writings"]]
    for m in messages:
        if m["state"] == "writing" and m["current"]["key"] != keys[-1]:
            following = keys[keys.index(m["current"]["key"]) + 1]
            if "/retry" not in following:  # a retry is not planned, it is asked for
                assert m["next"]["key"] == following, m["text"]
    # the pen: each tip is where a recorded sample had it, every guided writing draws ink
    from teachingbot_cli.record import samples

    files = file_messages(live_run.live_folder)
    xs = samples.decode([p for _, p in files["/control/state"]["messages"]])["x"]
    recorded = {tuple(np.round(x, 5)) for x in xs}
    pens = [json.loads(p) for _, p in by_topic["/scene/pen"].messages]
    tips = [e["spheres"][0]["pose"]["position"] for m in pens for e in m["entities"]
            if e["id"] == "pen"]
    assert tips and all((p["x"], p["y"], p["z"]) in recorded for p in tips)
    guided = sum(1 for w in manifest["writings"] if "ticks" in w["summary"])
    inked = {e["timestamp"]["sec"] // 100 for m in pens for e in m["entities"]
             if e["id"].startswith("ink/")}  # simulated writings have a 100 s slot each
    assert guided == 2 and len(inked) == guided


def test_a_vanished_client_changes_nothing_recorded(live_run: LiveRun):
    assert live_run.vanished.closed_by == "aborted"
    assert live_run.running_when_vanished
    where = live_run.extra["progress_when_vanished"]  # it left in the middle of a guided writing
    assert where["state"] == "writing" and where["current"]["guided"], where
    assert live_run.vanished.by_topic()["/control/state"].count > 0
    live, plain = live_run.live_folder, live_run.plain_folder
    names = sorted(p.name for p in live.glob("*.mcap"))
    assert names == sorted(p.name for p in plain.glob("*.mcap")) and len(names) == 15
    for name in names:
        assert (live / name).read_bytes() == (plain / name).read_bytes(), name
    assert not list(live.glob("*.partial"))

    def without_times(folder: Path) -> dict:
        m = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
        for k in ("created", "updated"):
            m.pop(k)
        for w in m["writings"]:
            w.pop("recorded_at")
        return m

    assert without_times(live) == without_times(plain)
