"""The attachment rmw_zenoh puts on every published sample (rmw_zenoh_cpp drops a sample without
one).

Specification: ``docs/design.md`` of ros2/rmw_zenoh, section "Publishers": "an attachment
containing a sequence number, a source timestamp and publisher GID ... 8 bytes for the sequence
number (int64_t), encoded as a little-endian; 8 bytes for the timestamp (number of ns since UNIX
EPOCH as int64_t), encoded as a little-endian; 1 byte for the length of the publisher GID
(currently always 16); 16 bytes for the publisher GID". 33 bytes in all.

The GID identifies the publisher, as rmw_zenoh_cpp derives it (``rmw_zenoh_cpp/src/detail/
liveliness_utils.cpp``, ``Entity::Entity``): ``simplified_XXH3_128bits`` (its
``simplified_xxhash3.cpp``, XXH3-128 with seed 0 and the default secret) of the entity's whole
liveliness token key, the 128-bit result stored ``memcpy(gid, &low64, 8)`` then
``memcpy(gid + 8, &high64, 8)``: on the little-endian hosts ROS 2 runs on, the low half's 8
bytes little-endian, then the high half's; that is the 128-bit integer little-endian, *not*
xxHash's canonical (big-endian) digest. The publisher puts it in every attachment
(``rmw_publisher_data.cpp``: ``entity_->copy_gid()``), and ``ros2 topic info -v`` shows the same
GID from the token. Its sequence numbers start at 1 (``sequence_number_(1)``).
"""

from __future__ import annotations

import struct

from teleopnet.errors import ConfigError, WireError

__all__ = ["ATTACHMENT", "ATTACHMENT_BYTES", "GID_BYTES", "AttachmentError",
           "decode_attachment", "encode_attachment", "gid_of"]

GID_BYTES = 16
ATTACHMENT_BYTES = 8 + 8 + 1 + GID_BYTES
#: the attachment's packing: sequence number, source ns, the GID's length, the GID
ATTACHMENT = struct.Struct(f"<qqB{GID_BYTES}s")


class AttachmentError(WireError):
    """A sample's attachment is missing or is not rmw_zenoh's; ``reason`` says which."""


def gid_of(token_key: str) -> bytes:
    """An entity's 16-byte GID, from its liveliness token: XXH3-128 of the key's bytes, low
    64 bits first, each half little-endian (module docstring)."""
    try:
        import xxhash
    except ImportError:
        raise ConfigError("the ROS 2 bridge needs xxhash (rmw_zenoh's GIDs): pip install "
                          "'teleopnet[ros2]'") from None
    return int(xxhash.xxh3_128_intdigest(token_key.encode())).to_bytes(GID_BYTES, "little")


def encode_attachment(seq: int, source_ns: int, gid: bytes) -> bytes:
    """The 33 bytes of one sample's attachment."""
    if len(gid) != GID_BYTES:
        raise ValueError(f"a GID has {GID_BYTES} bytes, not {len(gid)}")
    return ATTACHMENT.pack(seq, source_ns, GID_BYTES, gid)


def decode_attachment(data: bytes | None) -> tuple[int, int, bytes]:
    """(sequence number, source timestamp in ns since 1970, GID) of an attachment."""
    if data is None:
        raise AttachmentError("no_attachment", "sample without the rmw_zenoh attachment")
    if len(data) != ATTACHMENT_BYTES or data[16] != GID_BYTES:
        raise AttachmentError("bad_attachment", f"attachment of {len(data)} bytes, expected "
                                                f"{ATTACHMENT_BYTES} with a {GID_BYTES}-byte GID")
    seq, ns, _, gid = ATTACHMENT.unpack(data)
    return seq, ns, gid
