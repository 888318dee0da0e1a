"""MCAP traces: the one file every run, training run and report reads or writes.

Layout of a trace (what a run records in it: README.md, "Scenarios and partner FMUs"):

* Messages are JSON (message encoding ``json``, schema encoding ``jsonschema``), serialized
  deterministically, so two runs with the same inputs give byte-identical message data; the per-step FMU
  channels and the scene are protobuf (below), just as deterministic.
* Table channels (``add_table_channel``: a component's outputs when they are all scalar Real, Integer and
  Boolean, ``/fmu/<component>``) are protobuf instead (message and schema encoding ``protobuf``, which
  Foxglove reads): the schema is a FileDescriptorSet of message ``seaair.fmu.<Model>``, every field always
  written, so every message of a channel has one fixed byte layout and k rows are written at once
  (``write_rows``; orchestrator/trace_tables.py); a run's components are written together, step by step
  (``write_table_rows``: step i's message of each in turn, what ``write_row`` of each writes, encoded for all
  of them in one go and held back until about half a chunk of steps is there). Field names are the FMU's
  names made identifiers (``probe[1].T`` -> ``probe_1__T``) with the real name as the field's ``json_name``;
  the real names, types, descriptions and units are also in the channel's metadata, ``seaair.jsonschema``:
  the JSON Schema the channel would have as JSON, which :meth:`Trace.json_schema` returns. Readers give the
  same Python values for both encodings (dicts by the FMU's names; Integer as int, Boolean as bool); NaN and
  inf, which JSON writes as null, stay NaN and inf in protobuf. Traces written before table channels read as
  they always did.
* The scene (``/scene``: ``scene_update``, ``vehicle_scene``, ``posed_scene``) is ``foxglove.SceneUpdate`` in
  protobuf, Foxglove's own schema (orchestrator/foxglove_proto.py: its FileDescriptorSet, as
  foxglove-sdk's .proto files define it); every field written, so a scene of the same vehicles has one
  layout, and a run's scenes are encoded a few dozen at a time. Read back, its messages are the dicts the
  JSON form has (timestamps ``{"sec", "nsec"}``); traces with JSON scenes (before) read as they always did.
* Log time = publish time = ``start_time_ns`` + simulation time in ns. The start time is a fixed UTC
  default (2026-01-01), or the scenario's, so traces are reproducible and Foxglove shows a real date.
* Anything non-deterministic (wall clock, status) goes into metadata only: the ``seaair.run`` record,
  written on close. ``seaair.trace`` (written first) holds the time base the reader needs.
* Events go to ``/events`` as ``foxglove.Log`` (for Foxglove's Log panel) and, with their structured
  fields, to ``/events/detail`` as ``seaair.Event`` (for reports); the Log schema has no room for fields.
* Chunked, indexed, with a summary section (the mcap Writer's defaults), so readers can seek. Chunks are
  compressed with zstd at ``ZSTD_LEVEL`` (mcap's own level 3 where this mcap's Writer internals are not the
  ones trace_tables.BulkWriter replaces: then messages go through ``Writer.add_message`` one by one).
  Messages held back (steps, scenes) are written by :meth:`TraceWriter.flush` and on close, so a finished
  trace, a supervised run's included, has all of them; a process killed hard loses them with the chunk
  being filled (about a chunk and a half of steps at most, as against a chunk).

A trace is written to a hidden sibling (``.NAME.mcap.partial-<pid>``) and renamed onto its path only
when it is finished (with an error status too: a finished trace recording an FMU failure is a result), so
a run that cannot write or finish it (a full disk) never destroys the trace that was there before. A process
that dies hard while writing (SIGKILL, a segfault) leaves its partial file behind; a supervising process can
finish or rename it (:func:`partial_trace_path` names it).

A trace cut short (that partial file of a crashed or killed writer) lacks its summary; :func:`read_trace`
then reads it as a stream, keeps every complete chunk, and reports ``complete=False`` with the reason. A
finished trace's messages are read straight from the chunks its summary indexes (each CRC checked), with
mcap's reader taking over wherever that read meets anything else (a damaged chunk included).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import functools
import io
import json
import math
import operator
import os
import re
import struct
import time
import warnings
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, ChunkIndex, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from .foxglove_proto import SCENE_UPDATE
from .foxglove_proto import descriptor_set as proto_descriptor_set
from .foxglove_proto import encode as encode_proto
from .foxglove_proto import schema_of as proto_schema_of
from .foxglove_schemas import (
    FOXGLOVE_SCHEMAS,
    LINE_LOOP,
    LINE_STRIP,
    LOG_LEVELS,
    LOG_SCHEMA,
)
from .trace_tables import (
    RECORD_HEADER_SIZE,
    BulkWriter,
    TableChannel,
    TableField,
    TableGroup,
    _varint,
    bulk_supported,
    decode_descriptor,
    layout_of,
    message_record,
)

__all__ = [
    "DEFAULT_START_TIME_NS",
    "EVENTS_DETAIL_TOPIC",
    "EVENTS_TOPIC",
    "EVENT_SCHEMA",
    "SCHEMAS",
    "SCENE_TOPIC",
    "TABLE_SCHEMA_KEY",
    "TableField",
    "Trace",
    "TraceError",
    "TraceWriter",
    "Vehicle",
    "VehicleScene",
    "canonical_json",
    "format_time_ns",
    "parse_start_time",
    "partial_trace_path",
    "polyline_entity",
    "read_trace",
    "scene_update_payload",
    "sim_time_ns",
    "sim_times_ns",
    "vehicle_entity",
]

# 2026-01-01T00:00:00Z: fixed so that traces are reproducible and do not show 1970 in Foxglove.
DEFAULT_START_TIME_NS = 1_767_225_600 * 1_000_000_000

EVENTS_TOPIC = "/events"
EVENTS_DETAIL_TOPIC = "/events/detail"
SCENE_TOPIC = "/scene"
MAP_FRAME = "map"

TRACE_METADATA = "seaair.trace"  # time base and format, written when the trace opens
RUN_METADATA = "seaair.run"  # wall clock and status, written when it closes
_RESERVED_METADATA = (TRACE_METADATA, RUN_METADATA)
FORMAT_VERSION = "1"
# channel metadata of a table (protobuf) channel: the JSON Schema a JSON channel of it would have (units, text)
TABLE_SCHEMA_KEY = "seaair.jsonschema"
_BULK = True  # False: table records go through Writer.add_message one by one (what a test compares with)
# zstd level of chunks. On a mission trace's chunks (bench/trace_cost.py: FMU doubles, scene JSON) level -2
# takes 1.7 ms/MB to 0.48 of the size, -1 1.9 ms/MB to 0.50, 1 2.4 ms/MB to 0.52, mcap's default 3 5.7 ms/MB
# to 0.41, lz4 1.4 ms/MB to 0.56: at ~1 kB a step, -2 keeps compression under 2 us a step.
ZSTD_LEVEL = -2

EVENT_SCHEMA: dict[str, Any] = {
    "title": "seaair.Event",
    "description": "A run event with its structured fields (mirrors the foxglove.Log message on /events)",
    "type": "object",
    "properties": {
        "time": {"type": "number", "description": "Simulation time [s]"},
        "name": {"type": "string", "description": "Event name, e.g. 'run.error'"},
        "level": {"type": "string", "enum": ["debug", "info", "warning", "error", "fatal"]},
        "message": {"type": "string", "description": "Human-readable message"},
        "fields": {"type": "object", "description": "Structured, JSON-serializable details"},
    },
    "required": ["time", "name", "level", "message", "fields"],
}

_LEVEL_ALIASES = {"warn": "warning", "critical": "fatal"}
_LEVEL_NAMES = {value: name for name, value in LOG_LEVELS.items()}


class TraceError(Exception):
    """A trace cannot be written or read as asked; the message says which file and why."""


# --- time base ------------------------------------------------------------------------------------

_ISO_RE = re.compile(
    r"^(?P<date>\d{4}-\d{2}-\d{2})[T ](?P<time>\d{2}:\d{2}(?::\d{2})?)(?:\.(?P<frac>\d{1,9}))?"
    r"(?P<tz>Z|[+-]\d{2}:?\d{2})?$"
)
_EPOCH = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)


def parse_start_time(text: str) -> int:
    """Parse an ISO 8601 UTC timestamp (``"2026-03-01T00:00:00Z"``, fractions to ns) into Unix ns.

    Integer arithmetic throughout, so the result is exact. A timestamp without a zone is taken as UTC,
    since scenarios give UTC start times.
    """
    match = _ISO_RE.match(text.strip())
    if match is None:
        raise ValueError(f"start time {text!r} is not an ISO 8601 timestamp like '2026-01-01T00:00:00Z'")
    tz = match["tz"] or "Z"
    tz = "+00:00" if tz == "Z" else (tz if ":" in tz else f"{tz[:3]}:{tz[3:]}")
    clock = match["time"] if match["time"].count(":") == 2 else match["time"] + ":00"
    try:
        moment = _dt.datetime.fromisoformat(f"{match['date']}T{clock}{tz}")
    except ValueError as exc:
        raise ValueError(f"start time {text!r} is not a valid date and time: {exc}") from None
    delta = moment - _EPOCH
    seconds = delta.days * 86_400 + delta.seconds
    frac_ns = int((match["frac"] or "0").ljust(9, "0"))
    ns = seconds * 1_000_000_000 + frac_ns
    if ns < 0:
        raise ValueError(f"start time {text!r} is before 1970, which MCAP log times cannot express")
    return ns


def format_time_ns(ns: int) -> str:
    """Unix ns as an ISO 8601 UTC string with ns precision (for metadata a person reads)."""
    seconds, frac = divmod(ns, 1_000_000_000)
    moment = _EPOCH + _dt.timedelta(seconds=seconds)
    return moment.strftime("%Y-%m-%dT%H:%M:%S") + (f".{frac:09d}" if frac else "") + "Z"


def sim_time_ns(sim_time_s: float | int) -> int:
    """Simulation time in s -> integer ns, rounded to the nearest ns (so 0.1 * 3 gives 300000000).

    Prefer integer ticks where the caller has them: ``TraceWriter.write_ns(topic, k * step_ns, ...)``.
    """
    if isinstance(sim_time_s, (int, np.integer)) and not isinstance(sim_time_s, bool):
        return int(sim_time_s) * 1_000_000_000
    value = float(sim_time_s)
    if not math.isfinite(value):
        raise ValueError(f"simulation time must be finite, got {sim_time_s!r}")
    return round(value * 1e9)


def sim_times_ns(sim_times_s: np.ndarray | Sequence[float]) -> np.ndarray:
    """:func:`sim_time_ns` of every element, as int64: the same rounding (np.round rounds half to even, as
    round does, on the same float64 product), so a block of rows gets the log times one row at a time would."""
    times = np.asarray(sim_times_s)
    if times.dtype.kind in "iu":
        if times.size and (times.max() > _MAX_WHOLE_S or times.min() < -_MAX_WHOLE_S):
            raise ValueError("a simulation time is too large for integer ns")
        return times.astype(np.int64) * 1_000_000_000
    times = times.astype(np.float64, copy=False)
    scaled = np.round(times * 1e9)
    if not (np.abs(scaled) < 2.0**63).all():  # NaN and inf fail it too
        if not np.all(np.isfinite(times)):
            raise ValueError(f"simulation times must be finite, got {times[~np.isfinite(times)][0].item()!r}")
        raise ValueError("a simulation time is too large for integer ns")
    return scaled.astype(np.int64)


_MAX_WHOLE_S = (2**63 - 1) // 1_000_000_000


# --- deterministic JSON ---------------------------------------------------------------------------


def _jsonable(obj: Any, where: str = "payload") -> Any:
    """Plain JSON types only: NaN/inf become None (JSON has no NaN), numpy becomes Python."""
    try:
        return _clean(obj)
    except _NotJson as exc:
        raise TypeError(exc.message(where)) from None


class _NotJson(Exception):
    """A value or key JSON cannot hold; `path` is filled in on the way out, so the common case builds none."""

    def __init__(self, what: str) -> None:
        self.what = what
        self.path: list[str] = []

    def message(self, where: str) -> str:
        return f"{where}{''.join(reversed(self.path))} has {self.what}"


def _clean(obj: Any) -> Any:
    # Exact types first: a scene or an agent step is thousands of plain floats, str and dicts.
    kind = type(obj)
    if kind is float:
        return obj if math.isfinite(obj) else None
    if kind is str or kind is bool or kind is int or obj is None:
        return obj
    if kind is dict or isinstance(obj, Mapping):
        return _clean_mapping(obj)
    if kind is list or kind is tuple:
        return _clean_items(obj)
    return _clean_other(obj)


def _clean_mapping(obj: Mapping[Any, Any]) -> dict[str, Any]:
    out = {}
    for key, value in obj.items():
        if type(key) is not str:
            if isinstance(key, (bool, np.bool_)) or not isinstance(key, (str, int, np.integer)):
                raise _NotJson(f"a key {key!r} of type {type(key).__name__}; keys must be str")
            key = str(key)
        try:
            out[key] = _clean(value)
        except _NotJson as exc:
            exc.path.append(f".{key}")
            raise
    return out


def _clean_items(obj: Sequence[Any]) -> list[Any]:
    if all(type(value) is float for value in obj) and math.isfinite(sum(obj)):
        return list(obj)  # plain finite floats (an observation): as they are (a sum is NaN or inf where one is)
    out = []
    for i, value in enumerate(obj):
        try:
            out.append(_clean(value))
        except _NotJson as exc:
            exc.path.append(f"[{i}]")
            raise
    return out


def _clean_other(obj: Any) -> Any:
    if isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return int(obj)  # also flattens int subclasses (IntEnum) to plain int
    if isinstance(obj, float):
        return float(obj) if math.isfinite(obj) else None  # float(): np.float64 is a float subclass
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    if isinstance(obj, (list, tuple)):
        return _clean_items(obj)
    raise _NotJson(f"a value of type {type(obj).__name__}, which is not JSON-serializable")


def canonical_json(payload: Any) -> bytes:
    """The one serialization of a payload: sorted keys, no spaces, no NaN, numpy converted."""
    return json.dumps(_jsonable(payload), sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def _metadata_record(name: str, data: Mapping[str, Any]) -> dict[str, str]:
    # MCAP metadata is str -> str; other values are stored as canonical JSON text.
    record: dict[str, str] = {}
    for key, value in data.items():
        if not isinstance(key, str):
            raise TypeError(f"metadata {name!r} has a non-str key {key!r}")
        record[key] = value if isinstance(value, str) else canonical_json(value).decode()
    return record


def _pick_compression() -> CompressionType:
    # The mcap package decompresses whatever it can import; use the best codec present, else none.
    try:
        import zstandard  # noqa: F401

        return CompressionType.ZSTD
    except ImportError:
        pass
    try:
        import lz4.frame  # noqa: F401

        return CompressionType.LZ4
    except ImportError:
        return CompressionType.NONE


def _mcap_writer(stream: Any, chunk_size: int) -> Writer:
    """The block-appending writer where this mcap allows it, else mcap's own (same messages, one at a time)."""
    compression = _pick_compression()
    if _BULK and bulk_supported():
        return BulkWriter(stream, chunk_size=chunk_size, compression=compression, zstd_level=ZSTD_LEVEL)
    return Writer(stream, chunk_size=chunk_size, compression=compression)


def _int_ns(sim_ns: Any) -> int:
    if isinstance(sim_ns, (bool, np.bool_)) or not isinstance(sim_ns, (int, np.integer)):
        raise TypeError(f"sim_ns must be an int number of ns, got {sim_ns!r}; use write() for seconds")
    return int(sim_ns)


_ROW_BY_ROW = 2  # write_rows of at most this many rows encodes them one by one


def _foxglove_time(ns: int) -> dict[str, int]:
    sec, nsec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _normalize_level(level: str | int) -> str:
    if isinstance(level, int) and not isinstance(level, bool):
        if level not in _LEVEL_NAMES or level == 0:
            raise ValueError(f"event level {level} is not 1..5 (DEBUG, INFO, WARNING, ERROR, FATAL)")
        return _LEVEL_NAMES[level]
    name = str(level).lower()
    name = _LEVEL_ALIASES.get(name, name)
    if name not in LOG_LEVELS or name == "unknown":
        raise ValueError(f"event level {level!r} is not one of debug, info, warning, error, fatal")
    return name


# --- writer ---------------------------------------------------------------------------------------


def partial_trace_path(path: str | Path, pid: int | None = None) -> Path:
    """Where the process `pid` (default: this one) writes the trace for `path` until it is finished."""
    path = Path(path)
    return path.with_name(f".{path.name}.partial-{os.getpid() if pid is None else pid}")


class TraceWriter:
    """Writes one MCAP trace. Use as a context manager so that any exit finishes the file::

        with TraceWriter(path, metadata={"seaair.scenario": {...}}) as trace:
            trace.add_channel("/usv_0/state", "seaair.UsvState", schema)
            trace.write("/usv_0/state", t, {"x": x, "y": y})

    An exception (KeyboardInterrupt included) leaving the block is recorded as an error event at the
    last simulation time written, the file is finished, and the exception propagates.

    ``decimate={"/topic": n}`` keeps every n-th message of that topic (the first one kept); events are
    never decimated. ``chunk_size`` bounds what a crash can lose: the chunk being filled, and the steps
    (half a chunk at most) and scenes (_HELD_SCENES) held back to be encoded together.

    ``path`` is the final path; the file is written beside it (``partial_path``) and renamed onto it when
    finished. If a write or finishing fails (a full disk), the partial file is removed, whatever was at
    ``path`` before is kept, and the OSError (naming ``path``) propagates.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        start_time_ns: int = DEFAULT_START_TIME_NS,
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        attachments: Sequence[tuple[str, bytes, str]] | None = None,
        decimate: Mapping[str, int] | None = None,
        chunk_size: int = 1024 * 1024,
    ) -> None:
        if isinstance(start_time_ns, bool) or not isinstance(start_time_ns, (int, np.integer)):
            raise TypeError(f"start_time_ns must be an int of Unix ns, got {start_time_ns!r}")
        if start_time_ns < 0:
            raise ValueError(f"start_time_ns must be >= 0, got {start_time_ns}")
        self.path = Path(path)
        self.start_time_ns = int(start_time_ns)
        self._decimate: dict[str, int] = {}
        for topic, every in (decimate or {}).items():
            if topic in (EVENTS_TOPIC, EVENTS_DETAIL_TOPIC):
                raise ValueError(f"{topic} is never decimated: every event must reach the trace")
            if isinstance(every, bool) or not isinstance(every, int) or every < 1:
                raise ValueError(f"decimate[{topic!r}] must be an int >= 1, got {every!r}")
            self._decimate[topic] = every
        for name in metadata or {}:
            if name in _RESERVED_METADATA:
                raise ValueError(f"metadata name {name!r} is reserved for the trace writer")

        self._wall_start_ns = time.time_ns()
        self._mono_start = time.monotonic()
        self._channels: dict[str, tuple[int, str, bytes]] = {}  # topic -> (channel id, schema name, data)
        self._tables: dict[str, tuple[TableChannel, bytes]] = {}  # table topic -> (encoder, its JSON Schema)
        self._groups: dict[tuple[str, ...], TableGroup] = {}  # topics written together -> their encoder
        self._proto: dict[str, str] = {}  # protobuf topic of a Foxglove schema (the scene) -> its message
        self._pending: _Pending | None = None  # steps write_table_rows holds back
        self._held: dict[str, _HeldScenes] = {}  # scenes posed_scene holds back, by topic
        self._chunk_size = chunk_size
        self._schema_ids: dict[tuple[str, str, bytes], int] = {}
        self._seen: dict[str, int] = {}  # messages offered per topic, for decimation
        self._written: dict[str, int] = {}
        self._last_sim_ns = 0
        self._finished = False

        self.partial_path = partial_trace_path(self.path)
        try:
            self._stream = open(self.partial_path, "wb")  # closed in _finish()
        except OSError as exc:
            exc.filename = str(self.path)  # the file asked for, not the temporary name
            raise
        try:
            self._writer = _mcap_writer(self._stream, chunk_size)
            self._writer.start(profile="", library=f"seaair.trace/{FORMAT_VERSION}; {LIBRARY_IDENTIFIER}")
            # Written first, outside chunks, so that even a truncated trace keeps its time base.
            self._writer.add_metadata(
                TRACE_METADATA,
                {
                    "format_version": FORMAT_VERSION,
                    "start_time_ns": str(self.start_time_ns),
                    "start_time_utc": format_time_ns(self.start_time_ns),
                    "time_base": "log_time = publish_time = start_time_ns + simulation time in ns",
                    "decimate": canonical_json(self._decimate).decode(),
                },
            )
            for name, data in (metadata or {}).items():
                self.add_metadata(name, data)
            for name, data, media_type in attachments or ():
                self.add_attachment(name, data, media_type)
            self.add_channel(EVENTS_TOPIC, "foxglove.Log", LOG_SCHEMA)
            self.add_channel(EVENTS_DETAIL_TOPIC, "seaair.Event", EVENT_SCHEMA)
        except BaseException:
            self._stream.close()
            self.partial_path.unlink(missing_ok=True)
            raise

    # -- setup ------------------------------------------------------------------------------------

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add a metadata record (str -> str; other values are stored as canonical JSON text)."""
        self._check_open()
        self._io(self._writer.add_metadata, name, _metadata_record(name, data))

    def add_attachment(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        """Attach a file (scenario, system file). Its times are the start time, to stay reproducible."""
        self._check_open()
        self._io(
            self._writer.add_attachment,
            create_time=self.start_time_ns,
            log_time=self.start_time_ns,
            name=name,
            media_type=media_type,
            data=bytes(data),
        )

    def add_channel(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        """Register a JSON topic. Registering it again with the same schema is a no-op."""
        self._check_open()
        data = canonical_json(json_schema)
        if self._registered(topic, schema_name, data, table=False):
            return
        schema_id = self._schema_id(schema_name, "jsonschema", data)
        channel_id = self._io(self._writer.register_channel, topic=topic, message_encoding="json", schema_id=schema_id)
        self._channels[topic] = (channel_id, schema_name, data)

    def add_table_channel(
        self, topic: str, schema_name: str, fields: Sequence[TableField | Mapping[str, str]], *, title: str = ""
    ) -> None:
        """Register a table topic: protobuf message ``schema_name`` (``"seaair.fmu.USV"``) of scalar ``fields``,
        written with :meth:`write_row` / :meth:`write_rows` (or :meth:`write` of a dict of them). Its JSON
        Schema (``title``, each field's type, description and unit) goes into the channel's metadata, which
        ``Trace.json_schema`` reads back. Registering it again with the same fields is a no-op."""
        self._check_open()
        layout = layout_of(fields)
        data = layout.descriptor(schema_name)
        described = canonical_json(layout.json_schema(title or schema_name))
        if self._registered(topic, schema_name, data, table=True, described=described):
            return
        schema_id = self._schema_id(schema_name, "protobuf", data)
        channel_id = self._io(self._writer.register_channel, topic=topic, message_encoding="protobuf",
                              schema_id=schema_id, metadata={TABLE_SCHEMA_KEY: described.decode()})
        self._channels[topic] = (channel_id, schema_name, data)
        self._tables[topic] = (TableChannel(channel_id, layout), described)

    def _registered(self, topic: str, schema_name: str, data: bytes, *, table: bool, described: bytes = b"") -> bool:
        """True when ``topic`` is already registered just so; a different registration is an error."""
        known = self._channels.get(topic)
        if known is None:
            return False
        was_table = topic in self._tables
        same_table = not table or (was_table and self._tables[topic][1] == described)
        if known[1:] != (schema_name, data) or was_table != table or not same_table:
            raise TraceError(f"topic {topic!r} is already registered with schema {known[1]!r}, a different one")
        return True

    def _schema_id(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = self._schema_ids.get((name, encoding, data))
        if schema_id is None:
            schema_id = self._io(self._writer.register_schema, name=name, encoding=encoding, data=data)
            self._schema_ids[(name, encoding, data)] = schema_id
        return schema_id

    # -- messages ---------------------------------------------------------------------------------

    def write(self, topic: str, sim_time_s: float | int, payload: Mapping[str, Any]) -> bool:
        """Write a message at simulation time ``sim_time_s`` [s]. Returns False if decimation dropped it."""
        return self.write_ns(topic, sim_time_ns(sim_time_s), payload)

    def write_ns(self, topic: str, sim_ns: int, payload: Mapping[str, Any]) -> bool:
        """Like :meth:`write` with an exact integer simulation time in ns (e.g. ``tick * step_ns``)."""
        self._check_open()
        sim_ns = _int_ns(sim_ns)
        self._check_topic(topic)
        if topic in self._tables:
            return self.write_row(topic, sim_ns, self._row_of(topic, payload))
        if not self._offer(topic, 1, sim_ns):
            return False
        self._add(topic, sim_ns, self._encoded(topic, payload))
        return True

    def _encoded(self, topic: str, payload: Mapping[str, Any]) -> bytes:
        """A message of a JSON topic (canonical JSON) or of a Foxglove protobuf one (the scene) from its dict."""
        message = self._proto.get(topic)
        return canonical_json(payload) if message is None else encode_proto(message, payload)

    def write_row(self, topic: str, sim_ns: int, values: Sequence[Any]) -> bool:
        """One message of a table topic at exact simulation time ``sim_ns`` [ns]: ``values`` in the order of
        its fields (float, int or bool; an int field takes only an integer value). False if decimated."""
        self._check_open()
        if type(sim_ns) is not int:
            sim_ns = _int_ns(sim_ns)
        if self._pending is not None and topic in self._pending.topics:
            self._write_pending()  # a topic's messages in the order they came
        entry = self._tables.get(topic)
        table = entry[0] if entry is not None else self._table(topic)  # _table raises the error that fits
        if not self._offer(topic, 1, sim_ns):
            return False
        log_time = self.start_time_ns + sim_ns
        if not 0 <= log_time < 2**64:
            self._log_time(sim_ns)  # raises
        sequence = self._written.get(topic, 0)
        record = table.record(sequence, log_time, values)
        self._written[topic] = sequence + 1
        try:
            self._append_record(table, sequence, log_time, record)
        except OSError as exc:
            self._abort(exc)
            raise
        return True

    def write_rows(self, topic: str, sim_ns: np.ndarray, rows: np.ndarray) -> int:
        """k messages of a table topic at once: ``sim_ns`` (k,) integer ns, ``rows`` (k, fields) float64 (an int
        or bool field carried as a float64). The same messages, bytes and decimation as k calls of
        :meth:`write_row`, appended to the chunk in one go. Returns how many were written (after decimation)."""
        self._check_open()
        table = self._table(topic)
        if self._pending is not None and topic in self._pending.topics:
            self._write_pending()
        times = np.asarray(sim_ns)
        if times.ndim != 1 or (times.dtype.kind not in "iu" and times.size):
            raise TypeError(f"sim_ns must be a 1-D array of integer ns, got {times.dtype} of shape {times.shape}")
        rows = np.asarray(rows, dtype=np.float64)
        width = len(table.layout.names)
        if rows.shape != (len(times), width):
            raise ValueError(f"rows for {topic!r} must have shape ({len(times)}, {width}), got {rows.shape}")
        if len(times) <= _ROW_BY_ROW:  # the per-row path, without numpy's fixed cost per call
            return sum(self.write_row(topic, int(t), row) for t, row in zip(times.tolist(), rows.tolist()))
        seen = self._seen.get(topic, 0)
        hi = int(times.max())
        if not self._offer(topic, len(times), hi):
            return 0
        every = self._decimate.get(topic, 1)
        if every > 1:
            keep = np.flatnonzero(np.arange(seen, seen + len(times)) % every == 0)
            times, rows = times[keep], rows[keep]
            hi = int(times.max())
        lo = int(times.min())
        self._log_time(lo)
        self._log_time(hi)
        log_times = times.astype(np.uint64)  # exact: start + every time is in 0 .. 2**64 - 1, checked above
        log_times += np.uint64(self.start_time_ns)
        sequence = self._written.get(topic, 0)
        block = table.records(sequence, log_times, rows)
        self._written[topic] = sequence + len(block)
        try:
            self._append_block(table, sequence, log_times, block, self.start_time_ns + lo, self.start_time_ns + hi)
        except OSError as exc:
            self._abort(exc)
            raise
        return len(block)

    def write_table_rows(self, topics: Sequence[str], sim_ns: np.ndarray, rows: np.ndarray) -> int:
        """k steps of several table topics at once: ``sim_ns`` (k,) integer ns, ``rows`` (k, the fields of every
        topic in the order of ``topics``) float64. Writes what k rounds of :meth:`write_row` of each topic in turn
        write (step by step: the same messages, bytes and decimation), encoded for all topics in one go. Steps
        are held back until about half a chunk of them is there (or a message of one of these topics comes by
        another call, or :meth:`flush` or :meth:`close`), so that blocks of a few steps cost what long ones do.
        Returns the number of steps."""
        self._check_open()
        key = tuple(topics)
        group = self._groups.get(key)
        if group is None:
            group = self._table_group(key)
        times = np.asarray(sim_ns)
        if times.ndim != 1 or (times.dtype.kind not in "iu" and times.size):
            raise TypeError(f"sim_ns must be a 1-D array of integer ns, got {times.dtype} of shape {times.shape}")
        rows = np.asarray(rows, dtype=np.float64)
        k, columns = len(times), group.columns
        if rows.shape != (k, columns[-1]):
            raise ValueError(f"rows for {', '.join(key)} must have shape ({k}, {columns[-1]}), got {rows.shape}")
        if not k:
            return 0
        pending = self._pending
        if pending is not None and pending.group is not group:
            self._write_pending()
            pending = None
        if k <= _ROW_BY_ROW or any(topic in self._decimate for topic in key):
            # row by row (a step or two: numpy's cost per call is more than struct's; each topic decimated as
            # write_row does), after any held steps
            spans = list(zip(key, columns, columns[1:]))
            for t, row in zip(times.tolist(), rows.tolist()):
                for topic, a, b in spans:
                    self.write_row(topic, t, row[a:b])
            return k
        lo, hi = int(times.min()), int(times.max())
        self._log_time(lo)
        self._log_time(hi)
        group.check(rows)
        for topic in key:
            self._offer(topic, k, hi)
        if not isinstance(self._writer, BulkWriter):  # mcap's own Writer: a message at a time, at once
            self._write_group(group, key, times, rows)
            return k
        if pending is None:
            pending = self._pending = _Pending(group, key, max(1, self._chunk_size // (2 * group.width)))
        if k > pending.room:
            self._write_pending()
            if k >= pending.capacity:
                self._write_group(group, key, times, rows)
                return k
        log_times = times.astype(np.uint64)  # exact: start + every time is in 0 .. 2**64 - 1, checked above
        log_times += np.uint64(self.start_time_ns)
        written = self._written
        sequences = [written.get(topic, 0) for topic in key]
        for topic, sequence in zip(key, sequences):
            written[topic] = sequence + k
        pending.add(sequences, log_times, rows, self.start_time_ns + lo, self.start_time_ns + hi)
        if not pending.room:
            self._write_pending()
        return k

    def _write_all_held(self) -> None:
        """Write whatever write_table_rows and posed_scene hold back."""
        self._write_pending()
        for topic in list(self._held):
            self._write_held(topic)

    def _write_pending(self) -> None:
        """Write the steps write_table_rows holds back (their records made as they came) into the chunk."""
        pending = self._pending
        if pending is not None and pending.count:
            log_times, block, lo, hi = pending.take()
            try:
                self._writer.add_group_records(pending.group, log_times, block, lo, hi)
            except OSError as exc:
                self._abort(exc)
                raise

    def _write_group(self, group: TableGroup, key: tuple[str, ...], times: np.ndarray, rows: np.ndarray) -> None:
        """k steps of a group's topics, checked and offered (write_table_rows), into the chunk."""
        k = len(times)
        lo, hi = int(times.min()), int(times.max())
        log_times = times.astype(np.uint64)  # exact: start + every time is in 0 .. 2**64 - 1, checked
        log_times += np.uint64(self.start_time_ns)
        written = self._written
        sequences = [written.get(topic, 0) for topic in key]
        block = group.records(sequences, log_times, rows)
        for topic, sequence in zip(key, sequences):
            written[topic] = sequence + k
        try:
            if isinstance(self._writer, BulkWriter):
                start = self.start_time_ns
                self._writer.add_group_records(group, log_times, block, start + lo, start + hi)
            else:
                records = list(zip(group.channel_ids, group.starts, group.ends, sequences))
                for i, log_time in enumerate(log_times.tolist()):
                    for channel_id, start, end, sequence in records:
                        self._writer.add_message(channel_id=channel_id, log_time=log_time, publish_time=log_time,
                                                 data=block[i, start + RECORD_HEADER_SIZE:end].tobytes(),
                                                 sequence=sequence + i)
        except OSError as exc:
            self._abort(exc)
            raise

    def _table_group(self, topics: tuple[str, ...]) -> TableGroup:
        if len(set(topics)) != len(topics):
            raise ValueError(f"a topic is named twice in {', '.join(topics)}")
        group = TableGroup([self._table(topic) for topic in topics])
        self._groups[topics] = group
        return group

    def _offer(self, topic: str, k: int, max_sim_ns: int) -> bool:
        """Count k messages offered on ``topic`` (decimation counts them all); False if none of them is kept."""
        seen = self._seen.get(topic, 0)
        self._seen[topic] = seen + k
        self._last_sim_ns = max(self._last_sim_ns, max_sim_ns)
        every = self._decimate.get(topic, 1)
        return -seen % every < k  # the next kept index (a multiple of every) falls in this block

    def _check_topic(self, topic: str) -> None:
        if topic not in self._channels:
            known = ", ".join(sorted(self._channels))
            raise TraceError(f"unknown topic {topic!r}: call add_channel() for it first (known: {known})")

    def _table(self, topic: str) -> TableChannel:
        self._check_topic(topic)
        table = self._tables.get(topic)
        if table is None:
            raise TraceError(f"topic {topic!r} is a JSON topic: write it with write(), not as rows")
        return table[0]

    def _row_of(self, topic: str, payload: Mapping[str, Any]) -> list[Any]:
        names = self._tables[topic][0].layout.names
        missing = [n for n in names if n not in payload]
        if missing:
            raise TraceError(f"a message on table topic {topic!r} lacks field(s) {', '.join(map(repr, missing))}")
        return [math.nan if payload[n] is None else payload[n] for n in names]

    def _log_time(self, sim_ns: int) -> int:
        log_time = self.start_time_ns + sim_ns
        if log_time < 0:
            raise ValueError(f"simulation time {sim_ns} ns is before the epoch for start {self.start_time_ns}")
        if log_time >= 2**64:
            raise ValueError(f"simulation time {sim_ns} ns is beyond what MCAP log times can express")
        return log_time

    def _append_record(self, table: TableChannel, sequence: int, log_time: int, record: bytes) -> None:
        if isinstance(self._writer, BulkWriter):
            self._writer.add_record(table.channel_id, log_time, record)
        else:
            self._writer.add_message(channel_id=table.channel_id, log_time=log_time, publish_time=log_time,
                                     data=record[RECORD_HEADER_SIZE:], sequence=sequence)

    def _append_block(self, table: TableChannel, sequence: int, log_times: np.ndarray, block: np.ndarray,
                      lo: int, hi: int) -> None:
        if isinstance(self._writer, BulkWriter):
            self._writer.add_records(table.channel_id, log_times, block, lo, hi)
            return
        for i, log_time in enumerate(log_times.tolist()):
            self._writer.add_message(channel_id=table.channel_id, log_time=log_time, publish_time=log_time,
                                     data=block[i, RECORD_HEADER_SIZE:].tobytes(), sequence=sequence + i)

    def _add(self, topic: str, sim_ns: int, data: bytes) -> None:
        if self._held and topic in self._held:
            self._write_held(topic)  # a topic's messages in the order they came
        log_time = self._log_time(sim_ns)
        channel_id = self._channels[topic][0]
        sequence = self._written.get(topic, 0)
        self._written[topic] = sequence + 1
        if isinstance(self._writer, BulkWriter):  # the record Writer.add_message would build, built at once
            record = message_record(channel_id, sequence, log_time, data)
            self._io(self._writer.add_record, channel_id, log_time, record)
            return
        self._io(
            self._writer.add_message,
            channel_id=channel_id, log_time=log_time, publish_time=log_time, data=data, sequence=sequence
        )

    def event(
        self, sim_time_s: float | int, name: str, message: str, level: str | int = "info", **fields: Any
    ) -> None:
        """Record an event: ``foxglove.Log`` on /events, ``seaair.Event`` (with fields) on /events/detail."""
        self._event_ns(sim_time_ns(sim_time_s), name, message, level, fields)

    def _event_ns(
        self, sim_ns: int, name: str, message: str, level: str | int, fields: Mapping[str, Any]
    ) -> None:
        self._check_open()
        level_name = _normalize_level(level)
        self._last_sim_ns = max(self._last_sim_ns, sim_ns)
        log = {
            "timestamp": _foxglove_time(self.start_time_ns + sim_ns),
            "level": LOG_LEVELS[level_name],
            "message": str(message),
            "name": str(name),
            "file": "",  # no source location: it would differ between checkouts and break reproducibility
            "line": 0,
        }
        detail = {
            "time": sim_ns / 1e9,
            "name": str(name),
            "level": level_name,
            "message": str(message),
            "fields": _jsonable(dict(fields), "event fields"),
        }
        self._add(EVENTS_TOPIC, sim_ns, canonical_json(log))
        self._add(EVENTS_DETAIL_TOPIC, sim_ns, canonical_json(detail))

    def scene_update(
        self,
        sim_time_s: float | int,
        entities: Iterable[Mapping[str, Any]],
        *,
        deletions: Iterable[Mapping[str, Any]] = (),
        topic: str = SCENE_TOPIC,
    ) -> bool:
        """Write a ``foxglove.SceneUpdate`` (registering ``topic`` on first use: protobuf, Foxglove's schema),
        stamped at the sim time. On a topic registered as JSON (``add_channel``) it is written as JSON."""
        sim_ns = self._scene_ns(sim_time_s, topic)
        if sim_ns is None:
            return False
        payload = scene_update_payload(
            entities, timestamp_ns=self.start_time_ns + sim_ns, deletions=deletions
        )
        self._add(topic, sim_ns, self._encoded(topic, payload))
        return True

    def vehicle_scene(self, sim_time_s: float | int, vehicles: Iterable[Vehicle], *, topic: str = SCENE_TOPIC) -> bool:
        """What ``scene_update(sim_time_s, [vehicle_entity(...) for each vehicle])`` writes, byte for byte, from
        a template per vehicle: a run's scene every few seconds without building and walking its dicts."""
        vehicles = list(vehicles)
        if topic in self._channels and topic not in self._proto:  # a JSON scene topic: the dicts, as ever
            return self.scene_update(sim_time_s, [_entity_of(v) for v in vehicles], topic=topic)
        sim_ns = self._scene_ns(sim_time_s, topic)
        if sim_ns is None:
            return False
        scene = _scene_format(tuple(v.template_key for v in vehicles))
        numbers: list[float] = []
        for template, v in zip(scene.vehicles, vehicles):
            numbers += template.numbers(v)
        self._add(topic, sim_ns, scene.render(numbers, self.start_time_ns + sim_ns))
        return True

    def posed_scene(self, sim_time_s: float | int, scene: VehicleScene, poses: Sequence[float], *,
                    topic: str = SCENE_TOPIC) -> bool:
        """What :meth:`vehicle_scene` writes of ``scene``'s vehicles at ``poses`` (x [m], y [m], heading [rad] of
        each, flat), byte for byte, from the scene's one format: a run's scenes without a Vehicle each."""
        if topic in self._channels and topic not in self._proto:
            each = iter(poses)
            return self.vehicle_scene(sim_time_s, [v._replace(x=x, y=y, heading=h) for v, x, y, h in
                                                   zip(scene.vehicles, each, each, each)], topic=topic)
        values = [float(value) for value in poses]
        if len(values) != 3 * scene.size:
            raise ValueError(f"a scene of {scene.size} vehicles takes {3 * scene.size} numbers, got {len(values)}")
        for heading in values[2::3]:
            if math.isinf(heading):
                raise ValueError("math domain error")  # what sin of half of it raises, before anything is kept
        sim_ns = self._scene_ns(sim_time_s, topic)
        if sim_ns is None:
            return False
        held = self._held.get(topic)
        if held is None or held.scene is not scene:
            self._write_held(topic)
            held = self._held[topic] = _HeldScenes(scene)
        held.times.append(sim_ns)
        held.poses += values
        if len(held.times) >= _HELD_SCENES:
            self._write_held(topic)
        return True

    def posed_scenes(self, sim_times_s: np.ndarray | Sequence[float], scene: VehicleScene, poses: np.ndarray, *,
                     topic: str = SCENE_TOPIC) -> int:
        """:meth:`posed_scene` of each of k scenes at once: ``sim_times_s`` (k,), ``poses`` (k, 3 per vehicle).
        Returns how many were kept (after decimation)."""
        poses = np.asarray(poses, dtype=np.float64)
        times = np.asarray(sim_times_s)
        if poses.ndim != 2 or poses.shape != (len(times), 3 * scene.size):
            raise ValueError(f"poses of {len(times)} scenes of {scene.size} vehicles must have shape "
                             f"({len(times)}, {3 * scene.size}), got {poses.shape}")
        if topic in self._decimate or (topic in self._channels and topic not in self._proto) or len(times) <= 1:
            return sum(self.posed_scene(t, scene, row, topic=topic) for t, row in zip(times.tolist(), poses.tolist()))
        # a block's few scenes: plain Python beats numpy's cost per call
        seconds = times.astype(np.float64, copy=False).tolist()
        if not math.isfinite(sum(seconds)):
            sim_ns = [sim_time_ns(t) for t in seconds]  # raises for the one that is not finite (or all fit)
        else:
            sim_ns = [round(t * 1e9) for t in seconds]  # sim_time_ns of each
        values = poses.ravel().tolist()
        if any(map(math.isinf, values[2::3])):
            raise ValueError("math domain error")  # what sin of half of an infinite heading raises
        self._check_open()
        if topic not in self._channels:
            self._add_proto_channel(topic, SCENE_UPDATE, proto_descriptor_set(SCENE_UPDATE))
        elif topic in self._tables:
            raise TraceError(f"topic {topic!r} is a table topic, not a scene's")
        lo, hi = min(sim_ns), max(sim_ns)
        self._log_time(lo)
        self._log_time(hi)
        self._offer(topic, len(sim_ns), hi)
        held = self._held.get(topic)
        if held is None or held.scene is not scene:
            self._write_held(topic)
            held = self._held[topic] = _HeldScenes(scene)
        held.times += sim_ns
        held.poses += values
        if len(held.times) >= _HELD_SCENES:
            self._write_held(topic)
        return len(sim_ns)

    def _write_held(self, topic: str) -> None:
        """Write the scenes posed_scene holds back for ``topic``, all at once (_SceneFormat.records)."""
        held = self._held.pop(topic, None)
        if held is None or not held.times:
            return
        n, size = len(held.times), held.scene.size
        poses = np.array(held.poses, np.float64).reshape(n, size, 3)
        numbers = np.empty((n, size, len(_VEHICLE_SLOTS)))
        numbers[..., 0:2] = poses[..., 0:2]
        for i, (z, tz) in enumerate(held.scene._fixed):
            numbers[:, i, 2], numbers[:, i, 5] = z, tz
        halves = (0.5 * poses[..., 2]).ravel().tolist()  # as _yaw_pose; math's sin and cos, as vehicle_scene's
        numbers[..., 3] = np.array(list(map(math.sin, halves))).reshape(n, size)
        numbers[..., 4] = np.array(list(map(math.cos, halves))).reshape(n, size)
        log_times = np.array(held.times, np.uint64) + np.uint64(self.start_time_ns)  # each checked by _scene_ns
        channel_id = self._channels[topic][0]
        sequence = self._written.get(topic, 0)
        self._written[topic] = sequence + n
        try:
            for times, block in held.scene._format.records(channel_id, sequence, log_times, numbers.reshape(n, -1)):
                if isinstance(self._writer, BulkWriter):
                    self._writer.add_records(channel_id, times, block, int(times.min()), int(times.max()))
                else:
                    for log_time, record in zip(times.tolist(), block):
                        self._writer.add_message(channel_id=channel_id, log_time=log_time, publish_time=log_time,
                                                 data=record[RECORD_HEADER_SIZE:].tobytes(), sequence=sequence)
                        sequence += 1
        except OSError as exc:
            self._abort(exc)
            raise

    def _scene_ns(self, sim_time_s: float | int, topic: str) -> int | None:
        """A scene's simulation time [ns] (its topic registered on first use); None when decimation drops it."""
        self._check_open()
        if topic not in self._channels:
            self._add_proto_channel(topic, SCENE_UPDATE, proto_descriptor_set(SCENE_UPDATE))
        elif topic in self._tables:
            raise TraceError(f"topic {topic!r} is a table topic, not a scene's")
        sim_ns = sim_time_ns(sim_time_s)
        self._log_time(sim_ns)
        return sim_ns if self._offer(topic, 1, sim_ns) else None

    def _add_proto_channel(self, topic: str, schema_name: str, data: bytes) -> None:
        """Register a protobuf topic of messages ``schema_name`` (a Foxglove schema: foxglove_proto)."""
        schema_id = self._schema_id(schema_name, "protobuf", data)
        channel_id = self._io(self._writer.register_channel, topic=topic, message_encoding="protobuf",
                              schema_id=schema_id)
        self._channels[topic] = (channel_id, schema_name, data)
        self._proto[topic] = schema_name

    def flush(self) -> None:
        """Close the current chunk and push it to disk, so that a crash after this loses nothing before it."""
        self._check_open()
        self._write_all_held()
        self._io(self._writer.flush)

    # -- finishing --------------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._finished

    @property
    def last_sim_time_s(self) -> float:
        return self._last_sim_ns / 1e9

    def close(self, error: str | None = None, *, record: bool = True) -> None:
        """Finish the file (idempotent). With ``error`` the run's status is "error", and the error is first
        recorded as a ``run.error`` event, unless ``record`` is False (the caller has recorded its own)."""
        if self._finished:
            return
        status = "ok"
        if error is not None:
            status = "error"
            if record:
                self._event_ns(self._last_sim_ns, "run.error", error, "error", {})
        self._finish(status, error)

    def _finish(self, status: str, error: str | None) -> None:
        if self._finished:
            return
        self._finished = True  # first, so that a failure below is not retried on a half-written file
        try:
            self._write_all_held()
            wall_end_ns = time.time_ns()
            run = {
                "status": status,
                "wall_start_utc": format_time_ns(self._wall_start_ns),
                "wall_end_utc": format_time_ns(wall_end_ns),
                "wall_elapsed_s": f"{time.monotonic() - self._mono_start:.6f}",
                "last_sim_time_s": repr(self._last_sim_ns / 1e9),
                "messages_written": canonical_json(self._written).decode(),
            }
            if error is not None:
                run["error"] = error
            try:
                self._writer.add_metadata(RUN_METADATA, run)
                self._writer.finish()
                self._stream.flush()
                os.fsync(self._stream.fileno())  # the data on disk before the rename makes it the trace
            finally:
                self._stream.close()
            os.replace(self.partial_path, self.path)
        except BaseException as exc:
            self._abort(exc)
            raise

    def _io(self, call: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """`call` on the MCAP writer; a write that fails (a full disk) abandons the file."""
        try:
            return call(*args, **kwargs)
        except OSError as exc:
            self._abort(exc)
            raise

    def _abort(self, exc: BaseException) -> None:
        # The file cannot be finished (a failed write leaves the MCAP writer mid-record): drop the partial
        # file and keep whatever trace was at the path before. Later calls say the trace is closed.
        self._finished = True
        self._pending = None
        self._held = {}
        with contextlib.suppress(OSError):
            self._stream.close()
        self.partial_path.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(self.path)  # "[Errno 28] No space left on device: 'runs/x.mcap'"

    def _check_open(self) -> None:
        if self._finished:
            raise TraceError(f"trace {self.path} is already closed")

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if exc is None:
            self.close()
            return
        # Record the failure, finish the file, and let the original exception propagate: a problem
        # while finishing must not replace it, so it only becomes a warning.
        interrupted = not isinstance(exc, Exception)
        text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        try:
            if not self._finished:
                self._event_ns(
                    self._last_sim_ns,
                    "run.interrupted" if interrupted else "run.error",
                    text,
                    "error",
                    {"exception_type": type(exc).__name__, "exception_message": str(exc)},
                )
        except Exception as secondary:
            warnings.warn(f"could not record the error in trace {self.path}: {secondary}", stacklevel=2)
        try:
            self._finish("interrupted" if interrupted else "error", text)
        except Exception as secondary:
            warnings.warn(f"could not finish trace {self.path}: {secondary}", stacklevel=2)


_HELD_SCENES = 64  # scenes posed_scene holds back at most (about 100 kB of a run's)


class _HeldScenes:
    """Scenes of one VehicleScene written but not yet encoded (TraceWriter.posed_scene)."""

    def __init__(self, scene: VehicleScene) -> None:
        self.scene = scene
        self.times: list[int] = []
        self.poses: list[float] = []


class _Pending:
    """Steps of a group of table topics written but not yet in the chunk (TraceWriter.write_table_rows): their
    records, made as they came, in one buffer kept for the whole file."""

    def __init__(self, group: TableGroup, topics: tuple[str, ...], capacity: int) -> None:
        self.group, self.topics, self.capacity = group, frozenset(topics), capacity
        self.names = topics
        self.buffer = group.buffer(capacity)
        self.log_times = np.empty(capacity, np.uint64)
        self.count = 0
        self.lo = self.hi = 0

    @property
    def room(self) -> int:
        return self.capacity - self.count

    def add(self, sequences: Sequence[int], log_times: np.ndarray, rows: np.ndarray, lo: int, hi: int) -> None:
        n, k = self.count, len(log_times)
        self.group.fill(self.buffer, n, sequences, log_times, rows)
        self.log_times[n:n + k] = log_times
        self.lo, self.hi = (lo, hi) if not n else (min(self.lo, lo), max(self.hi, hi))
        self.count = n + k

    def take(self) -> tuple[np.ndarray, np.ndarray, int, int]:
        """(log times, records, lowest and highest log time) of the held steps; the buffer is free again."""
        n, self.count = self.count, 0
        return self.log_times[:n], self.buffer.block[:n], self.lo, self.hi


# --- Foxglove scene builders ----------------------------------------------------------------------

Color = Sequence[float] | Mapping[str, float] | str


def _color(color: Color) -> dict[str, float]:
    """RGBA in 0..1 from (r, g, b[, a]), {"r", "g", "b"[, "a"]} or "#rrggbb[aa]"."""
    if isinstance(color, str):
        text = color.lstrip("#")
        if len(text) not in (6, 8) or not re.fullmatch(r"[0-9a-fA-F]+", text):
            raise ValueError(f"color {color!r} is not '#rrggbb' or '#rrggbbaa'")
        parts = [int(text[i : i + 2], 16) / 255.0 for i in range(0, len(text), 2)]
    elif isinstance(color, Mapping):
        parts = [color["r"], color["g"], color["b"], color.get("a", 1.0)]
    else:
        parts = list(color)
    if len(parts) == 3:
        parts.append(1.0)
    if len(parts) != 4:
        raise ValueError(f"color {color!r} needs 3 or 4 components")
    r, g, b, a = (float(p) for p in parts)
    return {"r": r, "g": g, "b": b, "a": a}


def _yaw_pose(x: float, y: float, z: float, heading: float) -> dict[str, Any]:
    half = 0.5 * float(heading)
    return {
        "position": {"x": float(x), "y": float(y), "z": float(z)},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
    }


def _entity(
    entity_id: str, frame_id: str, timestamp_ns: int, **primitives: list[dict[str, Any]]
) -> dict[str, Any]:
    # Every field present, as Foxglove's own writers do, so no viewer has to guess defaults.
    entity: dict[str, Any] = {
        "timestamp": _foxglove_time(timestamp_ns),
        "frame_id": frame_id,
        "id": str(entity_id),
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        entity[kind] = primitives.get(kind, [])
    return entity


def vehicle_entity(
    entity_id: str,
    x: float,
    y: float,
    heading: float,
    color: Color,
    *,
    z: float = 0.0,
    size: tuple[float, float, float] = (20.0, 8.0, 4.0),
    shape: str = "cube",
    label: str | None = None,
    frame_id: str = MAP_FRAME,
    timestamp_ns: int = 0,
) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` for a vehicle at (x, y) [m] in the map frame.

    ``heading`` [rad] is counter-clockwise from +x (the USV model's ψ, ẋ = U cos ψ). The body is a cube
    (or a sphere, e.g. for the UAV) turned to the heading, with an arrow along it and a text label.
    ``timestamp_ns`` is overwritten by :meth:`TraceWriter.scene_update`.
    """
    if shape not in ("cube", "sphere"):
        raise ValueError(f"vehicle shape must be 'cube' or 'sphere', got {shape!r}")
    rgba = _color(color)
    pose = _yaw_pose(x, y, z, heading)
    length, width, height = (float(s) for s in size)
    body = {"pose": pose, "size": {"x": length, "y": width, "z": height}, "color": rgba}
    arrow = {
        "pose": pose,
        "shaft_length": length,
        "shaft_diameter": 0.25 * width,
        "head_length": 0.5 * length,
        "head_diameter": 0.6 * width,
        "color": rgba,
    }
    text = {
        "pose": _yaw_pose(x, y, z + height + 0.5 * length, 0.0),
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": rgba,
        "text": str(entity_id if label is None else label),
    }
    return _entity(entity_id, frame_id, timestamp_ns, **{f"{shape}s": [body]}, arrows=[arrow], texts=[text])


def polyline_entity(
    entity_id: str,
    points: Iterable[Sequence[float]] | np.ndarray,
    color: Color,
    *,
    thickness: float = 2.0,
    scale_invariant: bool = True,
    closed: bool = False,
    z: float = 0.0,
    frame_id: str = MAP_FRAME,
    timestamp_ns: int = 0,
) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` with one line through ``points`` ((x, y) or (x, y, z) [m]), e.g. the
    target isotherm or a track. ``closed`` draws a loop; ``thickness`` is in pixels when
    ``scale_invariant``, else metres. Non-finite points are dropped (a contour may have gaps)."""
    pts = []
    for point in points:  # rows of an (n, 2) / (n, 3) array, or sequences
        coords = [float(c) for c in point]
        if len(coords) not in (2, 3):
            raise ValueError(f"polyline point {point!r} needs 2 or 3 coordinates")
        px, py, pz = coords[0], coords[1], (coords[2] if len(coords) == 3 else float(z))
        if math.isfinite(px) and math.isfinite(py) and math.isfinite(pz):
            pts.append({"x": px, "y": py, "z": pz})
    line = {
        "type": LINE_LOOP if closed else LINE_STRIP,
        "pose": _yaw_pose(0.0, 0.0, 0.0, 0.0),
        "thickness": float(thickness),
        "scale_invariant": bool(scale_invariant),
        "points": pts,
        "color": _color(color),
        "colors": [],
        "indices": [],
    }
    return _entity(entity_id, frame_id, timestamp_ns, lines=[line])


def scene_update_payload(
    entities: Iterable[Mapping[str, Any]],
    *,
    timestamp_ns: int | None = None,
    deletions: Iterable[Mapping[str, Any]] = (),
) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate`` message; with ``timestamp_ns`` every entity is stamped with it."""
    stamped = []
    for entity in entities:
        entity = dict(entity)  # shallow copy: never alter the caller's entity
        if timestamp_ns is not None:
            entity["timestamp"] = _foxglove_time(timestamp_ns)
        stamped.append(entity)
    return {"deletions": [dict(d) for d in deletions], "entities": stamped}


class Vehicle(NamedTuple):
    """A vehicle in a scene: the arguments of :func:`vehicle_entity` (for :meth:`TraceWriter.vehicle_scene`)."""

    entity_id: str
    x: float
    y: float
    heading: float
    color: Color
    z: float = 0.0
    size: tuple[float, float, float] = (20.0, 8.0, 4.0)
    shape: str = "cube"
    label: str | None = None
    frame_id: str = MAP_FRAME

    @property
    def template_key(self) -> tuple[Any, ...]:
        color = self.color
        if not isinstance(color, (str, tuple)):
            color = tuple(sorted(color.items())) if isinstance(color, Mapping) else tuple(color)
        return (self.entity_id, color, tuple(self.size), self.shape, self.label, self.frame_id)


_SENTINELS = {name: struct.unpack("<d", struct.pack("<Q", 0x7FF8_5EA1_0000_0000 | i))[0]
              for i, name in enumerate(("x", "y", "z", "qz", "qw", "tz"), start=1)}  # quiet NaNs, told apart
_VEHICLE_SLOTS = tuple(_SENTINELS)  # what _VehicleEntity.numbers gives, in order
_ENTITY_TAG = b"\x12"  # SceneUpdate.entities (field 2, length-delimited)
_STAMP_TAG, _SECONDS_TAG, _NANOS_TAG = b"\x0a", b"\x08", b"\x10"  # SceneEntity.timestamp; its seconds and nanos


def _stamp_field(timestamp_ns: int) -> bytes:
    """SceneEntity.timestamp of ``timestamp_ns``, as foxglove_proto.encode writes {"sec", "nsec"}."""
    sec, nsec = divmod(timestamp_ns, 1_000_000_000)
    if 1 << 28 <= sec < 1 << 35:  # 1978 to 3058: five bytes, as _varint writes them
        seconds = bytes((sec & 0x7F | 0x80, sec >> 7 & 0x7F | 0x80, sec >> 14 & 0x7F | 0x80, sec >> 21 & 0x7F | 0x80,
                         sec >> 28))
    else:
        seconds = _varint(sec)
    stamp = _SECONDS_TAG + seconds + _NANOS_TAG + _varint(nsec)
    return _STAMP_TAG + _varint(len(stamp)) + stamp


def _varint_lengths(values: np.ndarray) -> np.ndarray:
    """How many bytes the varint of each (uint64) value takes."""
    lengths = np.ones(values.shape, np.int64)
    for bits in range(7, 64, 7):
        lengths += values >= np.uint64(1 << bits)
    return lengths


def _varint_bytes(values: np.ndarray, out: np.ndarray) -> None:
    """The varints of (uint64) values that all take out.shape[1] bytes, into out (k, that many) uint8."""
    n = out.shape[1]
    for j in range(n):
        byte = (values >> np.uint64(7 * j)) & np.uint64(0x7F)
        out[:, j] = byte | np.uint64(0x80) if j < n - 1 else byte


class _VehicleEntity:
    """The protobuf foxglove.SceneEntity of a vehicle_entity, without its timestamp, cut at the numbers a pose
    changes: the entity is built by vehicle_entity and encoded by foxglove_proto.encode themselves, with
    marker numbers at the leaves that vary, so the layout cannot drift from theirs."""

    def __init__(self, entity_id: str, color: Any, size: tuple[float, ...], shape: str, label: str | None,
                 frame_id: str) -> None:
        if isinstance(color, tuple) and color and isinstance(color[0], tuple):
            color = dict(color)
        entity = vehicle_entity(entity_id, 0.0, 0.0, 0.0, color, size=size, shape=shape, label=label,
                                frame_id=frame_id)
        del entity["timestamp"]  # field 1: the scene's, written before the rest
        body, text = entity[f"{shape}s"][0]["pose"], entity["texts"][0]["pose"]  # the arrow shares body's pose
        body["position"].update(x=_SENTINELS["x"], y=_SENTINELS["y"], z=_SENTINELS["z"])
        body["orientation"].update(z=_SENTINELS["qz"], w=_SENTINELS["qw"])
        text["position"].update(x=_SENTINELS["x"], y=_SENTINELS["y"], z=_SENTINELS["tz"])
        data = encode_proto("foxglove.SceneEntity", entity)
        self.size = len(data)
        marks = {struct.pack("<d", value): name for name, value in _SENTINELS.items()}
        self.pieces: list[bytes] = []  # the bytes around the numbers, in order (one more than slots)
        self.slots: list[str] = []
        pos = 0
        while True:
            hits = [(data.find(mark, pos), name) for mark, name in marks.items()]
            hits = [(at, name) for at, name in hits if at >= 0]
            if not hits:
                break
            at, name = min(hits)
            self.pieces.append(data[pos:at])
            self.slots.append(name)
            pos = at + 8
        self.pieces.append(data[pos:])
        if sorted(self.slots) != sorted(["x", "y"] * 3 + ["z", "qz", "qw"] * 2 + ["tz"]):  # body, arrow, text
            raise AssertionError(f"a vehicle entity's numbers are not where they were expected: {self.slots}")
        length, _, height = (float(s) for s in size)
        self._height, self._half_length = height, 0.5 * length

    def numbers(self, v: Vehicle) -> tuple[float, ...]:
        """x, y, z, qz, qw, tz (_VEHICLE_SLOTS) as vehicle_entity and _yaw_pose compute them."""
        half = 0.5 * float(v.heading)
        z = v.z
        return (float(v.x), float(v.y), float(z), math.sin(half), math.cos(half),
                float(z + self._height + self._half_length))


class _SceneFormat:
    """A whole foxglove.SceneUpdate of these vehicles (no deletions), protobuf, as one struct format for each
    length of the timestamp's encoding: the bytes around every vehicle's numbers, its doubles in between."""

    def __init__(self, keys: tuple[tuple[Any, ...], ...]) -> None:
        self.vehicles = [_vehicle_entity(key) for key in keys]
        self.count = len(keys)
        width = len(_VEHICLE_SLOTS)
        order = [i * width + _VEHICLE_SLOTS.index(name) for i, v in enumerate(self.vehicles) for name in v.slots]
        self._pick = operator.itemgetter(*order) if order else (lambda numbers: ())
        self._formats: dict[int, tuple[struct.Struct, list[Any], list[tuple[int, bytes, bytes, bytes]]]] = {}
        self._layouts: dict[tuple[int, int, int], _SceneLayout] = {}

    def _format(self, stamp: int) -> tuple[struct.Struct, list[Any], list[tuple[int, bytes, bytes, bytes]]]:
        """For a timestamp field of ``stamp`` bytes: the struct, its arguments (texts at the even places, every
        vehicle's doubles at the odd ones) and, per vehicle, (argument, text before, entity head, text after):
        the text where one vehicle's entity ends, the next one's tag, length and timestamp begin."""
        pieces: list[bytes] = [b""]
        heads = []
        for v in self.vehicles:
            heads.append((2 * (len(pieces) - 1), pieces[-1], _ENTITY_TAG + _varint(stamp + v.size), v.pieces[0]))
            pieces[-1] += heads[-1][2] + bytes(stamp) + v.pieces[0]
            pieces += v.pieces[1:]
        code = "<" + "d".join(f"{len(p)}s" for p in pieces)
        args: list[Any] = [b""] * (2 * len(pieces) - 1)
        args[0::2] = pieces
        made = self._formats[stamp] = (struct.Struct(code), args, heads)
        return made

    def render(self, numbers: list[float], timestamp_ns: int) -> bytes:
        """The message with x, y, z, qz, qw, tz of each vehicle in turn (``numbers``)."""
        stamp = _stamp_field(timestamp_ns)
        made = self._formats.get(len(stamp))
        packer, args, heads = made if made is not None else self._format(len(stamp))
        for index, before, head, after in heads:
            args[index] = before + head + stamp + after
        args[1::2] = self._pick(numbers)
        return packer.pack(*args)

    def records(self, channel_id: int, sequence: int, log_times: np.ndarray, numbers: np.ndarray) -> list[
            tuple[np.ndarray, np.ndarray]]:
        """n scenes as MCAP Message records, what ``message_record`` of ``render`` of each gives: ``numbers`` (n,
        6 per vehicle: x, y, z, qz, qw, tz) float64, ``log_times`` (n,) uint64 (= each entity's timestamp), their
        sequence numbers from ``sequence``. As (log times, (k, record size) uint8 block) of each run of scenes
        whose timestamps take as many bytes, in order: every block one fixed layout, filled by strided copies."""
        sec, nsec = np.divmod(log_times, np.uint64(1_000_000_000))
        lengths = _varint_lengths(sec) * 8 + _varint_lengths(nsec)  # one number per (seconds, nanos) length pair
        cuts = np.flatnonzero(np.diff(lengths)) + 1
        out = []
        for a, b in zip([0, *cuts.tolist()], [*cuts.tolist(), len(log_times)]):
            sec_length, nsec_length = divmod(int(lengths[a]), 8)
            block = self._block(channel_id, sec_length, nsec_length, b - a)
            layout = self._layouts[(channel_id, sec_length, nsec_length)]
            rows = block.shape[1]
            np.ndarray((b - a,), "<u4", buffer=block, offset=11, strides=(rows,))[...] = np.arange(
                sequence + a, sequence + b, dtype=np.uint32)
            np.ndarray((b - a, 2), "<u8", buffer=block, offset=15, strides=(rows, 8))[...] = log_times[a:b, None]
            stamp = np.empty((b - a, 2 + sec_length + nsec_length), np.uint8)
            stamp[:, 0] = _SECONDS_TAG[0]
            _varint_bytes(sec[a:b], stamp[:, 1:1 + sec_length])
            stamp[:, 1 + sec_length] = _NANOS_TAG[0]
            _varint_bytes(nsec[a:b], stamp[:, 2 + sec_length:])
            for offset in layout.stamps:
                np.ndarray(stamp.shape, np.uint8, buffer=block, offset=offset, strides=(rows, 1))[...] = stamp
            for offset, count, step, column, column_step in layout.runs:
                np.ndarray((b - a, count), "<f8", buffer=block, offset=offset, strides=(rows, step))[...] = (
                    numbers[a:b, column:column + column_step * count:column_step])
            out.append((log_times[a:b], block))
        return out

    def _block(self, channel_id: int, sec_length: int, nsec_length: int, n: int) -> np.ndarray:
        """n copies of the record template of scenes whose timestamps' seconds and nanos take these lengths."""
        key = (channel_id, sec_length, nsec_length)
        layout = self._layouts.get(key)
        if layout is None:
            layout = self._layouts[key] = _SceneLayout.make(self.vehicles, channel_id, sec_length, nsec_length)
        block = np.empty((n, len(layout.template)), np.uint8)
        block[...] = layout.template
        return block


class _SceneLayout(NamedTuple):
    """The Message record of a scene whose timestamp's seconds and nanos take given lengths: the bytes, where
    each entity's timestamp value (its seconds' tag on) goes, and runs of doubles as (offset, count, byte stride,
    first column of the numbers, column stride)."""

    template: np.ndarray
    stamps: list[int]
    runs: list[tuple[int, int, int, int, int]]

    @classmethod
    def make(cls, vehicles: Sequence[_VehicleEntity], channel_id: int, sec_length: int,
             nsec_length: int) -> _SceneLayout:
        stamp = 2 + sec_length + nsec_length  # tags and values of seconds and nanos
        field = 2 + stamp  # the timestamp field: its tag, length and the stamp
        message, stamps, slots = bytearray(), [], []
        for i, v in enumerate(vehicles):
            message += _ENTITY_TAG + _varint(field + v.size)
            message += _STAMP_TAG + _varint(stamp)
            stamps.append(RECORD_HEADER_SIZE + len(message))
            message += bytes(stamp)
            message += v.pieces[0]
            for name, piece in zip(v.slots, v.pieces[1:]):
                slots.append((RECORD_HEADER_SIZE + len(message), i * len(_VEHICLE_SLOTS) + _VEHICLE_SLOTS.index(name)))
                message += bytes(8) + piece
        record = message_record(channel_id, 0, 0, bytes(message))
        runs: list[list[int]] = []
        for offset, column in slots:
            if runs:
                first, count, step, first_column, column_step = runs[-1]
                d_offset = offset - (first + (count - 1) * step)
                d_column = column - (first_column + (count - 1) * column_step)
                if d_offset >= 8 and d_column >= 1 and (count == 1 or (d_offset, d_column) == (step, column_step)):
                    runs[-1] = [first, count + 1, d_offset, first_column, d_column]
                    continue
            runs.append([offset, 1, 8, column, 1])
        return cls(np.frombuffer(record, np.uint8).copy(), stamps, [tuple(r) for r in runs])  # type: ignore[misc]


class VehicleScene:
    """The scene of a fixed set of vehicles (what :class:`Vehicle` gives of each but x, y and heading, which it
    ignores) with only what a pose changes left open: made once, e.g. per run, for
    :meth:`TraceWriter.posed_scene`, which writes what vehicle_scene of those vehicles at those poses writes,
    byte for byte, without a Vehicle or a template lookup per scene."""

    def __init__(self, vehicles: Sequence[Vehicle]) -> None:
        self.vehicles = list(vehicles)
        self.size = len(vehicles)
        self._format = _scene_format(tuple(v.template_key for v in vehicles))
        self._fixed = []  # z and tz of each vehicle, as vehicle_scene computes them; no pose changes them
        for template, v in zip(self._format.vehicles, vehicles):
            _, _, z, _, _, tz = template.numbers(v._replace(heading=0.0))
            self._fixed.append((z, tz))

    def render(self, poses: Sequence[float], timestamp_ns: int) -> bytes:
        """The scene's message with each vehicle at its x [m], y [m], heading [rad] (``poses``, flat)."""
        if len(poses) != 3 * self.size:
            raise ValueError(f"a scene of {self.size} vehicles takes {3 * self.size} numbers, got {len(poses)}")
        numbers: list[float] = []
        each = iter(poses)
        sin, cos = math.sin, math.cos
        for (x, y, heading), (z, tz) in zip(zip(each, each, each), self._fixed):
            half = 0.5 * float(heading)  # as _yaw_pose; an infinite heading raises here
            numbers += (float(x), float(y), z, sin(half), cos(half), tz)
        return self._format.render(numbers, timestamp_ns)


def _entity_of(v: Vehicle) -> dict[str, Any]:
    return vehicle_entity(v.entity_id, v.x, v.y, v.heading, v.color, z=v.z, size=v.size, shape=v.shape,
                          label=v.label, frame_id=v.frame_id)


@functools.lru_cache(maxsize=256)
def _vehicle_entity(key: tuple[Any, ...]) -> _VehicleEntity:
    return _VehicleEntity(*key)


@functools.lru_cache(maxsize=64)
def _scene_format(keys: tuple[tuple[Any, ...], ...]) -> _SceneFormat:
    return _SceneFormat(keys)


# --- reader ---------------------------------------------------------------------------------------

_MAGIC = b"\x89MCAP0\r\n"


class _NoSummary(Exception):
    """The footer is intact but points to no summary section."""


class _Scan:
    """What one sequential pass over a (possibly damaged) MCAP stream could read."""

    def __init__(self) -> None:
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.messages: list[Message] = []
        self.metadata: list[Metadata] = []
        self.attachments: list[Attachment] = []
        self.problem: str | None = None
        self.saw_header = False


def _describe(exc: BaseException) -> str:
    text = str(exc)
    name = type(exc).__name__
    if name == "EndOfFile" or not text:
        return "the file ends in the middle of a record" if name == "EndOfFile" else name
    return f"{name}: {text}"


def _scan_stream(path: Path) -> _Scan:
    """Read records front to back, keeping everything up to the first unreadable one.

    Chunks are parsed here one by one so that a chunk whose content is damaged is skipped while later
    ones are still read (its record length is intact, so the stream stays in step).
    """
    scan = _Scan()
    with open(path, "rb") as f:
        records = StreamReader(f, skip_magic=False, emit_chunks=True).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as exc:  # damaged data can fail in any decoder
                scan.problem = _describe(exc)
                break
            scan.saw_header = True
            if isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as exc:
                    scan.problem = scan.problem or f"a damaged chunk was skipped ({_describe(exc)})"
                    continue
            else:
                inner = [record]
            for item in inner:
                if isinstance(item, Schema):
                    scan.schemas[item.id] = item
                elif isinstance(item, Channel):
                    scan.channels[item.id] = item
                elif isinstance(item, Message):
                    scan.messages.append(item)
                elif isinstance(item, Metadata):
                    scan.metadata.append(item)
                elif isinstance(item, Attachment):
                    scan.attachments.append(item)
    return scan


# --- reading chunks directly ----------------------------------------------------------------------
# A finished trace's messages, read from the chunks its summary indexes without a Python object per record:
# what SeekingReader.iter_messages(log_time_order=False) with validate_crcs=True gives (chunks in the
# summary's order, records in chunk order), at a fraction of its cost. Anything it does not read exactly as
# that reader would raises, and the trace is read with mcap's reader instead.

try:  # the codecs mcap's reader decompresses with, where installed
    import zstandard as _zstd
except ImportError:  # pragma: no cover - zstandard is a dependency
    _zstd = None  # type: ignore[assignment]
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover
    _lz4 = None  # type: ignore[assignment]

_RECORD_HEAD = struct.Struct("<BQ")  # opcode, record length
_MESSAGE_START = struct.Struct("<BQH4xQ")  # opcode, length and, if it is a Message: channel id, (sequence), log time
_CHUNK_HEAD = struct.Struct("<BQQQQII")  # Chunk: opcode, length, start, end, uncompressed size, crc, name length
_MESSAGE_FIXED = 22  # the Message fields before its data
_MESSAGE = int(Opcode.MESSAGE)
_CHUNK = int(Opcode.CHUNK)
_PARSED_IN_CHUNKS: dict[int, Any] = {int(Opcode.CHANNEL): Channel, int(Opcode.SCHEMA): Schema}


class _Unread(Exception):
    """Something the direct chunk reader does not read as mcap's reader would (mcap's reader then reads it)."""


def _read_chunked(path: Path, chunks: Sequence[ChunkIndex], buckets: Mapping[int, list[tuple[int, bytes]]],
                  known: frozenset[int]) -> None:
    """(log time, data) of every message in ``chunks`` appended to ``buckets[channel id]``, in file order.
    Messages of ``known`` channels without a bucket are dropped (a topic registered twice keeps its last
    channel, as _bucket does); any other channel id, a bad CRC or an unreadable record raises."""
    with open(path, "rb") as f:
        for index in chunks:
            _walk_records(_chunk_data(f, index.chunk_start_offset), buckets, known)


def _chunk_data(f: Any, offset: int) -> bytes:
    """The uncompressed records of the Chunk record at ``offset``, its CRC checked (0: none was written)."""
    f.seek(offset)
    head = _exactly(f, _CHUNK_HEAD.size)
    opcode, _, _, _, size, crc, name_length = _CHUNK_HEAD.unpack(head)
    if opcode != _CHUNK:
        raise _Unread(f"no chunk record at offset {offset}")
    name = _exactly(f, name_length).decode()
    (data_length,) = struct.unpack("<Q", _exactly(f, 8))
    data = _decompress(name, _exactly(f, data_length), size)
    if crc and zlib.crc32(data) != crc:
        raise _Unread(f"the chunk at offset {offset} fails its CRC")  # mcap's reader then reports the damage
    return data


def _exactly(f: Any, n: int) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise _Unread("a chunk runs past the end of the file")
    return data


def _decompress(name: str, data: bytes, size: int) -> bytes:
    # the calls mcap's get_chunk_data_stream makes; it takes any other name for uncompressed data, this refuses it
    if name == "zstd" and _zstd is not None:
        return _zstd.decompress(data, size)
    if name == "lz4" and _lz4 is not None:
        return _lz4.decompress(data)
    if name == "":
        return data
    raise _Unread(f"chunk compression {name!r}")


def _walk_records(data: bytes, buckets: Mapping[int, list[tuple[int, bytes]]], known: frozenset[int]) -> None:
    """breakup_chunk's walk over one chunk's records, keeping only each message's (log time, data)."""
    start_of, head = _MESSAGE_START.unpack_from, _RECORD_HEAD.unpack_from
    pos, end = 0, len(data)
    last = end - _MESSAGE_START.size
    channel_id = log_time = 0
    while pos < end:
        # one unpack a message; the tail, too short for a whole message, by its header alone
        if pos <= last:
            opcode, length, channel_id, log_time = start_of(data, pos)
        else:
            opcode, length = head(data, pos)  # struct.error where fewer than 9 bytes are left
        start = pos + 9
        pos = start + length
        if pos > end:
            raise _Unread("a record runs past the end of its chunk")
        if opcode == _MESSAGE:
            if length < _MESSAGE_FIXED:  # so a message that fits was read by start_of, not head
                raise _Unread("a message record shorter than its fixed fields")
            bucket = buckets.get(channel_id)
            if bucket is not None:
                bucket.append((log_time, data[start + _MESSAGE_FIXED:pos]))
            elif channel_id not in known:
                raise _Unread(f"a message on channel {channel_id}, which the summary lacks")
        elif opcode in _PARSED_IN_CHUNKS:
            _check_parses(_PARSED_IN_CHUNKS[opcode], data, start, length)


def _check_parses(record: Any, data: bytes, start: int, length: int) -> None:
    """breakup_chunk parses Channel and Schema records by their fields, not their length: the walk stays in
    step with it only where that parse reads exactly ``length`` bytes."""
    source = io.BytesIO(data)  # shares the bytes until written to: no copy of the chunk
    source.seek(start)
    stream = ReadDataStream(source)
    record.read(stream)
    if stream.count != length:
        raise _Unread(f"a {record.__name__} record whose fields do not fill its length")


class Trace:
    """A trace read back. Topics, schemas, metadata and attachments are read when it opens; message
    payloads are decoded per topic on first use and cached (do not modify the returned dicts).

    ``complete`` is False, with ``problem`` saying why in a sentence, when the file lacks its summary
    (the run did not finish it) or part of it could not be read; what could be read is still there.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.start_time_ns = DEFAULT_START_TIME_NS
        self._channels: dict[str, Channel] = {}
        self._schema_names: dict[str, str] = {}
        self._schema_data: dict[str, bytes] = {}
        self._schema_encodings: dict[str, str] = {}
        self._columns: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}  # protobuf: (times, columns)
        self._flat: dict[str, bool] = {}  # protobuf topic -> whether it is a table (flat messages)
        self._counts: dict[str, int] | None = None  # from the summary's statistics
        self._raw: dict[str, list[tuple[int, bytes]]] | None = None
        self._chunks: list[ChunkIndex] = []  # a finished file's chunk indexes: read directly (_read_chunks)
        self._readable: frozenset[int] = frozenset()  # ids of the summary's channels with their schema
        self._decoded: dict[str, list[tuple[float, dict[str, Any]]]] = {}
        self._complete = True
        self._problem: str | None = None
        self._open()

    # -- loading ----------------------------------------------------------------------------------

    def _open(self) -> None:
        try:
            with open(self.path, "rb") as f:
                head = f.read(len(_MAGIC))
        except FileNotFoundError:
            raise TraceError(f"{self.path} does not exist") from None
        except OSError as exc:
            raise TraceError(f"{self.path} cannot be read: {exc}") from None
        if head != _MAGIC:
            why = "the file is empty" if not head else "it does not start with the MCAP magic bytes"
            raise TraceError(f"{self.path} is not an MCAP trace: {why}")
        try:
            self._open_indexed()
        except _NoSummary:
            self._open_streamed("its footer says it has no summary section (index)")
        except Exception:  # no readable footer: the writer never finished the file
            self._open_streamed(
                "it ends without the summary section a finished trace has (the run writing it stopped)"
            )

    def _open_indexed(self) -> None:
        with open(self.path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None:
                raise _NoSummary()
            channels = sorted(summary.channels.values(), key=lambda c: c.id)
            metadata = list(reader.iter_metadata())
            attachments = list(reader.iter_attachments())
        self._set_records(summary.schemas, channels, metadata, attachments)
        self._chunks = list(summary.chunk_indexes)
        # mcap's reader fails on a message whose channel or schema the summary lacks; so does _read_chunks
        self._readable = frozenset(c.id for c in channels if c.schema_id == 0 or c.schema_id in summary.schemas)
        if summary.statistics is not None:
            by_id = summary.statistics.channel_message_counts
            self._counts = {c.topic: by_id.get(c.id, 0) for c in channels}

    def _open_streamed(self, reason: str) -> None:
        scan = _scan_stream(self.path)
        self._complete = False
        if not scan.saw_header:
            self._problem = (
                f"{self.path} is incomplete: its MCAP header cannot be read ({scan.problem}), so nothing in "
                "it is readable."
            )
        else:
            tail = f" (reading stopped because {scan.problem})" if scan.problem else ""
            self._problem = (
                f"{self.path} is incomplete: {reason}. It was read front to back instead, and "
                f"{len(scan.messages)} messages written before the cut were recovered{tail}."
            )
        self._set_records(scan.schemas, list(scan.channels.values()), scan.metadata, scan.attachments)
        self._bucket(scan.messages)

    def _set_records(
        self,
        schemas: Mapping[int, Schema],
        channels: Sequence[Channel],
        metadata: Sequence[Metadata],
        attachments: Sequence[Attachment],
    ) -> None:
        for channel in channels:
            self._channels[channel.topic] = channel
            schema = schemas.get(channel.schema_id)
            self._schema_names[channel.topic] = schema.name if schema is not None else ""
            self._schema_data[channel.topic] = schema.data if schema is not None else b""
            self._schema_encodings[channel.topic] = schema.encoding if schema is not None else ""
        for record in metadata:
            self.metadata[record.name] = dict(record.metadata)  # a repeated name: the later record wins
        for record in attachments:
            self.attachments[record.name] = bytes(record.data)
        base = self.metadata.get(TRACE_METADATA, {}).get("start_time_ns")
        if base is not None and base.isdigit():
            self.start_time_ns = int(base)

    def _bucket(self, messages: Iterable[Message]) -> None:
        by_id = {channel.id: topic for topic, channel in self._channels.items()}
        raw: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in self._channels}
        for message in messages:
            topic = by_id.get(message.channel_id)
            if topic is not None:
                raw[topic].append((message.log_time, bytes(message.data)))
        self._raw = _by_time(raw)

    def _load_raw(self) -> dict[str, list[tuple[int, bytes]]]:
        # One pass for all topics: every chunk holds all topics, so per-topic reads would decompress
        # the whole file once per topic.
        if self._raw is None:
            self._raw = self._read_chunks()
            if self._raw is None:  # not a file the direct read takes as it is (or a damaged one): mcap's reader
                self._read_messages()
        assert self._raw is not None
        return self._raw

    def _read_chunks(self) -> dict[str, list[tuple[int, bytes]]] | None:
        """What _read_messages buckets, read from the summary's chunk indexes directly; None where that read
        meets anything it does not read as mcap's reader would (no index, a bad CRC, an unknown record)."""
        if not self._chunks:
            return None
        buckets = {c.id: [] for c in self._channels.values() if c.id in self._readable}
        try:
            _read_chunked(self.path, self._chunks, buckets, self._readable)
        except Exception:  # _Unread, a decompression or struct error: mcap's reader says what it is
            return None
        return _by_time({topic: buckets.get(c.id, []) for topic, c in self._channels.items()})

    def _read_messages(self) -> None:
        """Every message through mcap's reader, CRCs checked; a damaged file read sequentially up to the damage."""
        try:
            with open(self.path, "rb") as f:
                reader = make_reader(f, validate_crcs=True)  # a damaged chunk must fail, not decode
                messages = [m for _, _, m in reader.iter_messages(log_time_order=False)]
            self._bucket(messages)
        except Exception as exc:  # a damaged chunk in a finished file
            scan = _scan_stream(self.path)
            self._complete = False
            self._problem = (
                f"{self.path} is damaged: its messages could not all be read ({_describe(exc)}), so it "
                f"was read sequentially up to the damage ({len(scan.messages)} messages)."
            )
            self._bucket(scan.messages)

    # -- what is in it ----------------------------------------------------------------------------

    @property
    def complete(self) -> bool:
        """True when the file was finished and every message in it could be read."""
        self._load_raw()  # a damaged chunk shows only when messages are read
        return self._complete

    @property
    def problem(self) -> str | None:
        """Why the trace is not complete, in a sentence; None when it is."""
        self._load_raw()
        return self._problem

    @property
    def topics(self) -> list[str]:
        """Topics in registration order (including topics without messages)."""
        return list(self._channels)

    @property
    def schemas(self) -> dict[str, str]:
        """Topic -> schema name (``foxglove.Log``, ``seaair.Event``, ...)."""
        return dict(self._schema_names)

    def json_schema(self, topic: str) -> dict[str, Any]:
        """The JSON Schema registered for ``topic``; for a protobuf (table) topic the one its channel metadata
        records (types, descriptions with units), else one made from its protobuf schema."""
        self._check_topic(topic)
        if self._is_table(topic):
            recorded = self._channels[topic].metadata.get(TABLE_SCHEMA_KEY)
            if recorded is not None:
                return json.loads(recorded)
            schema = self._proto_schema(topic)
            return {"type": "object", "title": self._schema_names[topic],
                    "properties": {name: {"type": _JSON_KINDS[kind]} for name, kind in zip(schema.names, schema.kinds)
                                   if kind in _JSON_KINDS}}
        if self._is_protobuf(topic):  # a Foxglove message (the scene): its JSON form's schema, where known
            return json.loads(json.dumps(FOXGLOVE_SCHEMAS.get(self._schema_names[topic], {})))
        data = self._schema_data[topic]
        return json.loads(data) if data else {}

    def _is_protobuf(self, topic: str) -> bool:
        return self._channels[topic].message_encoding == "protobuf" and self._schema_encodings[topic] == "protobuf"

    def _is_table(self, topic: str) -> bool:
        """A protobuf topic of flat messages (scalar fields only: a table channel); not, e.g., a scene."""
        if not self._is_protobuf(topic):
            return False
        flat = self._flat.get(topic)
        if flat is None:
            try:
                fields = proto_schema_of(self._schema_data[topic]).messages.get(self._schema_names[topic])
            except Exception:  # a damaged or foreign schema: the table reader says what is wrong with it
                fields = None
            flat = self._flat[topic] = fields is None or not any(f.repeated or f.type_name for f in fields)
        return flat

    def _decode_protobuf(self, topic: str) -> list[tuple[float, dict[str, Any]]]:
        """Every message of a protobuf topic of nested messages (the scene), by its file's schema, as dicts
        of their JSON form (foxglove_proto.ProtoSchema)."""
        name = self._schema_names[topic]
        try:
            schema = proto_schema_of(self._schema_data[topic])
            raw = self._load_raw()[topic]
            return [(self.sim_time_s(log_time), schema.decode(name, data)) for log_time, data in raw]
        except ValueError as exc:
            raise TraceError(f"{self.path}: a message on {topic!r} is not valid protobuf {name} ({exc})") from None

    def _proto_schema(self, topic: str) -> Any:
        try:
            return decode_descriptor(self._schema_data[topic], self._schema_names[topic])
        except Exception as exc:  # a damaged or foreign schema
            why = _describe(exc)
            raise TraceError(f"{self.path}: the protobuf schema of {topic!r} cannot be read ({why})") from None

    def _table_columns(self, topic: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """(simulation times, every field as a column) of a protobuf topic, all messages decoded at once."""
        cached = self._columns.get(topic)
        if cached is None:
            schema = self._proto_schema(topic)
            raw = self._load_raw()[topic]
            try:
                columns = schema.columns(list(map(_DATA, raw)))
            except ValueError as exc:
                raise TraceError(f"{self.path}: a message on {topic!r} is not valid protobuf ({exc})") from None
            log_times = np.fromiter(map(_LOG_TIME, raw), np.int64, len(raw))
            cached = ((log_times - self.start_time_ns) / 1e9, columns)  # as sim_time_s: exact int difference
            self._columns[topic] = cached
        return cached

    def sim_time_s(self, log_time_ns: int) -> float:
        """Log time (Unix ns) -> simulation time [s] of this trace."""
        return (log_time_ns - self.start_time_ns) / 1e9

    def _check_topic(self, topic: str) -> None:
        if topic not in self._channels:
            raise TraceError(f"{self.path} has no topic {topic!r} (topics: {', '.join(self._channels)})")

    def message_count(self, topic: str) -> int:
        """Number of messages on ``topic`` (from the summary when there is one, without reading them)."""
        self._check_topic(topic)
        if self._raw is None and self._counts is not None:
            return self._counts.get(topic, 0)
        return len(self._load_raw()[topic])

    def raw_messages(self, topic: str) -> list[tuple[int, bytes]]:
        """(log time ns, message bytes) in log-time order: the exact record, for comparing runs."""
        self._check_topic(topic)
        return list(self._load_raw()[topic])

    def messages(self, topic: str) -> Iterator[tuple[float, dict[str, Any]]]:
        """(simulation time [s], payload) in log-time order."""
        return iter(self._decode(topic))

    def _decode(self, topic: str) -> list[tuple[float, dict[str, Any]]]:
        self._check_topic(topic)
        cached = self._decoded.get(topic)
        if cached is not None:
            return cached
        encoding = self._channels[topic].message_encoding
        if self._is_table(topic):
            decoded = _rows_of(*self._table_columns(topic))
            self._decoded[topic] = decoded
            return decoded
        if self._is_protobuf(topic):
            decoded = self._decoded[topic] = self._decode_protobuf(topic)
            return decoded
        if encoding != "json":
            raise TraceError(f"{self.path}: topic {topic!r} has message encoding {encoding!r}, not json or protobuf")
        decoded = []
        for log_time, data in self._load_raw()[topic]:
            try:
                payload = json.loads(data)
            except ValueError as exc:
                raise TraceError(f"{self.path}: a message on {topic!r} is not valid JSON ({exc})") from None
            decoded.append((self.sim_time_s(log_time), payload))
        self._decoded[topic] = decoded
        return decoded

    def table(self, topic: str, fields: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Columns of a topic: ``"time"`` (simulation time [s]) and one per scalar field.

        Nested objects are flattened with dots (``pose.position.x``); lists and strings are left out.
        A column whose values are all bool is bool, all int is int64, otherwise float64 with NaN where
        a message lacks the field or has null (NaN was written as null). A payload key ``time`` is not
        a column: ``"time"`` always means the simulation time. A protobuf (table) topic is decoded
        column-wise: float64, int64 and bool columns as its fields' types, NaN as written.
        """
        self._check_topic(topic)
        if self._is_table(topic):
            return self._table_of_columns(topic, fields)
        rows = [(t, _flatten(payload)) for t, payload in self._decode(topic)]
        if fields is None:
            names: dict[str, None] = {}
            for _, flat in rows:
                for key, value in flat.items():
                    if key != "time" and _is_scalar_number(value):
                        names[key] = None
            columns = list(names)
        else:
            columns = [f for f in fields if f != "time"]
            for name in columns:
                values = [flat[name] for _, flat in rows if name in flat]
                if rows and not values:
                    raise TraceError(f"{self.path}: no message on {topic!r} has a field {name!r}")
                bad = next((v for v in values if v is not None and not _is_scalar_number(v)), None)
                if bad is not None:
                    raise TraceError(
                        f"{self.path}: field {name!r} on {topic!r} is not numeric (e.g. {bad!r})"
                    )
        out: dict[str, np.ndarray] = {"time": np.array([t for t, _ in rows], dtype=float)}
        for name in columns:
            values = [flat.get(name) for _, flat in rows]
            out[name] = _column(values)
        return out

    def _table_of_columns(self, topic: str, fields: Sequence[str] | None) -> dict[str, np.ndarray]:
        times, columns = self._table_columns(topic)
        names = [n for n in (columns if fields is None else fields) if n != "time"]
        for name in names:
            if name not in columns:
                raise TraceError(f"{self.path}: no message on {topic!r} has a field {name!r}")
        return {"time": times.copy(), **{name: columns[name].copy() for name in names}}

    def events(self) -> list[dict[str, Any]]:
        """The run's events (``seaair.Event`` dicts: time, name, level, message, fields) in time order."""
        if EVENTS_DETAIL_TOPIC not in self._channels:
            return []
        return [payload for _, payload in self._decode(EVENTS_DETAIL_TOPIC)]

    def __repr__(self) -> str:
        state = "complete" if self._complete else "incomplete"
        return f"Trace({str(self.path)!r}, {len(self._channels)} topics, {state})"


def _by_time(raw: dict[str, list[tuple[int, bytes]]]) -> dict[str, list[tuple[int, bytes]]]:
    for items in raw.values():
        items.sort(key=_LOG_TIME)  # stable: equal times keep their written order
    return raw


_LOG_TIME, _DATA = operator.itemgetter(0), operator.itemgetter(1)  # of a (log time, data) pair
_JSON_KINDS = {"double": "number", "int": "integer", "uint": "integer", "bool": "boolean"}


def _rows_of(times: np.ndarray, columns: Mapping[str, np.ndarray]) -> list[tuple[float, dict[str, Any]]]:
    """(time, payload) per message from decoded columns: Python float, int and bool, as JSON decoding gives."""
    names = list(columns)
    if not names:
        return [(t, {}) for t in times.tolist()]
    rows = zip(*(columns[n].tolist() for n in names))
    return [(t, dict(zip(names, row))) for t, row in zip(times.tolist(), rows)]


def _flatten(payload: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(payload, dict):
        return {prefix or "value": payload}
    flat: dict[str, Any] = {}
    for key, value in payload.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, dict):
            flat.update(_flatten(value, name))
        else:
            flat[name] = value
    return flat


def _is_scalar_number(value: Any) -> bool:
    return isinstance(value, (bool, int, float))


def _column(values: list[Any]) -> np.ndarray:
    present = [v for v in values if v is not None and _is_scalar_number(v)]
    if len(present) == len(values) and values:
        if all(isinstance(v, bool) for v in present):
            return np.array(present, dtype=bool)
        if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            return np.array(present, dtype=np.int64)
    return np.array([float(v) if v is not None and _is_scalar_number(v) else math.nan for v in values])


def read_trace(path: str | Path) -> Trace:
    """Open a trace for reading. Raises :class:`TraceError` only for a file that is missing or is not
    MCAP at all; a truncated or damaged trace opens with ``complete=False`` and a ``problem``."""
    return Trace(Path(path))


# The schema registry, re-exported so callers need one import for traces.
SCHEMAS: dict[str, dict[str, Any]] = {**FOXGLOVE_SCHEMAS, "seaair.Event": EVENT_SCHEMA}
