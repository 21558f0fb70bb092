"""Reading a recording back: every record of an MCAP file, complete or cut short by a crash.

A file a process wrote with ``--record`` (:mod:`teleopnet.recording.writer`) is read record by
record with ``mcap``'s stream reader (chunk CRCs checked), so a file without its summary section
(a SIGKILL) reads up to its last complete chunk; a file whose bytes are damaged is told apart from
one cut short (:class:`CorruptRecording`, with the byte offset and kind of the damaged record).
Messages are decoded from JSON into :class:`Recording`, which ``teleop report`` and the station's
replay read.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from teleopnet.errors import ConfigError

__all__ = ["MCAP_MAGIC", "CorruptRecording", "Recording", "iter_records", "read_recording"]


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
    from mcap.stream_reader import StreamReader  # ~60 ms: only to read a recording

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
