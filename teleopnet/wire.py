"""The wire format of a :class:`~teleopnet.packet.Packet`: one msgpack map per Zenoh sample.

=======  ===========================  =====================================================
key      msgpack type                 meaning
=======  ===========================  =====================================================
``v``    int                          wire version (:data:`WIRE_VERSION`); checked first
``ses``  str (≤ 64 chars)             session name: both sites and the proxy use the same
``side`` str ``local`` | ``remote``   the sender's side
``seq``  int ≥ 0                      the sender's sequence number (from 0, +1 per tick)
``t``    float64                      the sender's clock ``f(t)`` (s, monotonic, since start)
``p``    map str → array of float64   the law's payload: exactly the names the sender's half
                                      sends (``Law.LOCAL_SENDS``/``REMOTE_SENDS``), each a
                                      vector of the arm's DOF
=======  ===========================  =====================================================

Decoding validates everything before building a packet: size (≤ :data:`MAX_PACKET_BYTES`; every
msgpack string, array and map is capped *before* it is decoded, binary and extension types are
refused), the key set, types (floats must be floats: no ints, no bools), the payload names and
dimension, finite values, session and side. Any failure raises :class:`WireError` (a
:class:`~teleopnet.errors.DecodeError`) whose ``reason`` is one of :data:`REASONS` and whose
message is one line; no other exception type ever leaves :func:`decode`. A :class:`Decoder`
binds the expectations of one receiver and counts rejections by reason (:class:`WireStats`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import msgpack
import numpy as np

from teleopnet.errors import DecodeError
from teleopnet.packet import Packet, Vec

__all__ = [
    "MAX_DOF",
    "MAX_PACKET_BYTES",
    "REASONS",
    "WIRE_VERSION",
    "Decoder",
    "WireError",
    "WireStats",
    "decode",
    "encode",
    "peek_header",
]

#: bump on any incompatible change of the layout above
WIRE_VERSION = 1
#: a packet larger than this is refused before msgpack sees it
MAX_PACKET_BYTES = 16384
#: the longest vector accepted (a decoded array longer than this is refused while parsing)
MAX_DOF = 64
MAX_STR_LEN = 64
MAX_MAP_LEN = 16
_T_ABS_MAX = 1e10  # as the Ṫ estimator: beyond ±1e10 s a timestamp is garbage

SIDES = ("local", "remote")
_KEYS = frozenset({"v", "ses", "side", "seq", "t", "p"})

#: every ``WireError.reason``
REASONS = (
    "not_bytes", "too_large", "not_msgpack", "not_map", "version", "keys", "type", "session",
    "side", "fields", "dimension", "non_finite", "range",
)


class WireError(DecodeError):
    """A packet failed validation. ``reason`` is a short code (one of :data:`REASONS`)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class WireStats:
    """Decoded and rejected packet counts, rejections by reason; the last message per reason."""

    __slots__ = ("accepted", "last_message", "rejected", "rejected_by_reason")

    def __init__(self) -> None:
        self.accepted = 0
        self.rejected = 0
        self.rejected_by_reason: dict[str, int] = {}
        self.last_message: dict[str, str] = {}

    def count(self, err: WireError) -> bool:
        """Count a rejection; True the first time this reason is seen (to report it once)."""
        self.rejected += 1
        first = err.reason not in self.rejected_by_reason
        self.rejected_by_reason[err.reason] = self.rejected_by_reason.get(err.reason, 0) + 1
        self.last_message[err.reason] = str(err)
        return first

    def as_dict(self) -> dict[str, Any]:
        return {"accepted": self.accepted, "rejected": self.rejected,
                "rejected_by_reason": dict(self.rejected_by_reason)}


# -- encode ---------------------------------------------------------------------------------

def encode(packet: Packet, session: str, side: str) -> bytes:
    """The msgpack bytes of ``packet`` (floats as float64). About 3 µs for two 2-vectors."""
    p = {k: v.tolist() for k, v in packet.payload.items()}
    return msgpack.packb(
        {"v": WIRE_VERSION, "ses": session, "side": side, "seq": packet.seq,
         "t": float(packet.t_send_s), "p": p},
        use_bin_type=True,
    )


# -- decode ---------------------------------------------------------------------------------

def _unpack(data: Any) -> dict[Any, Any]:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError("not_bytes", f"packet is a {type(data).__name__}, not bytes")
    size = len(data) if not isinstance(data, memoryview) else data.nbytes
    if size > MAX_PACKET_BYTES:
        raise WireError("too_large", f"packet of {size} bytes exceeds {MAX_PACKET_BYTES} bytes")
    try:
        obj = msgpack.unpackb(
            data, raw=False, use_list=True, strict_map_key=True,
            max_str_len=MAX_STR_LEN, max_bin_len=0, max_ext_len=0,
            max_array_len=MAX_DOF, max_map_len=MAX_MAP_LEN,
        )
    except Exception as e:  # msgpack raises ValueError, TypeError, StackError, ExtraData ...
        msg = str(e).replace("\n", " ")[:120]
        raise WireError("not_msgpack", f"not a valid msgpack packet ({type(e).__name__}: {msg})"
                        ) from None
    if not isinstance(obj, dict):
        raise WireError("not_map", f"packet is a msgpack {type(obj).__name__}, not a map")
    return obj


def _check_version(obj: dict[Any, Any]) -> None:
    if "v" not in obj:
        raise WireError("keys", "packet has no wire version 'v'")
    v = obj["v"]
    if type(v) is not int:
        raise WireError("type", f"wire version 'v' is a {type(v).__name__}, not an int")
    if v != WIRE_VERSION:
        raise WireError(
            "version",
            f"peer speaks wire version {v}, this build speaks {WIRE_VERSION}: run the same "
            "teleopnet version on both sides",
        )


def _short(x: Any) -> str:
    r = repr(x)
    return r if len(r) <= 40 else r[:37] + "..."


def peek_header(data: Any) -> tuple[str, str, int, float]:
    """``(session, side, seq, t)`` of a packet, validating the header only (the proxy's view)."""
    return _header(_unpack(data))


def _bad_keys(obj: dict[Any, Any]) -> None:
    keys = set(obj)
    missing = sorted(_KEYS - keys)
    extra = sorted(_short(k) for k in keys - _KEYS)
    if missing:
        raise WireError("keys", f"packet misses key(s) {', '.join(missing)}")
    raise WireError("keys", f"packet has unknown key(s) {', '.join(extra)}")


def decode(data: Any, *, session: str, expect_side: str, fields: Sequence[str], n: int
           ) -> Packet:
    """Validate ``data`` and build the packet; :class:`WireError` (one line) on any problem.

    ``expect_side`` is the side the packet must come from (the peer's), ``fields`` the payload
    names the peer's half sends, ``n`` the DOF (length of every vector).
    """
    obj = _unpack(data)
    ses, side, seq, t = _header(obj)
    if ses != session:
        raise WireError("session", f"packet of session {_short(ses)}, expected {session!r}")
    if side != expect_side:
        raise WireError("side", f"packet from side {side!r}, expected {expect_side!r}")
    p = obj["p"]
    if type(p) is not dict:
        raise WireError("type", f"payload 'p' is a {type(p).__name__}, not a map")
    if len(p) != len(fields) or any(f not in p for f in fields):
        got = ", ".join(sorted(_short(k) for k in p)) or "nothing"
        raise WireError("fields", f"payload has {got}; a {side} half of this controller sends "
                                  f"{', '.join(fields)}: run the same --controller on both sides")
    payload: dict[str, Vec] = {}
    for name in fields:
        vals = p[name]
        if type(vals) is not list:
            raise WireError("type", f"payload {name!r} is a {type(vals).__name__}, not an array")
        if len(vals) != n:
            raise WireError("dimension", f"payload {name!r} has {len(vals)} entries: this arm has "
                                         f"{n} joints (both sides need the same DOF)")
        for x in vals:
            if type(x) is not float:
                raise WireError("type", f"payload {name!r} holds a {type(x).__name__}, not a "
                                        "float")
            if x - x != 0.0:  # inf - inf and nan - nan are nan
                raise WireError("non_finite", f"payload {name!r} holds {x!r}")
        payload[name] = np.array(vals, dtype=np.float64)
    return Packet(seq, t, payload)


def _header(obj: dict[Any, Any]) -> tuple[str, str, int, float]:
    _check_version(obj)
    if obj.keys() != _KEYS:
        _bad_keys(obj)
    ses, side, seq, t = obj["ses"], obj["side"], obj["seq"], obj["t"]
    if type(ses) is not str:
        raise WireError("type", f"session 'ses' is a {type(ses).__name__}, not a str")
    if type(side) is not str:
        raise WireError("type", f"side is a {type(side).__name__}, not a str")
    if side not in SIDES:
        raise WireError("side", f"side {_short(side)} is neither 'local' nor 'remote'")
    if type(seq) is not int:
        raise WireError("type", f"seq is a {type(seq).__name__}, not an int")
    if not 0 <= seq < 2**63:
        raise WireError("range", f"seq {seq} is outside [0, 2**63)")
    if type(t) is not float:
        raise WireError("type", f"sender time 't' is a {type(t).__name__}, not a float")
    if not math.isfinite(t):
        raise WireError("non_finite", f"sender time 't' is {t!r}")
    if not -_T_ABS_MAX <= t <= _T_ABS_MAX:
        raise WireError("range", f"sender time 't' = {t!r} s is beyond ±1e10 s")
    return ses, side, seq, t


class Decoder:
    """The decoder of one receiver: its session, the peer's side, fields and DOF, and stats."""

    __slots__ = ("expect_side", "fields", "n", "session", "stats")

    def __init__(self, *, session: str, expect_side: str, fields: Sequence[str], n: int) -> None:
        self.session = session
        self.expect_side = expect_side
        self.fields = tuple(fields)
        self.n = n
        self.stats = WireStats()

    def decode(self, data: Any) -> Packet:
        """Like :func:`decode`; counts the outcome. Raises :class:`WireError`."""
        try:
            pkt = decode(data, session=self.session, expect_side=self.expect_side,
                         fields=self.fields, n=self.n)
        except WireError as e:
            self.stats.count(e)
            raise
        self.stats.accepted += 1
        return pkt
