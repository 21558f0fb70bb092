"""The one place that relies on private names of the ``mcap`` writer (``mcap`` pinned exactly in
pyproject.toml for it).

Two memory changes for long recordings and one look into the chunk in progress, each checked
against the installed ``mcap`` when it is applied (a False return leaves the stock writer as it
is: the file stays right, only the memory or the deferral is lost).
``tests/test_recorder.py::test_the_mcap_private_names_the_recorder_relies_on_still_exist`` fails
the day ``mcap`` renames them.

- :func:`compact_chunk_index`: the writer keeps every chunk's index until the summary is written at
  close (the format's random access), as ``ChunkIndex`` objects of ~1.4 KB of Python objects a
  chunk (~6 000 chunks an hour of a site); this keeps each as the bytes of its summary record
  instead (~0.1 KB), and the summary is the same bytes.
- :func:`reuse_zstd_context`: the writer compresses each chunk with ``zstandard.compress``, which
  builds and frees a compression context (~1 MB of buffers) per call; glibc re-uses that space
  badly beside the loop's small allocations (the sites' malloc arenas grew ~2.3 MB/h in a soak,
  nearly all of it free bytes; ~0.6 MB/h with one context). This gives the writer one context per
  thread, which makes the same bytes.
- :func:`chunk_in_progress`: the writer's chunk builder, whose ``count`` (bytes so far) tells the
  recorder which message would finish a chunk (``teleopnet.recording.writer`` defers it).

Both memory changes are checked against the stock writer, byte for byte, in
``tests/test_recorder.py``. ``mcap`` is imported here only when a change is applied (its import
costs ~60 ms, which a process that does not record does not pay).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

__all__ = [
    "CHUNK_BUILDER_ATTR",
    "CHUNK_INDEX_ATTR",
    "MESSAGE_RECORD_BYTES",
    "chunk_in_progress",
    "compact_chunk_index",
    "reuse_zstd_context",
]

CHUNK_INDEX_ATTR = "_Writer__chunk_indices"  # mcap.writer.Writer's list of ChunkIndex (1.x)
CHUNK_BUILDER_ATTR = "_Writer__chunk_builder"  # its chunk in progress (``count``: bytes, 1.x)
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
    held = getattr(writer, CHUNK_INDEX_ATTR, None)
    if type(held) is not list or held:
        return False
    setattr(writer, CHUNK_INDEX_ATTR, _ChunkIndexRecords())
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


def chunk_in_progress(writer: Any) -> Any | None:
    """The writer's chunk builder (its ``count`` is the chunk's bytes so far), or None if this
    ``mcap`` keeps it some other way (the recorder then defers nothing)."""
    chunk = getattr(writer, CHUNK_BUILDER_ATTR, None)
    return chunk if isinstance(getattr(chunk, "count", None), int) else None
