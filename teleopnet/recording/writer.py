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
killed with SIGKILL leaves a file whose complete chunks are readable
(:func:`teleopnet.recording.reader.read_recording` reads a file without its summary section, up
to its last complete record). A clean :meth:`~McapRecorder.close` writes the summary (indexes,
statistics) and the ``summary`` metadata record (the process's exit summary), so
``mcap.reader.make_reader`` and Foxglove open it with random access.

Memory over long runs: the writer keeps each chunk's index as record bytes and compresses on one
zstd context per thread (:mod:`teleopnet.recording.mcap_internals`, the one module that relies on
``mcap``'s private names).

Metadata: a ``run`` record written first (side, session, controller, scenario, rate, clock
origins, ...; values are JSON-encoded strings, as MCAP metadata is ``str → str``).
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teleopnet import channels
from teleopnet.errors import ConfigError
from teleopnet.loop_gap import LoopClock, LoopGap
from teleopnet.recording.mcap_internals import (
    MESSAGE_RECORD_BYTES,
    chunk_in_progress,
    compact_chunk_index,
    reuse_zstd_context,
)

__all__ = [
    "CHUNK_SIZE",
    "QUEUE_CAPACITY",
    "Encoder",
    "McapRecorder",
    "RecorderStats",
    "check_record_path",
    "json_bytes",
    "tick_encoder",
]

#: 256 KiB ≈ 0.9 s of a site: what a SIGKILL can lose. Each chunk leaves its index in memory
#: until close: ~0.1 KB as record bytes (:mod:`teleopnet.recording.mcap_internals`), ~1.4 KB as
#: the writer's own objects; at 64 KiB the latter were ~10 MB/h of a site's RSS (the 60-minute
#: soak, docs/reliability.md)
CHUNK_SIZE = 256 * 1024
QUEUE_CAPACITY = 1 << 14  # ~16 s of one site at 1 kHz
BATCH = 32  # messages formatted between two yields of the interpreter lock (without a loop)
GAP_NEED_S = 2e-4  # beside a loop: a drain starts with at least this much of its gap left

Encoder = Callable[[Any], bytes]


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


def _finite(o: Any) -> Any:
    """``o`` with every non-finite float as ``None`` (arrays as lists); strings untouched."""
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if hasattr(o, "tolist"):  # numpy arrays and scalars
        return _finite(o.tolist())
    return o


def json_bytes(obj: Any) -> bytes:
    """Compact standard JSON (telemetry, summaries): NaN/inf as null, other objects as their
    ``str``. The values are cleaned, not the text, so a string may hold any letters."""
    return json.dumps(_finite(obj), separators=(",", ":"), default=str,
                      allow_nan=False).encode("utf-8")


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
        from mcap.writer import CompressionType, IndexType, Writer  # ~60 ms: only to record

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
        w.add_metadata("run", {k: json.dumps(_finite(v), default=str)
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
        chunk = chunk_in_progress(w) if until_ns is not None else None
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
                    w.add_metadata("summary", {"json": json.dumps(_finite(summary),
                                                                  default=str)})
                w.finish()
                self._fh.close()
            except (OSError, ValueError) as e:
                self.stats.error = f"finishing {self.path}: {e}"
            self._writer = None
        out = self.stats.as_dict()
        if self.gap is not None:
            out["writer_wakes"] = self.gap.summary()  # where the writer thread woke
        return out
