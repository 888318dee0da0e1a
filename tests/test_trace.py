"""Specification of the MCAP trace (orchestrator.trace): what a run writes and what a report reads back."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from seaair.orchestrator import trace as trace_module
from seaair.orchestrator.foxglove_schemas import FOXGLOVE_SCHEMAS, LOG_SCHEMA, SCENE_UPDATE_SCHEMA
from seaair.orchestrator.trace import (
    DEFAULT_START_TIME_NS,
    EVENT_SCHEMA,
    EVENTS_DETAIL_TOPIC,
    EVENTS_TOPIC,
    SCENE_TOPIC,
    TableField,
    Trace,
    TraceError,
    TraceWriter,
    canonical_json,
    parse_start_time,
    polyline_entity,
    read_trace,
    scene_update_payload,
    vehicle_entity,
)

STATE_SCHEMA = {
    "type": "object",
    "properties": {
        "x": {"type": "number"},
        "y": {"type": "number"},
        "pose": {"type": "object", "properties": {"psi": {"type": "number"}}},
        "ok": {"type": "boolean"},
        "phase": {"type": "integer"},
        "label": {"type": "string"},
    },
}


def _state(k: int) -> dict[str, Any]:
    return {
        "x": 1.5 * k,
        "y": -0.25 * k,
        "pose": {"psi": 0.1 * k},
        "ok": k % 2 == 0,
        "phase": k,
        "label": "a",
    }


def _write_run(path: Path, steps: int = 20, **kwargs: Any) -> Path:
    """A small run: a state topic at 10 Hz and an event, as the orchestrator would write it."""
    with TraceWriter(path, **kwargs) as trace:
        trace.add_channel("/usv_0/state", "seaair.UsvState", STATE_SCHEMA)
        for k in range(steps):
            trace.write_ns("/usv_0/state", k * 100_000_000, _state(k))
        trace.event(1.0, "mission.start", "USVs launched", n_usv=1)
    return path


# --- validation of payloads against the schemas ---------------------------------------------------

_TYPES = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
    "integer": int,
    "number": (int, float),
}


def _check_structurally(value: Any, schema: dict[str, Any], where: str = "$") -> None:
    """Enough of JSON Schema for these schemas, for when the jsonschema package is not installed."""
    expected = schema.get("type")
    if expected is not None:
        ok = isinstance(value, _TYPES[expected]) and not (expected in ("integer", "number") and value is True)
        ok = ok and not (expected in ("integer", "number") and isinstance(value, bool))
        assert ok, f"{where}: {value!r} is not {expected}"
    if "oneOf" in schema:
        assert sum(value == option.get("const") for option in schema["oneOf"]) == 1, f"{where}: {value!r}"
    if "enum" in schema:
        assert value in schema["enum"], f"{where}: {value!r}"
    if "minimum" in schema:
        assert value >= schema["minimum"], where
    if "maximum" in schema:
        assert value <= schema["maximum"], where
    for name in schema.get("required", []):
        assert name in value, f"{where}: missing {name}"
    for name, sub in schema.get("properties", {}).items():
        if isinstance(value, dict) and name in value:
            _check_structurally(value[name], sub, f"{where}.{name}")
    if "items" in schema and isinstance(value, list):
        for i, item in enumerate(value):
            _check_structurally(item, schema["items"], f"{where}[{i}]")


def _validate(payload: Any, schema: dict[str, Any]) -> None:
    try:
        import jsonschema
    except ImportError:
        _check_structurally(payload, schema)
        return
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.Draft202012Validator(schema).validate(payload)
    _check_structurally(payload, schema)  # the fallback must agree, so it is trusted where it is used


# --- time base ------------------------------------------------------------------------------------


def test_default_start_time_is_2026_01_01_utc() -> None:
    assert DEFAULT_START_TIME_NS == parse_start_time("2026-01-01T00:00:00Z") == 1_767_225_600 * 10**9


def test_parse_start_time_is_exact_to_the_nanosecond() -> None:
    assert parse_start_time("2026-03-01T00:00:00Z") == DEFAULT_START_TIME_NS + 59 * 86_400 * 10**9
    assert parse_start_time("2026-01-01T00:00:00.000000001Z") == DEFAULT_START_TIME_NS + 1
    assert parse_start_time("2026-01-01T01:00:00+01:00") == DEFAULT_START_TIME_NS
    with pytest.raises(ValueError, match="ISO 8601"):
        parse_start_time("yesterday")


def test_log_time_is_start_plus_sim_time_in_ns(tmp_path: Path) -> None:
    start = parse_start_time("2026-03-01T00:00:00Z")
    with TraceWriter(tmp_path / "t.mcap", start_time_ns=start) as trace:
        trace.add_channel("/a", "A", {"type": "object"})
        trace.write("/a", 0.3, {"v": 1})  # 0.1 * 3 would be 0.30000000000000004 s: rounded to the ns
        trace.write("/a", 0.1 * 3, {"v": 2})
        trace.write("/a", 7, {"v": 3})
        trace.write_ns("/a", 12_345, {"v": 4})
    with open(tmp_path / "t.mcap", "rb") as f:
        times = [(m.log_time, m.publish_time) for _, _, m in make_reader(f).iter_messages(topics=["/a"])]
    expected = [start + 300_000_000, start + 300_000_000, start + 7 * 10**9, start + 12_345]
    assert sorted(times) == sorted((t, t) for t in expected)
    back = read_trace(tmp_path / "t.mcap")
    assert back.start_time_ns == start
    assert [t for t, _ in back.messages("/a")] == [12_345e-9, 0.3, 0.3, 7.0]  # in log-time order


# --- round trip -----------------------------------------------------------------------------------


def test_round_trip_of_messages_metadata_and_attachments(tmp_path: Path) -> None:
    scenario = b'[scenario]\nname = "replica"\n'
    path = _write_run(
        tmp_path / "run.mcap",
        metadata={"seaair.scenario": {"name": "replica", "seed": 7}, "seaair.fmus": {"USV": "guid-1"}},
        attachments=[("scenario.toml", scenario, "application/toml")],
    )
    trace = read_trace(path)
    assert trace.complete and trace.problem is None
    assert trace.path == path
    assert trace.topics == [EVENTS_TOPIC, EVENTS_DETAIL_TOPIC, "/usv_0/state"]
    assert trace.schemas == {
        EVENTS_TOPIC: "foxglove.Log",
        EVENTS_DETAIL_TOPIC: "seaair.Event",
        "/usv_0/state": "seaair.UsvState",
    }
    assert trace.json_schema("/usv_0/state") == STATE_SCHEMA
    assert trace.metadata["seaair.scenario"] == {"name": "replica", "seed": "7"}  # MCAP metadata is str
    assert trace.metadata["seaair.fmus"] == {"USV": "guid-1"}
    assert trace.metadata["seaair.trace"]["start_time_ns"] == str(DEFAULT_START_TIME_NS)
    assert trace.metadata["seaair.run"]["status"] == "ok"
    assert trace.attachments == {"scenario.toml": scenario}
    assert trace.message_count("/usv_0/state") == 20
    messages = list(trace.messages("/usv_0/state"))
    assert [t for t, _ in messages] == pytest.approx([0.1 * k for k in range(20)])
    assert [p for _, p in messages] == [_state(k) for k in range(20)]


def test_table_is_columnar_with_flattened_scalar_fields(tmp_path: Path) -> None:
    with TraceWriter(tmp_path / "t.mcap") as trace:
        trace.add_channel("/s", "S", STATE_SCHEMA)
        trace.write(
            "/s", 0.0, {"x": 1.0, "pose": {"psi": 0.5}, "ok": True, "phase": 1, "label": "a", "v": [1]}
        )
        trace.write("/s", 0.5, {"x": np.float32(2.0), "pose": {"psi": float("nan")}, "ok": False, "phase": 2})
        trace.write("/s", 1.0, {"x": np.array(3.0), "ok": np.bool_(True), "phase": np.int64(3)})
    table = read_trace(tmp_path / "t.mcap").table("/s")
    assert set(table) == {"time", "x", "pose.psi", "ok", "phase"}  # no strings, no lists
    np.testing.assert_array_equal(table["time"], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(table["x"], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(table["pose.psi"], [0.5, np.nan, np.nan])  # NaN written as null; missing
    assert table["ok"].dtype == bool and table["ok"].tolist() == [True, False, True]
    assert table["phase"].dtype == np.int64 and table["phase"].tolist() == [1, 2, 3]
    only = read_trace(tmp_path / "t.mcap").table("/s", fields=["x"])
    assert set(only) == {"time", "x"}
    with pytest.raises(TraceError, match="label"):
        read_trace(tmp_path / "t.mcap").table("/s", fields=["label"])


def test_payloads_are_canonical_json(tmp_path: Path) -> None:
    assert (
        canonical_json({"b": 1, "a": [np.float64(0.5), math.inf, np.int32(2)]}) == b'{"a":[0.5,null,2],"b":1}'
    )
    with pytest.raises(TypeError, match="payload.when"):
        canonical_json({"when": object()})


# --- determinism ----------------------------------------------------------------------------------


def test_two_runs_with_the_same_inputs_give_identical_messages(tmp_path: Path) -> None:
    first = read_trace(_write_run(tmp_path / "a.mcap"))
    second = read_trace(_write_run(tmp_path / "b.mcap"))
    assert first.topics == second.topics
    for topic in first.topics:
        assert first.raw_messages(topic) == second.raw_messages(topic)  # data bytes and log times
    # The wall clock is in metadata only.
    assert "wall_start_utc" in first.metadata["seaair.run"]
    assert first.metadata["seaair.trace"] == second.metadata["seaair.trace"]


# --- decimation -----------------------------------------------------------------------------------


def test_decimation_keeps_every_nth_message_starting_with_the_first(tmp_path: Path) -> None:
    path = _write_run(tmp_path / "d.mcap", steps=10, decimate={"/usv_0/state": 3})
    trace = read_trace(path)
    assert [p["phase"] for _, p in trace.messages("/usv_0/state")] == [0, 3, 6, 9]
    assert trace.message_count(EVENTS_TOPIC) == 1  # events are not decimated
    with pytest.raises(ValueError, match="never decimated"):
        TraceWriter(tmp_path / "e.mcap", decimate={EVENTS_TOPIC: 2})


# --- channels and misuse --------------------------------------------------------------------------


def test_write_to_an_unknown_topic_is_a_clear_error(tmp_path: Path) -> None:
    with TraceWriter(tmp_path / "t.mcap") as trace:
        with pytest.raises(TraceError, match="unknown topic '/nope'.*add_channel"):
            trace.write("/nope", 0.0, {})


def test_add_channel_is_idempotent_per_topic(tmp_path: Path) -> None:
    with TraceWriter(tmp_path / "t.mcap") as trace:
        trace.add_channel("/a", "A", {"type": "object"})
        trace.add_channel("/a", "A", {"type": "object"})
        with pytest.raises(TraceError, match="already registered"):
            trace.add_channel("/a", "B", {"type": "object"})
        trace.write("/a", 0.0, {"v": 1})
    assert read_trace(tmp_path / "t.mcap").topics.count("/a") == 1


def test_close_is_idempotent_and_a_closed_trace_refuses_writes(tmp_path: Path) -> None:
    trace = TraceWriter(tmp_path / "t.mcap")
    trace.add_channel("/a", "A", {"type": "object"})
    trace.close()
    trace.close()
    with trace:  # leaving the block closes again: still harmless
        pass
    with pytest.raises(TraceError, match="closed"):
        trace.write("/a", 0.0, {})
    assert read_trace(tmp_path / "t.mcap").complete


def test_close_with_an_error_records_it(tmp_path: Path) -> None:
    trace = TraceWriter(tmp_path / "t.mcap")
    trace.close(error="FMU USV failed at t=3 s")
    back = read_trace(tmp_path / "t.mcap")
    assert [(e["name"], e["level"], e["message"]) for e in back.events()] == [
        ("run.error", "error", "FMU USV failed at t=3 s")
    ]
    assert back.metadata["seaair.run"]["status"] == "error"


# --- failures inside a run ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("exc", "name", "status"),
    [
        (RuntimeError("FMU crashed"), "run.error", "error"),
        (KeyboardInterrupt(), "run.interrupted", "interrupted"),
    ],
)
def test_an_exception_in_the_block_leaves_a_finished_trace_with_an_error_event(
    tmp_path: Path, exc: BaseException, name: str, status: str
) -> None:
    path = tmp_path / "crash.mcap"
    with pytest.raises(type(exc)):
        with TraceWriter(path) as trace:
            trace.add_channel("/a", "A", {"type": "object"})
            trace.write("/a", 2.5, {"v": 1})
            raise exc
    back = read_trace(path)
    assert back.complete, back.problem
    events = back.events()
    assert len(events) == 1
    event = events[0]
    assert (event["name"], event["level"], event["time"]) == (name, "error", 2.5)  # at the last sim time
    assert event["fields"]["exception_type"] == type(exc).__name__
    assert type(exc).__name__ in event["message"]
    assert back.metadata["seaair.run"]["status"] == status
    [(log_time, log)] = [(t, p) for t, p in back.messages(EVENTS_TOPIC)]
    assert log["level"] == 4 and log["name"] == name  # foxglove.Log ERROR
    assert log_time == 2.5


# --- damaged files --------------------------------------------------------------------------------


def test_a_truncated_trace_gives_what_was_written_before_the_cut(tmp_path: Path) -> None:
    # Small chunks, as after a crash only whole chunks survive.
    path = _write_run(tmp_path / "full.mcap", steps=400, chunk_size=2048)
    full = read_trace(path).raw_messages("/usv_0/state")
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    trace = read_trace(cut)
    assert trace.complete is False
    assert trace.problem is not None and str(cut) in trace.problem and "incomplete" in trace.problem
    partial = trace.raw_messages("/usv_0/state")
    assert 0 < len(partial) < len(full)
    assert partial == full[: len(partial)]
    assert trace.metadata["seaair.trace"]["start_time_ns"] == str(DEFAULT_START_TIME_NS)
    assert trace.message_count("/usv_0/state") == len(partial)
    assert trace.table("/usv_0/state")["x"].tolist() == [1.5 * k for k in range(len(partial))]


def test_a_damaged_chunk_in_a_finished_trace_is_skipped_and_reported(tmp_path: Path) -> None:
    path = _write_run(tmp_path / "t.mcap", steps=400, chunk_size=2048)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and len(summary.chunk_indexes) > 2
    chunk = summary.chunk_indexes[1]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length - 10] ^= 0xFF  # inside the chunk's records
    path.write_bytes(bytes(data))
    trace = read_trace(path)
    count = len(trace.raw_messages("/usv_0/state"))
    assert not trace.complete and "damaged" in (trace.problem or "")
    assert 0 < count < 400


def test_a_damaged_chunk_is_never_read_directly_and_ends_in_the_damaged_file_reading(tmp_path: Path) -> None:
    path = _write_run(tmp_path / "t.mcap", steps=400, chunk_size=2048)
    chunk = _chunk_indexes(path)[2]
    data = bytearray(path.read_bytes())
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0x55  # inside the compressed records
    path.write_bytes(bytes(data))
    assert read_trace(path)._read_chunks() is None
    trace = read_trace(path)
    assert not trace.complete and "damaged" in (trace.problem or "") and "read sequentially" in (trace.problem or "")
    assert 0 < len(trace.raw_messages("/usv_0/state")) < 400


def test_a_chunk_failing_only_its_crc_ends_in_the_damaged_file_reading(tmp_path: Path, monkeypatch) -> None:
    # uncompressed, so a changed byte still decompresses and parses: only the CRC can tell
    monkeypatch.setattr(trace_module, "_pick_compression", lambda: CompressionType.NONE)
    path = _write_run(tmp_path / "t.mcap", steps=400, chunk_size=2048)
    chunk = _chunk_indexes(path)[1]
    data = bytearray(path.read_bytes())
    where = data.index(b'"x":', chunk.chunk_start_offset, chunk.chunk_start_offset + chunk.chunk_length)
    data[where + 4] ^= 0x01  # a digit of a message's x: valid JSON, valid records, wrong CRC
    path.write_bytes(bytes(data))
    assert read_trace(path)._read_chunks() is None
    trace = read_trace(path)
    assert not trace.complete and "CRCValidationError" in (trace.problem or "")


def test_a_trace_cut_inside_its_header_is_empty_and_incomplete(tmp_path: Path) -> None:
    data = _write_run(tmp_path / "full.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:20])  # the MCAP magic and a piece of the header
    trace = read_trace(cut)
    assert trace.complete is False and "header" in (trace.problem or "")
    assert trace.topics == [] and trace.events() == []


@pytest.mark.parametrize("content", [b"", b"this is not a trace at all, just text\n" * 10])
def test_a_file_that_is_not_mcap_raises_trace_error_naming_it(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "garbage.mcap"
    path.write_bytes(content)
    with pytest.raises(TraceError, match="garbage.mcap is not an MCAP trace"):
        read_trace(path)


def test_a_missing_file_raises_trace_error(tmp_path: Path) -> None:
    with pytest.raises(TraceError, match="does not exist"):
        read_trace(tmp_path / "nope.mcap")


# --- indexing -------------------------------------------------------------------------------------


def test_the_file_is_chunked_and_indexed(tmp_path: Path) -> None:
    path = _write_run(tmp_path / "t.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert {c.topic for c in summary.channels.values()} == {
            EVENTS_TOPIC,
            EVENTS_DETAIL_TOPIC,
            "/usv_0/state",
        }
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        assert summary.chunk_indexes and summary.statistics is not None
        assert summary.statistics.message_count == 20 + 2  # one event = /events + /events/detail
        assert {m.name for m in reader.iter_metadata()} >= {"seaair.trace", "seaair.run"}


def _chunk_indexes(path: Path) -> list[Any]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return summary.chunk_indexes


# --- the direct chunk read ------------------------------------------------------------------------


def direct_and_through_mcap(path: Path) -> tuple[Any, Any]:
    """The messages of a trace as the direct chunk read buckets them, and as mcap's reader does."""
    direct = read_trace(path)._read_chunks()
    through_mcap = read_trace(path)
    through_mcap._read_messages()
    assert through_mcap.complete
    return direct, through_mcap._raw


def _write_mixed(path: Path, chunk_size: int) -> None:
    """JSON and table channels, blocks and single rows, log times out of order and repeated, events."""
    rng = np.random.default_rng(1)
    fields = [TableField("x"), TableField("n", "sfixed32"), TableField("ok", "bool")]
    with TraceWriter(path, chunk_size=chunk_size) as trace:
        trace.add_table_channel("/fmu/t", "seaair.fmu.T", fields)
        trace.add_channel("/usv_0/state", "seaair.UsvState", STATE_SCHEMA)
        for k in range(60):
            ticks = (np.arange(5) + 5 * k) * 100_000_000
            rows = np.column_stack([rng.normal(size=5), rng.integers(-9, 9, 5), rng.integers(0, 2, 5)])
            trace.write_rows("/fmu/t", ticks, rows)
            trace.write_row("/fmu/t", int(ticks[0]), [math.nan, 1, True])  # a repeated time
            trace.write_ns("/usv_0/state", int(ticks[-1]) - k % 3 * 10**9, _state(k))  # back in time
            if k % 20 == 0:
                trace.event(k * 0.5, "tick", f"step {k}", n=k)


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_the_direct_chunk_read_gives_what_mcaps_reader_gives(tmp_path: Path, monkeypatch, compression) -> None:
    monkeypatch.setattr(trace_module, "_pick_compression", lambda: compression)
    path = tmp_path / "t.mcap"
    _write_mixed(path, chunk_size=4096)
    assert len(_chunk_indexes(path)) > 3
    assert {c.compression for c in _chunk_indexes(path)} == {{CompressionType.NONE: ""}.get(
        compression, compression.name.lower())}
    direct, through_mcap = direct_and_through_mcap(path)
    assert direct is not None and direct == through_mcap and list(direct) == list(through_mcap)
    assert [t for t, _ in direct["/usv_0/state"]] == sorted(t for t, _ in direct["/usv_0/state"])
    monkeypatch.setattr(Trace, "_read_messages", _not_called)  # a finished trace is read directly
    trace = read_trace(path)
    assert trace.complete and trace.raw_messages("/fmu/t") == through_mcap["/fmu/t"]


def _not_called(self: Trace) -> None:
    raise AssertionError("mcap's reader was used on a file the direct read takes")


def test_an_old_json_only_trace_reads_directly_as_mcaps_reader_reads_it(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(trace_module, "_BULK", False)  # mcap's own Writer, zstd at its level, as traces were
    path = _write_run(tmp_path / "old.mcap", steps=300, chunk_size=2048)
    direct, through_mcap = direct_and_through_mcap(path)
    assert direct is not None and direct == through_mcap and len(direct["/usv_0/state"]) == 300


def test_another_writers_channels_read_directly_as_mcaps_reader_reads_them(tmp_path: Path) -> None:
    # a topic on two channels (the reader keeps the later), a channel without a schema, equal log times
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, chunk_size=300)
        writer.start()
        schema = writer.register_schema("S", "jsonschema", b"{}")
        ids = [writer.register_channel("/a", "json", schema), writer.register_channel("/a", "json", schema),
               writer.register_channel("/b", "json", 0)]
        for k in range(200):
            writer.add_message(ids[k % 3], log_time=(k * 7) % 50, data=b"%d" % k, publish_time=k)
        writer.finish()
    direct, through_mcap = direct_and_through_mcap(path)
    assert direct is not None and direct == through_mcap
    assert direct["/a"] and all(int(d) % 3 == 1 for _, d in direct["/a"])


def test_a_message_on_a_channel_the_summary_lacks_ends_in_the_damaged_file_reading(tmp_path: Path) -> None:
    path = tmp_path / "stray.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        channel = writer.register_channel("/a", "json", writer.register_schema("S", "jsonschema", b"{}"))
        writer.add_message(channel, log_time=1, data=b"1", publish_time=1)
        writer.add_message(channel + 7, log_time=2, data=b"2", publish_time=2)  # never registered
        writer.finish()
    assert read_trace(path)._read_chunks() is None
    trace = read_trace(path)
    assert not trace.complete and "damaged" in (trace.problem or "")


def test_a_trace_without_chunk_indexes_is_read_by_mcaps_reader(tmp_path: Path) -> None:
    path = tmp_path / "unchunked.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, use_chunking=False)
        writer.start()
        channel = writer.register_channel("/a", "json", writer.register_schema("S", "jsonschema", b"{}"))
        for k in range(5):
            writer.add_message(channel, log_time=5 - k, data=b"%d" % k, publish_time=0)
        writer.finish()
    trace = read_trace(path)
    assert trace._read_chunks() is None
    assert trace.complete and trace.raw_messages("/a") == [(5 - k, b"%d" % k) for k in reversed(range(5))]


# --- Foxglove schemas and payloads ----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(FOXGLOVE_SCHEMAS))
def test_foxglove_schemas_are_valid_json_schema_named_as_upstream(name: str) -> None:
    schema = FOXGLOVE_SCHEMAS[name]
    assert schema["title"] == name
    try:
        import jsonschema
    except ImportError:
        json.dumps(schema)
    else:
        jsonschema.Draft202012Validator.check_schema(schema)


def test_events_are_foxglove_log_messages_with_details_alongside(tmp_path: Path) -> None:
    with TraceWriter(tmp_path / "t.mcap") as trace:
        trace.event(
            12.5, "uav.turn_back", "range reached", level="warning", distance=1e5, soc=np.float64(0.4)
        )
    back = read_trace(tmp_path / "t.mcap")
    [(t, log)] = list(back.messages(EVENTS_TOPIC))
    _validate(log, LOG_SCHEMA)
    assert t == 12.5
    assert log["timestamp"] == {"sec": DEFAULT_START_TIME_NS // 10**9 + 12, "nsec": 500_000_000}
    assert (log["level"], log["name"], log["message"]) == (3, "uav.turn_back", "range reached")
    [event] = back.events()
    _validate(event, EVENT_SCHEMA)
    assert event == {
        "time": 12.5,
        "name": "uav.turn_back",
        "level": "warning",
        "message": "range reached",
        "fields": {"distance": 1e5, "soc": 0.4},
    }
    with TraceWriter(tmp_path / "u.mcap") as other, pytest.raises(ValueError, match="level"):
        other.event(0.0, "x", "y", level="loud")


def test_scene_updates_draw_vehicles_and_an_isotherm_in_the_map_frame(tmp_path: Path) -> None:
    theta = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    contour = np.column_stack([300 + 300 * np.cos(theta), 200 + 150 * np.sin(theta)])
    entities = [
        vehicle_entity("usv_0", 10.0, 20.0, math.pi / 2, (0.1, 0.4, 0.9)),
        vehicle_entity("uav_0", 0.0, 0.0, 0.0, "#ff8800", z=100.0, shape="sphere", size=(6, 6, 6)),
        polyline_entity("isotherm", contour, (1.0, 0.0, 0.0, 0.8), closed=True),
    ]
    payload = scene_update_payload(entities, timestamp_ns=DEFAULT_START_TIME_NS)
    _validate(payload, SCENE_UPDATE_SCHEMA)
    usv = payload["entities"][0]
    assert usv["frame_id"] == "map" and len(usv["cubes"]) == 1
    orientation = usv["cubes"][0]["pose"]["orientation"]  # heading pi/2 = a quarter turn about z
    half = math.sqrt(0.5)
    assert (orientation["z"], orientation["w"]) == pytest.approx((half, half))
    assert len(payload["entities"][1]["spheres"]) == 1
    assert len(payload["entities"][2]["lines"][0]["points"]) == 32

    with TraceWriter(tmp_path / "t.mcap", decimate={SCENE_TOPIC: 2}) as trace:
        for k in range(4):
            trace.scene_update(k * 0.5, entities)
    back = read_trace(tmp_path / "t.mcap")
    assert back.schemas[SCENE_TOPIC] == "foxglove.SceneUpdate"
    scenes = list(back.messages(SCENE_TOPIC))
    assert [t for t, _ in scenes] == [0.0, 1.0]
    assert scenes[1][1]["entities"][0]["timestamp"] == {"sec": DEFAULT_START_TIME_NS // 10**9 + 1, "nsec": 0}
    assert entities[0]["timestamp"] == {"sec": 0, "nsec": 0}  # the caller's entities are not modified
