"""Packet authentication with a pre-shared key (``--key-file``): HMAC-SHA256 over every packet.

A signed packet is the wire format's msgpack map followed by a fixed 64-byte trailer::

    body (msgpack map) || nonce (16 bytes) || epoch (u64, big-endian) || seq (u64, big-endian)
        || tag (32 bytes)
    tag = HMAC-SHA256(key, DOMAIN || nonce || epoch || seq || body)

The receiver (``teleopnet.envelope.open_signed``, used by ``wire.Decoder`` and the operator
messages' decoders) checks the tag over the whole packet with a constant-time comparison
*before* msgpack reads a byte, then that the packet was signed over *its own* nonce, then runs
its replay window on the trailer's (epoch, seq), decodes, and requires the header to carry the
same epoch and sequence number. A packet without a valid
tag is counted (``unsigned`` when it is too short to carry a trailer, ``bad_tag`` otherwise) and
dropped. The epoch (the sender's start time) makes a recording of an earlier run of the
*sender* useless: its epoch is older than the current one (``old_epoch``).

The receiver's nonce closes the window the epoch leaves open: right after the *receiver*
restarts it has no epoch to compare with, so a recording of the genuine sender would be accepted
until the sender's newer epoch arrives. Each site draws a fresh random nonce
(:func:`new_nonce`, 16 bytes from ``os.urandom``) when it starts and announces it as a Zenoh
liveliness token (``teleop/<session>/<side>/nonce/<epoch>/<hex>``, see
``teleopnet.transport.Liveliness``); the peer signs every packet over the newest nonce it has seen
(:data:`NO_NONCE` before it has seen one). A packet signed over another nonce — anything
recorded before the receiver's restart, or sent before the sender saw the new token — is
``stale_nonce`` and never applied. The nonce is public (it is in the key expression): it needs
to be fresh, not secret; the key makes it unforgeable. The proxy, which has no nonce of its
own, checks the tag only (``verify`` accepts any nonce).

The key file holds the key itself: any bytes, at least :data:`MIN_KEY_BYTES` of them after
stripping surrounding whitespace (``openssl rand -hex 32 > teleop.key`` makes a good one). It is
read once at start; the same file goes to both sites (the proxy needs no key: it forwards the
bytes untouched).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import stat
import struct
from pathlib import Path

from teleopnet.errors import ConfigError, WireError

__all__ = ["MIN_KEY_BYTES", "NONCE_BYTES", "NO_NONCE", "TRAILER_BYTES", "Authenticator", "load_key",
           "new_nonce"]

MIN_KEY_BYTES = 16
MAX_KEY_BYTES = 4096
DOMAIN = b"teleopnet/hmac-sha256/v2\x00"  # v2: the receiver's nonce in the signed trailer
NONCE_BYTES = 16
NO_NONCE = bytes(NONCE_BYTES)  # signed before the receiver's nonce was known: never accepted
_HEAD = struct.Struct(f">{NONCE_BYTES}sQQ")
_TAG = 32
#: length of the trailer of a signed message: the receiver's nonce, epoch, seq, tag
TRAILER_BYTES = _HEAD.size + _TAG


def new_nonce() -> bytes:
    """A fresh random receiver nonce (never :data:`NO_NONCE`)."""
    while True:
        n = os.urandom(NONCE_BYTES)
        if n != NO_NONCE:
            return n


def load_key(path: str) -> bytes:
    """Read a pre-shared key; :class:`ConfigError` (one line, naming the fix) when missing,
    unreadable, empty or too short."""
    p = Path(path)
    hint = "create one with: openssl rand -hex 32 > teleop.key (the same file on both sites)"
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ConfigError(f"--key-file {path!r}: no such file; {hint}") from None
    except OSError as e:
        raise ConfigError(f"--key-file {path!r}: cannot read it ({e.strerror or e})") from None
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"--key-file {path!r}: not a regular file; {hint}")
    if st.st_size > MAX_KEY_BYTES:
        raise ConfigError(f"--key-file {path!r}: {st.st_size} bytes is too large for a key "
                          f"(at most {MAX_KEY_BYTES}); {hint}")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ConfigError(f"--key-file {path!r}: cannot read it ({e.strerror or e}); check its "
                          "permissions") from None
    key = raw.strip()
    if not key:
        raise ConfigError(f"--key-file {path!r}: the file is empty; {hint}")
    if len(key) < MIN_KEY_BYTES:
        raise ConfigError(f"--key-file {path!r}: the key has {len(key)} bytes, at least "
                          f"{MIN_KEY_BYTES} are needed; {hint}")
    return key


def key_file_warning(path: str) -> str | None:
    """A warning when the key file is readable by other users (None if fine or unknown)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None
    if mode & (stat.S_IRGRP | stat.S_IROTH):
        return f"--key-file {path!r} is readable by other users: chmod 600 it"
    return None


class Authenticator:
    """Signs outgoing packets and verifies incoming ones with one pre-shared key."""

    __slots__ = ("_h",)

    def __init__(self, key: bytes) -> None:
        if len(key) < MIN_KEY_BYTES:
            raise ConfigError(f"a key needs at least {MIN_KEY_BYTES} bytes, got {len(key)}")
        h = hmac.new(key, DOMAIN, hashlib.sha256)
        self._h = h  # keyed and primed with the domain; copied per packet

    @classmethod
    def from_file(cls, path: str) -> Authenticator:
        return cls(load_key(path))

    def _tag(self, head: bytes, body: bytes) -> bytes:
        h = self._h.copy()
        h.update(head)
        h.update(body)
        return h.digest()

    def sign(self, body: bytes, epoch: int, seq: int, nonce: bytes = NO_NONCE) -> bytes:
        """``body`` with its trailer (the receiver's ``nonce``, epoch, seq, tag). About 2 µs."""
        head = _HEAD.pack(nonce, epoch, seq)
        return body + head + self._tag(head, body)

    def verify(self, data: bytes) -> tuple[bytes, int, int]:
        """(body, epoch, seq) of a signed packet, over whatever nonce; :class:`WireError` if
        its tag is not valid."""
        body, _, epoch, seq = self.verify_full(data)
        return body, epoch, seq

    def verify_full(self, data: bytes) -> tuple[bytes, bytes, int, int]:
        """(body, nonce, epoch, seq) of a signed packet; :class:`WireError` if its tag is not
        valid (the caller compares the nonce with its own)."""
        if len(data) <= TRAILER_BYTES:
            raise WireError("unsigned", f"packet of {len(data)} bytes carries no signature "
                                        "(is the sender running with the same --key-file?)")
        body = data[:-TRAILER_BYTES]
        head = data[-TRAILER_BYTES:-_TAG]
        if not hmac.compare_digest(self._tag(head, body), data[-_TAG:]):
            raise WireError("bad_tag", "packet signature does not match the key (a sender "
                                       "without the same --key-file, or a tampered packet)")
        nonce, epoch, seq = _HEAD.unpack(head)
        return body, nonce, epoch, seq
