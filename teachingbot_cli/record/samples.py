"""The 1 kHz control samples as protobuf messages, encoded and decoded a whole writing at once.

Foxglove plots a field over time from one message per tick, so a guided writing of ~5 000 ticks
is ~5 000 ``teachingbot.ControlSample`` messages. Built one by one with the protobuf library
that costs ~40 ms per writing (JSON: 25–130 ms, see ``docs/recording.md``). Here the messages
are built with numpy instead: every tick of a writing carries the same fields, every field has
a fixed size (packed doubles, ``sfixed32``, a one-byte ``bool``), so each message has the same
byte layout — field tags and lengths at fixed offsets, the values as raw little-endian
float64 in between. One structured array holds all ticks; its rows are the messages
(~1 ms per writing). The bytes are exactly what protobuf's wire format prescribes (the tests
decode them with the protobuf library); float64 values pass through bit for bit.

Decoding takes the same shortcut when a channel's messages share one layout (always for files
written here) and falls back to the protobuf library otherwise — e.g. for a file written by
another tool that omits default values.

This module writes protobuf's wire format by hand only for this fixed layout; the schema record
itself is a ``FileDescriptorSet`` built with the protobuf library's ``descriptor_pb2``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

from teachingbot_cli.record.schemas import (
    CONTROL_SAMPLE,
    PROTO_PACKAGE,
    SAMPLE_FIELD_BY_NAME,
    SAMPLE_FIELDS,
    SampleField,
)

_WT_VARINT, _WT_I64, _WT_LEN, _WT_I32 = 0, 1, 2, 5


# ---------------------------------------------------------------------------------------------
# Schema record


@cache
def file_descriptor_set() -> bytes:
    """The serialized ``FileDescriptorSet`` of ``teachingbot.ControlSample`` (MCAP schema data)."""
    from google.protobuf import descriptor_pb2

    fdp = descriptor_pb2.FileDescriptorProto(
        name="teachingbot/control_sample.proto", package=PROTO_PACKAGE, syntax="proto3"
    )
    msg = fdp.message_type.add(name=CONTROL_SAMPLE.rsplit(".", 1)[1])
    F = descriptor_pb2.FieldDescriptorProto
    types = {"double": F.TYPE_DOUBLE, "int": F.TYPE_SFIXED32, "bool": F.TYPE_BOOL}
    for f in SAMPLE_FIELDS:
        msg.field.add(
            name=f.name,
            number=f.number,
            type=types[f.kind],
            label=F.LABEL_REPEATED if f.size > 1 else F.LABEL_OPTIONAL,
            json_name=f.name,
        )
    return descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


@cache
def message_class(schema_data: bytes | None = None, name: str = CONTROL_SAMPLE) -> Any:
    """The protobuf message class for ``name`` from a serialized FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(schema_data or file_descriptor_set())
    pool = descriptor_pool.DescriptorPool()
    for fdp in fds.file:
        pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


# ---------------------------------------------------------------------------------------------
# Layout


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _wire_type(f: SampleField) -> int:
    if f.size > 1:
        return _WT_LEN
    return {"double": _WT_I64, "int": _WT_I32, "bool": _WT_VARINT}[f.kind]


def _prefix(f: SampleField) -> bytes:
    tag = _varint((f.number << 3) | _wire_type(f))
    return tag + _varint(8 * f.size) if f.size > 1 else tag


def _value_dtype(f: SampleField) -> tuple:
    base = {"double": "<f8", "int": "<i4", "bool": "u1"}[f.kind]
    return (f.name, base) if f.size == 1 else (f.name, base, (f.size,))


@dataclass(frozen=True)
class Layout:
    """The byte layout shared by every message of a writing: which fields, in which order."""

    fields: tuple[SampleField, ...]

    @property
    def dtype(self) -> np.dtype:
        parts = []
        for f in self.fields:
            parts.append((f"_p{f.number}", "u1", (len(_prefix(f)),)))
            parts.append(_value_dtype(f))
        return np.dtype(parts)  # packed: no alignment padding

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields)


def layout_for(names: Sequence[str]) -> Layout:
    """The layout of the fields ``names`` (in field-number order)."""
    unknown = sorted(set(names) - set(SAMPLE_FIELD_BY_NAME))
    if unknown:
        known = ", ".join(SAMPLE_FIELD_BY_NAME)
        raise ValueError(f"unknown control-sample field(s) {', '.join(unknown)}; known: {known}")
    return Layout(tuple(f for f in SAMPLE_FIELDS if f.name in set(names)))


# ---------------------------------------------------------------------------------------------
# Encoding


def check_arrays(arrays: Mapping[str, Any]) -> tuple[int, dict[str, np.ndarray]]:
    """Validate per-tick arrays: every required field present, shapes ``(n,)`` or ``(n, size)``."""
    missing = [f.name for f in SAMPLE_FIELDS if f.required and f.name not in arrays]
    if missing:
        raise ValueError(f"control samples lack required field(s): {', '.join(missing)}")
    layout_for(list(arrays))  # rejects unknown names
    n = int(np.shape(arrays["t"])[0]) if np.ndim(arrays["t"]) else -1
    if n < 0:
        raise ValueError("control samples: t must be a 1-D array of times")
    out: dict[str, np.ndarray] = {}
    for name, value in arrays.items():
        f = SAMPLE_FIELD_BY_NAME[name]
        a = np.asarray(value)
        want = (n,) if f.size == 1 else (n, f.size)
        if a.shape != want:
            raise ValueError(f"control samples: {name} has shape {a.shape}, expected {want}")
        if f.kind == "double":
            a = np.asarray(a, dtype=np.float64)
        elif f.kind == "int":
            if a.size and (a.min() < -(2**31) or a.max() >= 2**31):
                raise ValueError(f"control samples: {name} does not fit in 32 bits")
            a = a.astype(np.int32)
        else:
            a = a.astype(bool)
        out[name] = a
    return n, out


def encode_rows(arrays: Mapping[str, Any], head: int = 0) -> np.ndarray:
    """The protobuf ``ControlSample`` messages of whole per-tick arrays as the rows of one
    ``(n, size)`` uint8 array (every tick has the same layout, hence the same size).

    ``head`` > 0 makes the rows ``head + size`` bytes long, each message in the last ``size``
    bytes and the first ``head`` left for the caller to fill (``record.mcap_batch`` frames
    the messages there as MCAP records, so that they are not copied once more)."""
    n, checked = check_arrays(arrays)
    layout = layout_for(list(checked))
    size = layout.dtype.itemsize
    rows = np.empty((n, head + size), dtype=np.uint8)
    rec = rows[:, head:].view(layout.dtype)[:, 0]
    for f in layout.fields:
        rec[f"_p{f.number}"] = np.frombuffer(_prefix(f), dtype=np.uint8)
        rec[f.name] = checked[f.name]
    return rows


def encode(arrays: Mapping[str, Any]) -> list[bytes]:
    """One protobuf ``ControlSample`` message per tick, from whole per-tick arrays."""
    rows = encode_rows(arrays)
    raw, size = rows.tobytes(), rows.shape[1]
    return [raw[i : i + size] for i in range(0, len(rows) * size, size)]


# ---------------------------------------------------------------------------------------------
# Decoding


def _read_varint(buf: bytes, pos: int) -> tuple[int, int]:
    shift = value = 0
    while True:
        if pos >= len(buf) or shift > 63:
            raise ValueError("truncated varint")
        byte = buf[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, pos
        shift += 7


def _scan(buf: bytes) -> list[tuple[int, int, int]]:
    """(field number, wire type, value length) of each field of one message, in order."""
    out = []
    pos = 0
    while pos < len(buf):
        tag, pos = _read_varint(buf, pos)
        number, wt = tag >> 3, tag & 7
        if wt == _WT_VARINT:
            start = pos
            _, pos = _read_varint(buf, pos)
            length = pos - start
        elif wt == _WT_I64:
            length, pos = 8, pos + 8
        elif wt == _WT_I32:
            length, pos = 4, pos + 4
        elif wt == _WT_LEN:
            length, pos = _read_varint(buf, pos)
            pos += length
        else:
            raise ValueError(f"unsupported wire type {wt}")
        out.append((number, wt, length))
    if pos != len(buf):
        raise ValueError("message runs past its end")
    return out


def _fixed_layout(first: bytes) -> Layout | None:
    """The layout of ``first`` if it is one this module's encoder produces, else None."""
    by_number = {f.number: f for f in SAMPLE_FIELDS}
    try:
        scanned = _scan(first)
    except ValueError:
        return None
    fields = []
    for number, wt, length in scanned:
        f = by_number.get(number)
        if f is None or wt != _wire_type(f):
            return None
        want = 8 * f.size if f.size > 1 else {"double": 8, "int": 4, "bool": 1}[f.kind]
        if length != want:
            return None
        fields.append(f)
    numbers = [f.number for f in fields]
    if numbers != sorted(set(numbers)):
        return None
    return Layout(tuple(fields))


def decode(payloads: Sequence[bytes], schema_data: bytes | None = None) -> dict[str, np.ndarray]:
    """Per-tick arrays (``t``, ``x`` …) from the messages of one channel, in their order.

    Fields that no message carries are absent from the result. Raises ``ValueError`` if the
    messages cannot be decoded at all.
    """
    if not payloads:
        return {}
    layout = _fixed_layout(payloads[0])
    if layout is not None:
        out = _decode_fixed(payloads, layout)
        if out is not None:
            return out
    return _decode_with_library(payloads, schema_data)


def _decode_fixed(payloads: Sequence[bytes], layout: Layout) -> dict[str, np.ndarray] | None:
    dtype = layout.dtype
    if any(len(p) != dtype.itemsize for p in payloads):
        return None
    rec = np.frombuffer(b"".join(payloads), dtype=dtype)
    for f in layout.fields:
        if not np.all(rec[f"_p{f.number}"] == np.frombuffer(_prefix(f), dtype=np.uint8)):
            return None
        if f.kind == "bool" and np.any(rec[f.name] > 1):
            return None
    return columns(rec, layout)


def columns(rec: np.ndarray, layout: Layout) -> dict[str, np.ndarray]:
    """Each field of records read through ``layout.dtype`` as its own contiguous array
    (double → float64, int → int32, bool → bool); the records are assumed checked."""
    out = {}
    for f in layout.fields:
        col = rec[f.name]
        if f.kind == "double":
            out[f.name] = np.ascontiguousarray(col, dtype=np.float64)
        elif f.kind == "int":
            out[f.name] = np.ascontiguousarray(col, dtype=np.int32)
        else:
            out[f.name] = col.astype(bool)
    return out


def _decode_with_library(
    payloads: Sequence[bytes], schema_data: bytes | None
) -> dict[str, np.ndarray]:
    cls = message_class(schema_data)
    try:
        messages = [cls.FromString(bytes(p)) for p in payloads]
    except Exception as e:  # protobuf raises DecodeError (a subclass of Exception)
        raise ValueError(f"control samples are not valid protobuf ({e})") from None
    names = {fd.name for fd in cls.DESCRIPTOR.fields}
    out: dict[str, np.ndarray] = {}
    n = len(messages)
    for f in SAMPLE_FIELDS:
        if f.name not in names:
            continue
        if f.size == 1:
            values = [getattr(m, f.name) for m in messages]
            dtype = {"double": np.float64, "int": np.int32, "bool": bool}[f.kind]
            out[f.name] = np.asarray(values, dtype=dtype)
            continue
        rows = [getattr(m, f.name) for m in messages]
        if all(len(r) == 0 for r in rows):
            continue
        arr = np.full((n, f.size), np.nan)
        for i, r in enumerate(rows):
            if len(r) == f.size:
                arr[i] = r
        out[f.name] = arr
    return out


# ---------------------------------------------------------------------------------------------
# From the controller's result


def from_guided_writing(result: Any, stroke: np.ndarray, *,
                        apparent_mass_kg: Sequence[float] | None = None,
                        q: np.ndarray | None = None,
                        dq: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-tick arrays for :meth:`WritingRecorder.samples` from a guided writing's result.

    ``result`` is the controller's ``GuidedWriting`` (or anything with its fields: ``t``,
    ``x``, ``v``, ``x_d``, ``v_d``, ``stiffness``, ``damping``, ``force_est``, ``tau``,
    ``pen_down``, optional ``hand_force``/``contact_force``); ``stroke`` is the reference's
    stroke index per tick (``Reference.stroke``), cut or padded with −1 to the ticks that ran.
    With ``apparent_mass_kg`` the damping ratio ζ = B / (2√(K m)) per axis is recorded too.
    """
    t = np.asarray(result.t, dtype=float)
    n = len(t)
    s = np.full(n, -1, dtype=np.int32)
    src = np.asarray(stroke)
    m = min(n, len(src))
    s[:m] = src[:m]
    out: dict[str, np.ndarray] = {
        "t": t, "x": result.x, "v": result.v, "x_d": result.x_d, "v_d": result.v_d,
        "k_d": result.stiffness, "b_d": result.damping, "f_h": result.force_est,
        "tau": result.tau, "stroke": s, "pen_contact": result.pen_down,
    }
    for name, attr in (("f_hand", "hand_force"), ("f_contact", "contact_force")):
        value = getattr(result, attr, None)
        if value is not None:
            out[name] = value
    if q is not None:
        out["q"] = q
    if dq is not None:
        out["dq"] = dq
    if apparent_mass_kg is not None:
        k = np.asarray(result.stiffness, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            out["zeta"] = np.asarray(result.damping, float) / (
                2.0 * np.sqrt(k * np.asarray(apparent_mass_kg, dtype=float)))
    return out
