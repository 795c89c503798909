"""Message schemas of a writing's MCAP file.

Foxglove's own schemas are used where one fits, so that Foxglove shows those topics without
set-up: ``foxglove.CompressedImage`` (the writing as PNG), ``foxglove.Log`` (a readable line per
event) and ``foxglove.SceneUpdate`` (waypoint sets as lines and spheres in the 3D panel). Their
JSON Schemas are Foxglove's own, copied unchanged from the ``@foxglove/schemas`` npm package
(``record/foxglove/*.json``, MIT; the test suite checks them against the package), and a file
stores them as they are; JSON-encoded Foxglove messages carry bytes as base64 strings and
times as ``{sec, nsec}``, and fill every field the schema requires (a scene entity lists all
eight primitive arrays, most of them empty).

TeachingBot's own messages (``teachingbot.*``) are JSON with a JSON Schema, except the 1 kHz
control sample: that one is protobuf, with a descriptor built from :data:`SAMPLE_FIELDS`
(see :mod:`teachingbot_cli.record.samples` and ``docs/recording.md`` for why). Its JSON Schema
here describes the decoded dict, so every message of a file — whatever its wire encoding — can
be checked against one schema per name.

Times inside TeachingBot messages are ``t``: seconds since the writing started (the MCAP
``log_time`` of the same message is the writing's start plus ``t``, in nanoseconds).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import orjson

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

# ---------------------------------------------------------------------------------------------
# Building blocks

_NUMBER = {"type": "number"}
_STR = {"type": "string"}
_NONNEG_INT = {"type": "integer", "minimum": 0}
_T = {"type": "number", "minimum": 0, "description": "seconds since the writing started"}

_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
    "required": ["sec", "nsec"],
}


def _vec(n: int, item: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"type": "array", "items": item or _NUMBER, "minItems": n, "maxItems": n}


def _rows(width: dict[str, Any], min_items: int = 0) -> dict[str, Any]:
    return {"type": "array", "items": width, "minItems": min_items}


def _object(props: dict[str, Any], required: list[str], title: str, description: str) -> dict:
    return {
        "$schema": JSON_SCHEMA_DIALECT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": required,
        "additionalProperties": False,
    }


# ---------------------------------------------------------------------------------------------
# The 1 kHz control sample: one table drives the protobuf descriptor and the JSON Schema.


@dataclass(frozen=True)
class SampleField:
    """One field of ``teachingbot.ControlSample``.

    ``number`` is the protobuf field number (never reuse or renumber one); ``size`` is the
    number of values per tick (1 = scalar); ``kind`` is ``double``, ``int`` (sfixed32) or
    ``bool``.
    """

    number: int
    name: str
    size: int
    kind: str
    unit: str
    required: bool
    description: str


SAMPLE_FIELDS: tuple[SampleField, ...] = (
    SampleField(1, "t", 1, "double", "s", True, "time since the writing started"),
    SampleField(2, "x", 3, "double", "m", True, "tip position x, workspace frame"),
    SampleField(3, "v", 3, "double", "m/s", True, "tip velocity ẋ"),
    SampleField(4, "x_d", 3, "double", "m", True, "desired tip position x_d"),
    SampleField(5, "v_d", 3, "double", "m/s", True, "desired tip velocity ẋ_d"),
    SampleField(6, "k_d", 3, "double", "N/m", True, "stiffness K_d (diagonal)"),
    SampleField(7, "b_d", 3, "double", "N*s/m", True, "damping B_d (diagonal)"),
    SampleField(8, "f_h", 3, "double", "N", True,
                "estimated interaction force F̂_h at the handle, workspace frame"),
    SampleField(9, "tau", 7, "double", "N*m", True, "commanded joint torques τ"),
    SampleField(10, "stroke", 1, "int", "", True,
                "reference stroke index while the pen is to be down, -1 in pen-up transfers"),
    SampleField(11, "pen_contact", 1, "bool", "", False, "pen tip touches the paper"),
    SampleField(12, "f_hand", 3, "double", "N", False,
                "force the hand applies to the handle (simulation: the true value)"),
    SampleField(13, "f_contact", 3, "double", "N", False,
                "pen-paper contact force on the tip (simulation)"),
    SampleField(14, "q", 7, "double", "rad", False, "joint positions"),
    SampleField(15, "dq", 7, "double", "rad/s", False, "joint velocities"),
    SampleField(16, "zeta", 3, "double", "", False,
                "damping ratio B_d / (2 sqrt(K_d m)) per axis, with the apparent mass m"),
)
SAMPLE_FIELD_BY_NAME = {f.name: f for f in SAMPLE_FIELDS}
CONTROL_SAMPLE = "teachingbot.ControlSample"
PROTO_PACKAGE = "teachingbot"


def _sample_json_schema() -> dict[str, Any]:
    props: dict[str, Any] = {}
    for f in SAMPLE_FIELDS:
        item = {"double": _NUMBER, "int": {"type": "integer"}, "bool": {"type": "boolean"}}[f.kind]
        desc = f"{f.description} [{f.unit}]" if f.unit else f.description
        props[f.name] = {**(item if f.size == 1 else _vec(f.size, item)), "description": desc}
    return _object(
        props,
        [f.name for f in SAMPLE_FIELDS if f.required],
        CONTROL_SAMPLE,
        "One 1 kHz control tick of a guided writing (protobuf on the wire; this is the decoded "
        "message).",
    )


# ---------------------------------------------------------------------------------------------
# TeachingBot's own messages

_PHASE = {"type": "string", "pattern": "^[a-z_]+$",
          "description": "pretest, teaching, evaluation or survey"}
WRITING_STATUSES = ("completed", "stopped", "skipped", "aborted", "failed")

WRITING = _object(
    {
        "participant": {"type": "string", "minLength": 1},
        "char": {"type": "string", "minLength": 1},
        "method": _STR,
        "phase": _PHASE,
        "trial": {**_NONNEG_INT, "description": "index of the writing within its phase"},
        "iteration": {"type": ["integer", "null"], "minimum": 0,
                      "description": "teaching iteration m (teaching phase), else null"},
        "key": {"type": "string", "minLength": 1},
        "guided": {"type": "boolean"},
        "protocol": {
            "type": "object",
            "properties": {"name": _STR, "digest": _STR},
            "required": ["name", "digest"],
            "additionalProperties": False,
        },
        "software_version": _STR,
        "start_time": _TIME,
        "end_time": _TIME,
        "duration_s": {"type": "number", "minimum": 0},
        "status": {"enum": list(WRITING_STATUSES)},
        "stop_reason": _STR,
        "n_samples": _NONNEG_INT,
        "extra": {"type": "object", "description": "anything else the runner wants to keep"},
    },
    ["participant", "char", "method", "phase", "trial", "iteration", "key", "guided",
     "protocol", "software_version", "start_time", "end_time", "duration_s", "status",
     "stop_reason", "n_samples"],
    "teachingbot.Writing",
    "What this file holds: one writing of a session and how it ended.",
)

_POINTS2 = _rows(_vec(2))
WAYPOINTS = _object(
    {
        "t": _T,
        "unit": {"enum": ["px", "m"], "description": "px: image pixels; m: workspace metres"},
        "frame": {"enum": ["image", "workspace"]},
        "n_points": _NONNEG_INT,
        "strokes": _rows({
            "type": "object",
            "properties": {
                "points": {**_POINTS2, "description": "(n, 2) positions in stroke order"},
                "phase": {**_rows({"type": "number", "minimum": 0, "maximum": 1}),
                          "description": "phase t of each point (via-points), if not uniform"},
                "variance": {**_rows(_vec(2, {"type": "number", "minimum": 0})),
                             "description": "per point and axis, unit²"},
                "status": {**_STR, "description": "how this stroke was obtained (e.g. ok, "
                                                  "fallback, missing)"},
            },
            "required": ["points", "status"],
            "additionalProperties": False,
        }),
    },
    ["t", "unit", "frame", "n_points", "strokes"],
    "teachingbot.Waypoints",
    "A waypoint set per stroke: reference, written, training, via-points, style or posterior.",
)

_MATRIX = _rows(_rows(_NUMBER, 1))
STIFFNESS = _object(
    {
        "t": _T,
        "iteration": {"type": ["integer", "null"], "minimum": 0},
        "axes": _rows(_STR, 1),
        "damping_law": _STR,
        "strokes": _rows({
            "type": "object",
            "properties": {
                "k_d": {**_MATRIX, "description": "K_d per waypoint and axis [N/m]"},
                "b_d": {**_MATRIX, "description": "B_d per waypoint and axis [N*s/m]"},
                "k_r": {**_MATRIX, "description": "reference stiffness K_r [N/m]"},
                "k_s": {**_MATRIX, "description": "style stiffness K_s [N/m]"},
            },
            "required": ["k_d", "b_d"],
            "additionalProperties": False,
        }),
    },
    ["t", "iteration", "axes", "damping_law", "strokes"],
    "teachingbot.Stiffness",
    "The impedance schedule of a guided writing, per stroke, waypoint and axis.",
)

SAFETY_EVENT = _object(
    {
        "t": {**_T, "description": "when the rule first acted, seconds since the start"},
        "tick": {**_NONNEG_INT, "description": "control tick of the first action"},
        "count": {"type": "integer", "minimum": 1, "description": "ticks on which it acted"},
        "rule": {"type": "string", "minLength": 1},
        "value": {"type": ["number", "null"],
                  "description": "worst measured value (at a stop: the value at the stop)"},
        "limit": {"type": ["number", "null"]},
        "unit": _STR,
        "action": {**_STR, "description": "what the safety layer did (stop, clamp, warn)"},
        "message": _STR,
    },
    ["t", "tick", "count", "rule", "value", "limit", "unit", "action", "message"],
    "teachingbot.SafetyEvent",
    "A safety rule fired during a guided writing.",
)

EVENT = _object(
    {
        "t": _T,
        "kind": {"type": "string", "pattern": "^[a-z_]+$",
                 "description": "e.g. phase_start, trial_start, trial_end, pause, resume, skip, "
                                "abort, note"},
        "actor": {"enum": ["system", "operator", "participant"]},
        "phase": _STR,
        "trial": {"type": ["integer", "null"], "minimum": 0},
        "key": _STR,
        "reason": _STR,
        "data": {"type": "object"},
    },
    ["t", "kind", "actor", "phase", "trial", "key", "reason", "data"],
    "teachingbot.Event",
    "A phase or trial marker, or an operator action (pause, skip with reason, abort).",
)

QUESTIONNAIRE = _object(
    {
        "t": _T,
        "scale": {**_vec(2, {"type": "integer"}), "description": "lowest and highest point"},
        "anchors": _vec(2, _STR),
        "groups": _rows({
            "type": "object",
            "properties": {
                "group": _STR,
                "answers": _rows({
                    "type": "object",
                    "properties": {"item": {"type": "string", "minLength": 1},
                                   "value": {"type": "integer"}},
                    "required": ["item", "value"],
                    "additionalProperties": False,
                }),
            },
            "required": ["group", "answers"],
            "additionalProperties": False,
        }),
    },
    ["t", "scale", "anchors", "groups"],
    "teachingbot.Questionnaire",
    "Likert answers of the post-session questionnaire, per group of characters.",
)

# ---------------------------------------------------------------------------------------------
# Foxglove schemas (fields as Foxglove defines them)

FOXGLOVE_DIR = Path(__file__).with_name("foxglove")


def _foxglove(name: str) -> dict[str, Any]:
    """The official JSON Schema of ``foxglove.<name>`` (see the module docstring)."""
    return json.loads((FOXGLOVE_DIR / f"{name}.json").read_text(encoding="utf-8"))


COMPRESSED_IMAGE = _foxglove("CompressedImage")
LOG = _foxglove("Log")
SCENE_UPDATE = _foxglove("SceneUpdate")
LOG_LEVELS = {c["title"]: c["const"] for c in LOG["properties"]["level"]["oneOf"]}
LINE_STRIP, LINE_LOOP, LINE_LIST = (
    next(c["const"] for c in SCENE_UPDATE["properties"]["entities"]["items"]["properties"]
         ["lines"]["items"]["properties"]["type"]["oneOf"] if c["title"] == t)
    for t in ("LINE_STRIP", "LINE_LOOP", "LINE_LIST"))
SCENE_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                    "models")
"""The primitive arrays of a ``foxglove.SceneEntity`` (all required)."""

# ---------------------------------------------------------------------------------------------
# Registry

SCHEMAS: dict[str, dict[str, Any]] = {
    s["title"]: s
    for s in (WRITING, WAYPOINTS, STIFFNESS, _sample_json_schema(), SAFETY_EVENT, EVENT,
              QUESTIONNAIRE, COMPRESSED_IMAGE, LOG, SCENE_UPDATE)
}


_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_NON_STR_KEYS


def encode_json(message: Any) -> bytes:
    """A JSON message as the recordings (and the live view) hold it: compact UTF-8, and a
    non-finite number is refused (``ValueError``) — JSON has none, and a recording must not
    turn one silently into something else.

    orjson writes it (a whole session's JSON messages, ~20 MB of waypoints and scene lines, took
    about a second with the standard library's encoder and a twentieth of that with orjson);
    each number reads back as the same float64 (orjson writes the shortest decimal that does,
    as Python's ``repr``, but ``1e-5`` where ``repr`` has ``1e-05``). orjson writes NaN and ±inf
    as ``null``, so a message whose text holds a ``null`` is searched for a non-finite number;
    what orjson does not encode (an integer beyond 64 bits, an unknown type) is left to the
    standard library's encoder, which raises on what JSON cannot hold."""
    try:
        data = orjson.dumps(message, option=_ORJSON_OPTIONS)
    except TypeError:  # orjson.JSONEncodeError included
        return json.dumps(message, ensure_ascii=False, allow_nan=False,
                          separators=(",", ":")).encode()
    if b"null" in data and _non_finite(message):
        raise ValueError("Out of range float values are not JSON compliant: a message holds "
                         "NaN or an infinity")
    return data


def _non_finite(value: Any) -> bool:
    """Whether a NaN or ±inf is anywhere in ``value`` (dicts, lists, tuples, NumPy arrays)."""
    if isinstance(value, float | np.floating):
        return not math.isfinite(value)
    if isinstance(value, dict):
        return any(_non_finite(v) for v in value.values())
    if isinstance(value, list | tuple):
        return any(_non_finite(v) for v in value)
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "fc" and not bool(np.isfinite(value).all())
    return False


@cache
def schema_bytes(name: str) -> bytes:
    """The JSON Schema of ``name`` as stored in the MCAP schema record (made once per name:
    each writing's file stores about six)."""
    return json.dumps(SCHEMAS[name], ensure_ascii=False, separators=(",", ":")).encode()


@cache
def _validator(name: str):
    import jsonschema  # optional: tests and ``validate=True`` writers only

    schema = SCHEMAS[name]
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema)


def validation_errors(name: str, message: Any) -> list[str]:
    """Every way ``message`` breaks schema ``name`` (empty when it is valid); needs jsonschema."""
    v = _validator(name)
    return [f"{'/'.join(str(p) for p in e.absolute_path) or '(message)'}: {e.message}"
            for e in v.iter_errors(message)]
