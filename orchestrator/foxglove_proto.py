"""Foxglove's protobuf schema of a 3D scene, ``foxglove.SceneUpdate``, for a protobuf-encoded MCAP channel.

Transcribed from the generated files in github.com/foxglove/foxglove-sdk (``schemas/proto/foxglove/*.proto``:
SceneUpdate and the messages it contains, with ``google.protobuf.Timestamp`` and ``Duration``): the same
files, packages, message names, field names, numbers, types and enums, so that the schema is Foxglove's own.
:func:`descriptor_set` is the serialized ``google.protobuf.FileDescriptorSet`` a channel of it records
(schema encoding ``protobuf``; every file the message needs, dependencies first), encoded here by hand as
orchestrator.trace_tables encodes a table's.

Messages are written from the dicts a JSON channel of the same schema carries (``foxglove_schemas``,
``trace.vehicle_entity``): the JSON names, timestamps and durations as ``{"sec", "nsec"}`` (protobuf's
``seconds`` and ``nanos``), a bytes field as base64 text or bytes. Every field a dict has is written, in
field-number order, zeros included: so a scene of the same vehicles always has the same byte layout, and its
numbers sit at fixed offsets (what ``trace.VehicleScene`` fills in). :class:`ProtoSchema` reads any message
of a FileDescriptorSet back to those dicts (every field, absent ones at their defaults).
"""
from __future__ import annotations

import base64
import functools
import struct
from collections.abc import Mapping
from typing import Any, NamedTuple

from .trace_tables import _bytes_field, _int_field, _key, _read_varint, _signed, _str_field, _varint, _wire_fields

__all__ = ["SCENE_UPDATE", "ProtoSchema", "descriptor_set", "encode", "schema_of"]

SCENE_UPDATE = "foxglove.SceneUpdate"

# FieldDescriptorProto.Type
DOUBLE, INT64, INT32, FIXED32, BOOL, STRING, MESSAGE, BYTES, ENUM = 1, 3, 5, 7, 8, 9, 11, 12, 14
_OPTIONAL, _REPEATED = 1, 3
_WIRE = {DOUBLE: 1, INT64: 0, INT32: 0, FIXED32: 5, BOOL: 0, STRING: 2, MESSAGE: 2, BYTES: 2, ENUM: 0}
_PACKED = {FIXED32: "I", DOUBLE: "d"}  # proto3 packs repeated scalars: these are the fixed-size ones used here


class _Field(NamedTuple):
    name: str  # protobuf's
    number: int
    type: int
    repeated: bool = False
    type_name: str = ""  # a message's or enum's full name


def _f(name: str, number: int, kind: int | str, repeated: bool = False) -> _Field:
    if isinstance(kind, str):  # a message or, with "enum:", an enum
        enum = kind.startswith("enum:")
        return _Field(name, number, ENUM if enum else MESSAGE, repeated, kind.removeprefix("enum:"))
    return _Field(name, number, kind, repeated)


def _pose_color(pose: int, color: int) -> list[_Field]:
    return [_f("pose", pose, "foxglove.Pose"), _f("color", color, "foxglove.Color")]


# full name -> (file, fields in number order, nested enums {name: [(value name, number)]})
_MESSAGES: dict[str, tuple[str, list[_Field], dict[str, list[tuple[str, int]]]]] = {
    "google.protobuf.Timestamp": ("google/protobuf/timestamp.proto",
                                  [_f("seconds", 1, INT64), _f("nanos", 2, INT32)], {}),
    "google.protobuf.Duration": ("google/protobuf/duration.proto",
                                 [_f("seconds", 1, INT64), _f("nanos", 2, INT32)], {}),
    "foxglove.Vector3": ("foxglove/Vector3.proto", [_f("x", 1, DOUBLE), _f("y", 2, DOUBLE), _f("z", 3, DOUBLE)], {}),
    "foxglove.Point3": ("foxglove/Point3.proto", [_f("x", 1, DOUBLE), _f("y", 2, DOUBLE), _f("z", 3, DOUBLE)], {}),
    "foxglove.Quaternion": ("foxglove/Quaternion.proto",
                            [_f("x", 1, DOUBLE), _f("y", 2, DOUBLE), _f("z", 3, DOUBLE), _f("w", 4, DOUBLE)], {}),
    "foxglove.Color": ("foxglove/Color.proto",
                       [_f("r", 1, DOUBLE), _f("g", 2, DOUBLE), _f("b", 3, DOUBLE), _f("a", 4, DOUBLE)], {}),
    "foxglove.Pose": ("foxglove/Pose.proto",
                      [_f("position", 1, "foxglove.Vector3"), _f("orientation", 2, "foxglove.Quaternion")], {}),
    "foxglove.KeyValuePair": ("foxglove/KeyValuePair.proto", [_f("key", 1, STRING), _f("value", 2, STRING)], {}),
    "foxglove.ArrowPrimitive": ("foxglove/ArrowPrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("shaft_length", 2, DOUBLE), _f("shaft_diameter", 3, DOUBLE),
        _f("head_length", 4, DOUBLE), _f("head_diameter", 5, DOUBLE), _f("color", 6, "foxglove.Color")], {}),
    "foxglove.CubePrimitive": ("foxglove/CubePrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("size", 2, "foxglove.Vector3"), _f("color", 3, "foxglove.Color")], {}),
    "foxglove.SpherePrimitive": ("foxglove/SpherePrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("size", 2, "foxglove.Vector3"), _f("color", 3, "foxglove.Color")], {}),
    "foxglove.CylinderPrimitive": ("foxglove/CylinderPrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("size", 2, "foxglove.Vector3"), _f("bottom_scale", 3, DOUBLE),
        _f("top_scale", 4, DOUBLE), _f("color", 5, "foxglove.Color")], {}),
    "foxglove.LinePrimitive": ("foxglove/LinePrimitive.proto", [
        _f("type", 1, "enum:foxglove.LinePrimitive.Type"), _f("pose", 2, "foxglove.Pose"), _f("thickness", 3, DOUBLE),
        _f("scale_invariant", 4, BOOL), _f("points", 5, "foxglove.Point3", True), _f("color", 6, "foxglove.Color"),
        _f("colors", 7, "foxglove.Color", True), _f("indices", 8, FIXED32, True)],
        {"Type": [("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)]}),
    "foxglove.TriangleListPrimitive": ("foxglove/TriangleListPrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("points", 2, "foxglove.Point3", True), _f("color", 3, "foxglove.Color"),
        _f("colors", 4, "foxglove.Color", True), _f("indices", 5, FIXED32, True)], {}),
    "foxglove.TextPrimitive": ("foxglove/TextPrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("billboard", 2, BOOL), _f("font_size", 3, DOUBLE),
        _f("scale_invariant", 4, BOOL), _f("color", 5, "foxglove.Color"), _f("text", 6, STRING)], {}),
    "foxglove.ModelPrimitive": ("foxglove/ModelPrimitive.proto", [
        _f("pose", 1, "foxglove.Pose"), _f("scale", 2, "foxglove.Vector3"), _f("color", 3, "foxglove.Color"),
        _f("override_color", 4, BOOL), _f("url", 5, STRING), _f("media_type", 6, STRING), _f("data", 7, BYTES)], {}),
    "foxglove.SceneEntityDeletion": ("foxglove/SceneEntityDeletion.proto", [
        _f("timestamp", 1, "google.protobuf.Timestamp"), _f("type", 2, "enum:foxglove.SceneEntityDeletion.Type"),
        _f("id", 3, STRING)], {"Type": [("MATCHING_ID", 0), ("ALL", 1)]}),
    "foxglove.SceneEntity": ("foxglove/SceneEntity.proto", [
        _f("timestamp", 1, "google.protobuf.Timestamp"), _f("frame_id", 2, STRING), _f("id", 3, STRING),
        _f("lifetime", 4, "google.protobuf.Duration"), _f("frame_locked", 5, BOOL),
        _f("metadata", 6, "foxglove.KeyValuePair", True), _f("arrows", 7, "foxglove.ArrowPrimitive", True),
        _f("cubes", 8, "foxglove.CubePrimitive", True), _f("spheres", 9, "foxglove.SpherePrimitive", True),
        _f("cylinders", 10, "foxglove.CylinderPrimitive", True), _f("lines", 11, "foxglove.LinePrimitive", True),
        _f("triangles", 12, "foxglove.TriangleListPrimitive", True), _f("texts", 13, "foxglove.TextPrimitive", True),
        _f("models", 14, "foxglove.ModelPrimitive", True)], {}),
    SCENE_UPDATE: ("foxglove/SceneUpdate.proto", [
        _f("deletions", 1, "foxglove.SceneEntityDeletion", True), _f("entities", 2, "foxglove.SceneEntity", True)],
        {}),
}

# what the JSON form (foxglove_schemas: Foxglove's JSON schemas) calls a field where it differs from protobuf
_TIME_TYPES = ("google.protobuf.Timestamp", "google.protobuf.Duration")
_JSON_NAMES = {"seconds": "sec", "nanos": "nsec"}


def _json_name(message: str, field: str) -> str:
    return _JSON_NAMES.get(field, field) if message in _TIME_TYPES else field


# --- the schema -----------------------------------------------------------------------------------


def _message_of(full_name: str) -> tuple[str, str]:
    package, _, name = full_name.rpartition(".")
    return package, name


def _field_descriptor(field: _Field) -> bytes:
    out = (_str_field(1, field.name) + _int_field(3, field.number)
           + _int_field(4, _REPEATED if field.repeated else _OPTIONAL) + _int_field(5, field.type))
    if field.type_name:
        out += _str_field(6, "." + field.type_name)
    return out


def _message_descriptor(full_name: str) -> bytes:
    _, fields, enums = _MESSAGES[full_name]
    out = _str_field(1, _message_of(full_name)[1])
    out += b"".join(_bytes_field(2, _field_descriptor(f)) for f in fields)
    for enum, values in enums.items():
        out += _bytes_field(4, _str_field(1, enum) + b"".join(
            _bytes_field(2, _str_field(1, name) + _int_field(2, number)) for name, number in values))
    return out


def _dependencies(full_name: str) -> list[str]:
    """The messages whose files ``full_name``'s file imports (its message-typed fields' types)."""
    return list(dict.fromkeys(f.type_name for f in _MESSAGES[full_name][1] if f.type == MESSAGE))


def _file_order(full_name: str) -> list[str]:
    """``full_name`` and every message it needs, each after the messages it needs (a file after its imports)."""
    order: list[str] = []

    def visit(name: str) -> None:
        if name in order:
            return
        for dependency in _dependencies(name):
            visit(dependency)
        order.append(name)

    visit(full_name)
    return order


@functools.cache
def descriptor_set(full_name: str = SCENE_UPDATE) -> bytes:
    """The serialized FileDescriptorSet of message ``full_name``: its .proto file and every file it imports."""
    files = []
    for name in _file_order(full_name):
        path, _, _ = _MESSAGES[name]
        package, _ = _message_of(name)
        imports = b"".join(_str_field(3, _MESSAGES[d][0]) for d in _dependencies(name))
        files.append(_bytes_field(1, _str_field(1, path) + _str_field(2, package) + imports
                                  + _bytes_field(4, _message_descriptor(name)) + _str_field(12, "proto3")))
    return b"".join(files)


# --- writing --------------------------------------------------------------------------------------

_DOUBLE = struct.Struct("<d")


class _Encoder(NamedTuple):
    key: str  # the JSON name the dict has
    number: int
    type: int
    repeated: bool
    tag: bytes
    message: str


@functools.cache
def _encoders(full_name: str) -> tuple[tuple[_Encoder, ...], frozenset[str]]:
    fields = _MESSAGES[full_name][1]
    encoders = []
    for f in fields:
        wire = 2 if f.repeated and f.type in _PACKED else _WIRE[f.type]
        encoders.append(_Encoder(_json_name(full_name, f.name), f.number, f.type, f.repeated, _key(f.number, wire),
                                 f.type_name if f.type == MESSAGE else ""))
    return tuple(encoders), frozenset(e.key for e in encoders)


def encode(full_name: str, payload: Mapping[str, Any]) -> bytes:
    """Message ``full_name`` of this schema from its JSON form: every field ``payload`` has (None: left out), in
    field-number order. A key the message lacks is an error (protobuf could not carry it)."""
    return bytes(_encode(full_name, payload))


def _encode(full_name: str, payload: Mapping[str, Any]) -> bytearray:
    encoders, keys = _encoders(full_name)
    unknown = [k for k in payload if k not in keys]
    if unknown:
        raise TypeError(f"a {full_name} has no field {unknown[0]!r} (fields: {', '.join(sorted(keys))})")
    out = bytearray()
    for e in encoders:
        value = payload.get(e.key)
        if value is None:
            continue
        if not e.repeated:
            out += e.tag
            _value(out, e, value)
        elif e.type in _PACKED:
            if len(value):
                data = struct.pack(f"<{len(value)}{_PACKED[e.type]}", *value)
                out += e.tag + _varint(len(data)) + data
        else:
            for item in value:
                out += e.tag
                _value(out, e, item)
    return out


def _value(out: bytearray, e: _Encoder, value: Any) -> None:
    kind = e.type
    if kind == DOUBLE:
        out += _DOUBLE.pack(float(value))
    elif kind == MESSAGE:
        data = _encode(e.message, value)
        out += _varint(len(data))
        out += data
    elif kind == STRING or kind == BYTES:
        data = (str(value).encode() if kind == STRING else
                base64.b64decode(value, validate=True) if isinstance(value, str) else bytes(value))
        out += _varint(len(data))
        out += data
    elif kind == BOOL:
        out.append(1 if value else 0)
    elif kind == FIXED32:
        out += struct.pack("<I", value)
    else:  # INT64, INT32, ENUM: varints (a negative one in ten bytes, as protobuf writes it)
        if isinstance(value, bool) or int(value) != value:
            raise TypeError(f"field {e.key!r} takes an integer, got {value!r}")
        out += _varint(int(value))


# --- reading --------------------------------------------------------------------------------------


class ProtoSchema:
    """The messages of a serialized FileDescriptorSet, and how to read one back to its JSON form (every field;
    absent ones at protobuf's defaults: 0, "", False, [], a message of defaults; google.protobuf.Timestamp and
    Duration as ``{"sec", "nsec"}``; bytes as base64 text; unknown fields skipped)."""

    def __init__(self, data: bytes):
        self.messages: dict[str, list[_Field]] = {}
        for number, _, file in _wire_fields(data):
            if number != 1:
                continue
            package = ""
            bodies = []
            for fnum, _, value in _wire_fields(file):
                if fnum == 2:
                    package = value.decode()
                elif fnum == 4:
                    bodies.append(value)
            for body in bodies:
                self._add(package, body)

    def _add(self, scope: str, body: bytes) -> None:
        name, fields, nested = "", [], []
        for number, _, value in _wire_fields(body):
            if number == 1:
                name = value.decode()
            elif number == 2:
                attrs: dict[int, Any] = {}
                for fnum, _, fvalue in _wire_fields(value):
                    attrs[fnum] = fvalue
                type_name = attrs.get(6, b"").decode().lstrip(".")
                fields.append(_Field(attrs.get(1, b"").decode(), int(attrs.get(3, 0)), int(attrs.get(5, 0)),
                                     attrs.get(4) == _REPEATED, type_name))
            elif number == 3:
                nested.append(value)
        full_name = f"{scope}.{name}" if scope else name
        self.messages[full_name] = fields
        for body in nested:
            self._add(full_name, body)

    def decode(self, full_name: str, data: bytes, _depth: int = 0) -> dict[str, Any]:
        """One message ``full_name`` of this schema, as a dict by the JSON names."""
        if _depth > 64:
            raise ValueError("messages nested more than 64 deep")
        fields = self.messages.get(full_name)
        if fields is None:
            raise ValueError(f"the schema defines no message {full_name}")
        by_number = {f.number: f for f in fields}
        values: dict[str, Any] = {}
        for number, wire, raw in _wire_fields(data):
            f = by_number.get(number)
            if f is None:
                continue
            key = _json_name(full_name, f.name)
            if f.repeated:
                items = values.setdefault(key, [])
                if wire == 2 and f.type not in (STRING, BYTES, MESSAGE):  # packed scalars
                    items.extend(self._packed(f, raw))
                else:
                    items.append(self._scalar(f, wire, raw, _depth))
            else:
                values[key] = self._scalar(f, wire, raw, _depth)
        out = {}
        for f in fields:  # every field, in number order; absent ones at their defaults
            key = _json_name(full_name, f.name)
            out[key] = values[key] if key in values else self._default(f, _depth)
        return out

    def _scalar(self, f: _Field, wire: int, raw: Any, depth: int) -> Any:
        kind = f.type
        if kind == MESSAGE:
            return self.decode(f.type_name, raw, depth + 1)
        if kind == STRING:
            return raw.decode()
        if kind == BYTES:
            return base64.b64encode(raw).decode()
        if kind == DOUBLE or kind == 2:  # double, float
            return (_DOUBLE.unpack(raw.to_bytes(8, "little"))[0] if wire == 1
                    else struct.unpack("<f", raw.to_bytes(4, "little"))[0])
        if kind == BOOL:
            return raw != 0
        if kind in (17, 18):  # sint32, sint64: zigzag
            return (raw >> 1) ^ -(raw & 1)
        if kind in (INT64, 16):  # int64, sfixed64
            return _signed(raw, 64)
        if kind in (INT32, ENUM, 15):  # int32, enum (ten-byte varints when negative), sfixed32
            return _signed(raw, 32)
        return raw  # unsigned and fixed

    def _packed(self, f: _Field, raw: bytes) -> list[Any]:
        if f.type in (FIXED32, 15, 2):  # fixed32, sfixed32, float
            code = {FIXED32: "I", 15: "i", 2: "f"}[f.type]
            return list(struct.unpack(f"<{len(raw) // 4}{code}", raw))
        if f.type in (DOUBLE, 6, 16):  # double, fixed64, sfixed64
            code = {DOUBLE: "d", 6: "Q", 16: "q"}[f.type]
            return list(struct.unpack(f"<{len(raw) // 8}{code}", raw))
        out, pos = [], 0
        while pos < len(raw):
            value, pos = _read_varint(raw, pos)
            out.append(self._scalar(f, 0, value, 0))
        return out

    def _default(self, f: _Field, depth: int) -> Any:
        if f.repeated:
            return []
        if f.type == MESSAGE:
            return self.decode(f.type_name, b"", depth + 1)
        return {DOUBLE: 0.0, 2: 0.0, BOOL: False, STRING: "", BYTES: ""}.get(f.type, 0)


@functools.cache
def schema_of(descriptor: bytes) -> ProtoSchema:
    """The ProtoSchema of a serialized FileDescriptorSet (read once per distinct schema)."""
    return ProtoSchema(descriptor)
