"""Table channels of a trace (orchestrator.trace_tables): fixed-layout protobuf messages written in blocks,
read back with the FMU's names and exact values, in a file mcap indexes as it indexes its own."""
from __future__ import annotations

import io
import json
import math
import os
import struct
import threading
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from seaair.orchestrator import recording
from seaair.orchestrator import trace as trace_module
from seaair.orchestrator.foxglove_proto import SCENE_UPDATE, schema_of
from seaair.orchestrator.foxglove_schemas import SCENE_UPDATE_SCHEMA
from seaair.orchestrator.recording import OutputRecorder
from seaair.orchestrator.scenario import load_scenario
from seaair.orchestrator.trace import (
    SCENE_TOPIC,
    TableField,
    TraceError,
    TraceWriter,
    Vehicle,
    VehicleScene,
    canonical_json,
    polyline_entity,
    read_trace,
    scene_update_payload,
    sim_time_ns,
    sim_times_ns,
    vehicle_entity,
)
from seaair.orchestrator.trace_tables import (
    BulkWriter,
    TableChannel,
    TableLayout,
    bulk_supported,
    decode_descriptor,
)

FIELDS = [
    TableField("x", "double", "East position", "m"),
    TableField("probe[1].T", "double", "Measured temperature", "degC"),
    TableField("phase", "sfixed32", "Flight phase"),
    TableField("ok", "bool", "Landed"),
    TableField("count", "sfixed64", "Samples"),
    TableField("probe[1]_T", "double"),  # sanitizes to the same identifier as probe[1].T: must stay distinct
]
SPECIALS = [math.nan, -math.nan, math.inf, -math.inf, -0.0, 0.0, 5e-324, 1.7976931348623157e308, 0.1]


def _rows(k: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = rng.normal(size=(k, len(FIELDS))) * 1e3
    rows[: len(SPECIALS), 0] = SPECIALS[:k]
    rows[:, 1] = np.frombuffer(rng.bytes(8 * k), "<f8")  # any bit pattern, NaN payloads included
    rows[:, 2] = rng.integers(-(2**31), 2**31, k)
    rows[:2, 2] = [-(2**31), 2**31 - 1][:k]
    rows[:, 3] = rng.integers(0, 2, k)
    rows[:, 4] = rng.integers(-(2**53), 2**53, k)
    return rows[:k]


def _write(path: Path, blocks: list[int], *, per_row: bool = False, **kwargs) -> np.ndarray:
    """Rows written in blocks of the given sizes (or row by row), 0.1 s apart; returns the rows."""
    rows = _rows(sum(blocks))
    ticks = np.arange(len(rows), dtype=np.int64) * 100_000_000
    with TraceWriter(path, **kwargs) as trace:
        trace.add_table_channel("/fmu/t", "seaair.fmu.T", FIELDS, title="Outputs of t (T)")
        trace.add_channel("/other", "O", {"type": "object"})
        start = 0
        for size in blocks:
            if per_row:
                for i in range(start, start + size):
                    trace.write_row("/fmu/t", int(ticks[i]), rows[i].tolist())
            else:
                trace.write_rows("/fmu/t", ticks[start:start + size], rows[start:start + size])
            trace.write_ns("/other", int(ticks[start]), {"at": start})
            start += size
    return rows


def _bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, np.float64).view(np.uint64)


# --- round trip -------------------------------------------------------------------------------------------


def test_a_table_channel_round_trips_bit_exact_with_the_fmus_names(tmp_path):
    rows = _write(tmp_path / "t.mcap", [3, 1, 200, 2])
    trace = read_trace(tmp_path / "t.mcap")
    assert trace.complete and trace.schemas["/fmu/t"] == "seaair.fmu.T"
    table = trace.table("/fmu/t")
    assert list(table) == ["time"] + [f.name for f in FIELDS]
    np.testing.assert_array_equal(table["time"], np.arange(len(rows)) * 100_000_000 / 1e9)
    assert table["time"].tolist() == [sim for sim, _ in trace.messages("/fmu/t")]
    for i in (0, 1, 5):  # doubles: every bit, NaN payloads and -0.0 included
        np.testing.assert_array_equal(_bits(table[FIELDS[i].name]), _bits(rows[:, i]))
    assert table["phase"].dtype == np.int64 and table["phase"].tolist() == rows[:, 2].astype(np.int64).tolist()
    assert table["ok"].dtype == bool and table["ok"].tolist() == (rows[:, 3] != 0).tolist()
    assert table["count"].tolist() == rows[:, 4].astype(np.int64).tolist()
    _, first = next(trace.messages("/fmu/t"))
    assert list(first) == [f.name for f in FIELDS]
    assert type(first["phase"]) is int and type(first["ok"]) is bool and type(first["x"]) is float
    assert first["phase"] == -(2**31)
    assert trace.table("/fmu/t", ["ok", "time"]).keys() == {"time", "ok"}
    with pytest.raises(TraceError, match="no message on '/fmu/t' has a field 'nope'"):
        trace.table("/fmu/t", ["nope"])


def test_the_json_schema_of_a_table_topic_keeps_types_descriptions_and_units(tmp_path):
    _write(tmp_path / "t.mcap", [2])
    schema = read_trace(tmp_path / "t.mcap").json_schema("/fmu/t")
    assert schema["title"] == "Outputs of t (T)"
    assert schema["properties"]["x"] == {"type": "number", "description": "East position [m]"}
    assert schema["properties"]["phase"] == {"type": "integer", "description": "Flight phase"}
    assert schema["properties"]["ok"]["type"] == "boolean"
    with open(tmp_path / "t.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == "/fmu/t")
    schema_record = summary.schemas[channel.schema_id]
    assert (channel.message_encoding, schema_record.encoding) == ("protobuf", "protobuf")


def test_the_schema_is_a_file_descriptor_set_naming_fields_by_identifier_with_the_real_name_as_json_name():
    layout = TableLayout(FIELDS)
    data = layout.descriptor("seaair.fmu.T")
    assert layout.proto_names == ["x", "probe_1__T", "phase", "ok", "count", "probe_1__T_2"]
    decoded = decode_descriptor(data, "seaair.fmu.T")
    assert decoded.names == [f.name for f in FIELDS]
    assert [(f.number, f.proto_type) for f in decoded.fields] == [(1, 1), (2, 1), (3, 15), (4, 8), (5, 16), (6, 1)]
    # FileDescriptorSet.file[0]: name, package, message_type, syntax (the bytes protoc would write for it)
    (key, file), = _fields(data)
    assert key == (1, 2)
    parts = dict(_fields(file))
    assert parts[(1, 2)] == b"seaair/fmu/T.proto" and parts[(2, 2)] == b"seaair.fmu"
    assert parts[(12, 2)] == b"proto3"
    message = dict((k, v) for k, v in _fields(parts[(4, 2)]) if k == (1, 2))
    assert message[(1, 2)] == b"T"
    with pytest.raises(ValueError, match="protobuf message name"):
        layout.descriptor("seaair.fmu.my-usv")


def test_google_protobuf_parses_the_schema_and_a_message(tmp_path):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    rows = _write(tmp_path / "t.mcap", [3])
    trace = read_trace(tmp_path / "t.mcap")
    files = descriptor_pb2.FileDescriptorSet.FromString(trace._schema_data["/fmu/t"])
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("seaair.fmu.T"))
    message = cls.FromString(trace.raw_messages("/fmu/t")[0][1])
    assert message.phase == int(rows[0, 2]) and message.ok == bool(rows[0, 3])
    assert message.DESCRIPTOR.fields_by_name["probe_1__T"].json_name == "probe[1].T"


def _fields(data: bytes) -> list[tuple[tuple[int, int], bytes]]:
    out, pos = [], 0
    while pos < len(data):
        key, pos = _varint(data, pos)
        assert key & 7 == 2, "only length-delimited fields are read here"
        size, pos = _varint(data, pos)
        out.append(((key >> 3, 2), data[pos:pos + size]))
        pos += size
    return out


def _varint(data: bytes, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, pos


def test_messages_without_the_fixed_layout_decode_generically():
    layout = TableLayout(FIELDS[:4])
    schema = decode_descriptor(layout.descriptor("a.B"), "a.B")
    fixed = TableChannel(1, layout).record(0, 0, [1.5, 2.5, -7, True])[31:]
    # another writer's encoding of the same schema: default values left out, fields out of order, a varint
    # bool, an unknown field (number 9) and a multi-byte varint where the layout has one byte
    foreign = (struct.pack("<Bi", 3 << 3 | 5, -7) + bytes([1 << 3 | 1]) + struct.pack("<d", 1.5)
               + bytes([9 << 3 | 0, 5]) + bytes([4 << 3 | 0, 0x81, 0x00]))
    columns = schema.columns([fixed, foreign, b""])
    assert columns["x"].tolist() == [1.5, 1.5, 0.0]
    assert columns["probe[1].T"].tolist() == [2.5, 0.0, 0.0]  # absent: proto3's default
    assert columns["phase"].tolist() == [-7, -7, 0]
    assert columns["ok"].tolist() == [True, True, False]
    with pytest.raises(ValueError):
        schema.columns([b"\x09\x00"])  # a double cut short


def test_the_columnar_decode_gives_what_decoding_each_message_gives():
    layout = TableLayout(FIELDS)  # runs of doubles broken by an sfixed32, a bool and an sfixed64
    assert len(layout.runs) > 3
    schema = decode_descriptor(layout.descriptor("a.B"), "a.B")
    rows = _rows(40)
    messages = [TableChannel(1, layout).record(i, i, row)[31:] for i, row in enumerate(rows.tolist())]
    odd = bytearray(messages[3])
    odd[0] = 6 << 3 | 1  # the layout's size, not its tags: x is read as field 6, the last double
    for batch in (messages, [*messages[:3], bytes(odd), *messages[4:]], [*messages, b""], []):
        columns = schema.columns(batch)
        assert list(columns) == [f.name for f in FIELDS]
        for name, dtype in zip(columns, [np.float64, np.float64, np.int64, bool, np.int64, np.float64]):
            expected = np.array([schema.decode(m)[name] for m in batch], dtype)
            assert columns[name].dtype == dtype, name
            np.testing.assert_array_equal(columns[name], expected, err_msg=name)
    fixed = schema.columns(messages)
    for i in (0, 1, 5):  # the fixed layout's doubles, every bit
        np.testing.assert_array_equal(_bits(fixed[FIELDS[i].name]), _bits(rows[:, i]))
    assert fixed["x"][3] == rows[3, 0] and schema.columns([bytes(odd)])["x"][0] == 0.0  # absent: the default


# --- writing ---------------------------------------------------------------------------------------------


def test_blocks_write_the_same_messages_and_chunks_as_rows_one_by_one(tmp_path):
    a, b = tmp_path / "blocks.mcap", tmp_path / "rows.mcap"
    _write(a, [1, 2, 3, 500, 7, 300], chunk_size=4096)
    _write(b, [1, 2, 3, 500, 7, 300], per_row=True, chunk_size=4096)
    ta, tb = read_trace(a), read_trace(b)
    for topic in ta.topics:
        assert ta.raw_messages(topic) == tb.raw_messages(topic), topic
    with open(a, "rb") as fa, open(b, "rb") as fb:
        sa, sb = make_reader(fa).get_summary(), make_reader(fb).get_summary()
    assert len(sa.chunk_indexes) > 10
    assert [(c.chunk_start_offset, c.message_start_time, c.message_end_time, c.uncompressed_size)
            for c in sa.chunk_indexes] == [(c.chunk_start_offset, c.message_start_time, c.message_end_time,
                                            c.uncompressed_size) for c in sb.chunk_indexes]


def test_the_same_inputs_give_the_same_message_bytes(tmp_path):
    _write(tmp_path / "a.mcap", [10, 90])
    _write(tmp_path / "b.mcap", [10, 90])
    a, b = read_trace(tmp_path / "a.mcap"), read_trace(tmp_path / "b.mcap")
    assert a.raw_messages("/fmu/t") == b.raw_messages("/fmu/t")
    assert {len(data) for _, data in a.raw_messages("/fmu/t")} == {TableLayout(FIELDS).size}


def test_without_mcap_internals_the_same_messages_are_written_one_by_one(tmp_path, monkeypatch):
    _write(tmp_path / "bulk.mcap", [3, 400])
    monkeypatch.setattr(trace_module, "_BULK", False)
    _write(tmp_path / "plain.mcap", [3, 400])
    bulk, plain = read_trace(tmp_path / "bulk.mcap"), read_trace(tmp_path / "plain.mcap")
    assert plain.raw_messages("/fmu/t") == bulk.raw_messages("/fmu/t")


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE])
def test_bulk_writer_writes_what_mcaps_writer_writes_byte_for_byte(compression):
    # Pins the mcap Writer internals BulkWriter replaces (mcap 1.6): at mcap's zstd level the two files are
    # identical, chunk boundaries, message indexes, statistics and summary included.
    assert bulk_supported()
    layout = TableLayout(FIELDS)
    rows = _rows(3000)
    log_times = (np.arange(3000, dtype=np.uint64) * 10**9) + 7
    outputs = []
    for bulk in (False, True):
        out = io.BytesIO()
        writer = (BulkWriter(out, chunk_size=50_000, compression=compression, zstd_level=3) if bulk
                  else Writer(out, chunk_size=50_000, compression=compression))
        writer.start()
        schema = writer.register_schema("s", "protobuf", layout.descriptor("a.S"))
        table, other = writer.register_channel("/t", "protobuf", schema), writer.register_channel("/o", "json", 0)
        channel = TableChannel(table, layout)
        for start in range(0, 3000, 150):
            stop = start + 150
            if bulk:
                times = log_times[start:stop]
                writer.add_records(table, times, channel.records(start, times, rows[start:stop]), int(times.min()),
                                   int(times.max()))
            else:
                for i in range(start, stop):
                    record = channel.record(i, int(log_times[i]), rows[i].tolist())
                    writer.add_message(table, int(log_times[i]), record[31:], int(log_times[i]), i)
            writer.add_message(other, int(log_times[start]), b'{"a":1}', int(log_times[start]), start)
        writer.finish()
        outputs.append(out.getvalue())
    assert outputs[0] == outputs[1]


SECOND = [TableField("u", "double"), TableField("flag", "bool"), TableField("n", "sfixed32")]


def _write_steps(path: Path, blocks: list[int], *, per_step: bool = False, other: bool = False, **kwargs) -> np.ndarray:
    """Two table topics written step by step (write_row of each in turn) or in blocks of steps of both
    (write_table_rows), 0.1 s apart, with a JSON message after each block when `other`; returns the rows."""
    first = _rows(sum(blocks))
    rows = np.concatenate([first, first[:, [0, 3, 2]]], axis=1)
    ticks = np.arange(len(rows), dtype=np.int64) * 100_000_000
    with TraceWriter(path, **kwargs) as trace:
        trace.add_table_channel("/fmu/t", "seaair.fmu.T", FIELDS)
        trace.add_table_channel("/fmu/s", "seaair.fmu.S", SECOND)
        trace.add_channel("/other", "O", {"type": "object"})
        start = 0
        for size in blocks:
            if per_step:
                for i in range(start, start + size):
                    trace.write_row("/fmu/t", int(ticks[i]), rows[i, :6].tolist())
                    trace.write_row("/fmu/s", int(ticks[i]), rows[i, 6:].tolist())
            else:
                trace.write_table_rows(["/fmu/t", "/fmu/s"], ticks[start:start + size], rows[start:start + size])
            if other:
                trace.write_ns("/other", int(ticks[start]), {"at": start})
            start += size
    return rows


def _before_run_metadata(path: Path) -> bytes:
    data = path.read_bytes()
    return data[:data.index(b"seaair.run")]  # the rest: wall clock times


@pytest.mark.parametrize("chunk_size", [300, 2048, 50_000])
def test_steps_of_several_topics_write_the_file_steps_one_by_one_write(tmp_path, chunk_size, monkeypatch):
    blocks = [1, 2, 3, 500, 7, 300, 1200]
    for bulk in (True, False):
        monkeypatch.setattr(trace_module, "_BULK", bulk)
        a, b = tmp_path / f"steps-{bulk}.mcap", tmp_path / f"one-{bulk}.mcap"
        _write_steps(a, blocks, chunk_size=chunk_size)
        _write_steps(b, blocks, per_step=True, chunk_size=chunk_size)
        assert _before_run_metadata(a) == _before_run_metadata(b)  # chunks, indexes, statistics: byte for byte
    ta, tb = read_trace(tmp_path / "steps-True.mcap"), read_trace(tmp_path / "steps-False.mcap")
    for topic in ta.topics:
        assert ta.raw_messages(topic) == tb.raw_messages(topic)
    assert ta.table("/fmu/s")["flag"].dtype == bool and ta.message_count("/fmu/t") == sum(blocks)


def test_steps_held_back_keep_every_topics_messages_and_their_order(tmp_path):
    # a JSON message after every block: the steps are written later than it, each topic's messages as ever
    a, b = tmp_path / "steps.mcap", tmp_path / "one.mcap"
    rows = _write_steps(a, [5, 70, 70, 3, 700, 1], other=True, chunk_size=4096)
    _write_steps(b, [5, 70, 70, 3, 700, 1], per_step=True, other=True, chunk_size=4096)
    ta, tb = read_trace(a), read_trace(b)
    assert ta.complete and ta.topics == tb.topics
    for topic in ta.topics:
        assert ta.raw_messages(topic) == tb.raw_messages(topic), topic
    np.testing.assert_array_equal(_bits(ta.table("/fmu/s")["u"]), _bits(rows[:, 6]))
    with open(a, "rb") as f:  # sequences per channel, in log-time order, as mcap reads them through the indexes
        sequences = [m.sequence for _, c, m in make_reader(f).iter_messages(topics=["/fmu/t"])]
    assert sequences == list(range(len(rows)))


def test_a_row_of_a_held_topic_comes_after_the_held_steps_and_flush_writes_them(tmp_path):
    rows = _rows(12)
    both = np.concatenate([rows, rows[:, [0, 3, 2]]], axis=1)
    ticks = np.arange(12, dtype=np.int64) * 10
    with TraceWriter(tmp_path / "t.mcap") as trace:
        trace.add_table_channel("/fmu/t", "seaair.fmu.T", FIELDS)
        trace.add_table_channel("/fmu/s", "seaair.fmu.S", SECOND)
        trace.write_table_rows(["/fmu/t", "/fmu/s"], ticks[:10], both[:10])
        trace.write_row("/fmu/s", 100, both[10, 6:].tolist())  # the held steps of /fmu/s go first
        trace.write_table_rows(["/fmu/t", "/fmu/s"], ticks[11:], both[11:])
        trace.flush()
        assert trace._pending.count == 0
        with pytest.raises(ValueError, match="cannot hold"):  # checked when written, not when the steps go out
            trace.write_table_rows(["/fmu/t", "/fmu/s"], ticks[:3], np.where(np.arange(9) == 2, 0.5, both[:3]))
        with pytest.raises(ValueError, match="shape"):
            trace.write_table_rows(["/fmu/t", "/fmu/s"], ticks[:3], both[:3, :8])
        with pytest.raises(TraceError, match="JSON topic"):
            trace.add_channel("/j", "J", {"type": "object"})
            trace.write_table_rows(["/fmu/t", "/j"], ticks[:1], both[:1, :7])
    trace = read_trace(tmp_path / "t.mcap")
    assert [t for t, _ in trace.raw_messages("/fmu/s")] == [trace.start_time_ns + 10 * i for i in range(10)] + [
        trace.start_time_ns + 100, trace.start_time_ns + 110]
    with open(tmp_path / "t.mcap", "rb") as f:
        sequences = [m.sequence for _, c, m in make_reader(f).iter_messages(log_time_order=False)
                     if c.topic == "/fmu/s"]
    assert sequences == list(range(12))


def test_decimation_of_blocks_keeps_every_nth_row_as_rows_one_by_one_would(tmp_path):
    rows = _write(tmp_path / "d.mcap", [1, 5, 2, 13, 4], decimate={"/fmu/t": 3})
    trace = read_trace(tmp_path / "d.mcap")
    np.testing.assert_array_equal(trace.table("/fmu/t")["time"], np.arange(0, len(rows), 3) * 100_000_000 / 1e9)
    np.testing.assert_array_equal(_bits(trace.table("/fmu/t")["x"]), _bits(rows[::3, 0]))
    _write(tmp_path / "r.mcap", [1, 5, 2, 13, 4], per_row=True, decimate={"/fmu/t": 3})
    assert read_trace(tmp_path / "r.mcap").raw_messages("/fmu/t") == trace.raw_messages("/fmu/t")
    with open(tmp_path / "d.mcap", "rb") as f:
        sequences = [m.sequence for _, c, m in make_reader(f).iter_messages() if c.topic == "/fmu/t"]
    assert sequences == list(range(len(range(0, len(rows), 3))))


def test_the_mcap_reader_reads_the_file_through_its_indexes(tmp_path):
    rows = _write(tmp_path / "t.mcap", [100, 900], chunk_size=8192)
    start = trace_module.DEFAULT_START_TIME_NS
    with open(tmp_path / "t.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        table = next(c.id for c in summary.channels.values() if c.topic == "/fmu/t")
        assert summary.statistics.channel_message_counts[table] == len(rows)
        assert summary.statistics.message_count == len(rows) + 2
        assert summary.statistics.message_start_time == start
        assert summary.statistics.message_end_time == start + (len(rows) - 1) * 100_000_000
        assert len(summary.chunk_indexes) > 5
        assert all(table in c.message_index_offsets for c in summary.chunk_indexes)
        window = [m.log_time for _, _, m in reader.iter_messages(
            topics=["/fmu/t"], starting_at=start + 10**9, ending_before=start + 2 * 10**9)]  # seeks by the indexes
        assert window == [start + k * 100_000_000 for k in range(10, 20)]
        every = [m for _, c, m in reader.iter_messages(topics=["/fmu/t"])]
    assert len(every) == len(rows)
    assert [m.sequence for m in every] == list(range(len(rows)))
    assert all(m.publish_time == m.log_time for m in every)


def test_a_truncated_trace_keeps_the_rows_of_its_finished_chunks(tmp_path):
    rows = _write(tmp_path / "full.mcap", [2000], chunk_size=4096)
    data = (tmp_path / "full.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    trace = read_trace(tmp_path / "cut.mcap")
    assert not trace.complete and "incomplete" in (trace.problem or "")
    x = trace.table("/fmu/t")["x"]
    assert 0 < len(x) < len(rows)
    np.testing.assert_array_equal(_bits(x), _bits(rows[: len(x), 0]))
    assert trace.json_schema("/fmu/t")["properties"]["x"]["description"] == "East position [m]"


def test_rows_a_field_cannot_hold_or_of_the_wrong_shape_are_refused(tmp_path):
    with TraceWriter(tmp_path / "t.mcap") as trace:
        trace.add_table_channel("/t", "a.T", FIELDS)
        trace.add_table_channel("/t", "a.T", FIELDS)  # the same again: a no-op
        trace.add_channel("/j", "J", {"type": "object"})
        good = _rows(5)
        for column, value in ((2, 2.5), (2, math.nan), (2, 2.0**31), (4, 2.0**63)):
            bad = good.copy()
            bad[3, column] = value
            with pytest.raises(ValueError, match=FIELDS[column].name):
                trace.write_rows("/t", np.arange(5), bad)
            with pytest.raises(ValueError, match=FIELDS[column].name):
                trace.write_row("/t", 0, bad[3].tolist())
        with pytest.raises(ValueError, match="shape"):
            trace.write_rows("/t", np.arange(4), good)
        with pytest.raises(TypeError, match="integer ns"):
            trace.write_rows("/t", np.arange(5) * 0.5, good)
        with pytest.raises(ValueError, match="has 6 values"):
            trace.write_row("/t", 0, [1.0])
        with pytest.raises(TraceError, match="JSON topic"):
            trace.write_rows("/j", np.arange(5), good)
        with pytest.raises(TraceError, match="unknown topic"):
            trace.write_row("/nope", 0, good[0].tolist())
        with pytest.raises(TraceError, match="already registered"):
            trace.add_table_channel("/t", "a.T", FIELDS[:2])
        with pytest.raises(TraceError, match="already registered"):
            trace.add_channel("/t", "a.T", {"type": "object"})
        assert trace.write("/t", 1.0, dict(zip([f.name for f in FIELDS], good[0].tolist())))
        with pytest.raises(TraceError, match="lacks field"):
            trace.write("/t", 1.0, {"x": 1.0})
    assert read_trace(tmp_path / "t.mcap").message_count("/t") == 1  # nothing refused reached the file
    with pytest.raises(TraceError, match="closed"):
        trace.write_rows("/t", np.arange(5), good)


def test_vectorized_sim_time_rounds_exactly_as_sim_time_ns():
    rng = np.random.default_rng(3)
    times = np.concatenate([
        rng.uniform(0, 1e5, 20_000), np.arange(20_000) * 0.1, np.arange(2000) * 1e-9 + 0.5e-9,
        (np.arange(2000) + 0.5) / 1e9, [0.0, -0.0, 1e-10, 2.5e-9, 3.5e-9, 1e9, -1.5e-9],
    ])
    assert sim_times_ns(times).tolist() == [sim_time_ns(float(t)) for t in times]
    assert sim_times_ns(np.array([3, 7])).tolist() == [3_000_000_000, 7_000_000_000]
    with pytest.raises(ValueError, match="finite"):
        sim_times_ns(np.array([0.0, math.nan]))


# --- the recorder -----------------------------------------------------------------------------------------


@pytest.fixture()
def master():
    scenario = load_scenario("rendezvous-paper")
    m = scenario.master()
    m.start()
    yield scenario, m
    m.close()


def test_record_writes_the_same_bytes_as_record_rows_of_one_row_and_of_a_block(tmp_path, master):
    scenario, m = master
    paths = [tmp_path / f"{kind}.mcap" for kind in ("record", "one", "block")]
    writers = [TraceWriter(p) for p in paths]
    recorders = [OutputRecorder(w, m, scenario.roles) for w in writers]
    record, one, block = recorders
    assert record.takes_rows and len(record.names) == 50 + 3 * 9 + 8
    assert record.names[:2] == ["eddy.probe[1].T", "eddy.probe[1].T_true"]
    times, rows = [], []
    for _ in range(25):
        t = m.time
        values = record.record(t)
        row = record.row_reader.read().copy()
        assert values == record.values_from_row(row)
        one.record_rows(np.array([t]), row[None, :])
        times.append(t)
        rows.append(row)
        m.step()
    block.record_rows(np.array(times), np.array(rows))
    assert isinstance(values["uav_0"]["phase"], int)
    for w in writers:
        w.close()
    traces = [read_trace(p) for p in paths]
    for topic in traces[0].topics:
        assert traces[0].raw_messages(topic) == traces[1].raw_messages(topic) == traces[2].raw_messages(topic)
    assert traces[0].message_count("/fmu/usv_0") == 25


def test_a_trace_in_the_json_format_before_tables_still_reads_to_the_same_values(tmp_path, master):
    scenario, m = master
    with TraceWriter(tmp_path / "json.mcap") as old, TraceWriter(tmp_path / "table.mcap") as new:
        recorders = [OutputRecorder(old, m, scenario.roles, tables=False), OutputRecorder(new, m, scenario.roles)]
        assert not recorders[0].takes_rows
        for _ in range(10):
            for r in recorders:
                r.scene(m.time, r.record(m.time))
            m.step()
    old, new = read_trace(tmp_path / "json.mcap"), read_trace(tmp_path / "table.mcap")
    assert old.schemas == new.schemas and old.topics == new.topics
    for topic in [t for t in old.topics if t.startswith("/fmu/")]:
        assert old._channels[topic].message_encoding == "json"
        assert new._channels[topic].message_encoding == "protobuf"
        assert list(old.messages(topic)) == list(new.messages(topic))  # finite values: JSON holds them exactly
        assert old.json_schema(topic) == new.json_schema(topic)
        ta, tb = old.table(topic), new.table(topic)
        assert ta.keys() == tb.keys()
        for name in ta:
            assert ta[name].dtype == tb[name].dtype and ta[name].tolist() == tb[name].tolist(), (topic, name)
    assert old.raw_messages("/scene") == new.raw_messages("/scene")
    assert sum(len(d) for t in new.topics for _, d in new.raw_messages(t)) < sum(
        len(d) for t in old.topics for _, d in old.raw_messages(t))


def scenes_both_ways(tmp_path, scenario, m, check=lambda recorder: None) -> tuple[list, list]:
    """Five scenes 7 steps apart, by `scene(values_from_row(row))` and by `scene_from_row(row)`: their raw
    messages. `check` sees the row-fed recorder first."""
    with TraceWriter(tmp_path / "values.mcap") as a, TraceWriter(tmp_path / "row.mcap") as b:
        by_values, by_row = OutputRecorder(a, m, scenario.roles), OutputRecorder(b, m, scenario.roles)
        check(by_row)
        for _ in range(5):
            row = by_values.row_reader.read().copy()
            by_values.scene(m.time, by_values.values_from_row(row))
            by_row.scene_from_row(m.time, row)
            m.step(7)
    return tuple(read_trace(tmp_path / f"{name}.mcap").raw_messages("/scene") for name in ("values", "row"))


def test_a_scene_from_a_row_is_the_scene_of_its_values(tmp_path, master):
    scenario, m = master
    by_values, by_row = scenes_both_ways(tmp_path, scenario, m)
    assert len(by_values) == 5 and by_values == by_row
    _, first = next(read_trace(tmp_path / "row.mcap").messages("/scene"))
    assert [e["id"] for e in first["entities"]] == ["usv_0", "usv_1", "usv_2", "uav_0"]


def test_a_scene_from_a_row_converts_units_and_points_a_vehicle_without_heading_along_x(tmp_path, master,
                                                                                        monkeypatch):
    scenario, m = master
    real, seen = recording._pose_outputs, []

    def converted(comp):  # km and degrees, as a partner FMU's; every other vehicle without a heading output
        (x, _, _), (y, _, _), (psi, _, _) = real(comp)
        seen.append(comp.name)
        return (x, 1000.0, 0.0), (y, 1000.0, -50.0), (None if len(seen) % 2 else psi, math.pi / 180, 0.0)

    monkeypatch.setattr(recording, "_pose_outputs", converted)

    def converting(recorder):
        assert not recorder._plain_poses and recorder._no_heading

    by_values, by_row = scenes_both_ways(tmp_path, scenario, m, converting)
    assert len(by_values) == 5 and by_values == by_row


class _Forwarding:
    """A writer that is not a TraceWriter (as a supervised run's pipe is not), forwarding every call to one."""

    def __init__(self, trace: TraceWriter) -> None:
        self._trace = trace

    def __getattr__(self, name: str):
        return getattr(self._trace, name)


def test_a_scene_from_a_row_through_another_writer_is_the_same_message(tmp_path, master):
    scenario, m = master
    with TraceWriter(tmp_path / "direct.mcap") as a, TraceWriter(tmp_path / "forwarded.mcap") as b:
        direct, forwarded = OutputRecorder(a, m, scenario.roles), OutputRecorder(_Forwarding(b), m, scenario.roles)
        assert direct._scene is not None and forwarded._scene is None  # posed_scene, vehicle_scene
        for _ in range(5):
            row = direct.row_reader.read().copy()
            direct.scene_from_row(m.time, row)
            forwarded.scene_from_row(m.time, row)
            m.step(7)
    scenes = read_trace(tmp_path / "direct.mcap").raw_messages("/scene")
    assert len(scenes) == 5 and scenes == read_trace(tmp_path / "forwarded.mcap").raw_messages("/scene")


def test_record_rows_refuses_rows_of_the_wrong_shape(tmp_path, master):
    scenario, m = master
    with TraceWriter(tmp_path / "t.mcap") as trace:
        recorder = OutputRecorder(trace, m, scenario.roles)
        with pytest.raises(ValueError, match="shape"):
            recorder.record_rows(np.array([0.0]), np.zeros((1, 3)))
        with pytest.raises(ValueError, match="values"):
            recorder.values_from_row(np.zeros(3))


# --- the scene --------------------------------------------------------------------------------------------


def test_a_vehicle_scene_is_the_bytes_scene_update_of_vehicle_entities_writes(tmp_path):
    rng = np.random.default_rng(5)
    colors = [(0.1, 0.45, 0.85, 1.0), "#ff8800", {"r": 0.2, "g": 0.3, "b": 0.4}, [0.5, 0.5, 0.5]]
    with TraceWriter(tmp_path / "fast.mcap") as fast, TraceWriter(tmp_path / "slow.mcap") as slow:
        for k in range(200):
            vehicles = []
            for i in range(3):
                x, y, z = (float(rng.choice(SPECIALS[:8])) if rng.random() < 0.2 else float(rng.normal() * 1e4)
                           for _ in range(3))
                heading = math.nan if rng.random() < 0.05 else float(rng.normal() * 4)
                vehicles.append(Vehicle(f"v{i}", x, y, heading, colors[(k + i) % 4], z=z,
                                        size=(40.0, 16.0, float(rng.random() * 9)), shape=("cube", "sphere")[i % 2],
                                        label=None if i else 'a "label" ü'))
            t = k * 0.1
            fast.vehicle_scene(t, vehicles)
            slow.scene_update(t, [vehicle_entity(v.entity_id, v.x, v.y, v.heading, v.color, z=v.z, size=v.size,
                                                 shape=v.shape, label=v.label) for v in vehicles])
    a, b = read_trace(tmp_path / "fast.mcap"), read_trace(tmp_path / "slow.mcap")
    assert a.raw_messages("/scene") == b.raw_messages("/scene") and a.message_count("/scene") == 200
    assert a.schemas["/scene"] == "foxglove.SceneUpdate"


def test_a_posed_scene_is_the_bytes_vehicle_scene_of_the_same_vehicles_writes(tmp_path):
    rng = np.random.default_rng(11)
    colors = [(0.1, 0.45, 0.85, 1.0), "#ff8800", {"r": 0.2, "g": 0.3, "b": 0.4}, [0.5, 0.5, 0.5]]
    fleet = [Vehicle(f"v{i}", 0.0, 0.0, 0.0, colors[i], z=[0.0, -0.0, 2.5, math.nan][i],
                     size=(40.0, 16.0, float(i) + 0.5), shape=("cube", "sphere")[i % 2],
                     label=None if i else 'a "label" 100%') for i in range(4)]
    scene = VehicleScene(fleet)
    # poses that repeat (a waiting vehicle's texts are kept), and the numbers that compare equal but are
    # written apart (0.0 and -0.0), or are never equal (NaN)
    fixed = [[0.0, 0.0, 0.0], [-0.0, 0.0, -0.0], [-0.0, -0.0, -0.0], [math.nan] * 3, [math.nan] * 3,
             [math.inf, -math.inf, 1.0], [math.inf, -math.inf, 1.0], [1.5, 2.5, 0.5], [1.5, 2.5, 0.5]]
    poses = [list(fleet[0][1:4]) for _ in fleet]
    with TraceWriter(tmp_path / "posed.mcap") as fast, TraceWriter(tmp_path / "vehicles.mcap") as slow:
        for k in range(300):
            for i in range(len(fleet)):
                if k < len(fixed):
                    poses[i] = fixed[(k + i) % len(fixed)] if i % 2 else fixed[k]
                elif rng.random() < 0.6 and not (k == 101 and i == 3):  # else it waits where it was
                    poses[i] = [float(rng.choice(SPECIALS)) if rng.random() < 0.1 else float(rng.normal() * 1e4)
                                for _ in range(2)] + [math.nan if rng.random() < 0.05 else float(rng.normal() * 4)]
            t = k * 0.1
            flat = [n for pose in poses for n in pose]
            fast.posed_scene(t, scene, flat)
            slow.vehicle_scene(t, [v._replace(x=x, y=y, heading=h) for v, (x, y, h) in zip(fleet, poses)])
            if k == 100:  # an infinite heading is refused by both (sin), and leaves no stale text behind
                x, y, _ = poses[3]
                with pytest.raises(ValueError):
                    fast.posed_scene(t, scene, [*flat[:-3], x + 1.0, y + 1.0, math.inf])
                with pytest.raises(ValueError):
                    slow.vehicle_scene(t, [*fleet[:3], fleet[3]._replace(x=x + 1.0, y=y + 1.0, heading=math.inf)])
    a, b = read_trace(tmp_path / "posed.mcap"), read_trace(tmp_path / "vehicles.mcap")
    assert a.raw_messages("/scene") == b.raw_messages("/scene") and a.message_count("/scene") == 300
    with pytest.raises(ValueError, match="takes 12 numbers"):
        scene.render([0.0] * 9, 0)


def test_posed_scenes_at_once_are_the_bytes_of_each_posed_scene(tmp_path):
    rng = np.random.default_rng(3)
    fleet = [Vehicle(f"v{i}", 0.0, 0.0, 0.0, "#ff8800", z=float(i), shape=("cube", "sphere")[i % 2]) for i in range(3)]
    scene = VehicleScene(fleet)
    with TraceWriter(tmp_path / "many.mcap") as many, TraceWriter(tmp_path / "each.mcap") as each:
        start = 0
        for k in [1, 7, 3, 100, 2, 64, 9]:
            times = (start + np.arange(k)) * 0.25  # timestamps whose nanos take one to four bytes
            poses = rng.normal(size=(k, 9)) * 1e4
            poses[rng.random(k) < 0.1] = math.nan
            many.posed_scenes(times, scene, poses)
            for t, pose in zip(times.tolist(), poses.tolist()):
                each.posed_scene(t, scene, pose)
            start += k
        with pytest.raises(ValueError):
            many.posed_scenes(np.array([1.0, 2.0]), scene, np.array([[0.0] * 9, [0.0] * 8 + [math.inf]]))
        with pytest.raises(ValueError, match="shape"):
            many.posed_scenes(np.array([1.0]), scene, np.zeros((1, 6)))
    a, b = read_trace(tmp_path / "many.mcap"), read_trace(tmp_path / "each.mcap")
    assert a.raw_messages("/scene") == b.raw_messages("/scene") and a.message_count("/scene") == 186


def test_scenes_from_rows_are_the_scenes_from_each_row(tmp_path, master, monkeypatch):
    scenario, m = master
    real = recording._pose_outputs

    def converted(comp):  # km and degrees for one vehicle, as a partner FMU's, without a heading for another
        (x, fx, ox), (y, fy, oy), psi = real(comp)
        if comp.name == "usv_1":
            return (x, 1000.0, 0.0), (y, 1000.0, -50.0), (psi[0], math.pi / 180, 0.0)
        return (x, fx, ox), (y, fy, oy), ((None, 1.0, 0.0) if comp.name == "usv_2" else psi)

    monkeypatch.setattr(recording, "_pose_outputs", converted)
    with TraceWriter(tmp_path / "rows.mcap") as a, TraceWriter(tmp_path / "row.mcap") as b:
        together, each = OutputRecorder(a, m, scenario.roles), OutputRecorder(b, m, scenario.roles)
        times, rows = [], []
        for _ in range(20):
            times.append(m.time)
            rows.append(together.row_reader.read().copy())
            m.step(3)
        rows[4][:] = -0.0
        together.scenes_from_rows(np.array(times[:1]), np.array(rows[:1]))
        together.scenes_from_rows(np.array(times[1:]), np.array(rows[1:]))
        for t, row in zip(times, rows):
            each.scene_from_row(t, row)
    scenes = read_trace(tmp_path / "rows.mcap").raw_messages("/scene")
    assert len(scenes) == 20 and scenes == read_trace(tmp_path / "row.mcap").raw_messages("/scene")


def test_the_scene_is_foxgloves_protobuf_scene_update_which_google_protobuf_parses(tmp_path):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    theta = np.linspace(0.0, 2 * np.pi, 6, endpoint=False)
    vehicles = [Vehicle("usv_0", 10.0, 20.0, 0.5, (0.1, 0.45, 0.85, 1.0), size=(40.0, 16.0, 8.0)),
                Vehicle("uav_0", -5.0, 7.5, -1.0, "#ff8800", z=100.0, shape="sphere", label="UAV")]
    with TraceWriter(tmp_path / "t.mcap") as trace:
        trace.vehicle_scene(1.5, vehicles)
        trace.scene_update(2.0, [polyline_entity("iso", np.column_stack([np.cos(theta), np.sin(theta)]), "#ff0000",
                                                 closed=True)], deletions=[{"timestamp": {"sec": 1, "nsec": 2},
                                                                            "type": 1, "id": "old"}])
        trace.posed_scene(2.5, VehicleScene(vehicles), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    back = read_trace(tmp_path / "t.mcap")
    channel = back._channels[SCENE_TOPIC]
    assert (channel.message_encoding, back._schema_encodings[SCENE_TOPIC]) == ("protobuf", "protobuf")
    assert back.schemas[SCENE_TOPIC] == "foxglove.SceneUpdate"
    files = descriptor_pb2.FileDescriptorSet.FromString(back._schema_data[SCENE_TOPIC])
    assert [f.name for f in files.file][-2:] == ["foxglove/SceneEntity.proto", "foxglove/SceneUpdate.proto"]
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    entity = pool.FindMessageTypeByName("foxglove.SceneEntity")
    # Foxglove's field numbers (schemas/proto/foxglove/*.proto of foxglove-sdk)
    assert {f.name: f.number for f in entity.fields} == {
        "timestamp": 1, "frame_id": 2, "id": 3, "lifetime": 4, "frame_locked": 5, "metadata": 6, "arrows": 7,
        "cubes": 8, "spheres": 9, "cylinders": 10, "lines": 11, "triangles": 12, "texts": 13, "models": 14}
    assert entity.fields_by_name["timestamp"].message_type.full_name == "google.protobuf.Timestamp"
    line = pool.FindMessageTypeByName("foxglove.LinePrimitive")
    assert [(v.name, v.number) for v in line.fields_by_name["type"].enum_type.values] == [
        ("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)]
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName("foxglove.SceneUpdate"))
    decoded = list(back.messages(SCENE_TOPIC))
    assert [t for t, _ in decoded] == [1.5, 2.0, 2.5]
    for (_, data), (_, payload) in zip(back.raw_messages(SCENE_TOPIC), decoded):
        message = cls.FromString(data)
        assert len(message.entities) == len(payload["entities"])
        for parsed, mine in zip(message.entities, payload["entities"]):
            assert parsed.id == mine["id"] and parsed.frame_id == "map"
            assert (parsed.timestamp.seconds, parsed.timestamp.nanos) == (mine["timestamp"]["sec"],
                                                                         mine["timestamp"]["nsec"])
        # what protobuf itself serializes (defaults left out) reads back to the same dicts
        assert schema_of(back._schema_data[SCENE_TOPIC]).decode(SCENE_UPDATE, message.SerializeToString()) == payload
    usv = decoded[0][1]["entities"][0]
    assert usv == json.loads(json.dumps(scene_update_payload(
        [vehicle_entity("usv_0", 10.0, 20.0, 0.5, (0.1, 0.45, 0.85, 1.0), size=(40.0, 16.0, 8.0))],
        timestamp_ns=trace.start_time_ns + 1_500_000_000)["entities"][0]))
    assert decoded[1][1]["deletions"] == [{"timestamp": {"sec": 1, "nsec": 2}, "type": 1, "id": "old"}]
    assert decoded[1][1]["entities"][0]["lines"][0]["type"] == 1 and len(decoded[1][1]["entities"][0]["lines"][0][
        "points"]) == 6
    assert cls.FromString(back.raw_messages(SCENE_TOPIC)[2][1]).entities[1].spheres[0].pose.position.z == 100.0
    assert back.json_schema(SCENE_TOPIC)["title"] == "foxglove.SceneUpdate"


def test_a_scene_topic_registered_as_json_gets_json_scenes_that_read_as_the_protobuf_ones(tmp_path):
    vehicles = [Vehicle("usv_0", 10.0, 20.0, 0.5, (0.1, 0.45, 0.85, 1.0)), Vehicle("uav_0", 1.0, 2.0, 0.0, "#ff8800")]
    with TraceWriter(tmp_path / "json.mcap") as old, TraceWriter(tmp_path / "proto.mcap") as new:
        old.add_channel(SCENE_TOPIC, "foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA)  # as traces were written
        for writer in (old, new):
            writer.vehicle_scene(1.0, vehicles)
            writer.posed_scene(2.0, VehicleScene(vehicles), [3.0, 4.0, 0.25, 5.0, 6.0, -0.25])
            writer.posed_scenes(np.array([3.0, 4.0]), VehicleScene(vehicles), np.ones((2, 6)))
    a, b = read_trace(tmp_path / "json.mcap"), read_trace(tmp_path / "proto.mcap")
    assert a._channels[SCENE_TOPIC].message_encoding == "json"
    assert a.raw_messages(SCENE_TOPIC)[0][1].startswith(b'{"deletions":[],"entities":[{"arrows":')
    assert list(a.messages(SCENE_TOPIC)) == list(b.messages(SCENE_TOPIC))
    assert a.json_schema(SCENE_TOPIC) == b.json_schema(SCENE_TOPIC) == SCENE_UPDATE_SCHEMA
    assert a.table(SCENE_TOPIC).keys() == b.table(SCENE_TOPIC).keys()


def test_canonical_json_of_numpy_enums_and_bad_values():
    import enum

    class Phase(enum.IntEnum):
        CRUISE = 3

    payload = {"b": (np.bool_(True), np.int64(2), np.float32(0.5)), "a": {"z": [math.nan, Phase.CRUISE]},
               "n": np.array([[1.0, math.inf]]), 7: "seven"}
    assert canonical_json(payload) == b'{"7":"seven","a":{"z":[null,3]},"b":[true,2,0.5],"n":[[1.0,null]]}'
    with pytest.raises(TypeError, match=r"payload\.a\[1\]\.k has a value of type set"):
        canonical_json({"a": [0, {"k": set()}]})
    with pytest.raises(TypeError, match=r"payload\.a has a key True of type bool"):
        canonical_json({"a": {True: 1}})
    ents = [vehicle_entity("u", 1.0, 2.0, 0.5, "#00ff00")]
    assert canonical_json(scene_update_payload(ents)).startswith(b'{"deletions":[],"entities":[{"arrows":')


# --- the supervised run's pipe ----------------------------------------------------------------------------


def test_a_supervised_run_forwards_blocks_as_one_frame_each_and_the_parent_writes_the_same_trace(tmp_path):
    from seaair import supervise

    rows = _rows(300)
    ticks = np.arange(300, dtype=np.int64) * 100_000_000
    vehicles = [Vehicle("usv_0", 1.0, 2.0, 0.3, (0.1, 0.45, 0.85, 1.0), size=(40.0, 16.0, 8.0))]

    def calls(trace) -> None:
        trace.add_table_channel("/fmu/t", "seaair.fmu.T", FIELDS, title="Outputs of t (T)")
        trace.write_row("/fmu/t", 0, rows[0].tolist())
        trace.write_rows("/fmu/t", ticks[1:200], rows[1:200])
        trace.write_table_rows(["/fmu/t"], ticks[200:], rows[200:])
        trace.vehicle_scene(1.0, vehicles)
        trace.close()

    read_fd, write_fd = os.pipe()
    frames: list[int] = []
    result: dict[str, object] = {}

    def parent() -> None:
        original = supervise.pickle.loads

        def counting(data: bytes):
            frames.append(len(data))
            return original(data)

        supervise.pickle.loads = counting
        try:
            result["writer"] = supervise._apply_frames(read_fd, _NoBar(), {})[0]
        finally:
            supervise.pickle.loads = original

    thread = threading.Thread(target=parent)
    thread.start()
    child = supervise.PipeTraceWriter(write_fd, tmp_path / "piped.mcap")
    calls(child)
    os.close(write_fd)
    thread.join(timeout=60)
    assert child.last_sim_time_s == pytest.approx(29.9)
    assert len(frames) == 7  # open, channel, one row, two blocks, the scene, close
    direct = TraceWriter(tmp_path / "direct.mcap")
    calls(direct)
    a, b = read_trace(tmp_path / "piped.mcap"), read_trace(tmp_path / "direct.mcap")
    for topic in b.topics:
        assert a.raw_messages(topic) == b.raw_messages(topic), topic


class _NoBar:
    disable = True
