"""The Foxglove layout shipped with the project names topics and fields that exist."""

from __future__ import annotations

import json
import re

from teachingbot_cli.live import LAYOUT, progress, scene
from teachingbot_cli.record import schemas, topics

KNOWN_TOPICS = {v for k, v in vars(topics).items() if k.isupper() and isinstance(v, str)} | {
    scene.PEN, scene.WORKSPACE, progress.PROGRESS}


def _panels(node):
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def test_layout_panels_and_their_topics():
    doc = json.loads(LAYOUT.read_text(encoding="utf-8"))
    config = doc["configById"]
    assert sorted(_panels(doc["layout"])) == sorted(config)
    kinds = {pid.split("!")[0] for pid in config}
    assert {"3D", "Plot", "RosOut", "Image"} <= kinds
    refs = []
    for pid, cfg in config.items():
        kind = pid.split("!")[0]
        if kind == "3D":
            refs += list(cfg["topics"])
            assert set(cfg["topics"]) == {topics.SCENE, scene.PEN, scene.WORKSPACE}
            assert cfg["followTf"] == scene.FRAME
        elif kind == "Plot":
            refs += [p["value"] for p in cfg["paths"]]
        elif kind == "RosOut":
            refs.append(cfg["topicToRender"])
        elif kind == "Image":
            refs.append(cfg["imageMode"]["imageTopic"])
        elif kind == "RawMessages":
            refs.append(cfg["topicPath"])
    plotted = set()
    for ref in refs:
        topic, _, path = ref.partition(".")
        assert topic in KNOWN_TOPICS, ref
        if topic == topics.CONTROL:
            m = re.fullmatch(r"(\w+)\[(\d+)\]", path)
            assert m, ref
            field = schemas.SAMPLE_FIELD_BY_NAME[m.group(1)]
            assert int(m.group(2)) < field.size, ref
            plotted.add(field.name)
        elif topic == progress.PROGRESS and path:
            assert path in progress.SCHEMA["properties"], ref
    assert {"x", "x_d", "k_d", "f_h"} <= plotted
    assert topics.LOG in refs and topics.CAMERA in refs
