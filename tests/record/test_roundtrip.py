"""Everything written reads back equal — through the mcap package's own reader and ours."""

from __future__ import annotations

import base64
import json

import cv2
import numpy as np
import pytest

from teachingbot_cli.characters.types import Waypoints
from teachingbot_cli.record import samples as codec
from teachingbot_cli.record import schemas, topics
from teachingbot_cli.record.reader import read_writing
from teachingbot_cli.record.writer import WritingMeta, WritingRecorder, writing_filename
from tests.record.conftest import START_NS, make_samples

jsonschema = pytest.importorskip("jsonschema")


def bits(a) -> np.ndarray:
    """Compare float64 arrays bit for bit (NaN, -0.0 and all)."""
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).view(np.uint64)


def mcap_messages(path):
    """All messages via the mcap package's seeking reader (uses the summary and indexes)."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        reader = make_reader(f)
        out = [(s, c, m) for s, c, m in reader.iter_messages(log_time_order=True)]
        summary = reader.get_summary()
        attachments = list(reader.iter_attachments())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return out, summary, attachments, metadata


def test_mcap_reader_sees_every_topic_with_its_schema(full_writing):
    msgs, summary, attachments, metadata = mcap_messages(full_writing.path)
    by_topic = {c.topic: (s, c) for s, c, _ in msgs}
    expected = {topics.WRITING, topics.EVENTS, topics.LOG, topics.CAMERA, topics.REFERENCE,
                topics.WRITTEN, topics.TRAINING, topics.VIAPOINTS, topics.POSTERIOR,
                topics.STIFFNESS, topics.CONTROL, topics.SAFETY, topics.QUESTIONNAIRE,
                topics.SCENE}
    assert set(by_topic) == expected
    for topic, (schema, channel) in by_topic.items():
        if topic == topics.CONTROL:
            assert (schema.name, schema.encoding, channel.message_encoding) == (
                "teachingbot.ControlSample", "protobuf", "protobuf")
        else:
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            stored = json.loads(schema.data)
            assert stored == schemas.SCHEMAS[schema.name]
            jsonschema.validators.validator_for(stored).check_schema(stored)
    assert summary.statistics.channel_message_counts[by_topic[topics.CONTROL][1].id] == 5000
    assert [a.name for a in attachments] == ["protocol.toml"]
    assert attachments[0].data == full_writing.protocol_toml
    assert metadata["teachingbot.writing"]["key"] == "木/teaching/2"
    assert metadata["teachingbot.writing"]["start_ns"] == str(START_NS)


def test_every_json_message_validates_against_its_schema(full_writing):
    msgs, *_ = mcap_messages(full_writing.path)
    n_checked = 0
    for schema, channel, message in msgs:
        if channel.message_encoding != "json":
            continue
        data = json.loads(message.data)
        assert schemas.validation_errors(schema.name, data) == [], channel.topic
        n_checked += 1
    assert n_checked >= 15


def test_samples_decoded_by_protobuf_library_equal_what_was_written(full_writing):
    msgs, *_ = mcap_messages(full_writing.path)
    control = [(s, m) for s, c, m in msgs if c.topic == topics.CONTROL]
    cls = codec.message_class(control[0][0].data)  # from the file's own descriptor
    decoded = [cls.FromString(m.data) for _, m in control]
    s = full_writing.samples
    for f in schemas.SAMPLE_FIELDS:
        if f.name not in s:
            assert all(len(getattr(d, f.name)) == 0 for d in decoded[:10]) if f.size > 1 else True
            continue
        got = np.array([getattr(d, f.name) if f.size == 1 else list(getattr(d, f.name))
                        for d in decoded])
        if f.kind == "double":
            assert np.array_equal(bits(got), bits(s[f.name])), f.name
        else:
            assert np.array_equal(got, s[f.name]), f.name
    # log/publish times: start + t, monotonic, identical
    log = np.array([m.log_time for _, m in control])
    assert np.array_equal(log, START_NS + np.rint(s["t"] * 1e9).astype(np.int64))
    assert all(m.publish_time == m.log_time for _, m in control)
    assert [m.sequence for _, m in control] == list(range(len(control)))


def test_decoded_samples_validate_against_the_json_schema(full_writing):
    from google.protobuf.json_format import MessageToDict

    msgs, *_ = mcap_messages(full_writing.path)
    control = [(s, m) for s, c, m in msgs if c.topic == topics.CONTROL]
    cls = codec.message_class(control[0][0].data)
    for _, m in control[::250]:
        d = MessageToDict(cls.FromString(m.data), preserving_proto_field_name=True,
                          always_print_fields_with_no_presence=True)
        d = {k: v for k, v in d.items() if v != [] or schemas.SAMPLE_FIELD_BY_NAME[k].required}
        assert schemas.validation_errors("teachingbot.ControlSample", d) == []


def test_our_reader_returns_everything_bit_exact(full_writing):
    w = full_writing
    d = read_writing(w.path)
    assert d.finished and d.problems == []
    for name, a in w.samples.items():
        if a.dtype == np.float64:
            assert np.array_equal(bits(d.samples[name]), bits(a)), name
        else:
            assert np.array_equal(d.samples[name], a), name
    assert "dq" not in d.samples  # not written → absent, not zeros

    def wp(topic):
        msg = d.topic(topic)[0]
        return Waypoints.from_list([s["points"] for s in msg["strokes"]], msg["unit"]), msg

    for topic, orig in ((topics.REFERENCE, w.reference), (topics.WRITTEN, w.written),
                        (topics.TRAINING, w.training), (topics.VIAPOINTS, w.viapoints)):
        got, msg = wp(topic)
        assert got.unit == orig.unit and len(got) == len(orig)
        for a, b in zip(got.strokes, orig.strokes, strict=True):
            assert np.array_equal(bits(a), bits(b)), topic
        assert msg["n_points"] == orig.n_points
    assert [s["status"] for s in d.topic(topics.TRAINING)[0]["strokes"]] == ["ok", "ok", "fallback"]
    for got, orig in zip(d.topic(topics.VIAPOINTS)[0]["strokes"], w.viapoint_phase, strict=True):
        assert np.array_equal(bits(got["phase"]), bits(orig))
    for got, orig in zip(d.topic(topics.POSTERIOR)[0]["strokes"], w.posterior_var, strict=True):
        assert np.array_equal(bits(got["variance"]), bits(orig))
    stiff = d.topic(topics.STIFFNESS)[0]
    for got, k, b in zip(stiff["strokes"], w.k_d, w.b_d, strict=True):
        assert np.array_equal(bits(got["k_d"]), bits(k)) and np.array_equal(bits(got["b_d"]), bits(b))
    assert stiff["iteration"] == 2 and stiff["axes"] == ["x", "y", "z"]

    img = d.topic(topics.CAMERA)[0]
    assert img["format"] == "png"
    pixels = cv2.imdecode(np.frombuffer(base64.b64decode(img["data"]), np.uint8),
                          cv2.IMREAD_UNCHANGED)
    assert np.array_equal(pixels, w.image)

    safety = d.topic(topics.SAFETY)[0]
    assert safety == {"t": 1.234, "tick": 1234, "count": 1, "rule": "force_limit",
                      "value": 31.5, "limit": 30.0, "unit": "", "action": "stop",
                      "message": "hand force above limit"}
    logs = d.topic(topics.LOG)
    assert [entry["level"] for entry in logs] == [2, 4, 2]  # info, error (safety stop), info
    events = d.topic(topics.EVENTS)
    assert [(e["kind"], e["actor"], e["reason"]) for e in events] == [
        ("trial_start", "system", ""), ("pause", "operator", "participant asked")]
    q = d.topic(topics.QUESTIONNAIRE)[0]
    assert {g["group"]: {a["item"]: a["value"] for a in g["answers"]} for g in q["groups"]} \
        == w.answers
    scene = d.topic(topics.SCENE)
    assert [e["entities"][0]["id"] for e in scene] == [topics.TRAINING, topics.VIAPOINTS,
                                                      topics.POSTERIOR]  # metres only
    assert len(scene[1]["entities"][0]["spheres"]) == w.viapoints.n_points

    writing = d.writing
    assert writing["status"] == "completed" and writing["n_samples"] == 5000
    assert writing["duration_s"] == 5.0 and writing["extra"] == w.extra
    assert writing["start_time"] == {"sec": START_NS // 10**9, "nsec": START_NS % 10**9}
    assert d.attachments["protocol.toml"].data == w.protocol_toml
    assert d.meta["participant"] == "P0-1"
    for topic, msgs in d.messages.items():
        times = [m.log_time for m in msgs]
        assert times == sorted(times), topic


def test_special_floats_round_trip_in_samples(tmp_path):
    rng = np.random.default_rng(3)
    s = make_samples(50, rng, optional=False)
    s["x"][0] = [np.nan, np.inf, -np.inf]
    s["x"][1] = [-0.0, 5e-324, np.finfo(float).max]
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "一/teaching/0", "paper", "d")
    with WritingRecorder(tmp_path / "a.mcap", meta, start_ns=0) as rec:
        rec.samples(s["t"], {k: v for k, v in s.items() if k != "t"})
    d = read_writing(tmp_path / "a.mcap")
    assert np.array_equal(bits(d.samples["x"]), bits(s["x"]))


def test_samples_written_by_protobuf_library_decode_too():
    """Another tool's encoder omits default values (t = 0, stroke = 0, empty fields): the
    reader must fall back to the library and fill proto3 defaults."""
    rng = np.random.default_rng(4)
    s = make_samples(20, rng, optional=False)
    s["stroke"][:] = 0
    cls = codec.message_class()
    payloads = [cls(**{k: (v[i].item() if v.ndim == 1 else v[i].tolist()) for k, v in s.items()}
                    ).SerializeToString() for i in range(20)]
    assert len(payloads[0]) < len(payloads[1])  # t = 0 and stroke = 0 left out
    out = codec.decode(payloads)
    for k, v in s.items():
        assert np.array_equal(out[k], v), k


def test_vectorised_encoding_is_what_the_library_parses_and_reencodes():
    rng = np.random.default_rng(5)
    s = make_samples(30, rng)
    payloads = codec.encode(s)
    cls = codec.message_class()
    for i in (0, 7, 29):
        m = cls.FromString(payloads[i])
        assert np.array_equal(bits(list(m.tau)), bits(s["tau"][i]))
        assert m.stroke == s["stroke"][i] and m.pen_contact == s["pen_contact"][i]
        assert np.array_equal(bits(list(m.zeta)), bits(s["zeta"][i]))  # field 16: 2-byte tag


def test_samples_in_two_calls_continue(tmp_path):
    rng = np.random.default_rng(6)
    s = make_samples(100, rng, optional=False)
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d", guided=True)
    with WritingRecorder(tmp_path / "a.mcap", meta, start_ns=0) as rec:
        first = {k: v[:60] for k, v in s.items()}
        second = {k: v[60:] for k, v in s.items()}
        rec.samples(first.pop("t"), first)
        rec.samples(second.pop("t"), **second)
    d = read_writing(tmp_path / "a.mcap")
    assert np.array_equal(d.samples["tau"], s["tau"]) and d.writing["n_samples"] == 100


@pytest.mark.parametrize("compression", ["none", "lz4", "zstd"])
def test_every_compression_reads_back(tmp_path, compression):
    rng = np.random.default_rng(7)
    s = make_samples(200, rng)
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    with WritingRecorder(tmp_path / "a.mcap", meta, compression=compression) as rec:
        rec.samples(s.pop("t"), s)
    d = read_writing(tmp_path / "a.mcap")
    assert d.finished and np.array_equal(bits(d.samples["f_h"]), bits(s["f_h"]))


def test_bad_writer_input_is_refused(tmp_path):
    rng = np.random.default_rng(8)
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    with pytest.raises(ValueError, match=".mcap"):
        WritingRecorder(tmp_path / "a.bin", meta)
    rec = WritingRecorder(tmp_path / "a.mcap", meta, start_ns=0)
    s = make_samples(10, rng, optional=False)
    t = s.pop("t")
    with pytest.raises(ValueError, match="required field.*tau"):
        rec.samples(t, {k: v for k, v in s.items() if k != "tau"})
    with pytest.raises(ValueError, match="unknown control-sample field"):
        rec.samples(t, {**s, "force": s["x"]})
    with pytest.raises(ValueError, match=r"x has shape \(10, 2\)"):
        rec.samples(t, {**s, "x": s["x"][:, :2]})
    rec.samples(t + 1.0, s)
    with pytest.raises(ValueError, match="time went backwards"):
        rec.samples(t, s)
    with pytest.raises(ValueError, match="not a PNG"):
        rec.image(b"GIF89a", t=0.0)
    with pytest.raises(ValueError, match="off the scale"):
        rec.questionnaire({"all": {"x": 9}}, scale=(1, 5), anchors=("a", "b"), t=0.0)
    with pytest.raises(ValueError, match="Out of range float|NaN"):
        rec.waypoints(topics.WRITTEN, Waypoints((np.array([[np.nan, 0.0]]),)))
    with pytest.raises(ValueError, match="status"):
        rec.close("done")
    rec.close()
    with pytest.raises(ValueError, match="already closed"):
        rec.event("note", t=0.0)


def test_writing_filename_is_readable_safe_and_ordered():
    assert writing_filename(3, "木/pretest/2") == "003_木_pretest_2.mcap"
    assert writing_filename(12, "一/teaching/0") < writing_filename(100, "一/teaching/0")
    assert writing_filename(1, "a b/c*?") == "001_a_b_cu002au003f.mcap"


def test_control_package_safety_events_are_recorded(tmp_path):
    """The controller's own event type (``kind`` as the action, NaN when a rule has no value)."""
    from teachingbot_cli.control.safety import SafetyEvent as ControlEvent

    events = [ControlEvent(rule="torque_rate", kind="clamp", tick=40, t=0.04, count=12,
                           value=1.3, limit=1.0, unit="N*m/ms"),
              ControlEvent(rule="hand_fault", kind="stop", tick=7, t=0.007, count=1,
                           value=float("nan"), limit=float("nan"), unit="", message="no hand")]
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d", guided=True)
    with WritingRecorder(tmp_path / "a.mcap", meta, start_ns=0, validate=True) as rec:
        rec.safety(events)
    d = read_writing(tmp_path / "a.mcap")
    got = d.topic(topics.SAFETY)
    assert [(e["rule"], e["action"], e["count"], e["value"]) for e in got] == [
        ("hand_fault", "stop", 1, None), ("torque_rate", "clamp", 12, 1.3)]  # in time order
    assert [entry["level"] for entry in d.topic(topics.LOG)] == [4, 3]


def test_controller_result_maps_onto_the_sample_fields(tmp_path):
    """``from_guided_writing`` takes the controller's own result type (a stop cut it short)."""
    from teachingbot_cli.characters.types import PenPath
    from teachingbot_cli.control.controller import GuidedWriting

    rng = np.random.default_rng(9)
    n = 300
    arr = {k: rng.normal(size=(n, 3)) for k in ("x", "v", "x_d", "v_d", "force_est",
                                                  "hand_force", "contact_force")}
    k = rng.uniform(200, 1200, (n, 3))
    gw = GuidedWriting(dt=1e-3, t=np.arange(n) * 1e-3, stiffness=k, damping=0.5 * np.sqrt(k),
                       tau=rng.normal(size=(n, 7)), pen_down=rng.random(n) > 0.5,
                       pen_path=PenPath(()), events=[], stop=None, **arr)
    ref_stroke = np.r_[np.full(100, -1), np.zeros(150), np.ones(200)]  # longer than the run
    fields = codec.from_guided_writing(gw, ref_stroke, apparent_mass_kg=[3.0, 3.0, 4.0])
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d", guided=True)
    with WritingRecorder(tmp_path / "a.mcap", meta, start_ns=0) as rec:
        rec.samples(fields.pop("t"), fields)
    d = read_writing(tmp_path / "a.mcap")
    assert np.array_equal(bits(d.samples["f_h"]), bits(gw.force_est))
    assert np.array_equal(bits(d.samples["f_contact"]), bits(gw.contact_force))
    assert np.array_equal(d.samples["stroke"], ref_stroke[:n].astype(np.int32))
    assert np.array_equal(d.samples["pen_contact"], gw.pen_down)
    assert np.allclose(d.samples["zeta"], gw.damping_ratio([3.0, 3.0, 4.0]), rtol=1e-15)


def test_schemas_reject_malformed_messages(full_writing, tmp_path):
    """The schema checks above can fail: each schema refuses a message that breaks it."""
    d = read_writing(full_writing.path)
    wp_msg = d.topic(topics.REFERENCE)[0]
    bad = {**wp_msg, "strokes": [{"points": [[1.0, 2.0, 3.0]], "status": "ok"}]}
    assert schemas.validation_errors("teachingbot.Waypoints", bad)
    writing = {k: v for k, v in d.writing.items() if k != "status"}
    assert any("status" in e for e in schemas.validation_errors("teachingbot.Writing", writing))
    img = {k: v for k, v in d.topic(topics.CAMERA)[0].items() if k != "data"}
    assert schemas.validation_errors("foxglove.CompressedImage", img)
    log = {**d.topic(topics.LOG)[0], "level": 9}
    assert schemas.validation_errors("foxglove.Log", log)
    sample = {"t": 0.0, "x": [0.0, 0.0]}
    assert schemas.validation_errors("teachingbot.ControlSample", sample)
    meta = WritingMeta("p", "一", "rgw", "teaching", 0, "k", "paper", "d")
    with WritingRecorder(tmp_path / "a.mcap", meta, validate=True) as rec:
        with pytest.raises(ValueError, match="breaks teachingbot.Event"):
            rec.event("Not A Kind", t=0.0)


def test_json_messages_read_back_as_the_same_numbers_and_refuse_non_finite_ones():
    """``encode_json`` (orjson) against the standard library's reader: every float64 comes back
    bit for bit, whatever its size; a NaN or ±inf is refused wherever it sits, also beside a
    ``None`` (which orjson's ``null`` for NaN would otherwise hide); what orjson cannot encode is
    encoded by the standard library."""
    import json

    from teachingbot_cli.record.schemas import encode_json

    rng = np.random.default_rng(5)
    values = rng.normal(size=20_000) * 10.0 ** rng.integers(-300, 300, size=20_000)
    values = np.concatenate([values, [0.0, -0.0, 5e-324, 1.7976931348623157e308, 1e-5, 1e16]])
    message = {"t": 0.5, "trial": None, "points": values.tolist(), "arr": values[:50],
               "scalar": np.float64(2.5), 3: "int key", "text": "木 null"}
    back = json.loads(encode_json(message))
    assert [v.hex() for v in back["points"]] == [v.hex() for v in values.tolist()]
    assert [v.hex() for v in back["arr"]] == [v.hex() for v in values[:50].tolist()]
    assert (back["trial"], back["scalar"], back["3"], back["text"]) == (None, 2.5, "int key",
                                                                        "木 null")
    for bad in (float("nan"), float("inf"), -np.inf, np.float64("nan"), np.array([0.0, np.nan])):
        for where in ({"a": None, "b": [1.0, bad]}, {"a": [{"b": bad}], "c": None}, [bad]):
            with pytest.raises(ValueError, match="Out of range float"):
                encode_json(where)
    big = {"n": 2 ** 70, "x": 1.5}  # beyond orjson's 64-bit integers: the standard library's
    assert json.loads(encode_json(big)) == big
    with pytest.raises(TypeError):
        encode_json({"x": object()})
