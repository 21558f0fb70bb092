"""The MCAP recorder: channels with JSON schemas, one message per put, a bounded queue that drops
(and counts) instead of blocking, files readable after a crash up to the last complete chunk."""

from __future__ import annotations

import json
import math
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from teleopnet import channels
from teleopnet.errors import ConfigError
from teleopnet.recording import mcap_internals
from teleopnet.recording.convert import record_trace
from teleopnet.recording.reader import read_recording
from teleopnet.recording.writer import McapRecorder, check_record_path, tick_encoder


def _tick(k: float, n: int = 2, peer: bool = True) -> tuple[object, ...]:
    q = np.full(n, 0.1 * k)
    return (k * 1e-3, q, q * 2, q * 3, np.zeros(n), (q - 0.01) if peer else None,
            k * 1e-3 - 0.05 if peer else math.nan, 0.01, 0.995, 0.5, -0.1, 0.2, 1, 12.0)


def test_tick_encoder_is_valid_json_with_nulls_for_missing_values() -> None:
    enc = tick_encoder(2)
    m = json.loads(enc(_tick(5, peer=False)))
    assert list(m) == list(channels.TICK_FIELDS)
    assert m["peer_q"] == [None, None] and m["error"] == [None, None]
    assert m["peer_t_send_s"] is None and m["delay_raw_s"] is None
    m = json.loads(enc(_tick(5)))
    assert m["error"] == pytest.approx([0.01, 0.01])
    assert m["delay_raw_s"] == pytest.approx(0.05)
    assert m["q"] == pytest.approx([0.5, 0.5]) and m["state"] == 1


def test_recording_has_every_channel_with_its_schema_and_every_message(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path, poll_s=0.005)
    ch = rec.add_channel("/local/tick", "tick", tick_encoder(2))
    tel = rec.add_channel("/local/telemetry", "telemetry")
    rec.start({"side": "local", "session": "t", "n": 2, "t0_unix_ns": 123})
    for k in range(500):
        assert rec.put(ch, 1000 + k, _tick(k))
    rec.put(tel, 2000, b'{"kind":"site"}')
    stats = rec.close({"ticks": 500})
    assert stats["written"] == 501 and stats["dropped"] == 0 and stats["error"] is None
    with path.open("rb") as f:  # the standard reader, with the summary section
        r = make_reader(f)
        summ = r.get_summary()
        assert summ is not None and summ.statistics is not None
        topics = {c.topic: c for c in summ.channels.values()}
        assert set(topics) == {"/local/tick", "/local/telemetry"}
        for c in topics.values():
            s = summ.schemas[c.schema_id]
            assert s.encoding == "jsonschema" and c.message_encoding == "json"
            json.loads(s.data)  # a JSON schema
        assert summ.statistics.channel_message_counts[topics["/local/tick"].id] == 500
        for _, _, msg in r.iter_messages(topics=["/local/tick"]):
            json.loads(msg.data)
    got = read_recording(path)
    assert got.complete and got.run["t0_unix_ns"] == 123 and got.summary == {"ticks": 500}
    ts = [m["t_s"] for m in got.topic("/local/tick")]
    assert ts == pytest.approx([k * 1e-3 for k in range(500)])


def test_a_full_queue_drops_and_counts_and_never_blocks(tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "x.mcap", queue_capacity=100, poll_s=10.0)
    ch = rec.add_channel("/local/tick", "tick", tick_encoder(2))
    rec.start({"side": "local"})  # the writer sleeps 10 s: nothing drains meanwhile
    t0 = time.perf_counter()
    ok = [rec.put(ch, k, _tick(k)) for k in range(1000)]
    assert time.perf_counter() - t0 < 0.5  # 1000 puts never waited for the disk
    assert sum(ok) == 100 and rec.stats.dropped == 900
    stats = rec.close()
    assert stats["written"] == 100 and stats["dropped"] == 900
    assert len(read_recording(tmp_path / "x.mcap").topic("/local/tick")) == 100


def test_beside_a_loop_a_drain_stops_at_the_gaps_end_and_the_rest_follows(
        tmp_path: Path) -> None:
    rec = McapRecorder(tmp_path / "x.mcap", poll_s=10.0)  # the thread sleeps: drained here
    ch = rec.add_channel("/local/tick", "tick", tick_encoder(2))
    rec.start({"side": "local"})
    for k in range(300):
        rec.put(ch, k, _tick(k))
    assert rec._drain(until_ns=time.monotonic_ns())  # the gap is over: one message, then stop
    assert rec.stats.written == 1
    assert rec._drain(until_ns=time.monotonic_ns() + 10**9) is False  # a long gap: all of it
    assert rec.stats.written == 300
    for k in range(300, 310):
        rec.put(ch, k, _tick(k))
    assert rec._drain() is False and rec.stats.written == 310  # without a loop: all, always
    rec.close()
    got = read_recording(tmp_path / "x.mcap").topic("/local/tick")
    assert [m["t_s"] for m in got] == pytest.approx([k * 1e-3 for k in range(310)])


def test_beside_a_loop_the_message_that_finishes_a_chunk_waits_for_the_next_gap(
        tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    rec = McapRecorder(path, poll_s=10.0, chunk_size=4096)  # ~15 tick messages a chunk
    ch = rec.add_channel("/local/tick", "tick", tick_encoder(2))
    rec.start({"side": "local"})
    for k in range(100):
        rec.put(ch, k, _tick(k))
    far = time.monotonic_ns() + 10**10  # gaps long enough for everything
    stops = 0
    while rec._drain(until_ns=far):  # each stops before the message that finishes a chunk
        stops += 1
    assert rec.stats.written == 100
    rec.close()
    with path.open("rb") as f:
        summ = make_reader(f).get_summary()
    assert summ is not None
    assert stops == len(summ.chunk_indexes) - 1 >= 5  # every chunk but the last (closed) one
    assert all(not ci.message_index_offsets for ci in summ.chunk_indexes)  # no message index
    got = read_recording(path).topic("/local/tick")
    assert [m["t_s"] for m in got] == pytest.approx([k * 1e-3 for k in range(100)])


def test_a_file_cut_anywhere_reads_up_to_its_last_complete_chunk(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    rec = McapRecorder(path, chunk_size=4096, poll_s=0.005)
    ch = rec.add_channel("/remote/tick", "tick", tick_encoder(2))
    rec.start({"side": "remote"})
    for k in range(3000):
        rec.put(ch, k, _tick(k))
    rec.close()
    data = path.read_bytes()
    counts = []
    for frac in (0.2, 0.5, 0.77, 0.95):
        cut = tmp_path / f"cut{frac}.mcap"
        cut.write_bytes(data[: int(len(data) * frac)])
        got = read_recording(cut)
        assert not got.complete and got.truncated_error is not None
        ts = [m["t_s"] for m in got.topic("/remote/tick")]
        assert ts == pytest.approx([k * 1e-3 for k in range(len(ts))])  # a prefix, in order
        counts.append(len(ts))
    assert 0 < counts[0] < counts[1] < counts[2] <= counts[3] <= 3000  # 95 %: the summary


def test_file_is_readable_while_being_written(tmp_path: Path) -> None:
    """What a SIGKILL leaves: the writer flushes every batch, so a copy taken mid-run holds the
    chunks completed so far."""
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, chunk_size=4096, poll_s=0.005)
    ch = rec.add_channel("/local/tick", "tick", tick_encoder(2))
    rec.start({"side": "local"})
    stop = threading.Event()

    def feed() -> None:
        k = 0
        while not stop.is_set():
            rec.put(ch, k, _tick(k))
            k += 1
            time.sleep(0.0002)

    th = threading.Thread(target=feed)
    th.start()
    try:
        deadline = time.monotonic() + 10
        n = 0
        while n < 200 and time.monotonic() < deadline:
            time.sleep(0.05)
            shutil.copy(path, tmp_path / "snap.mcap")
            n = len(read_recording(tmp_path / "snap.mcap").topic("/local/tick"))
        assert n >= 200
    finally:
        stop.set()
        th.join()
        rec.close()


def test_bad_paths_and_files_are_one_line_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"\.mcap"):
        check_record_path(str(tmp_path / "run.txt"))
    with pytest.raises(ConfigError, match="no such directory"):
        check_record_path(str(tmp_path / "nope" / "run.mcap"))
    with pytest.raises(ConfigError, match="no such recording"):
        read_recording(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not mcap at all" * 10)
    with pytest.raises(ConfigError, match="not an MCAP recording"):
        read_recording(junk)


def test_lockstep_trace_records_the_same_tick_channels(sim, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from teleopnet.scenario import load_scenario

    res = sim("scattering", "push-release", duration=1.0)
    sc = load_scenario("push-release").with_overrides(duration_s=1.0)
    stats = record_trace(tmp_path / "sim.mcap", res, sc)
    assert stats["dropped"] == 0
    got = read_recording(tmp_path / "sim.mcap")
    n = len(res.trace.t)
    for side in ("local", "remote"):
        msgs = got.topic(f"/{side}/tick")
        assert len(msgs) == n
        assert set(msgs[0]) == set(channels.TICK_FIELDS)
    assert got.topic("/remote/tick")[10]["tau"] == pytest.approx(res.trace.tau_r[10].tolist())


def _write_stock_and_ours(path_stock: Path, path_ours: Path, n_msgs: int,
                          monkeypatch: pytest.MonkeyPatch) -> tuple[int, int]:
    """The same messages through a stock ``mcap`` Writer and through one with the recorder's
    two memory changes; returns the chunk counts."""
    import mcap.writer as mw
    import zstandard

    enc = tick_encoder(2)
    msgs = [enc(_tick(k)) for k in range(n_msgs)]

    def write(path: Path, ours: bool) -> int:
        if ours:
            assert mcap_internals.reuse_zstd_context()
        else:
            monkeypatch.setattr(mw, "zstandard", zstandard)
        with path.open("wb") as fh:
            w = mw.Writer(fh, chunk_size=16 * 1024, compression=mw.CompressionType.ZSTD)
            if ours:
                assert mcap_internals.compact_chunk_index(w)
            w.start(profile="teleopnet", library="teleopnet")
            sid = w.register_schema("tick", "jsonschema", b"{}")
            chans = [w.register_channel(t, "json", sid) for t in ("/local/tick", "/local/ev")]
            for k, m in enumerate(msgs):
                w.add_message(chans[k % 7 == 0], log_time=k * 10**6, data=m,
                              publish_time=k * 10**6, sequence=k)
            w.finish()
        with path.open("rb") as fh:
            return len(make_reader(fh).get_summary().chunk_indexes)  # type: ignore[union-attr]

    return write(path_stock, False), write(path_ours, True)


def test_compact_chunk_index_and_one_zstd_context_write_the_stock_writers_bytes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stock, ours = tmp_path / "stock.mcap", tmp_path / "ours.mcap"
    n_chunks, n_ours = _write_stock_and_ours(stock, ours, 3000, monkeypatch)
    assert n_chunks == n_ours > 20
    assert ours.read_bytes() == stock.read_bytes()
    with ours.open("rb") as fh:  # random access through the summary's chunk indexes
        r = make_reader(fh)
        got = [m.sequence for _, _, m in r.iter_messages(topics=["/local/ev"],
                                                          starting_at=1000 * 10**6)]
    assert got == [k for k in range(1000, 3000) if k % 7 == 0]


def test_the_recorder_keeps_about_a_tenth_of_a_kilobyte_per_chunk(tmp_path: Path) -> None:
    """What an hour of recording leaves in memory until close: the chunk indexes (module doc).
    The stock writer's objects are ~1.4 KB a chunk; the recorder's record bytes ~0.1 KB."""
    import tracemalloc

    enc = tick_encoder(2)
    msgs = [enc(_tick(k)) for k in range(300)]
    rec = McapRecorder(tmp_path / "r.mcap", chunk_size=4096)
    rec.add_channel("/local/tick", "tick")
    rec.add_channel("/local/ev", "tick")
    rec.start({"side": "local"})
    rec._stop.set()  # this test drives the writer itself, without the thread
    assert rec._thread is not None
    rec._thread.join()
    assert rec.compact_index and rec.zstd_one_context
    w = rec._writer
    held = getattr(w, mcap_internals.CHUNK_INDEX_ATTR)

    def chunks_and_memory(n_rounds: int) -> tuple[int, int]:
        for _ in range(n_rounds):
            for k, m in enumerate(msgs):
                w.add_message(1 + (k % 7 == 0), log_time=k, data=m, publish_time=k,
                              sequence=k)
        w.flush()  # ends the chunk in progress: no builder buffer in the figure
        return len(held), tracemalloc.get_traced_memory()[0]

    tracemalloc.start()
    try:
        c0, m0 = chunks_and_memory(2)
        c1, m1 = chunks_and_memory(20)
    finally:
        tracemalloc.stop()
    per_chunk = (m1 - m0) / (c1 - c0)
    assert c1 - c0 > 200
    assert per_chunk < 300, f"{per_chunk:.0f} B per chunk"
    rec.close()
    assert len(read_recording(tmp_path / "r.mcap").topic("/local/tick")) > 0


def test_the_mcap_private_names_the_recorder_relies_on_still_exist(tmp_path: Path) -> None:
    """``teleopnet.recording.mcap_internals`` reaches into ``mcap``'s writer; this fails the day
    ``mcap`` renames what it reaches for (the recorder would then fall back to the stock writer:
    a right file, but the memory and the chunk deferral lost)."""
    import mcap.writer as mw

    with (tmp_path / "x.mcap").open("wb") as fh:
        w = mw.Writer(fh, compression=mw.CompressionType.ZSTD)
        assert type(getattr(w, mcap_internals.CHUNK_INDEX_ATTR, None)) is list
        assert mcap_internals.compact_chunk_index(w)
        chunk = mcap_internals.chunk_in_progress(w)
        assert chunk is not None
        w.start(profile="teleopnet", library="teleopnet")
        sid = w.register_schema("tick", "jsonschema", b"{}")
        ch = w.register_channel("/local/tick", "json", sid)
        before = chunk.count
        w.add_message(ch, log_time=1, data=b"{}", publish_time=1, sequence=0)
        assert chunk.count - before == mcap_internals.MESSAGE_RECORD_BYTES + 2
        w.finish()
    assert mcap_internals.reuse_zstd_context()
