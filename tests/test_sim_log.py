"""sim.log: round trips, the stock MCAP reader, cut files at every offset, corrupt and foreign
files, determinism, pipes, recovery and export."""

from __future__ import annotations

import io
import json
import math
import os
import struct
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from tests.log_samples import CODE_VERSION, SCENARIO, as_v2, assert_records_equal, make_frame, make_records, write_log

from sim import LOG_FORMAT_VERSION
from sim.frame import BondBreak, BondCount, Contacts, Frame, Particles, PlateSample, ProbeSample, RunEnd
from sim.log import (
    LogFormatError,
    LogTruncatedWarning,
    LogWriter,
    McapJsonWriter,
    export_parquet,
    follow_log,
    open_log,
    read_stream,
    recover_log,
)

HERE = Path(__file__).parent


@pytest.fixture
def records():
    recs = make_records(6, seed=3)
    # a field a newer writer might add, and a NaN probe (stored as JSON null)
    recs[0] = make_frame(0, 0.0, seed=3, extra={"stress_xx": np.linspace(0, 1, 12, dtype=np.float32)})
    recs[1] = ProbeSample(t=0.0, vx=math.nan, vy=math.nan, n=0)
    return recs


@pytest.fixture
def finished(tmp_path, records):
    path = tmp_path / "run.mcap"
    run_end = write_log(path, records)
    return path, records + [run_end]


def _quiet_open(path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finished file must not warn
        return open_log(path)


# --- round trip ---------------------------------------------------------------------------


def test_round_trip_every_field(finished):
    path, want = finished
    with _quiet_open(path) as log:
        assert log.indexed and log.finished and log.truncated_at is None
        assert log.scenario == json.loads(json.dumps(SCENARIO))
        assert log.code_version == CODE_VERSION
        assert log.format_version == LOG_FORMAT_VERSION
        assert log.run_end == want[-1]
        frames = [r for r in want if isinstance(r, Frame)]
        assert log.frame_count == len(frames) == 6
        assert (log.t_start, log.t_end) == (0.0, frames[-1].t)
        assert_records_equal(list(log.records()), want)
        assert_records_equal(list(log.frames()), frames)
        for kind in (ProbeSample, PlateSample, BondBreak, BondCount, RunEnd):
            assert_records_equal(log.scalars(kind), [r for r in want if isinstance(r, kind)])
        got = next(log.frames())
        assert got.particles.x.dtype == np.float64 and got.contacts.bonded.dtype == np.uint8
        assert got.extra["stress_xx"].dtype == np.float32
        assert got.particles.x.ctypes.data % 8 == 0  # aligned views


def test_frame_at_seeks_nearest_frame_at_or_before(finished):
    path, want = finished
    frames = [r for r in want if isinstance(r, Frame)]
    with _quiet_open(path) as log:
        for f in frames:
            assert log.frame_at(f.t).index == f.index
            assert log.frame_at(f.t + 0.0004).index == f.index  # between frames: the earlier
        assert log.frame_at(-1.0).index == 0  # before the first frame: the first
        assert log.frame_at(10.0).index == log.frame_at(math.inf).index == frames[-1].index
        assert_records_equal([log.frame_at(0.002)], [frames[2]])


def test_metadata_and_attachment_written_first_without_wall_clock(finished):
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from mcap.records import Attachment, Chunk, Header, Metadata

    path, _ = finished
    with open(path, "rb") as f:
        kinds = [type(r) for r in StreamReader(f, emit_chunks=True).records]
    assert kinds[:3] == [Header, Metadata, Attachment]
    assert kinds.index(Chunk) > 2
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = list(reader.iter_metadata())
        attachments = list(reader.iter_attachments())
    assert [m.name for m in meta] == ["slopewatch"]
    assert meta[0].metadata["format_version"] == LOG_FORMAT_VERSION
    assert json.loads(meta[0].metadata["scenario"]) == json.loads(json.dumps(SCENARIO))
    assert [(a.name, a.media_type, a.create_time, a.log_time) for a in attachments] == [
        ("scenario.json", "application/json", 0, 0)]


def test_stock_mcap_reader_opens_our_file(finished):
    """Any MCAP tool can read the log: stock reader, JSON and Arrow decoders of their own."""
    import pyarrow as pa
    from mcap.reader import make_reader

    path, want = finished
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = list(reader.iter_messages())
    topics = {c.topic: (c.message_encoding, summary.schemas[c.schema_id].encoding)
              for c in summary.channels.values()}
    assert topics == {"/frames": ("arrow", "arrow"), "/probe_e": ("json", "jsonschema"),
                      "/plate": ("json", "jsonschema"), "/bond_breaks": ("json", "jsonschema"),
                      "/bonds": ("json", "jsonschema"), "/run_end": ("json", "jsonschema")}
    assert len(messages) == len(want)
    frames = [r for r in want if isinstance(r, Frame)]
    arrow = [m for _, c, m in messages if c.topic == "/frames"]
    table = pa.ipc.open_stream(arrow[0].data).read_all()
    assert table.column("t")[0].as_py() == frames[0].t

    def plane_bits(table, name):  # a float column is its float32 bytes plane by plane
        planes = table.column(name).combine_chunks().flatten().to_numpy()
        return np.ascontiguousarray(planes.reshape(4, -1).T).view("<u4").ravel()

    # a whole (key) frame: the float32 values themselves (docs/log-format.md)
    np.testing.assert_array_equal(plane_bits(table, "c_fn").view("<f4"), frames[0].contacts.fn.astype(np.float32))
    # the next one, a delta frame: zigzag differences of the float32 bits from the frame before
    delta = pa.ipc.open_stream(arrow[1].data).read_all()
    assert delta.schema.metadata[b"slopewatch.delta"] == b"0"
    z = plane_bits(delta, "p_x")
    d = (z >> np.uint32(1)) ^ (np.uint32(0) - (z & np.uint32(1)))
    x0 = frames[0].particles.x.astype("<f4").view("<u4")
    np.testing.assert_array_equal((x0 + d).view("<f4"), frames[1].particles.x.astype(np.float32))
    assert [m.log_time for m in arrow] == [round(f.t * 1e9) for f in frames]
    plates = [json.loads(m.data) for _, c, m in messages if c.topic == "/plate"]
    assert plates[1] == {"t": 0.001, "x": -0.0625, "y": 0.04 - 5e-6, "fx": 0.01, "fy": 1.5}
    probe0 = [json.loads(m.data) for _, c, m in messages if c.topic == "/probe_e"][0]
    assert probe0["vx"] is None  # NaN stored as null (JSON has no NaN)
    schema = json.loads(summary.schemas[next(c.schema_id for c in summary.channels.values()
                                             if c.topic == "/bond_breaks")].data)
    assert schema["properties"]["mode"]["enum"] == ["tension", "shear"]
    assert "m/s" in json.loads(summary.schemas[next(c.schema_id for c in summary.channels.values()
                                                    if c.topic == "/probe_e")].data)["properties"]["vx"]["description"]
    assert summary.statistics.message_count == len(want)


def test_reading_a_log_imports_no_numba():
    code = ("import sys, sim.log, sim.cli_log; from sim.log import open_log, follow_log;"
            "sys.exit(1 if 'numba' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_same_records_give_same_bytes(tmp_path, records):
    write_log(tmp_path / "a.mcap", records)
    write_log(tmp_path / "b.mcap", records)
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_compressed_chunks_round_trip(tmp_path, records, compression):
    path = tmp_path / "c.mcap"
    run_end = write_log(path, records, compression=compression)
    with _quiet_open(path) as log:
        assert_records_equal(list(log.records()), records + [run_end])
    assert_records_equal(list(read_stream(io.BytesIO(path.read_bytes()))), records + [run_end])


def test_writer_rejects_misuse(tmp_path):
    w = LogWriter(tmp_path / "m.mcap", SCENARIO, CODE_VERSION)
    w.write_frame(make_frame(0, 0.002))
    with pytest.raises(ValueError, match="time order"):
        w.write_frame(make_frame(1, 0.001))
    with pytest.raises(TypeError, match="Frame"):
        w.write_frame(ProbeSample(0.0, 0.0, 0.0, 1))
    with pytest.raises(TypeError, match="PlateSample"):
        w.write_plate(ProbeSample(0.0, 0.0, 0.0, 1))
    with pytest.raises(ValueError, match="reserved"):
        w.write_frame(make_frame(1, 0.003, extra={"p_x": np.zeros(3)}))
    w.finish()
    w.finish()  # safe twice
    with pytest.raises(ValueError, match="finished"):
        w.write_frame(make_frame(2, 0.004))
    with _quiet_open(tmp_path / "m.mcap") as log:
        assert log.frame_count == 1 and log.run_end == RunEnd(t=0.002, frames=1, status="finished")


def test_writer_accepts_a_scenario_object():
    from sim.scenario import Scenario

    buf = io.BytesIO()
    with LogWriter(buf, Scenario(seed=7), CODE_VERSION) as w:
        w.write_frame(make_frame(0, 0.0))
    stream = read_stream(io.BytesIO(buf.getvalue()))
    assert [type(r) for r in stream] == [Frame, RunEnd]
    assert Scenario.from_dict(stream.scenario) == Scenario(seed=7)


def test_exception_in_with_block_writes_error_run_end(tmp_path):
    path = tmp_path / "e.mcap"
    with pytest.raises(RuntimeError, match="blew up"):
        with LogWriter(path, SCENARIO, CODE_VERSION) as w:
            w.write_frame(make_frame(0, 0.0))
            w.write_frame(make_frame(1, 0.001))
            raise RuntimeError("blew up at step 7")
    with _quiet_open(path) as log:
        assert log.finished and log.frame_count == 2
        assert log.run_end == RunEnd(t=0.001, frames=2, status="error", message="blew up at step 7")


def test_a_second_writer_on_a_live_log_is_refused(tmp_path):
    path = tmp_path / "live.mcap"
    with LogWriter(path, SCENARIO, CODE_VERSION) as w:
        w.write_frame(make_frame(0, 0.0))
        with pytest.raises(OSError, match="another process is writing"):
            LogWriter(path, SCENARIO, CODE_VERSION)
        w.write_frame(make_frame(1, 0.001))  # the live log was not clobbered
    assert _quiet_open(path).frame_count == 2
    # a regular file handed over as a file object (e.g. stdout redirected to a file) is locked too
    with open(tmp_path / "redirected.mcap", "wb") as f, LogWriter(f, SCENARIO, CODE_VERSION) as w:
        with pytest.raises(OSError, match="another process is writing"):
            LogWriter(tmp_path / "redirected.mcap", SCENARIO, CODE_VERSION)


# --- crashed and cut files -------------------------------------------------------------------


def _tiny_log(path):
    """A small log (about 17 kB): two tiny frames, one probe sample, the end marker."""
    records = [make_frame(0, 0.0, n=3, m=2), ProbeSample(t=0.0, vx=1e-3, vy=-2e-3, n=3),
               make_frame(1, 0.001, n=3, m=2)]
    with LogWriter(path, {"name": "tiny"}, CODE_VERSION) as w:
        for r in records:
            w.write_record(r)
    return records + [RunEnd(t=0.001, frames=2, status="finished")]


def _boundaries(path):
    """End offsets of every chunk and of the frame chunks, from the stock reader's index."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    frame_ch = next(c.id for c in summary.channels.values() if c.topic == "/frames")
    ends = sorted(ci.chunk_start_offset + ci.chunk_length for ci in summary.chunk_indexes)
    frame_ends = sorted(ci.chunk_start_offset + ci.chunk_length for ci in summary.chunk_indexes
                        if frame_ch in ci.message_index_offsets)
    first = min(ci.chunk_start_offset for ci in summary.chunk_indexes)
    return ends, frame_ends, first


def test_cut_at_every_byte_offset(tmp_path):
    """Each prefix of a small log reads exactly its complete frames, with the documented
    warning, or (before the metadata is complete) the documented one-line error."""
    full = tmp_path / "full.mcap"
    want = _tiny_log(full)
    data = full.read_bytes()
    ends, frame_ends, first_chunk = _boundaries(full)
    cut_path = tmp_path / "cut.mcap"
    grow = open(cut_path, "wb", buffering=0)  # grown one byte a step: truncating is slow here
    errors, checked = 0, set()
    for cut in range(len(data)):
        if cut:
            grow.write(data[cut - 1:cut])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                log = open_log(cut_path)
            except LogFormatError as exc:
                assert cut < first_chunk, cut  # only before the metadata is complete
                msg = str(exc)
                assert "\n" not in msg and str(cut_path) in msg and "byte" in msg
                errors += 1
                continue
        with log:
            n_frames = sum(end <= cut for end in frame_ends)
            n_records = sum(end <= cut for end in ends)
            assert log.frame_count == n_frames, cut
            assert log.finished == (n_records == len(want)) and not log.indexed, cut
            assert (ends[n_records - 1] if n_records else 0) <= log.truncated_at <= cut
            if n_records not in checked:  # decode everything once per distinct prefix
                checked.add(n_records)
                assert_records_equal(list(log.records()), want[:n_records])
        messages = [str(w.message) for w in caught]
        assert [w.category for w in caught] == [LogTruncatedWarning], (cut, messages)
        assert f"read {n_frames} complete frame(s)" in messages[0] and "byte" in messages[0]
    grow.close()
    assert 0 < errors < first_chunk + 1 and checked == set(range(len(want) + 1))
    # the complete file reads as finished and indexed, without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with open_log(full) as log:
            assert log.finished and log.indexed
            assert_records_equal(list(log.records()), want)


def test_cut_stream_at_many_offsets(tmp_path):
    """read_stream on prefixes: complete records only, then a warning (or the error).

    Every 5th offset plus each chunk boundary and its neighbours (the stream reader shares
    the record splitter that the every-offset test above drives through open_log).
    """
    path = tmp_path / "s.mcap"
    want = _tiny_log(path)
    data = path.read_bytes()
    ends, _, first_chunk = _boundaries(path)
    cuts = set(range(0, len(data) + 1, 5)) | {e + d for e in ends for d in (-1, 0, 1)} | {len(data)}
    for cut in sorted(cuts):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                got = list(read_stream(io.BytesIO(data[:cut])))
            except LogFormatError as exc:
                assert cut < first_chunk and "\n" not in str(exc), cut
                continue
        n_records = sum(end <= cut for end in ends)
        assert [type(r) for r in got] == [type(r) for r in want[:n_records]], cut
        if n_records == len(want):
            assert not caught  # the RunEnd arrived: finished, whatever follows
        else:
            assert [w.category for w in caught] == [LogTruncatedWarning], cut


def test_crashed_log_reads_and_recovers(tmp_path):
    records = make_records(4, seed=2)
    path = tmp_path / "crash.mcap"
    write_log(path, records, finish=False)
    with pytest.warns(LogTruncatedWarning, match=r"read 4 complete frame\(s\)"):
        log = open_log(path)
    assert not log.finished and not log.indexed and log.truncated_at == path.stat().st_size
    assert_records_equal(list(log.records()), records)
    assert log.frame_at(0.0021).index == 2
    log.close()
    out = tmp_path / "recovered.mcap"
    with pytest.warns(LogTruncatedWarning):
        result = recover_log(path, out)
    assert result == {"frames": 4, "truncated_at": path.stat().st_size, "added_run_end": True}
    with _quiet_open(out) as fixed:
        assert fixed.indexed and fixed.finished
        assert fixed.run_end.status == "error" and f"byte {path.stat().st_size}" in fixed.run_end.message
        assert fixed.run_end.frames == 4 and fixed.run_end.t == records[-1].t
        assert_records_equal(list(fixed.records())[:-1], records)
    with pytest.raises(ValueError, match="refusing to overwrite"):
        recover_log(out, out)


# --- foreign and corrupt files -------------------------------------------------------------


def _one_line_error(path, match):
    with pytest.raises(LogFormatError) as info:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LogTruncatedWarning)
            log = open_log(path)
            list(log.records())
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg and "byte" in msg, msg
    assert match in msg, msg
    assert isinstance(info.value, ValueError)


def test_foreign_files_give_one_line_errors(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("just some text, long enough to have a footer-sized tail........\n")
    _one_line_error(text, "not an MCAP file")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    _one_line_error(empty, "not a log")
    rnd = tmp_path / "random.bin"
    rnd.write_bytes(np.random.default_rng(0).bytes(5000))
    _one_line_error(rnd, "not an MCAP file")


def test_an_mcap_file_from_another_tool_is_refused(tmp_path):
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("x", "jsonschema", b"{}")
        ch = w.register_channel("/x", "json", sid)
        w.add_message(ch, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    _one_line_error(path, "not a slopewatch log")


def _chunk_offsets(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    frame_ch = next(c.id for c in summary.channels.values() if c.topic == "/frames")
    return [ci.chunk_start_offset for ci in summary.chunk_indexes if frame_ch in ci.message_index_offsets]


def test_corrupt_chunk_data_is_caught_by_crc(finished, tmp_path):
    path, _ = finished
    data = bytearray(path.read_bytes())
    at = _chunk_offsets(path)[2] + 200
    data[at] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    _one_line_error(bad, "CRC mismatch")
    cut = tmp_path / "flipped-crashed.mcap"  # same damage, sequential (crashed-file) reader
    cut.write_bytes(bytes(data[:-100]))
    _one_line_error(cut, "CRC mismatch")


def test_huge_length_field_is_an_error_not_an_allocation(finished, tmp_path):
    path, _ = finished
    data = bytearray(path.read_bytes())
    at = _chunk_offsets(path)[1]
    struct.pack_into("<Q", data, at + 1, 1 << 62)
    bad = tmp_path / "huge.mcap"
    bad.write_bytes(bytes(data[: len(data) - 50]))  # no footer: the sequential reader meets it
    _one_line_error(bad, f"record at byte {at} claims")
    stream = io.BytesIO(bytes(data))
    with pytest.raises(LogFormatError, match="claims"):
        list(read_stream(stream))


def test_unknown_opcode_is_corrupt(finished, tmp_path):
    path, _ = finished
    data = bytearray(path.read_bytes())
    at = _chunk_offsets(path)[1]
    data[at] = 0x42
    bad = tmp_path / "opcode.mcap"
    bad.write_bytes(bytes(data[:-50]))
    _one_line_error(bad, f"unknown record opcode 0x42 at byte {at}")


def test_missing_file():
    with pytest.raises(FileNotFoundError, match="no such log"):
        open_log("/nonexistent/run.mcap")


# --- pipes and stdout -------------------------------------------------------------------


def test_write_to_stdout_and_read_stream_from_a_pipe(tmp_path):
    code = ("import sys; sys.path.insert(0, sys.argv[1]);"
            "from log_samples import make_records, write_log; write_log('-', make_records(5, seed=9))")
    proc = subprocess.Popen([sys.executable, "-c", code, str(HERE)], stdout=subprocess.PIPE)
    reader = read_stream(proc.stdout)
    got = list(reader)
    assert proc.wait(timeout=60) == 0
    assert reader.finished and reader.scenario == json.loads(json.dumps(SCENARIO))
    want = make_records(5, seed=9)
    assert_records_equal(got[:-1], want)
    assert got[-1] == RunEnd(t=0.004, frames=5, status="finished")
    # the piped bytes are the same as a file's (the counting wrapper gives the same offsets)
    write_log(tmp_path / "f.mcap", want)
    out = subprocess.run([sys.executable, "-c", code, str(HERE)], stdout=subprocess.PIPE, check=True)
    assert out.stdout == (tmp_path / "f.mcap").read_bytes()


def test_read_stream_warns_without_run_end():
    buf = io.BytesIO()
    write_log(buf, make_records(3), finish=False)
    buf.seek(0)
    with pytest.warns(LogTruncatedWarning, match=r"read 3 complete frame\(s\)"):
        got = list(read_stream(buf))
    assert sum(isinstance(r, Frame) for r in got) == 3


def test_follow_a_finished_file_stops_at_run_end(finished):
    path, want = finished
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert_records_equal(list(follow_log(path, wait_timeout=5)), want)


# --- McapJsonWriter ------------------------------------------------------------------------


def test_mcap_json_writer(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "monitor.mcap"
    schema = {"title": "asp", "type": "object", "properties": {"value": {"type": ["number", "null"]}}}
    with McapJsonWriter(path, metadata={"source": "run.mcap"}) as w:
        for k in range(5):
            w.write("/monitor/asp", 0.001 * k, {"value": np.float64(k) if k != 3 else math.nan}, schema)
        w.write("/monitor/alarm", 0.004, {"frame": np.int64(4)}, {"type": "object"})
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        got = [(c.topic, m.log_time, json.loads(m.data)) for _, c, m in reader.iter_messages()]
        meta = list(reader.iter_metadata())
    assert len(summary.schemas) == 2 and len(summary.channels) == 2
    assert got[3] == ("/monitor/asp", 3000000, {"value": None})
    assert got[-1] == ("/monitor/alarm", 4000000, {"frame": 4})
    assert meta[0].metadata == {"source": "run.mcap"}


# --- export --------------------------------------------------------------------------------


def test_export_parquet_tables(finished, tmp_path):
    import pyarrow.parquet as pq

    path, want = finished
    frames = [r for r in want if isinstance(r, Frame)]
    ticks = []
    with _quiet_open(path) as log:
        result = export_parquet(log, tmp_path / "out", every=2, progress=ticks.append, batch_frames=2)
    assert sum(ticks) == len(frames) and result["frames"] == 3
    parts = pq.read_table(tmp_path / "out" / "particles.parquet")
    contacts = pq.read_table(tmp_path / "out" / "contacts.parquet")
    assert parts.column_names == ["frame", "t", "id", "x", "y", "vx", "vy", "omega", "radius"]
    assert contacts.column_names == ["frame", "t", "i", "j", "fn", "fn_contact", "fn_bond", "ft", "bonded"]
    kept = frames[::2]
    assert parts.num_rows == sum(len(f.particles) for f in kept)
    f2 = frames[2]
    sel = parts.filter(parts.column("frame").to_numpy() == 2)
    f2 = as_v2(f2)  # the values the log stores
    np.testing.assert_array_equal(sel.column("x").to_numpy(), f2.particles.x)
    assert set(sel.column("t").to_numpy()) == {f2.t}
    selc = contacts.filter(contacts.column("frame").to_numpy() == 2)
    np.testing.assert_array_equal(selc.column("fn").to_numpy(), f2.contacts.fn)
    np.testing.assert_array_equal(selc.column("bonded").to_numpy(), f2.contacts.bonded)
    assert os.path.exists(result["contacts"])


# --- one reader protocol ---------------------------------------------------------------------


def test_every_reader_is_a_log_reader_and_a_context_manager(finished):
    from sim.log import LogReader, open_records

    path, want = finished
    readers = [open_log(path), follow_log(path, wait_timeout=5), read_stream(io.BytesIO(path.read_bytes()))]
    for reader in readers:
        assert isinstance(reader, LogReader)
        with reader as r:
            assert r is reader
            assert_records_equal(list(r.records()), want)
            assert r.finished and r.scenario == json.loads(json.dumps(SCENARIO)) and r.frame_count == 6
    assert readers[0]._file.closed  # the file reader released its file


def test_open_records_gives_a_closable_reader_and_keeps_the_first_record(finished):
    from sim.log import open_records

    path, want = finished
    for source, kw in ((path, {}), (path, {"follow": True, "wait_timeout": 5}),
                       ("-", {"stdin": io.BytesIO(path.read_bytes())})):
        reader, scenario = open_records(source, **kw)
        with reader:
            assert scenario.name == SCENARIO["name"]
            assert_records_equal(list(reader), want)  # the record peeked for the scenario is still first
    offline, _ = open_records(path)
    with offline:
        pass
    assert offline._file.closed


def test_raw_messages_copy_a_log_byte_for_byte(finished, tmp_path):
    path, want = finished
    copy = tmp_path / "copy.mcap"
    # the same writer settings as the original (write_log: uncompressed chunks)
    with open_log(path) as log, LogWriter(copy, log.scenario, log.code_version, compression="none") as writer:
        for message in log.raw_messages():
            writer.write_raw(message)
        writer.finish(log.run_end)
    assert copy.read_bytes() == path.read_bytes()


# --- format version 2 (compact frames) and reading version 1 ----------------------------------


def test_version_1_logs_still_read_exactly(tmp_path):
    records = make_records(4, seed=3)
    path = tmp_path / "v1.mcap"
    frames = [r for r in records if isinstance(r, Frame)]
    w = LogWriter(path, SCENARIO, CODE_VERSION, frame_version=1)
    for r in records:
        w.write_record(r)
    w.finish(RunEnd(t=frames[-1].t, frames=len(frames), status="finished"))
    with open_log(path) as log:
        assert log.format_version == "1"
        assert_records_equal(list(log.records())[:-1], records, stored=1)


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("compression", ["lz4", "zstd", "none"])
def test_compact_frames_round_trip_to_float32_and_rebuild_ids(compression, version):
    from sim.log.format import decode_frame, encode_frame

    f = make_frame(3, 0.25, n=40, m=90, seed=5)
    got = decode_frame(encode_frame(f, version, compression), "test")
    assert_records_equal([got], [f])
    # ids in another order than 0..n-1 are stored (ids outside 0..n-1 are refused on read)
    p = f.particles
    odd = Frame(f.index, f.t, Particles.from_arrays(id=p.id[::-1], x=p.x, y=p.y, vx=p.vx, vy=p.vy,
                                                    omega=p.omega, radius=p.radius), f.contacts)
    assert decode_frame(encode_frame(odd, version, compression), "test").particles.id.tolist() == p.id[::-1].tolist()


@pytest.mark.parametrize("span", [1, 126, 127, 32766, 32767, 100_000])
def test_version_3_stores_contact_differences_in_the_narrowest_integer_exactly(span):
    import pyarrow as pa

    from sim.log.format import decode_frame, encode_frame

    n = span + 2
    i = np.array([0, 0, 1, span, 1])  # not sorted: a negative difference too
    j = np.array([1, span + 1, span, span + 1, 2])
    c = Contacts.from_arrays(i=i, j=j, fn=np.ones(5), fn_contact=np.ones(5), fn_bond=np.zeros(5),
                             ft=np.zeros(5), bonded=np.zeros(5))
    z = np.zeros(n)
    p = Particles.from_arrays(id=np.arange(n), x=z, y=z, vx=z, vy=z, omega=z, radius=np.full(n, 1e-3))
    blob = encode_frame(Frame(0, 0.0, p, c), 3)
    got = decode_frame(blob, "test").contacts
    assert got.i.tolist() == i.tolist() and got.j.tolist() == j.tolist()
    width = pa.ipc.open_stream(blob).schema.field("c_dj").type.value_type.bit_width
    assert width == (8 if span + 1 <= 127 else 16 if span + 1 <= 32767 else 32)  # j - i up to span + 1


def test_version_2_logs_still_read_exactly(tmp_path):
    """A log as version 2 wrote it (lz4 buffers, uncompressed chunks) reads as it did."""
    records = make_records(4, seed=6)
    path = tmp_path / "v2.mcap"
    frames = [r for r in records if isinstance(r, Frame)]
    w = LogWriter(path, SCENARIO, CODE_VERSION, frame_version=2, compression="none")
    for r in records:
        w.write_record(r)
    w.finish(RunEnd(t=frames[-1].t, frames=len(frames), status="finished"))
    with open_log(path) as log:
        assert log.format_version == "2"
        assert_records_equal(list(log.records())[:-1], records)


def test_a_default_log_compresses_its_chunks_with_zstd_and_reads_back(tmp_path):
    from mcap.reader import make_reader

    records = make_records(3, seed=8)
    path = tmp_path / "v3.mcap"
    w = LogWriter(path, SCENARIO, CODE_VERSION)
    for r in records:
        w.write_record(r)
    w.finish()
    with open(path, "rb") as f:
        chunks = list(make_reader(f).get_summary().chunk_indexes)
    assert chunks and {c.compression for c in chunks} == {"zstd"}
    with open_log(path) as log:
        assert log.format_version == LOG_FORMAT_VERSION == "3"
        assert_records_equal(list(log.records())[:-1], records)


def test_version_2_is_smaller_and_the_resolution_is_as_documented():
    from sim.log.format import encode_frame

    f = make_frame(0, 0.0, n=1600, m=3500, seed=1)
    v1, v2 = encode_frame(f, 1).size, encode_frame(f, 2).size
    assert v2 < 0.5 * v1
    # float32 positions in a 0.125 m box: steps of at most 2^-27 m (7.5 nm)
    x = np.linspace(-0.125, 0.125, 10001)
    assert np.max(np.abs(x.astype(np.float32) - x)) <= 2.0**-27 / 2


def test_recovering_a_version_1_log_keeps_version_1(tmp_path):
    from sim.log import recover_log

    records = make_records(3, seed=4)
    src, dst = tmp_path / "v1.mcap", tmp_path / "fixed.mcap"
    w = LogWriter(src, SCENARIO, CODE_VERSION, frame_version=1)
    for r in records:
        w.write_record(r)
    w._out.target.stream.flush()  # a writer that died: no end marker, no summary
    with pytest.warns(LogTruncatedWarning):
        recover_log(src, dst)
    w._out.target.close()
    with open_log(dst) as log:
        assert log.format_version == "1"
        assert_records_equal(list(log.records())[:-1], records, stored=1)


# --- version 3 delta frames ----------------------------------------------------------------


def _delta_log(path, n_frames=75, **kw):
    """A default (version 3) log of frames with the same 40 grains and changing contacts (new
    pairs, lost pairs), every scalar kind between them."""
    records = [r if not isinstance(r, Frame) else make_frame(r.index, r.t, n=40, m=90, seed=7)
               for r in make_records(n_frames, seed=7)]
    w = LogWriter(path, SCENARIO, CODE_VERSION, **kw)
    for r in records:
        w.write_record(r)
    w.finish()
    return records


def test_delta_frames_read_back_exactly_in_order_and_out_of_order(tmp_path):
    from sim.log.format import KEY_EVERY, frame_follows

    path = tmp_path / "d.mcap"
    records = _delta_log(path)
    frames = [r for r in records if isinstance(r, Frame)]
    with open_log(path) as log:
        raw = [m for m in log.raw_messages() if m.topic == "/frames"]
        # a whole frame every KEY_EVERY frames, each other one follows the frame before it
        assert [frame_follows(m.data) for m in raw] == [None if k % KEY_EVERY == 0 else k - 1
                                                       for k in range(len(frames))]
        assert_records_equal(list(log.records())[:-1], records)
        order = np.random.default_rng(3).permutation(len(frames))
        assert_records_equal([log.frame_at(frames[k].t) for k in order], [frames[k] for k in order])
        assert log.t_end == frames[-1].t
        # two iterators at once share the file's decoder
        pairs = list(zip(log.frames(), log.frames()))
        assert_records_equal([a for a, _ in pairs], frames)
        assert_records_equal([b for _, b in pairs], frames)
    with open(path, "rb") as f:
        assert_records_equal([r for r in read_stream(f) if isinstance(r, Frame)], frames)


def test_a_frame_with_other_grains_is_stored_whole_and_a_copied_log_stays_readable(tmp_path):
    from sim.log.format import frame_follows

    path = tmp_path / "g.mcap"
    w = LogWriter(path, SCENARIO, CODE_VERSION)
    frames = [make_frame(0, 0.0, n=40, m=90), make_frame(1, 0.001, n=40, m=90),
              make_frame(2, 0.002, n=41, m=90), make_frame(3, 0.003, n=41, m=90)]
    for f in frames:
        w.write_frame(f)
    w.finish()
    with open_log(path) as log:
        assert [frame_follows(m.data) for m in log.raw_messages() if m.topic == "/frames"] == [None, 0, None, 2]
        assert_records_equal(list(log.frames()), frames)
        copy = tmp_path / "copy.mcap"
        with LogWriter(copy, log.scenario, log.code_version) as c:
            for m in log.raw_messages():
                c.write_raw(m)
            c.write_frame(make_frame(4, 0.004, n=41, m=90))  # after copied frames: whole
    with open_log(copy) as log:
        assert_records_equal(list(log.frames()), frames + [make_frame(4, 0.004, n=41, m=90)])


def test_a_delta_frame_without_the_frame_it_follows_is_refused_or_skipped_with_a_warning(tmp_path):
    from sim.log.format import MissingReference, decode_frame, encode_frame

    f0, f1 = make_frame(0, 0.0, n=40, m=90), make_frame(1, 0.001, n=40, m=90)
    with pytest.raises(MissingReference, match="frame 1 is stored as a difference from frame 0"):
        decode_frame(encode_frame(f1, previous=f0), "here")
    with pytest.raises(LogFormatError, match="difference from frame 0"):
        decode_frame(encode_frame(f1, previous=f0), "here", make_frame(5, 0.0, n=40, m=90))
    with pytest.raises(ValueError, match="same grains"):
        encode_frame(make_frame(1, 0.001, n=41), previous=f0)
    # a stream that lost a frame's chunk: the frames after it up to the next whole one are
    # skipped with one warning, the rest is read
    path = tmp_path / "d.mcap"
    records = _delta_log(path, n_frames=40, compression="none")
    frames = [r for r in records if isinstance(r, Frame)]
    raw = bytearray(path.read_bytes())
    from tests.test_reliability import chunk_offsets

    size = lambda o: 9 + struct.unpack_from("<Q", raw, o + 1)[0]
    # the chunks that hold a frame (the first one also holds the schemas and channels)
    frame_chunks = [o for o in chunk_offsets(bytes(raw)) if b"slopewatch.frame" in raw[o:o + size(o)]]
    assert len(frame_chunks) == len(frames)
    raw[frame_chunks[3]] ^= 0x80  # frame 3's chunk becomes a "private" record
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = [r for r in read_stream(io.BytesIO(bytes(raw))) if isinstance(r, Frame)]
    assert [f.index for f in got] == [0, 1, 2, *range(32, 40)]
    assert_records_equal(got, frames[:3] + frames[32:])
    skipped = [w for w in caught if "frames skipped up to the next whole frame" in str(w.message)]
    assert len(skipped) == 1 and "frame 4 is stored as a difference from frame 3" in str(skipped[0].message)


def test_sorted_contact_lists_are_stored_as_kept_and_added_pairs_exactly(tmp_path):
    """The simulator's contact lists are sorted by pair: a delta frame stores which pairs of
    the frame before are kept and the added ones; pairs come and go, none stay, all change."""
    import pyarrow as pa

    rng = np.random.default_rng(11)
    pool = np.array([(i, j) for i in range(40) for j in range(i + 1, min(i + 6, 40))])

    def frame(k, pick):
        f = make_frame(k, 0.001 * k, n=40, m=len(pick), seed=k)
        i, j = pool[pick, 0], pool[pick, 1]
        c = f.contacts
        return Frame(k, f.t, f.particles, Contacts.from_arrays(i=i, j=j, fn=c.fn, fn_contact=c.fn_contact,
                                                             fn_bond=c.fn_bond, ft=c.ft, bonded=c.bonded))

    picks = [np.sort(rng.choice(len(pool), 120, replace=False))]
    for _ in range(5):
        keep = picks[-1][rng.random(len(picks[-1])) < 0.9]
        new = rng.choice(np.setdiff1d(np.arange(len(pool)), keep), 15, replace=False)
        picks.append(np.sort(np.concatenate((keep, new))))
    picks += [np.zeros(0, np.int64), picks[0], np.setdiff1d(np.arange(len(pool)), picks[0])]
    frames = [frame(k, p) for k, p in enumerate(picks)]
    path = tmp_path / "m.mcap"
    with LogWriter(path, SCENARIO, CODE_VERSION) as w:
        for f in frames:
            w.write_frame(f)
    with open_log(path) as log:
        msgs = [m for m in log.raw_messages() if m.topic == "/frames"]
        merged = [pa.ipc.open_stream(m.data).schema.metadata.get(b"slopewatch.contacts") for m in msgs]
        assert merged == [None] + [b"merge"] * (len(frames) - 1)
        assert_records_equal(list(log.frames()), frames)


def test_frame_at_moving_forward_continues_from_the_frame_it_holds(tmp_path):
    path = tmp_path / "d.mcap"
    frames = [r for r in _delta_log(path) if isinstance(r, Frame)]
    with open_log(path) as log:
        decoded = []
        real = log._decoder.decode
        log._decoder.decode = lambda msg: decoded.append(1) or real(msg)
        assert_records_equal([log.frame_at(f.t) for f in frames[40:50]], frames[40:50])
        # frame 40: a first try (it follows 39), the key frame 32 and 33..39, itself again;
        # then one decode each
        assert len(decoded) == 1 + 8 + 1 + 9


def test_zstd_chunks_decompress_right_in_turn_and_after_a_corrupt_one():
    """The decompressor is kept between chunks (per thread): each chunk still gives its own
    bytes, also after a chunk that failed, and in another thread."""
    import threading

    import zstandard

    from sim.log.parser import decompress

    payloads = [bytes(range(256)) * 40, b"slope" * 999, b""]
    packed = [zstandard.compress(p) for p in payloads]
    for p, z in zip(payloads, packed):
        assert bytes(decompress("zstd", memoryview(z), len(p), "t")) == p
    with pytest.raises(LogFormatError, match="corrupt zstd chunk"):
        decompress("zstd", memoryview(packed[0][:-9] + b"\x00" * 9), len(payloads[0]), "t")
    assert bytes(decompress("zstd", memoryview(packed[1]), len(payloads[1]), "t")) == payloads[1]
    other = []
    thread = threading.Thread(target=lambda: other.append(bytes(decompress("zstd", memoryview(packed[0]),
                                                                           len(payloads[0]), "t"))))
    thread.start()
    thread.join()
    assert other == [payloads[0]]
