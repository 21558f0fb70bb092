"""The attachment rmw_zenoh puts on every published sample (rmw_zenoh_cpp drops a sample without
one).

Specification: ``docs/design.md`` of ros2/rmw_zenoh, section "Publishers": "an attachment
containing a sequence number, a source timestamp and publisher GID ... 8 bytes for the sequence
number (int64_t), encoded as a little-endian; 8 bytes for the timestamp (number of ns since UNIX
EPOCH as int64_t), encoded as a little-endian; 1 byte for the length of the publisher GID
(currently always 16); 16 bytes for the publisher GID". 33 bytes in all.

The GID identifies the publisher. rmw_zenoh_cpp derives it as the XXH3-128 hash of the
publisher's liveliness token; :func:`gid_of` takes 16 bytes of BLAKE2b of the same token instead
(no XXH3 in the standard library). Both are stable per token and unique per entity; a receiver
copies the GID into the message info and compares GIDs for equality, it does not recompute them.
"""

from __future__ import annotations

import hashlib
import struct

from teleopnet.errors import WireError

__all__ = ["ATTACHMENT_BYTES", "GID_BYTES", "AttachmentError", "decode_attachment",
           "encode_attachment", "gid_of"]

GID_BYTES = 16
ATTACHMENT_BYTES = 8 + 8 + 1 + GID_BYTES
_FMT = struct.Struct(f"<qqB{GID_BYTES}s")


class AttachmentError(WireError):
    """A sample's attachment is missing or is not rmw_zenoh's; ``reason`` says which."""


def gid_of(token_key: str) -> bytes:
    """A publisher's 16-byte GID, from its liveliness token (module docstring)."""
    return hashlib.blake2b(token_key.encode(), digest_size=GID_BYTES).digest()


def encode_attachment(seq: int, source_ns: int, gid: bytes) -> bytes:
    """The 33 bytes of one sample's attachment."""
    if len(gid) != GID_BYTES:
        raise ValueError(f"a GID has {GID_BYTES} bytes, not {len(gid)}")
    return _FMT.pack(seq, source_ns, GID_BYTES, gid)


def decode_attachment(data: bytes | None) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp in ns since 1970, GID) of an attachment."""
    if data is None:
        raise AttachmentError("no_attachment", "sample without the rmw_zenoh attachment")
    if len(data) != ATTACHMENT_BYTES or data[16] != GID_BYTES:
        raise AttachmentError("bad_attachment", f"attachment of {len(data)} bytes, expected "
                                                f"{ATTACHMENT_BYTES} with a {GID_BYTES}-byte GID")
    seq, ns, _, gid = _FMT.unpack(data)
    return seq, ns, gid
