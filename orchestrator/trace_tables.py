"""Table channels of a trace: fixed-layout protobuf messages, written in blocks.

A table channel carries one message per recorded step whose fields are all scalars: FMI Real as protobuf
``double``, Integer as ``sfixed32`` (``sfixed64`` for UInt32), Boolean as ``bool``. Every field is always
written, in field-number order, so every message of a channel has the same bytes layout: the tags are
constants and the values sit at fixed offsets. That is what makes them cheap: k messages are k rows of a
``(k, record size)`` byte array filled by a few strided numpy assignments, and read back by one
``np.frombuffer``. Foxglove reads them as ordinary protobuf (schema encoding ``protobuf``: the schema data
is a serialized ``google.protobuf.FileDescriptorSet``, encoded here by hand).

Names: protobuf field names must be identifiers, FMU names (``probe[1].T``) need not be; the field name is
the sanitized name and ``json_name`` holds the real one, which is what a reader gives back.

:class:`TableGroup` encodes several channels written together, step by step: k steps' records of all of
them as one ``(k, width)`` array, each row step i's record of every channel in turn (what ``record`` of
each, step after step, gives).

:class:`BulkWriter` is mcap's ``Writer`` with its chunk builder replaced, so that the message records of a
block (of one channel, or of a group's steps) go into the chunk being filled in one append (with the
chunk's message indexes and the file's statistics updated as ``Writer.add_message`` would, and the chunk
closed after the same record), into one buffer kept for the whole file, and chunks are compressed with a
cheaper zstd level and written straight to the file.
It uses the mcap Writer's name-mangled internals (mcap 1.6); :func:`bulk_supported` says whether this mcap
has them, and where it does not the trace falls back to one ``add_message`` per row (same messages).
"""
from __future__ import annotations

import functools
import itertools
import re
import struct
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import IO, Any, NamedTuple

import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, ChunkIndex, Schema
from mcap.writer import CompressionType, IndexType, Writer

__all__ = [
    "FIELD_TYPES",
    "RECORD_HEADER_SIZE",
    "BulkWriter",
    "DecodedSchema",
    "TableChannel",
    "TableField",
    "TableGroup",
    "TableLayout",
    "bulk_supported",
    "decode_descriptor",
    "layout_of",
    "message_record",
    "proto_identifier",
]

# type -> (FieldDescriptorProto.Type, wire type, value bytes, struct code, numpy dtype, JSON Schema type)
FIELD_TYPES: dict[str, tuple[int, int, int, str, str, str]] = {
    "double": (1, 1, 8, "d", "<f8", "number"),
    "sfixed32": (15, 5, 4, "i", "<i4", "integer"),
    "sfixed64": (16, 1, 8, "q", "<i8", "integer"),
    "bool": (8, 0, 1, "?", "?", "boolean"),
}
_INT_LIMITS = {"sfixed32": (-(2**31), 2**31 - 1), "sfixed64": (-(2**63), 2**63 - 1)}

# MCAP Message record: opcode, record length, channel id, sequence, log time, publish time, then the data
_RECORD = struct.Struct("<BQHIQQ")
RECORD_HEADER_SIZE = _RECORD.size  # 31
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_MESSAGE_INDEX_OPCODE = int(Opcode.MESSAGE_INDEX)
_CHUNK_OPCODE = int(Opcode.CHUNK)
_CHUNK_HEAD = struct.Struct("<BQQQQII")  # Chunk: opcode, length, start, end, uncompressed size, crc, name length
_SEQ, _LOG, _PUB = 11, 15, 23  # byte offsets in the record header

_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


@dataclass(frozen=True)
class TableField:
    """One column of a table channel: its real name (any text), protobuf type, description and unit."""

    name: str
    type: str = "double"
    description: str = ""
    unit: str = ""

    def __post_init__(self) -> None:
        if self.type not in FIELD_TYPES:
            raise ValueError(f"field {self.name!r}: type {self.type!r} is not one of {', '.join(FIELD_TYPES)}")

    def json_schema(self) -> dict[str, str]:
        """The JSON Schema property a JSON channel would have for it (the unit in brackets, as reports read)."""
        text = f"{self.description} [{self.unit}]" if self.unit else self.description
        return {"type": FIELD_TYPES[self.type][5], "description": text}


# --- protobuf wire format -------------------------------------------------------------------------


def _varint(value: int) -> bytes:
    if 0 <= value < 0x80:
        return _SMALL[value]
    out = bytearray()
    value &= (1 << 64) - 1  # negative ints are ten-byte two's complement, as protobuf's
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


_SMALL = [bytes((i,)) for i in range(0x80)]


def _key(number: int, wire: int) -> bytes:
    return _varint(number << 3 | wire)


def _bytes_field(number: int, payload: bytes) -> bytes:
    return _key(number, 2) + _varint(len(payload)) + payload


def _str_field(number: int, text: str) -> bytes:
    return _bytes_field(number, text.encode())


def _int_field(number: int, value: int) -> bytes:
    return _key(number, 0) + _varint(value)


def _read_varint(data: bytes | memoryview, pos: int) -> tuple[int, int]:
    shift = result = 0
    while True:
        if pos >= len(data):
            raise ValueError("a varint runs past the end of the message")
        byte = data[pos]
        pos += 1
        result |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return result, pos
        shift += 7
        if shift >= 70:
            raise ValueError("a varint is longer than ten bytes")


def _wire_fields(data: bytes | memoryview) -> Iterator[tuple[int, int, Any]]:
    """(field number, wire type, value) of every field: an int for varint and fixed, bytes for length-delimited."""
    pos, end = 0, len(data)
    while pos < end:
        key, pos = _read_varint(data, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            value, pos = _read_varint(data, pos)
        elif wire in (1, 5):
            size = 8 if wire == 1 else 4
            if pos + size > end:
                raise ValueError("a fixed-size field runs past the end of the message")
            value, pos = int.from_bytes(data[pos:pos + size], "little"), pos + size
        elif wire == 2:
            size, pos = _read_varint(data, pos)
            if pos + size > end:
                raise ValueError("a length-delimited field runs past the end of the message")
            value, pos = bytes(data[pos:pos + size]), pos + size
        else:
            raise ValueError(f"wire type {wire} (groups) is not supported")
        yield number, wire, value


def _signed(value: int, bits: int) -> int:
    value &= (1 << bits) - 1
    return value - (1 << bits) if value >> (bits - 1) else value


# FieldDescriptorProto.Type -> (our column kind, how a wire value becomes a Python value)
_DECODERS: dict[int, tuple[str, Any]] = {
    1: ("double", lambda v: struct.unpack("<d", v.to_bytes(8, "little"))[0]),
    2: ("double", lambda v: struct.unpack("<f", v.to_bytes(4, "little"))[0]),  # float
    3: ("int", lambda v: _signed(v, 64)),  # int64
    4: ("uint", lambda v: v & (2**64 - 1)),  # uint64
    5: ("int", lambda v: _signed(v, 32)),  # int32
    6: ("uint", lambda v: v),  # fixed64
    7: ("int", lambda v: v),  # fixed32
    8: ("bool", lambda v: v != 0),
    13: ("int", lambda v: v & (2**32 - 1)),  # uint32
    14: ("int", lambda v: _signed(v, 32)),  # enum
    15: ("int", lambda v: _signed(v, 32)),  # sfixed32
    16: ("int", lambda v: _signed(v, 64)),  # sfixed64
    17: ("int", lambda v: (v >> 1) ^ -(v & 1)),  # sint32
    18: ("int", lambda v: (v >> 1) ^ -(v & 1)),  # sint64
}
_OUR_TYPES = {1: "double", 15: "sfixed32", 16: "sfixed64", 8: "bool"}
_DEFAULTS = {"double": 0.0, "int": 0, "uint": 0, "bool": False}
_COLUMN_DTYPES = {"double": np.float64, "int": np.int64, "uint": np.uint64, "bool": bool}


@dataclass(frozen=True)
class _Field:
    """A field as the schema describes it: what a reader needs."""

    name: str  # the real name (json_name)
    number: int
    proto_type: int


def _proto_names(names: Sequence[str]) -> list[str]:
    """Valid, distinct protobuf identifiers for the real names (``probe[1].T`` -> ``probe_1__T``)."""
    out: list[str] = []
    taken: set[str] = set()
    for name in names:
        base = re.sub(r"[^A-Za-z0-9_]", "_", name) or "_"
        if not base[0].isalpha() and base[0] != "_":
            base = "_" + base
        candidate, n = base, 1
        while candidate in taken:
            n += 1
            candidate = f"{base}_{n}"
        taken.add(candidate)
        out.append(candidate)
    return out


def _split_full_name(full_name: str) -> tuple[str, str]:
    parts = full_name.split(".")
    if not all(_IDENT.fullmatch(p) for p in parts):
        raise ValueError(f"schema name {full_name!r} is not a protobuf message name like 'seaair.fmu.USV'")
    return ".".join(parts[:-1]), parts[-1]


def proto_identifier(text: str) -> str:
    """``text`` as a protobuf identifier (a model name in a schema name)."""
    return _proto_names([text])[0]


# --- layout ---------------------------------------------------------------------------------------


class TableLayout:
    """The fixed byte layout of a message of a table channel: tags and values at fixed offsets."""

    def __init__(self, fields: Sequence[TableField]):
        self.fields = tuple(fields)
        self.names = [f.name for f in self.fields]
        if len(set(self.names)) != len(self.names):
            raise ValueError(f"a table channel's field names must be distinct, got {self.names}")
        self.proto_names = _proto_names(self.names)
        self.types = [f.type for f in self.fields]
        template, offsets = bytearray(), []
        for number, kind in enumerate(self.types, start=1):
            template += _key(number, FIELD_TYPES[kind][1])
            offsets.append(len(template))
            template += bytes(FIELD_TYPES[kind][2])
        self.template = bytes(template)
        self.size = len(template)
        self.offsets = offsets
        self.runs = self._runs()
        self.struct_codes = "".join(_tag_code(_key(i, FIELD_TYPES[t][1])) + FIELD_TYPES[t][3]
                                    for i, t in enumerate(self.types, start=1))
        self.int_columns = [i for i, t in enumerate(self.types) if t in _INT_LIMITS]

    def _runs(self) -> list[tuple[int, int, int, int, str]]:
        """(first field, count, offset, stride, dtype): consecutive fields of one type at a constant stride,
        each filled or read by one strided numpy view."""
        runs: list[list[Any]] = []
        for i, (kind, offset) in enumerate(zip(self.types, self.offsets)):
            last = runs[-1] if runs else None
            if last is not None and last[4] == FIELD_TYPES[kind][4]:
                stride = offset - self.offsets[i - 1]
                if last[1] == 1 or last[3] == stride:
                    last[1] += 1
                    last[3] = stride
                    continue
            runs.append([i, 1, offset, FIELD_TYPES[kind][2], FIELD_TYPES[kind][4]])
        return [tuple(r) for r in runs]  # type: ignore[misc]

    # -- schema -----------------------------------------------------------------------------------

    def descriptor(self, full_name: str) -> bytes:
        """A serialized FileDescriptorSet with one proto3 file defining message ``full_name``."""
        package, message = _split_full_name(full_name)
        fields = b"".join(
            _bytes_field(2, _str_field(1, proto) + _int_field(3, number) + _int_field(4, 1)  # LABEL_OPTIONAL
                         + _int_field(5, FIELD_TYPES[kind][0]) + _str_field(10, real))
            for number, (proto, real, kind) in enumerate(zip(self.proto_names, self.names, self.types), start=1)
        )
        file = (_str_field(1, (package.replace(".", "/") + "/" if package else "") + f"{message}.proto")
                + (_str_field(2, package) if package else b"")
                + _bytes_field(4, _str_field(1, message) + fields)
                + _str_field(12, "proto3"))
        return _bytes_field(1, file)

    def json_schema(self, title: str) -> dict[str, Any]:
        """What a JSON channel of these fields registers: read back by ``Trace.json_schema``."""
        return {"type": "object", "title": title, "properties": {f.name: f.json_schema() for f in self.fields}}

    # -- encoding ---------------------------------------------------------------------------------

    def check_ints(self, rows: np.ndarray) -> None:
        """Integer fields must hold integers in their type's range (a float64 row carries them)."""
        for i in self.int_columns:
            col = rows[:, i]
            lo, hi = _INT_LIMITS[self.types[i]]
            ok = (col == np.trunc(col)) & (col >= lo) & (col < hi + 1)  # NaN compares False; 2**63 is exact
            if not ok.all():
                bad = col[~ok][0].item()
                raise ValueError(f"field {self.names[i]!r} is a {self.types[i]} and cannot hold {bad!r}")

    # -- decoding ---------------------------------------------------------------------------------

    def decode_fixed(self, data: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(rows that have this layout, columns of those rows) from messages of ``self.size`` bytes each."""
        ok = self._matches(data)
        good = data if ok.all() else data[ok]
        columns: dict[str, np.ndarray] = {}
        for first, count, offset, stride, dtype in self.runs:
            values = _run_values(good, offset, stride, count, dtype)
            columns.update(zip(self.names[first:first + count], values))
        return ok, columns

    def _matches(self, data: np.ndarray) -> np.ndarray:
        """Which rows have this layout's tags (and one-byte bools)."""
        if not data.shape[0]:
            return np.zeros(0, bool)
        values = np.zeros(self.size, bool)
        for kind, offset in zip(self.types, self.offsets):
            values[offset:offset + FIELD_TYPES[kind][2]] = True
        template = np.frombuffer(self.template, np.uint8)
        ok = np.all(data[:, ~values] == template[~values], axis=1)
        for kind, offset in zip(self.types, self.offsets):
            if kind == "bool":
                ok &= data[:, offset] <= 1  # a varint bool of one byte; anything else is not this layout
        return ok


_READ_AS = {"<f8": np.float64, "<i4": np.int64, "<i8": np.int64, "?": bool}  # a run's dtype -> its columns'


def _run_values(rows: np.ndarray, offset: int, stride: int, count: int, dtype: str) -> np.ndarray:
    """(count, k) values of a run of fields over k rows of bytes: one strided view (what the writer fills),
    converted in one copy, each field's column a contiguous row of it."""
    k = rows.shape[0]
    if not k:
        return np.zeros((count, 0), _READ_AS[dtype])
    rows = np.ascontiguousarray(rows)
    view = np.ndarray((count, k), dtype, buffer=rows, offset=offset, strides=(stride, rows.strides[0]))
    return view.astype(_READ_AS[dtype], order="C")


def _tag_code(tag: bytes) -> str:
    # One struct item per tag, so that values interleave with tags as every other argument.
    return {1: "B", 2: "H"}.get(len(tag), f"{len(tag)}s")


def _tag_value(tag: bytes) -> int | bytes:
    return tag[0] if len(tag) == 1 else int.from_bytes(tag, "little") if len(tag) == 2 else tag


# --- a registered channel -------------------------------------------------------------------------


class TableChannel:
    """Encodes the MCAP Message records of one table channel: one at a time (struct) or k at once (numpy)."""

    def __init__(self, channel_id: int, layout: TableLayout):
        self.channel_id = channel_id
        self.layout = layout
        self.record_size = RECORD_HEADER_SIZE + layout.size
        self._struct = struct.Struct("<BQHIQQ" + layout.struct_codes)
        self._args: list[Any] = [_MESSAGE_OPCODE, self.record_size - 9, channel_id, 0, 0, 0]
        for number, kind in enumerate(layout.types, start=1):
            self._args += [_tag_value(_key(number, FIELD_TYPES[kind][1])), None]
        header = _RECORD.pack(_MESSAGE_OPCODE, self.record_size - 9, channel_id, 0, 0, 0)
        self._template = np.frombuffer(header + layout.template, np.uint8)
        self._buffers: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[np.ndarray, int, int]]]] = {}

    def record(self, sequence: int, log_time: int, values: Sequence[Any]) -> bytes:
        """One Message record (header and data) for one row of values."""
        layout = self.layout
        if len(values) != len(layout.names):
            raise ValueError(f"a row of this table channel has {len(layout.names)} values, got {len(values)}")
        args = self._args
        args[3], args[4], args[5] = sequence, log_time, log_time
        args[7::2] = values
        for i in layout.int_columns:
            args[7 + 2 * i] = _exact_int(values[i], layout.names[i], layout.types[i])
        try:
            return self._struct.pack(*args)
        except struct.error as exc:
            raise ValueError(f"a row of this table channel cannot be encoded: {exc}") from None

    def records(self, sequence: int, log_times: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """k Message records as a (k, record size) uint8 array, rows (k, fields) of float64. The array is this
        channel's buffer for k rows: valid until the next call (the chunk copies it)."""
        k = rows.shape[0]
        if self.layout.int_columns:
            self.layout.check_ints(rows)
        block, seq, times, runs = self._buffer(k)
        seq[...] = np.arange(sequence, sequence + k, dtype=np.uint32)
        times[...] = log_times[:, None]  # log time and publish time
        for view, first, count in runs:
            view[...] = rows[:, first:first + count]
        return block

    def _buffer(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[np.ndarray, int, int]]]:
        """A (k, record size) block with the tags written, and views of its sequence, times and value runs:
        made once per block size (a run's blocks are mostly one decision long), values overwritten per use."""
        cached = self._buffers.get(k)
        if cached is None:
            if len(self._buffers) >= 4:
                self._buffers.pop(next(iter(self._buffers)))
            size = self.record_size
            block = np.empty((k, size), np.uint8)
            block[...] = self._template
            seq = np.ndarray((k,), "<u4", buffer=block, offset=_SEQ, strides=(size,))
            times = np.ndarray((k, 2), "<u8", buffer=block, offset=_LOG, strides=(size, _PUB - _LOG))
            runs = [(np.ndarray((k, count), dtype, buffer=block, offset=RECORD_HEADER_SIZE + offset,
                                strides=(size, step)), first, count)
                    for first, count, offset, step, dtype in self.layout.runs]
            cached = self._buffers[k] = (block, seq, times, runs)
        return cached


class TableGroup:
    """Encodes the records of several table channels written together, step by step: the k steps of a block
    as one ``(k, width)`` byte array whose row i is step i's record of each channel in order, the bytes k rounds
    of :meth:`TableChannel.record` over the channels give, filled by a few strided numpy assignments for all
    of them (where a block per channel costs a round of numpy calls per channel)."""

    def __init__(self, tables: Sequence[TableChannel]):
        self.tables = tuple(tables)
        self.channel_ids = [t.channel_id for t in self.tables]
        self.sizes = [t.record_size for t in self.tables]
        self.starts = list(itertools.accumulate(self.sizes, initial=0))[:-1]  # each record's offset in a step
        self.ends = [a + n for a, n in zip(self.starts, self.sizes)]
        self.width = sum(self.sizes)
        self.columns = list(itertools.accumulate((len(t.layout.names) for t in self.tables), initial=0))
        self._template = np.concatenate([t._template for t in self.tables]) if self.tables else np.zeros(0, np.uint8)
        self._checked = [(t.layout, self.columns[i], self.columns[i + 1])
                         for i, t in enumerate(self.tables) if t.layout.int_columns]
        self._buffers: dict[int, GroupBuffer] = {}

    def check(self, rows: np.ndarray) -> None:
        """Integer fields must hold integers in their type's range (TableLayout.check_ints of each channel)."""
        for layout, a, b in self._checked:
            layout.check_ints(rows[:, a:b])

    def records(self, sequences: Sequence[int], log_times: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """k steps' records as a (k, width) uint8 array: ``rows`` (k, fields of every channel in order) float64,
        checked (:meth:`check`), ``sequences`` the first sequence number of each channel. Valid until the next
        call (the chunk copies it)."""
        k = rows.shape[0]
        cached = self._buffers.get(k)
        if cached is None:
            if len(self._buffers) >= 8:
                self._buffers.pop(next(iter(self._buffers)))
            cached = self._buffers[k] = self.buffer(k)
        self.fill(cached, 0, sequences, log_times, rows)
        return cached.block

    def buffer(self, k: int) -> GroupBuffer:
        """Room for k steps' records: the tags written, views of every sequence, time and value run (the values
        are overwritten per use, the rest stays)."""
        width = self.width
        block = np.empty((k, width), np.uint8)
        block[...] = self._template
        seqs, times, runs = [], [], []
        for table, start, column in zip(self.tables, self.starts, self.columns):
            seqs.append(np.ndarray((k,), "<u4", buffer=block, offset=start + _SEQ, strides=(width,)))
            times.append(np.ndarray((k, 2), "<u8", buffer=block, offset=start + _LOG, strides=(width, _PUB - _LOG)))
            runs += [(np.ndarray((k, count), dtype, buffer=block, offset=start + RECORD_HEADER_SIZE + offset,
                                 strides=(width, step)), column + first, count)
                     for first, count, offset, step, dtype in table.layout.runs]
        return GroupBuffer(block, seqs, times, runs)

    def fill(self, buffer: GroupBuffer, at: int, sequences: Sequence[int], log_times: np.ndarray,
             rows: np.ndarray) -> None:
        """The records of k steps into rows ``at`` .. ``at + k`` of ``buffer``."""
        k = rows.shape[0]
        stop = at + k
        count = np.arange(k, dtype=np.uint32)
        for view, first in zip(buffer.seqs, sequences):
            np.add(count, np.uint32(first), out=view[at:stop])
        stamps = log_times[:, None]
        for view in buffer.times:
            view[at:stop] = stamps  # log time and publish time
        for view, first, n in buffer.runs:
            view[at:stop] = rows[:, first:first + n]


class GroupBuffer(NamedTuple):
    """Rows of a group's records (TableGroup.buffer) and views of what varies in them."""

    block: np.ndarray
    seqs: list[np.ndarray]
    times: list[np.ndarray]
    runs: list[tuple[np.ndarray, int, int]]


def message_record(channel_id: int, sequence: int, log_time: int, data: bytes) -> bytes:
    """The MCAP Message record of ``data`` (log time = publish time), as mcap's Message.write writes it."""
    return _RECORD.pack(_MESSAGE_OPCODE, 22 + len(data), channel_id, sequence, log_time, log_time) + data


def _exact_int(value: Any, name: str, kind: str) -> int:
    try:
        as_int = int(value)
    except (ValueError, OverflowError):
        raise ValueError(f"field {name!r} is a {kind} and cannot hold {value!r}") from None
    lo, hi = _INT_LIMITS[kind]
    if as_int != value or not lo <= as_int <= hi:
        raise ValueError(f"field {name!r} is a {kind} and cannot hold {value!r}")
    return as_int


# --- reading a schema back ------------------------------------------------------------------------


class DecodedSchema:
    """A table channel's message as its FileDescriptorSet describes it, and how to decode its messages."""

    def __init__(self, fields: Sequence[_Field]):
        self.fields = list(fields)
        self.names = [f.name for f in self.fields]
        self.kinds = [_DECODERS[f.proto_type][0] if f.proto_type in _DECODERS else "skip" for f in self.fields]
        ours = [(f.number == i and f.proto_type in _OUR_TYPES) for i, f in enumerate(self.fields, start=1)]
        # the fast layout applies when the schema is one this module writes: fields 1..n of its types
        self.layout = (TableLayout([TableField(f.name, _OUR_TYPES[f.proto_type]) for f in self.fields])
                       if all(ours) else None)
        self._by_number = {f.number: i for i, f in enumerate(self.fields)}

    def columns(self, messages: Sequence[bytes]) -> dict[str, np.ndarray]:
        """One column per field over all messages: the fixed layout with np.frombuffer where messages have it,
        generic protobuf decoding for the others (fields absent take protobuf's defaults)."""
        k = len(messages)
        fixed, cols = self._fixed_columns(messages)
        if k and fixed.all():  # the common case, every message in the layout: its columns are the table
            return cols
        out = {name: np.zeros(k, _COLUMN_DTYPES[kind]) for name, kind in zip(self.names, self.kinds)
               if kind != "skip"}
        where = np.flatnonzero(fixed)
        for name, col in cols.items():
            out[name][where] = col
        for i in np.flatnonzero(~fixed):
            for name, value in self.decode(messages[i]).items():
                out[name][i] = value
        return out

    def _fixed_columns(self, messages: Sequence[bytes]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(which messages have the fixed layout, the columns of those): one np.frombuffer over them all."""
        k, layout = len(messages), self.layout
        if layout is None or not k:
            return np.zeros(k, bool), {}
        fixed = np.fromiter(map(len, messages), np.int64, k) == layout.size
        if not fixed.any():
            return fixed, {}
        blob = b"".join(messages if fixed.all() else itertools.compress(messages, fixed.tolist()))
        ok, cols = layout.decode_fixed(np.frombuffer(blob, np.uint8).reshape(-1, layout.size))
        fixed[np.flatnonzero(fixed)[~ok]] = False  # the right size but not the layout's tags: decoded generically
        return fixed, cols

    def decode(self, data: bytes) -> dict[str, Any]:
        """One message, generically: every known scalar field, absent ones at their defaults."""
        values = {name: _DEFAULTS[kind] for name, kind in zip(self.names, self.kinds) if kind != "skip"}
        for number, wire, raw in _wire_fields(data):
            i = self._by_number.get(number)
            if i is None or self.kinds[i] == "skip" or wire == 2:
                continue  # unknown fields and packed repeated ones are not columns
            values[self.names[i]] = _DECODERS[self.fields[i].proto_type][1](raw)
        return values


def decode_descriptor(data: bytes, full_name: str) -> DecodedSchema:
    """The message ``full_name`` of a serialized FileDescriptorSet (else its first message)."""
    found: list[tuple[str, list[_Field]]] = []
    for number, _, file in _wire_fields(data):
        if number != 1:
            continue
        package, messages = "", []
        for fnum, _, value in _wire_fields(file):
            if fnum == 2:
                package = value.decode()
            elif fnum == 4:
                messages.append(value)
        for message in messages:
            name, fields = _message_fields(message)
            found.append((f"{package}.{name}" if package else name, fields))
    if not found:
        raise ValueError("the FileDescriptorSet defines no message")
    fields = next((f for n, f in found if n == full_name), found[0][1])
    return DecodedSchema(fields)


def _message_fields(message: bytes) -> tuple[str, list[_Field]]:
    name, fields = "", []
    for number, _, value in _wire_fields(message):
        if number == 1:
            name = value.decode()
        elif number == 2:
            attrs: dict[int, Any] = {}
            for fnum, _, fvalue in _wire_fields(value):
                attrs[fnum] = fvalue
            if attrs.get(4) == 3:  # LABEL_REPEATED: not a scalar column
                continue
            real = attrs.get(10) or attrs.get(1) or b""
            fields.append(_Field(real.decode(), int(attrs.get(3, 0)), int(attrs.get(5, 0))))
    return name, fields


# --- the MCAP writer with block appends -----------------------------------------------------------

_INTERNALS = ("_Writer__chunk_builder", "_Writer__statistics", "_Writer__chunk_size", "_Writer__flush",
              "_Writer__stream", "_Writer__record_builder", "_Writer__chunk_indices", "_Writer__index_types",
              "_Writer__compression", "_Writer__enable_crcs", "_Writer__maybe_finalize_chunk",
              "_Writer__finalize_chunk")


@functools.cache
def bulk_supported() -> bool:
    """Whether this mcap's Writer has the internals BulkWriter replaces (those of mcap 1.6)."""
    probe = Writer.__new__(Writer)
    try:
        Writer.__init__(probe, _NullStream(), compression=CompressionType.NONE)
    except Exception:
        return False
    return all(hasattr(probe, name) for name in _INTERNALS)


class _NullStream:
    def write(self, data: bytes) -> int:
        return len(data)

    def tell(self) -> int:
        return 0


class _MessageIndex:
    """The message index of one channel in the chunk being filled: (log time, offset) pairs, single records'
    in lists and blocks' as arrays, kept in the order they came."""

    def __init__(self, channel_id: int):
        self.channel_id = channel_id
        self.times: list[int] = []  # single records since the last block
        self.offsets: list[int] = []
        self._segments: list[np.ndarray] = []  # (n, 2) uint64 arrays

    def add_block(self, log_times: np.ndarray, first: int, k: int, record_size: int) -> None:
        self._settle()
        entries = np.empty((k, 2), np.uint64)
        entries[:, 0] = log_times
        entries[:, 1] = np.arange(first, first + k * record_size, record_size, dtype=np.uint64)
        self._segments.append(entries)

    def _settle(self) -> None:
        if self.times:
            self._segments.append(np.array([self.times, self.offsets], np.uint64).T)
            self.times, self.offsets = [], []

    def write(self, stream: RecordBuilder) -> None:
        self._settle()
        entries = np.concatenate(self._segments).astype("<u8", copy=False) if self._segments else np.empty(0)
        n = len(entries)
        stream.write(struct.pack("<BQHI", _MESSAGE_INDEX_OPCODE, 6 + 16 * n, self.channel_id, 16 * n))
        stream.write(np.ascontiguousarray(entries).tobytes())


class _ChunkBuilder:
    """What mcap's ChunkBuilder does, with whole records appended in one go, into one buffer kept for every
    chunk of the file (a fresh megabyte a chunk costs its page faults, in every copy made of it)."""

    def __init__(self) -> None:
        self._data = bytearray(64 * 1024)
        self._used = 0
        self._view: memoryview | None = None  # what end() handed out, until reset()
        self.message_indices: dict[int, _MessageIndex] = {}
        self.message_start_time = 0
        self.message_end_time = 0
        self.num_messages = 0

    @property
    def count(self) -> int:
        return self._used

    def _append(self, data: Any) -> None:
        start = self._used
        stop = start + len(data)  # bytes (a memoryview's are cast to "B")
        if stop > len(self._data):
            self._grow(stop)
        self._data[start:stop] = data
        self._used = stop

    def _grow(self, size: int) -> None:
        self._release()
        self._data.extend(bytes(max(size, 2 * len(self._data)) - len(self._data)))

    def _release(self) -> None:
        if self._view is not None:
            self._view.release()
            self._view = None

    def end(self) -> memoryview:
        """The chunk's records: a view of the buffer, valid until reset() (compress and checksum it first)."""
        self._release()
        self._view = memoryview(self._data)[:self._used]
        return self._view

    def reset(self) -> None:
        self._release()
        self._used = 0
        self.message_indices = {}
        self.message_start_time = self.message_end_time = self.num_messages = 0

    def add_channel(self, channel: Channel) -> None:
        self._add_other(channel)

    def add_schema(self, schema: Schema) -> None:
        self._add_other(schema)

    def _add_other(self, record: Channel | Schema) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self._append(builder.end())

    def add_message(self, message: Any) -> None:
        data = message.data
        header = _RECORD.pack(_MESSAGE_OPCODE, 22 + len(data), message.channel_id, message.sequence,
                              message.log_time, message.publish_time)
        self.add_record(message.channel_id, message.log_time, header + data)  # Message.write's bytes

    def add_record(self, channel_id: int, log_time: int, record: bytes) -> None:
        """One record: add_records of one, without its sequence handling (the per-step path)."""
        if self.num_messages == 0 or log_time < self.message_start_time:
            self.message_start_time = log_time
        if log_time > self.message_end_time:
            self.message_end_time = log_time
        index = self.message_indices.get(channel_id)
        if index is None:
            index = self.message_indices[channel_id] = _MessageIndex(channel_id)
        index.times.append(log_time)
        index.offsets.append(self._used)
        self.num_messages += 1
        self._append(record)

    def add_records(self, channel_id: int, log_times: np.ndarray, records: Any, record_size: int, lo: int,
                    hi: int) -> None:
        """Append len(log_times) records of record_size bytes each (one buffer) of one channel, their log
        times (uint64) from lo to hi."""
        k = len(log_times)
        self.message_start_time = lo if self.num_messages == 0 else min(self.message_start_time, lo)
        self.message_end_time = max(self.message_end_time, hi)
        index = self.message_indices.get(channel_id)
        if index is None:
            index = self.message_indices[channel_id] = _MessageIndex(channel_id)
        index.add_block(log_times, self._used, k, record_size)
        self.num_messages += k
        self._append(records)

    def add_group_records(self, group: TableGroup, log_times: np.ndarray, flat: memoryview, start: int, stop: int,
                          bounds: tuple[int, int] | None) -> None:
        """Append the records in bytes ``start`` .. ``stop`` (record boundaries) of a group's block (``flat``, its
        steps ``group.width`` bytes each, log times ``log_times``); ``bounds``: their (min, max) log time."""
        width, base = group.width, self._used
        first_step, last_step = start // width, (stop - 1) // width
        if bounds is None:
            part = log_times[first_step:last_step + 1]
            bounds = (int(part.min()), int(part.max()))
        lo, hi = bounds
        self.message_start_time = lo if self.num_messages == 0 else min(self.message_start_time, lo)
        self.message_end_time = max(self.message_end_time, hi)
        first = group.starts.index(start % width)  # indexes in the order the piece's records come
        for channel_id, offset in itertools.chain(zip(group.channel_ids[first:], group.starts[first:]),
                                                  zip(group.channel_ids[:first], group.starts[:first])):
            i0 = -((offset - start) // width)  # the first step whose record of this channel starts at or after start
            i1 = -((offset - stop) // width)
            if i1 <= i0:
                continue
            index = self.message_indices.get(channel_id)
            if index is None:
                index = self.message_indices[channel_id] = _MessageIndex(channel_id)
            index.add_block(log_times[i0:i1], base + i0 * width + offset - start, i1 - i0, width)
            self.num_messages += i1 - i0
        self._append(flat[start:stop])


class BulkWriter(Writer):
    """mcap's Writer, with Message records of a channel appended in blocks (:meth:`add_records`) and chunks
    compressed with zstd at ``zstd_level`` (mcap's is 3). Otherwise the file is what Writer writes, byte for
    byte (at level 3, the same file)."""

    def __init__(self, output: IO[bytes], *, chunk_size: int, compression: CompressionType,
                 zstd_level: int = 3) -> None:
        super().__init__(output, chunk_size=chunk_size, compression=compression)
        self._builder = _ChunkBuilder()
        self._Writer__chunk_builder = self._builder
        self._stats = self._Writer__statistics
        self._limit = self._Writer__chunk_size
        self._zstd = None
        if compression == CompressionType.ZSTD:
            import zstandard

            self._zstd = zstandard.ZstdCompressor(level=zstd_level)

    def add_record(self, channel_id: int, log_time: int, record: bytes) -> None:
        """One complete Message record (header and data) of ``channel_id``."""
        self._count(channel_id, 1, log_time, log_time)
        builder = self._builder
        builder.add_record(channel_id, log_time, record)
        if builder.count > self._limit:  # Writer.__maybe_finalize_chunk, inline on the per-step path
            self._Writer__finalize_chunk()

    def add_records(self, channel_id: int, log_times: np.ndarray, block: np.ndarray, lo: int, hi: int) -> None:
        """k complete Message records, rows of ``block`` (k, record size), log times from ``lo`` to ``hi``, split
        over chunks exactly where k add_message calls would close them (a chunk closes after the record that
        takes it past chunk_size)."""
        k, size = block.shape
        if not k:
            return
        self._count(channel_id, k, lo, hi)
        builder, done = self._builder, 0
        while done < k:
            room = self._limit - builder.count
            n = min(k - done, room // size + 1 if room >= 0 else 1)
            part = log_times[done:done + n]
            bounds = (lo, hi) if n == k else (int(part.min()), int(part.max()))
            builder.add_records(channel_id, part, memoryview(block[done:done + n]).cast("B"), size, *bounds)
            done += n
            if builder.count > self._limit:  # Writer.__maybe_finalize_chunk
                self._Writer__finalize_chunk()

    def add_group_records(self, group: TableGroup, log_times: np.ndarray, block: np.ndarray, lo: int,
                          hi: int) -> None:
        """k steps of ``group``'s channels, rows of ``block`` (k, group.width), each row a record of every channel
        in turn, log times (k,) from ``lo`` to ``hi``: split over chunks exactly where add_message of each record
        in that order would close them (after the record that takes a chunk past chunk_size)."""
        k, width = block.shape
        if not k:
            return
        for channel_id in group.channel_ids:
            self._count(channel_id, k, lo, hi)
        flat = memoryview(block).cast("B")
        builder, total, start = self._builder, k * width, 0
        while start < total:
            # the first record ending past it closes the chunk (the first one, where the chunk is past its size)
            threshold = start + max(self._limit - builder.count, 0)
            step, rest = divmod(threshold, width)
            stop = total if step >= k else step * width + next(e for e in group.ends if e > rest)
            builder.add_group_records(group, log_times, flat, start, min(stop, total), (lo, hi) if start == 0
                                      and stop >= total else None)
            start = min(stop, total)
            if builder.count > self._limit:  # Writer.__maybe_finalize_chunk
                self._Writer__finalize_chunk()

    def _count(self, channel_id: int, k: int, lo: int, hi: int) -> None:
        stats = self._stats
        if stats.message_count == 0 or lo < stats.message_start_time:
            stats.message_start_time = lo
        if hi > stats.message_end_time:
            stats.message_end_time = hi
        stats.channel_message_counts[channel_id] += k
        stats.message_count += k

    # Writer's private __finalize_chunk, overridden by its mangled name: the one place chunks are written
    def _Writer__finalize_chunk(self) -> None:
        builder = self._builder
        if builder.num_messages == 0:
            return
        self._stats.chunk_count += 1
        data = builder.end()
        compression, compressed = self._compress(data)
        chunk = Chunk(compression=compression, data=compressed, message_start_time=builder.message_start_time,
                      message_end_time=builder.message_end_time,
                      uncompressed_crc=zlib.crc32(data) if self._Writer__enable_crcs else 0,
                      uncompressed_size=len(data))
        records, stream = self._Writer__record_builder, self._Writer__stream
        self._Writer__flush()
        chunk_start = stream.tell()
        if getattr(self, "_Writer__enable_data_crcs", False):  # the data section's CRC sees every byte
            chunk.write(records)
            chunk_length = records.count
            self._Writer__flush()
        else:  # Chunk.write's bytes, the compressed records straight to the file (no copy through the builder)
            name = compression.encode()
            head = _CHUNK_HEAD.pack(_CHUNK_OPCODE, 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed),
                                    chunk.message_start_time, chunk.message_end_time, chunk.uncompressed_size,
                                    chunk.uncompressed_crc, len(name)) + name + struct.pack("<Q", len(compressed))
            stream.write(head)
            stream.write(compressed)
            chunk_length = len(head) + len(compressed)
        index = ChunkIndex(message_start_time=chunk.message_start_time, message_end_time=chunk.message_end_time,
                           chunk_start_offset=chunk_start, chunk_length=chunk_length, message_index_offsets={},
                           message_index_length=0, compression=compression, compressed_size=len(compressed),
                           uncompressed_size=len(data))
        index_start = stream.tell()
        if self._Writer__index_types & IndexType.MESSAGE:
            for channel_id, message_index in builder.message_indices.items():
                index.message_index_offsets[channel_id] = index_start + records.count
                message_index.write(records)
        index.message_index_length = records.count
        self._Writer__flush()
        self._Writer__chunk_indices.append(index)
        builder.reset()

    def _compress(self, data: bytes) -> tuple[str, bytes]:
        kind = self._Writer__compression
        if kind == CompressionType.ZSTD:
            return "zstd", self._zstd.compress(data)  # type: ignore[union-attr]
        if kind == CompressionType.LZ4:
            import lz4.frame

            return "lz4", lz4.frame.compress(data)
        return "", data


def layout_of(fields: Sequence[TableField] | Sequence[Mapping[str, str]]) -> TableLayout:
    """A layout from TableFields (or dicts of their attributes, as a pipe may carry them)."""
    return TableLayout([f if isinstance(f, TableField) else TableField(**f) for f in fields])
