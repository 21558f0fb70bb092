"""MCAP recording off the control loop: a bounded hand-off queue and a writer thread.

The loop calls :meth:`McapRecorder.put` once per message: an O(1) append of a tuple of references
(the tick's arrays are new objects each tick, never mutated afterwards) to a ``deque``; when the
queue holds ``queue_capacity`` items the message is *dropped and counted* (``dropped``), never
waited for. The writer thread wakes every ``poll_s`` (no per-message wake-up), formats what is
queued (the per-tick channel with a ``%`` template, :func:`teleopnet.channels.tick_template`),
and adds it to the ``mcap`` writer. Beside a site's loop (``loop_clock``) it wakes in the loop's
idle gap right after a tick and stops before the loop's next deadline, what is left waiting for
the next gap (:mod:`teleopnet.loop_gap`); without one (the proxy) it yields the interpreter lock
between small batches.

Crash safety: the file is chunked (``chunk_size``, 256 KiB ≈ 0.9 s of one planar2 site at 1 kHz)
and zstd-compressed per chunk; the stream is flushed to the kernel after every batch, so a process
killed with SIGKILL leaves a file whose complete chunks are readable (:func:`read_recording`
reads a file without its summary section, up to its last complete record). A clean
:meth:`~McapRecorder.close` writes the summary (indexes, statistics) and the ``summary``
metadata record (the process's exit summary), so ``mcap.reader.make_reader`` and Foxglove open it
with random access.

Memory over long runs: the ``mcap`` writer keeps every chunk's index until the summary is written
at close (the format's random access). It holds them as ``ChunkIndex`` objects, ~1.4 KB of Python
objects a chunk (~6 000 chunks an hour of a site); :func:`compact_chunk_index` keeps each as the
bytes of its summary record instead (~0.1 KB) and the summary is the same bytes. The writer also
compresses each chunk with ``zstandard.compress``, which builds and frees a compression context (~1
MB of buffers) per call; glibc re-used that space badly beside the loop's small allocations (in a
20-minute soak the sites' malloc arenas grew 2.3–2.4 MB/h, nearly all of it free bytes; 0.5–0.7
MB/h with one context). :func:`reuse_zstd_context` gives the writer one context per thread, which
makes the same bytes. Both are checked against the stock writer, byte for byte, in
``tests/test_recorder.py``.

Metadata: a ``run`` record written first (side, session, controller, scenario, rate, clock
origins, ...; values are JSON-encoded strings, as MCAP metadata is ``str → str``).
"""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet import channels
from teleopnet.errors import ConfigError
from teleopnet.loop_gap import LoopClock, LoopGap

__all__ = ["McapRecorder", "Recording", "read_recording", "tick_encoder"]

#: 256 KiB ≈ 0.9 s of a site: what a SIGKILL can lose. Each chunk leaves its index in memory
#: until close (module doc): ~0.1 KB as record bytes (:func:`compact_chunk_index`), ~1.4 KB as
#: the writer's own objects; at 64 KiB the latter were ~10 MB/h of a site's RSS (the 60-minute
#: soak of 2026-12-17, README's Reliability)
CHUNK_SIZE = 256 * 1024
QUEUE_CAPACITY = 1 << 14  # ~16 s of one site at 1 kHz
BATCH = 32  # messages formatted between two yields of the interpreter lock (without a loop)
GAP_NEED_S = 2e-4  # beside a loop: a drain starts with at least this much of its gap left

Encoder = Callable[[Any], bytes]

_CHUNK_INDEX_ATTR = "_Writer__chunk_indices"  # mcap.writer.Writer's list of ChunkIndex (1.x)
_CHUNK_BUILDER_ATTR = "_Writer__chunk_builder"  # its chunk in progress (``count``: bytes, 1.x)
#: a Message record's bytes besides its data (opcode, length, channel, sequence, two times)
MESSAGE_RECORD_BYTES = 1 + 8 + 2 + 4 + 8 + 8


class _ChunkIndexRecords:
    """Stands in for the ``mcap`` writer's list of chunk indexes: it serialises each
    ``ChunkIndex`` on ``append`` (as the writer would at ``finish``) into one ``bytearray`` and
    hands ``finish`` one object whose ``write`` puts those bytes into the summary."""

    def __init__(self) -> None:
        self._raw = bytearray()
        self._n = 0

    def append(self, index: Any) -> None:
        from mcap.data_stream import RecordBuilder

        b = RecordBuilder()
        index.write(b)
        self._raw += b.end()
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __iter__(self) -> Iterator[Any]:
        if self._n:
            yield _RawRecords(bytes(self._raw))


class _RawRecords:
    def __init__(self, raw: bytes) -> None:
        self.raw = raw

    def write(self, builder: Any) -> None:
        builder.write(self.raw)


def compact_chunk_index(writer: Any) -> bool:
    """Make a fresh ``mcap.writer.Writer`` keep its chunk indexes as record bytes (module doc).
    False (and the writer left as it is) if this ``mcap`` keeps them some other way."""
    held = getattr(writer, _CHUNK_INDEX_ATTR, None)
    if type(held) is not list or held:
        return False
    setattr(writer, _CHUNK_INDEX_ATTR, _ChunkIndexRecords())
    return True


class _ZstdOneContext:
    """``mcap.writer``'s ``zstandard`` module with ``compress`` on one ``ZstdCompressor`` per
    thread and level (a compressor is not thread-safe; ``compress`` resets it per frame, so
    the bytes are those of ``zstandard.compress``); everything else is the module's."""

    def __init__(self, module: Any) -> None:
        self._module = module
        self._local = threading.local()

    def compress(self, data: bytes, level: int = 3) -> bytes:
        per_level = self._local.__dict__.setdefault("by_level", {})
        c = per_level.get(level)
        if c is None:
            c = per_level[level] = self._module.ZstdCompressor(level=level)
        return c.compress(data)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


def reuse_zstd_context() -> bool:
    """Give ``mcap``'s writer one zstd context per thread (module doc). Idempotent; False if
    this ``mcap`` does not compress through a module-level ``zstandard``."""
    import mcap.writer as mw

    z = getattr(mw, "zstandard", None)
    if isinstance(z, _ZstdOneContext):
        return True
    if z is None or not callable(getattr(z, "compress", None)) \
            or not hasattr(z, "ZstdCompressor"):
        return False
    setattr(mw, "zstandard", _ZstdOneContext(z))  # noqa: B010 (the module is typed as one)
    return True


def check_record_path(path: str, flag: str = "--record") -> Path:
    """A writable ``.mcap`` path, or a one-line :class:`ConfigError`."""
    p = Path(path)
    if p.suffix != ".mcap":
        raise ConfigError(f"{flag} {path!r}: use a path ending in .mcap")
    if not p.parent.is_dir():
        raise ConfigError(f"{flag} {path!r}: no such directory {str(p.parent)!r}")
    if p.is_dir():
        raise ConfigError(f"{flag} {path!r}: is a directory; give a file name ending in .mcap")
    return p


def tick_encoder(n: int) -> Encoder:
    """Encoder of a ``/<side>/tick`` item: ``(t_s, q, dq, tau, tau_ext, peer_q, peer_t_send_s,
    tdot, gamma, kinetic_J, E_ext_J, E_port_J, state, lateness_us)``; ``peer_q`` may be None,
    ``peer_t_send_s`` NaN before the first packet. ``error`` and ``delay_raw_s`` are derived
    here, off the loop."""
    tpl = channels.tick_template(n)
    nan_vec = (math.nan,) * n
    fix = channels.fix_nonfinite

    def enc(item: Any) -> bytes:
        (t, q, dq, tau, tau_ext, peer_q, peer_t, tdot, gamma, ke, e_ext, e_port, state,
         late_us) = item
        if peer_q is None:
            pq: Any = nan_vec
            err: Any = nan_vec
        else:
            pq = peer_q.tolist()
            err = (q - peer_q).tolist()
        vals = (t, *q.tolist(), *dq.tolist(), *tau.tolist(), *tau_ext.tolist(), *pq, *err,
                peer_t, t - peer_t, tdot, gamma, ke, e_ext, e_port, state, late_us)
        return fix(tpl % vals).encode("ascii")

    return enc


def _json_default(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


def json_bytes(obj: Any) -> bytes:
    """Compact JSON with NaN/inf as null."""
    return channels.fix_nonfinite(
        json.dumps(obj, separators=(",", ":"), default=_json_default)).encode("utf-8")


@dataclass
class RecorderStats:
    queued: int = 0
    written: int = 0
    dropped: int = 0  # not recorded: full queue, or after the recording stopped
    max_queue: int = 0
    bytes: int = 0
    errors: int = 0
    error: str | None = None
    lost_after_stop: int = 0  # of ``dropped``: messages after a write error stopped it
    stopped_at_written: int | None = None  # messages in the file when a write error stopped it

    def as_dict(self) -> dict[str, Any]:
        return {"queued": self.queued, "written": self.written, "dropped": self.dropped,
                "max_queue": self.max_queue, "bytes": self.bytes, "error": self.error,
                "stopped": self.stopped_at_written is not None,
                "lost_after_stop": self.lost_after_stop}


class McapRecorder:
    """One MCAP file written by a background thread. ``add_channel`` before ``start``."""

    def __init__(self, path: str | Path, *, queue_capacity: int = QUEUE_CAPACITY,
                 chunk_size: int = CHUNK_SIZE, poll_s: float = 0.02,
                 compression: str = "zstd", label: str = "teleop",
                 loop_clock: LoopClock | None = None) -> None:
        self.path = Path(path)
        self.capacity = int(queue_capacity)
        self.chunk_size = chunk_size
        self.poll_s = poll_s
        self.compression = compression
        self.label = label  # the program named in the one message of a write error
        # a site's loop clock: the writer works in the loop's idle gaps (teleopnet.loop_gap)
        self.loop_clock = loop_clock
        self.gap: LoopGap | None = None
        self.stats = RecorderStats()
        self._q: deque[tuple[int, int, Any]] = deque()
        self._channels: list[tuple[str, str]] = []  # (topic, schema kind)
        self._encoders: list[Encoder | None] = []
        self._ids: list[int] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._writer: Any = None
        self._fh: Any = None
        self.closed = False
        self.compact_index = False  # the writer's chunk index kept as bytes (module doc)
        self.zstd_one_context = False  # its chunks compressed on one context (module doc)

    def add_channel(self, topic: str, kind: str, encoder: Encoder | None = None) -> int:
        """Declare a channel (``kind``: a :data:`teleopnet.channels.SCHEMAS` key); returns the
        index to pass to :meth:`put`. ``encoder`` turns a queued item into the message bytes
        (None: items are bytes already)."""
        if kind not in channels.SCHEMAS:
            raise ValueError(f"unknown channel kind {kind!r}")
        self._channels.append((topic, kind))
        self._encoders.append(encoder)
        return len(self._channels) - 1

    def start(self, run_meta: dict[str, Any]) -> None:
        """Open the file, write the header, the ``run`` metadata, schemas and channels, and
        start the writer thread."""
        from mcap.writer import CompressionType, IndexType, Writer

        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}[self.compression]
        try:
            self._fh = self.path.open("wb")
        except OSError as e:
            raise ConfigError(f"cannot write the recording {str(self.path)!r}: "
                              f"{e.strerror or e}") from None
        if comp == CompressionType.ZSTD:
            self.zstd_one_context = reuse_zstd_context()
        # no Message Index records (optional in MCAP: readers find a message through the
        # chunk indexes and read its chunk): writing them was half of each chunk's finish,
        # ~0.5 ms holding the interpreter lock, and 16 uncompressed bytes a message on disk
        w = Writer(self._fh, chunk_size=self.chunk_size, compression=comp,
                   index_types=IndexType.ALL & ~IndexType.MESSAGE)
        self.compact_index = compact_chunk_index(w)
        w.start(profile="teleopnet", library="teleopnet")
        w.add_metadata("run", {k: json.dumps(v, default=_json_default)
                               for k, v in run_meta.items()})
        schema_ids: dict[str, int] = {}
        for topic, kind in self._channels:
            if kind not in schema_ids:
                name, _ = channels.SCHEMAS[kind]
                schema_ids[kind] = w.register_schema(name, "jsonschema",
                                                     channels.schema_json(kind))
            self._ids.append(w.register_channel(topic, "json", schema_ids[kind]))
        self._fh.flush()
        self._writer = w
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    # -- the loop side: never blocks --------------------------------------------------------
    def put(self, channel: int, log_time_ns: int, item: Any) -> bool:
        """Queue one message (O(1), no lock, no I/O). False (and counted) if the queue is
        full or the recorder is closed."""
        q = self._q
        if len(q) >= self.capacity or self.closed:
            self.stats.dropped += 1
            if self.stats.stopped_at_written is not None:
                self.stats.lost_after_stop += 1
            return False
        q.append((channel, log_time_ns, item))
        return True

    # -- the writer thread ------------------------------------------------------------------
    def _drain(self, until_ns: int | None = None) -> bool:
        """Format and write what is queued; with ``until_ns`` (monotonic), stop at that instant
        (after at least one message). True if it stopped with messages left."""
        q = self._q
        st = self.stats
        w = self._writer
        ids, encs = self._ids, self._encoders
        # beside a loop: a message that would finish the chunk in progress (compress and write
        # it: ~0.5–1.5 ms) waits to be the first of the next gap's drain, which has the most
        # time before the loop's deadline
        chunk = getattr(w, _CHUNK_BUILDER_ATTR, None) if until_ns is not None else None
        if not isinstance(getattr(chunk, "count", None), int):  # (another mcap: no deferral)
            chunk = None
        size = self.chunk_size
        n = len(q)
        if n > st.max_queue:
            st.max_queue = n
        k = 0
        left = False  # stopped with messages left (the gap closed, or a chunk to finish)
        while q:
            ch, t_ns, item = q.popleft()
            try:
                enc = encs[ch]
                data = enc(item) if enc is not None else item
                if chunk is not None and k and \
                        chunk.count + MESSAGE_RECORD_BYTES + len(data) > size:
                    q.appendleft((ch, t_ns, item))
                    left = True
                    break
                w.add_message(ids[ch], log_time=t_ns, data=data, publish_time=t_ns,
                              sequence=st.written)
            except OSError:  # the file, not the item: stop (``_run``)
                raise
            except Exception as e:  # a bad item must not kill the recording
                st.errors += 1
                if st.error is None:
                    st.error = f"{type(e).__name__}: {e}"
                continue
            st.written += 1
            st.bytes += len(data)
            k += 1
            if until_ns is not None:
                if q and time.monotonic_ns() >= until_ns:  # the loop's deadline is near
                    left = True
                    break
            elif k % BATCH == 0:
                time.sleep(0)  # let the control loop take the interpreter lock
        self._fh.flush()
        return left

    def _run(self) -> None:
        # beside a site's loop, each drain runs in the loop's idle gap and hands the lock back
        # before its next deadline (a 20 ms drain held it ~300 µs on the VM: ~18 ticks a
        # second came due meanwhile and ran ~240 µs late); what is left waits for the next gap
        self.gap = gap = LoopGap(self.loop_clock, self.poll_s, need_s=GAP_NEED_S)
        left = False
        while not gap.wait(self._stop, soon=left):
            try:
                left = self._drain(gap.until_ns)
            except OSError as e:  # disk full ...: stop writing, keep the loop running
                self._stopped(e)
                return
        with contextlib.suppress(OSError):
            self._drain()

    def _stopped(self, e: OSError) -> None:
        """(writer thread) A write failed (disk full, I/O error): stop recording for good, say
        so once; the loop goes on, what it puts from now is counted (``lost_after_stop``)."""
        import sys

        st = self.stats
        st.error = f"writing {self.path}: {e.strerror or e}"
        st.stopped_at_written = st.written
        self.closed = True
        lost = len(self._q)
        self._q.clear()
        st.dropped += lost
        st.lost_after_stop += lost
        print(f"{self.label}: recording stopped: {st.error}; the control loop goes on, "
              f"{st.written} messages are in the file (teleop report reads it up to the last "
              "complete chunk); later ones are counted in recorder.lost_after_stop",
              file=sys.stderr, flush=True)

    def close(self, summary: dict[str, Any] | None = None) -> dict[str, Any]:
        """Stop the thread, write what is queued, the ``summary`` metadata and the MCAP
        summary section. Returns the statistics (``dropped`` counts full-queue drops)."""
        if self._thread is not None and not self.closed:
            self._stop.set()
            self._thread.join()
        self.closed = True
        self.stats.queued = self.stats.written + len(self._q)
        w = self._writer
        if w is not None and self.stats.stopped_at_written is not None:  # the disk is full:
            with contextlib.suppress(OSError, ValueError):  # leave the file as it is
                self._fh.close()
            self._writer = None
        elif w is not None:
            try:
                if summary is not None:
                    w.add_metadata("summary", {"json": json.dumps(summary,
                                                                  default=_json_default)})
                w.finish()
                self._fh.close()
            except (OSError, ValueError) as e:
                self.stats.error = f"finishing {self.path}: {e}"
            self._writer = None
        out = self.stats.as_dict()
        if self.gap is not None:
            out["writer_wakes"] = self.gap.summary()  # where the writer thread woke
        return out


# -- reading --------------------------------------------------------------------------------

@dataclass
class Recording:
    """What a (possibly truncated) recording holds."""

    path: Path
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)  # id → name, enc
    channels: dict[int, tuple[str, int, str]] = field(default_factory=dict)  # topic, schema, enc
    messages: dict[str, list[tuple[int, dict[str, Any]]]] = field(default_factory=dict)
    complete: bool = False  # the footer was read (closed cleanly)
    truncated_error: str | None = None  # why reading stopped early (cut short, or corrupt)
    corrupt_at: int | None = None  # the byte where a corrupt (not cut short) file failed
    size: int = 0  # bytes in the file

    @property
    def run(self) -> dict[str, Any]:
        return self.metadata.get("run", {})

    @property
    def summary(self) -> dict[str, Any] | None:
        s = self.metadata.get("summary")
        return s.get("json") if s else None

    def topic(self, name: str) -> list[dict[str, Any]]:
        return [m for _, m in self.messages.get(name, [])]

    def sides(self) -> list[str]:
        return sorted({t.split("/")[1] for t in self.messages if t.count("/") == 2})


MCAP_MAGIC = b"\x89MCAP0\r\n"


_OPCODES = {1: "Header", 2: "Footer", 3: "Schema", 4: "Channel", 5: "Message", 6: "Chunk",
            7: "MessageIndex", 8: "ChunkIndex", 9: "Attachment", 10: "AttachmentIndex",
            11: "Statistics", 12: "Metadata", 13: "MetadataIndex", 14: "SummaryOffset",
            15: "DataEnd"}


class CorruptRecording(Exception):
    """Reading stopped inside a recording, not at a cut-short tail: its bytes are damaged.
    ``offset``: where the damaged top-level record starts; ``record``: its kind."""

    def __init__(self, offset: int, record: str, cause: BaseException) -> None:
        super().__init__(f"{record} record: {type(cause).__name__}: {cause}")
        self.offset = offset
        self.record = record
        self.cause = cause


def _record_at(f: Any, pos: int, size: int) -> str:
    """The kind of the top-level record starting at ``pos`` (from its opcode + length)."""
    f.seek(pos)
    head = f.read(9)
    if len(head) < 9:
        return "last"
    op, length = head[0], int.from_bytes(head[1:], "little")
    kind = _OPCODES.get(op)
    if kind is None:
        return f"unknown (opcode {op:#04x})"
    if pos + 9 + length > size:
        return f"{kind} (its length {length} runs past the end)"
    return kind


def iter_records(path: str | Path) -> Iterator[Any]:
    """The MCAP records of ``path`` in order (chunk CRCs checked). A failure is yielded as the
    last item: the exception itself where the file was cut short (a crash: reading reached the
    end of the file, which lacks the closing magic), a :class:`CorruptRecording` with the byte
    offset where the reader was when the bytes of the file are damaged."""
    from mcap.stream_reader import StreamReader

    size = Path(path).stat().st_size
    with open(path, "rb") as f:
        f.seek(max(0, size - len(MCAP_MAGIC)))
        closed_cleanly = f.read() == MCAP_MAGIC
        f.seek(0)
        it = iter(StreamReader(f, validate_crcs=True).records)
        start = len(MCAP_MAGIC)  # where the record being read starts: the reader has read
        while True:  # everything before it when it yields (a chunk's records: the whole chunk)
            try:
                rec = next(it)
            except StopIteration:
                return
            except Exception as e:
                if f.tell() < size or closed_cleanly:
                    yield CorruptRecording(start, _record_at(f, start, size), e)
                else:
                    yield e
                return
            start = f.tell()
            yield rec


def read_recording(path: str | Path, topics: set[str] | None = None) -> Recording:
    """Read every record of a recording (complete or cut by a crash), decoding JSON messages.
    Raises :class:`ConfigError` (one line) if it is not an MCAP file at all."""
    from mcap.records import Channel, Footer, Message, Metadata, Schema

    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{str(p)!r}: no such recording (an .mcap file written with --record)")
    rec = Recording(p, size=p.stat().st_size)
    first = True
    for r in iter_records(p):
        if isinstance(r, Exception):
            if first:
                raise ConfigError(f"{str(p)!r} is not an MCAP recording ({type(r).__name__}: "
                                  f"{r})") from None
            if isinstance(r, CorruptRecording):
                rec.corrupt_at = r.offset
                rec.truncated_error = str(r)
            else:
                rec.truncated_error = f"{type(r).__name__}: {r}"
            break
        first = False
        if isinstance(r, Message):
            ch = rec.channels.get(r.channel_id)
            if ch is None or (topics is not None and ch[0] not in topics):
                continue
            try:
                m = json.loads(r.data)
            except ValueError:
                continue
            rec.messages.setdefault(ch[0], []).append((r.log_time, m))
        elif isinstance(r, Channel):
            rec.channels[r.id] = (r.topic, r.schema_id, r.message_encoding)
        elif isinstance(r, Schema):
            rec.schemas[r.id] = (r.name, r.encoding, r.data)
        elif isinstance(r, Metadata):
            rec.metadata[r.name] = {k: _loads(v) for k, v in r.metadata.items()}
        elif isinstance(r, Footer):
            rec.complete = True
    return rec


def _loads(v: str) -> Any:
    try:
        return json.loads(v)
    except ValueError:
        return v


def record_trace(path: str | Path, res: Any, sc: Any) -> dict[str, Any]:
    """Write a lockstep run (``lockstep.SimResult``) as the sites' ``/<side>/tick`` channels
    (both sides in one file, clock origin 0): the same channels a real-time run records.
    Per tick ``q, dq`` are the state after the tick (as the real-time sites record them),
    ``E_port_J`` carries the whole channel energy on the local side (so E = local − remote),
    and what the trace does not keep (τ_e/τ_h, the peer's packets) is null."""
    from teleopnet.arm import Arm
    from teleopnet.laws import get_law

    tr = res.trace
    law = get_law(res.controller)
    gains = law.GainsT.from_mapping(sc.gains.get(law.name, {}), where=f"gains.{law.name}")
    N = len(tr.t)
    n = tr.q_l.shape[1] if N else 0
    rec = McapRecorder(path, queue_capacity=max(16, 2 * N + 4))
    enc = tick_encoder(n)
    chans = {s: rec.add_channel(channels.topic(s, "tick"), "tick", enc) for s in ("local",
                                                                                  "remote")}
    rec.start({"side": "sim", "session": "lockstep", "controller": res.controller,
               "scenario": res.scenario, "rate_hz": sc.rate_hz, "dt_s": sc.dt_s, "n": n,
               "arm": sc.arm_local, "has_channel_energy": law.has_channel_energy(),
               "beta_r": law.beta_r(gains), "t0_unix_ns": 0, "t0_mono_ns": 0})
    arms = {"local": Arm.load(sc.arm_local), "remote": Arm.load(sc.arm_remote)}
    nan = math.nan
    for s, q, dq, tau, tdot, hold in (
        ("local", tr.q_l, tr.dq_l, tr.tau_l, tr.tdot_l_est, tr.hold_l),
        ("remote", tr.q_r, tr.dq_r, tr.tau_r, tr.tdot_r_est, tr.hold_r),
    ):
        arm = arms[s]
        zeros = np.zeros(n)
        for k in range(N):
            j = min(k + 1, N - 1)
            E = float(tr.E[k]) if s == "local" and law.has_channel_energy() else 0.0
            rec.put(chans[s], round(float(tr.t[k]) * 1e9),
                    (float(tr.t[k]), q[j], dq[j], tau[k], zeros, None, nan, float(tdot[k]),
                     nan, arm.kinetic_energy(q[j], dq[j]), nan, E, 2 if hold[k] else 1, 0.0))
    return rec.close({"metrics": res.metrics})
