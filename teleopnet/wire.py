"""The wire format of a :class:`~teleopnet.packet.Packet`: one msgpack map per Zenoh sample.

=======  ===========================  =====================================================
key      msgpack type                 meaning
=======  ===========================  =====================================================
``v``    int                          wire version (:data:`WIRE_VERSION`); checked first
``ses``  str (≤ 64 chars)             session name: both sites and the proxy use the same
``side`` str ``local`` | ``remote``   the sender's side
``ep``   int ≥ 0                      the sender's *epoch*: its wall clock (ns since 1970) when
                                      the process started; a new epoch is a restarted peer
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

Stream checks (:class:`Decoder`, stateful): per peer epoch a sliding replay window of
:data:`REPLAY_WINDOW` sequence numbers accepts every sequence number at most once (a late or
reordered packet inside the window is accepted once; a repeat is ``replay``, one older than the
window ``old_seq``); a packet of an older epoch is ``old_epoch`` (a replayed recording or a
leftover of the peer's previous run); a newer epoch is a restarted peer (``Decoder.restarts``,
``Decoder.new_epoch``) and resets the window. A packet newer than all so far must not go back in
sender time (``time_backwards``) and must not claim that more sender time has passed since the
newest packet than receiver time plus ``max_ahead_s`` (``time_future``; after
:data:`FUTURE_RESYNC` such packets in a row the jump is accepted: the delay really dropped).

Sequence accounting (:meth:`Decoder.seq_summary`; counts only, it decides nothing). The sender
numbers its packets 0, 1, 2, ... (+1 per packet sent, one per tick run; skipped ticks send
nothing and use no number). Per peer epoch the decoder *records* the sequence number of every
packet that passed the stream checks (accepted, or rejected after them: ``time_*``,
``too_fast``, and in signed mode a body that fails to decode or ``auth_mismatch``), each number
once, in a bitmask of :data:`REPLAY_WINDOW` numbers of its own, and keeps ``first`` (the lowest
number recorded) and ``newest`` (the highest). ``missing`` is the count of numbers in
``[first, newest]`` never recorded: the zero bits that leave the bitmask when it slides
(``int.bit_count``), plus the zero bits still in it when it is read; a late packet that fills a
gap while its number is inside the window is not missing. Every accepted or rejected packet that
is not recorded (a rejection before or by the stream checks: malformed, ``bad_tag``,
``stale_nonce``, ``replay``, ``old_seq``, ``old_epoch``, ...; or a packet more than the window
behind the newest number recorded) is counted ``uncounted``. So for one sender epoch whose
packets were numbered ``0 .. sent − 1``, exactly: ``sent = first + (accepted + rejected −
uncounted) + missing + (sent − 1 − newest)``; a packet arriving later than the window lets its
number be counted missing (it was, for the control loop) and the packet itself uncounted.

Signed packets (``teleopnet.auth``, ``--key-file``): ``msgpack map || receiver nonce (16 bytes) ||
epoch (8 bytes) || seq (8 bytes) || HMAC-SHA256 tag (32 bytes)``. With a key the :class:`Decoder`
verifies the tag over everything before it *before* msgpack sees a byte (``unsigned``/
``bad_tag``), then (given its own ``nonce``) that the packet was signed over it
(``stale_nonce``), runs the replay window on the trailer's (epoch, seq), then decodes and
requires the header to carry the same epoch and sequence number (``auth_mismatch``).
:func:`peek_header` reads the header of a signed packet without the key (the proxy forwards the
bytes untouched).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import msgpack
import numpy as np
from mypy_extensions import mypyc_attr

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
WIRE_VERSION = 2
#: a packet larger than this is refused before msgpack sees it
MAX_PACKET_BYTES = 16384
#: the longest vector accepted (a decoded array longer than this is refused while parsing)
MAX_DOF = 64
MAX_STR_LEN = 64
MAX_MAP_LEN = 16
_T_ABS_MAX = 1e10  # as the Ṫ estimator: beyond ±1e10 s a timestamp is garbage

SIDES = ("local", "remote")
_KEYS = frozenset({"v", "ses", "side", "ep", "seq", "t", "p"})
#: sequence numbers remembered per epoch (a late packet up to this many behind is accepted once)
REPLAY_WINDOW = 256
#: a packet may claim at most this much more sender time than receiver time passed (s)
MAX_AHEAD_S = 1.0
#: after this many consecutive ``time_future`` packets of one epoch the decoder takes the jump as
#: real (a delay that dropped by more than ``MAX_AHEAD_S`` at once) instead of locking out
FUTURE_RESYNC = 200
#: the sender's epoch may be at most this far ahead of the receiver's wall clock (ns)
_EPOCH_AHEAD_NS = 86_400 * 10**9
#: length of the trailer of a signed packet: the receiver's nonce, epoch, seq, tag
TRAILER_BYTES = 16 + 8 + 8 + 32
#: this process's epoch (see the table above)
PROCESS_EPOCH = time.time_ns()

#: every ``WireError.reason``
REASONS = (
    "not_bytes", "too_large", "not_msgpack", "not_map", "version", "keys", "type", "session",
    "side", "fields", "dimension", "non_finite", "range",
    # stream checks (Decoder)
    "replay", "old_seq", "old_epoch", "time_backwards", "time_future", "too_fast",
    # signed packets (teleopnet.auth); ``signed``: a signed packet at a site without a key;
    # ``stale_nonce``: signed over another nonce than this receiver's (a replay of a recording
    # made before it restarted, or a sender that has not yet seen its new nonce)
    "unsigned", "bad_tag", "auth_mismatch", "signed", "stale_nonce",
)


@mypyc_attr(allow_interpreted_subclasses=True)  # teleopnet.operator.messages subclasses it
class WireError(DecodeError):
    """A packet failed validation. ``reason`` is a short code (one of :data:`REASONS`)."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


class WireStats:
    """Decoded and rejected packet counts, rejections by reason; the last message per reason;
    the packets left out of the sequence accounting (``uncounted``, see :class:`Decoder`)."""

    __slots__ = ("accepted", "last_message", "rejected", "rejected_by_reason", "restarts",
                 "uncounted")

    def __init__(self) -> None:
        self.accepted = 0
        self.restarts = 0
        self.rejected = 0
        self.uncounted = 0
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
                "rejected_by_reason": dict(self.rejected_by_reason),
                "peer_restarts": self.restarts}


# -- encode ---------------------------------------------------------------------------------

def encode(packet: Packet, session: str, side: str, epoch: int = PROCESS_EPOCH) -> bytes:
    """The msgpack bytes of ``packet`` (floats as float64). About 3 µs for two 2-vectors."""
    p = {k: v.tolist() for k, v in packet.payload.items()}
    return msgpack.packb(
        {"v": WIRE_VERSION, "ses": session, "side": side, "ep": epoch, "seq": packet.seq,
         "t": float(packet.t_send_s), "p": p},
        use_bin_type=True,
    )


# -- decode ---------------------------------------------------------------------------------

def check_bytes(data: Any) -> None:
    """Type and size of a packet (before anything else reads it)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise WireError("not_bytes", f"packet is a {type(data).__name__}, not bytes")
    size = len(data) if not isinstance(data, memoryview) else data.nbytes
    if size > MAX_PACKET_BYTES:
        raise WireError("too_large", f"packet of {size} bytes exceeds {MAX_PACKET_BYTES} bytes")


def _unpack(data: Any, trailer_ok: bool = False) -> dict[Any, Any]:
    check_bytes(data)
    try:
        obj = msgpack.unpackb(
            data, raw=False, use_list=True, strict_map_key=True,
            max_str_len=MAX_STR_LEN, max_bin_len=0, max_ext_len=0,
            max_array_len=MAX_DOF, max_map_len=MAX_MAP_LEN,
        )
    except msgpack.ExtraData as e:
        if len(e.extra) == TRAILER_BYTES and not trailer_ok:
            raise WireError("signed", "the peer signs its packets (it runs with --key-file) and "
                                      "this site has no key: give both sites the same "
                                      "--key-file") from None
        if not (trailer_ok and len(e.extra) == TRAILER_BYTES):
            raise WireError("not_msgpack", f"not a valid msgpack packet ({len(e.extra)} bytes "
                                           "after the map)") from None
        obj = e.unpacked
    except Exception as e:  # msgpack raises ValueError, TypeError, StackError ...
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
    """``(session, side, seq, t)`` of a packet, signed or not, validating the header only (the
    proxy's view; it cannot check a tag)."""
    ses, side, _, seq, t = _header(_unpack(data, trailer_ok=True))
    return ses, side, seq, t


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
    names the peer's half sends, ``n`` the DOF (length of every vector). Stateless: the stream
    checks are the :class:`Decoder`'s.
    """
    return decode_full(data, session=session, expect_side=expect_side, fields=fields, n=n)[1]


def decode_full(data: Any, *, session: str, expect_side: str, fields: Sequence[str], n: int
                ) -> tuple[int, Packet]:
    """:func:`decode` that also returns the sender's epoch."""
    obj = _unpack(data)
    ses, side, ep, seq, t = _header(obj)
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
    return ep, Packet(seq, t, payload)


def _header(obj: dict[Any, Any]) -> tuple[str, str, int, int, float]:
    _check_version(obj)
    if obj.keys() != _KEYS:
        _bad_keys(obj)
    ses, side, ep, seq, t = obj["ses"], obj["side"], obj["ep"], obj["seq"], obj["t"]
    if type(ses) is not str:
        raise WireError("type", f"session 'ses' is a {type(ses).__name__}, not a str")
    if type(side) is not str:
        raise WireError("type", f"side is a {type(side).__name__}, not a str")
    if side not in SIDES:
        raise WireError("side", f"side {_short(side)} is neither 'local' nor 'remote'")
    if type(ep) is not int:
        raise WireError("type", f"epoch 'ep' is a {type(ep).__name__}, not an int")
    if not 0 <= ep < 2**63:
        raise WireError("range", f"epoch {ep} is outside [0, 2**63)")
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
    return ses, side, ep, seq, t


class Decoder:
    """The decoder of one receiver: its session, the peer's side, fields and DOF, the stream
    checks (replay window, epochs, sender-time jumps), optionally a key (``auth``), and stats.

    ``new_epoch`` is True right after a packet opened a newer epoch than a previous one (the
    peer restarted: the caller drops what it buffered from the old run and resets its view).
    """

    __slots__ = ("_a_first", "_a_got", "_a_missing", "_a_newest", "_a_recorded", "_counted",
                 "_ep", "_future_run", "_mask", "_max_seq", "_seen", "_t_recv", "_t_send",
                 "auth", "earlier_missing", "earlier_recorded", "expect_side",
                 "fields", "max_ahead_s", "min_interval_s", "n", "new_epoch", "nonce",
                 "session", "stats", "window")

    def __init__(self, *, session: str, expect_side: str, fields: Sequence[str], n: int,
                 auth: Any = None, window: int = REPLAY_WINDOW,
                 max_ahead_s: float = MAX_AHEAD_S, nonce: bytes | None = None,
                 min_interval_s: float = 0.0) -> None:
        self.session = session
        self.expect_side = expect_side
        self.fields = tuple(fields)
        self.n = n
        self.auth = auth  #: a ``teleopnet.auth.Authenticator`` or None
        #: this receiver's nonce (with ``auth``): packets signed over another are refused
        self.nonce = nonce
        self.window = window
        self.max_ahead_s = max_ahead_s
        #: a packet newer than the newest must be at least this much later in sender time
        #: (the runner: 0.95 of the control period; the genuine sender's ticks are a period apart
        #: on its grid): a peer sending faster is cut to the nominal rate (``too_fast``) instead
        #: of feeding the Ṫ estimator and the wave-energy budget many times per tick
        self.min_interval_s = min_interval_s
        self.stats = WireStats()
        self.new_epoch = False
        self._ep = -1  # no packet yet
        self._max_seq = -1
        self._seen = 0  # bit i: seq _max_seq − i was accepted
        self._t_send = -math.inf
        self._t_recv = -math.inf
        self._future_run = 0
        # sequence accounting of the current epoch (module doc): bit i of _a_got: number
        # _a_newest − i was recorded (bits for numbers below _a_first are set: not missing)
        self._mask = (1 << window) - 1
        self._a_first = -1
        self._a_newest = -1
        self._a_got = self._mask
        self._a_missing = 0  # zero bits that left _a_got
        self._a_recorded = 0
        self._counted = False  # the packet being decoded was recorded
        #: missing and recorded numbers of the peer's earlier epochs (before its restarts)
        self.earlier_missing = 0
        self.earlier_recorded = 0

    def decode(self, data: Any, t_recv_s: float | None = None) -> Packet:
        """Validate ``data`` (received at ``t_recv_s`` on this site's clock, if known) and
        count the outcome. Raises :class:`WireError`; nothing else escapes."""
        self.new_epoch = False
        self._counted = False
        try:
            pkt = self._decode(data, t_recv_s)
        except WireError as e:
            self.stats.count(e)
            if not self._counted:
                self.stats.uncounted += 1
            raise
        except Exception as e:  # defence in depth: a bug must not stop the loop
            err = WireError("not_msgpack", f"undecodable packet ({type(e).__name__})")
            self.stats.count(err)
            if not self._counted:
                self.stats.uncounted += 1
            raise err from None
        self.stats.accepted += 1
        if not self._counted:
            self.stats.uncounted += 1
        return pkt

    def seq_summary(self) -> dict[str, Any]:
        """The sequence accounting of the peer's current epoch (module doc): ``first``,
        ``newest`` (None before any packet), ``missing``, ``recorded`` (= newest − first + 1 −
        missing), ``uncounted`` (all epochs), and the earlier epochs' missing and recorded."""
        started = self._a_first >= 0
        return {"epoch": self._ep if started else None,
                "first": self._a_first if started else None,
                "newest": self._a_newest if started else None,
                "missing": self.missing, "recorded": self._a_recorded,
                "uncounted": self.stats.uncounted,
                "earlier_epochs_missing": self.earlier_missing,
                "earlier_epochs_recorded": self.earlier_recorded}

    @property
    def missing(self) -> int:
        """Numbers in [first, newest] of the current epoch never recorded (module doc)."""
        if self._a_first < 0:
            return 0
        return self._a_missing + self.window - self._a_got.bit_count()

    def _decode(self, data: Any, t_recv_s: float | None) -> Packet:
        if self.auth is not None:
            check_bytes(data)
            try:  # before msgpack reads a byte
                body, nonce, t_ep, t_seq = self.auth.verify_full(bytes(data))
            except WireError as e:
                if e.reason == "bad_tag" and "bad_tag" not in self.stats.rejected_by_reason:
                    self._diagnose_unsigned(data)  # the first one only: its message is shown
                raise
            if self.nonce is not None and nonce != self.nonce:
                raise WireError("stale_nonce", "packet signed for another run of this site (a "
                                               "replayed recording, or a sender that has not "
                                               "yet seen this site's new nonce)")
            self._check_stream(t_ep, t_seq)
            try:  # the signed (epoch, seq) passed the stream checks: a rejection is recorded
                ep, pkt = decode_full(body, session=self.session, expect_side=self.expect_side,
                                      fields=self.fields, n=self.n)
                if ep != t_ep or pkt.seq != t_seq:
                    raise WireError("auth_mismatch", f"header epoch/seq {ep}/{pkt.seq} differ "
                                                     f"from the signed {t_ep}/{t_seq}")
                self._check_time(ep, pkt, t_recv_s)
            except WireError:
                if t_ep == self._ep:
                    self._record(t_seq)
                raise
        else:
            ep, pkt = decode_full(data, session=self.session, expect_side=self.expect_side,
                                  fields=self.fields, n=self.n)
            self._check_stream(ep, pkt.seq)
            try:
                self._check_time(ep, pkt, t_recv_s)
            except WireError:
                if ep == self._ep:
                    self._record(pkt.seq)
                raise
        self._commit(ep, pkt, t_recv_s)
        return pkt

    def _record(self, seq: int) -> None:
        """Sequence accounting: record ``seq`` of the current epoch (module doc); a number
        already recorded, or one more than the window behind the newest, stays uncounted."""
        d = self._a_newest - seq
        if d < 0:  # newer: slide, counting the zero bits that leave
            s, got, w = -d, self._a_got, self.window
            if s < w:
                self._a_missing += s - (got >> (w - s)).bit_count()
                self._a_got = ((got << s) | 1) & self._mask
            else:  # the whole window leaves, and s − w numbers never entered it
                self._a_missing += w - got.bit_count() + s - w
                self._a_got = 1
            self._a_newest = seq
        elif d >= self.window:
            return  # too late to tell whether it was counted missing or recorded: uncounted
        elif seq < self._a_first:  # below the lowest so far (reordered at the epoch's start):
            # the numbers between it and the old first become countable (their bits, set as
            # "below first", are cleared: missing unless they arrive), its own bit stays set
            d0 = self._a_newest - self._a_first
            self._a_got &= ~(((1 << (d - d0 - 1)) - 1) << (d0 + 1))
            self._a_first = seq
        else:
            bit = 1 << d
            if self._a_got & bit:
                return  # recorded already (a repeat of a rejected packet): uncounted
            self._a_got |= bit  # a late packet fills its gap
        self._a_recorded += 1
        self._counted = True

    def _diagnose_unsigned(self, data: Any) -> None:
        """A packet that failed the tag check but is a whole valid unsigned packet: the peer
        runs without the key (a clearer ``bad_tag`` message than a forgery's)."""
        try:
            decode_full(data, session=self.session, expect_side=self.expect_side,
                        fields=self.fields, n=self.n)
        except Exception:
            return
        raise WireError("bad_tag", "the peer does not sign its packets (it runs without "
                                   "--key-file) and this site requires a signature: give both "
                                   "sites the same --key-file")

    def _check_stream(self, ep: int, seq: int) -> None:
        if ep < self._ep:
            raise WireError("old_epoch", f"packet of the peer's epoch {ep}, older than its "
                                         f"current {self._ep} (a replay or a previous run)")
        if ep > time.time_ns() + _EPOCH_AHEAD_NS:
            raise WireError("range", f"epoch {ep} is more than a day ahead of this clock")
        if ep > self._ep:
            return  # a new (or the first) epoch: the window starts over
        d = self._max_seq - seq
        if d < 0:
            return
        if d >= self.window:
            raise WireError("old_seq", f"seq {seq} is {d} behind the newest {self._max_seq} "
                                       f"(window {self.window})")
        if (self._seen >> d) & 1:
            raise WireError("replay", f"seq {seq} was already received")

    def _check_time(self, ep: int, pkt: Packet, t_recv_s: float | None) -> None:
        if ep != self._ep or pkt.seq <= self._max_seq:
            return
        t = pkt.t_send_s
        if t < self._t_send:
            raise WireError("time_backwards", f"seq {pkt.seq} has sender time {t:.6f} s, before "
                                              f"the newest packet's {self._t_send:.6f} s")
        if t - self._t_send < self.min_interval_s:
            raise WireError("too_fast", f"seq {pkt.seq} is {(t - self._t_send) * 1e3:.3f} ms of "
                                        "sender time after the newest packet: the peer sends "
                                        "faster than the control rate (run both sites at the "
                                        "same --rate-hz)")
        if t_recv_s is not None and (t - self._t_send) - (t_recv_s - self._t_recv) \
                > self.max_ahead_s:
            self._future_run += 1
            if self._future_run >= FUTURE_RESYNC:
                self._future_run = 0
                return
            raise WireError("time_future", f"sender time jumped {t - self._t_send:.3f} s ahead "
                                           f"in {t_recv_s - self._t_recv:.3f} s")

    def _commit(self, ep: int, pkt: Packet, t_recv_s: float | None) -> None:
        seq = pkt.seq
        if ep != self._ep:
            if self._ep >= 0:
                self.new_epoch = True
                self.stats.restarts += 1
                self.earlier_missing += self.missing
                self.earlier_recorded += self._a_recorded
            self._ep, self._max_seq, self._seen, self._future_run = ep, seq, 1, 0
            # the accounting starts over at this number (the bits below it: "below first")
            self._a_first = self._a_newest = seq
            self._a_got, self._a_missing, self._a_recorded = self._mask, 0, 1
            self._counted = True
        elif seq > self._max_seq:
            shift = seq - self._max_seq
            self._seen = ((self._seen << shift) | 1) & ((1 << self.window) - 1) \
                if shift < self.window else 1
            self._max_seq = seq
            self._future_run = 0
            if seq == self._a_newest + 1:  # the accounting's common case, inline: the bit
                got = self._a_got  # leaving is the top one
                self._a_missing += 1 - (got >> (self.window - 1))
                self._a_got = ((got << 1) | 1) & self._mask
                self._a_newest = seq
                self._a_recorded += 1
                self._counted = True
            else:
                self._record(seq)
        else:
            self._seen |= 1 << (self._max_seq - seq)
            self._record(seq)
            return  # a late packet: the newest's times stay
        self._t_send = pkt.t_send_s
        self._t_recv = t_recv_s if t_recv_s is not None else -math.inf
