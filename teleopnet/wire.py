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

Decoding validates everything before building a packet: the size (≤ :data:`MAX_PACKET_BYTES`)
before msgpack sees a byte, then the map against :class:`teleopnet.schemas.SitePacket` (msgspec,
in one pass: the key set, each field's type and bound; strings ≤ 64 characters, vectors ≤
:data:`MAX_DOF` finite floats, binary and extension types refused; floats must be floats: no
ints, no bools), the version (reported first, whatever else is wrong), session and side, the payload
names and dimension. Any failure raises :class:`WireError` (a
:class:`~teleopnet.errors.DecodeError`) whose ``reason`` is one of :data:`REASONS` and whose
message is one line naming the field and its bound; no other exception type ever leaves
:func:`decode`. A :class:`Decoder` binds the expectations of one receiver and counts rejections
by reason (:class:`WireStats`).

Stream checks (:class:`Decoder`, stateful; ``teleopnet.envelope``'s :class:`~teleopnet.envelope.
Stream` and :class:`~teleopnet.envelope.SenderClock`, the same for every message): per peer
epoch a sliding replay window of :data:`REPLAY_WINDOW` sequence numbers accepts every sequence
number at most once (a late or reordered packet inside the window is accepted once; a repeat is
``replay``, one older than the window ``old_seq``); a packet of an older epoch is ``old_epoch``
(a replayed recording or a leftover of the peer's previous run); a newer epoch is a restarted
peer (``Decoder.stats.restarts``, ``Decoder.new_epoch``) and resets the window. A packet newer
than all so far must not go back in sender time (``time_backwards``), must come at least
``min_interval_s`` of sender time after the newest (``too_fast``), and must not claim that more
sender time has passed since the newest packet than receiver time plus ``max_ahead_s``
(``time_future``; after :data:`FUTURE_RESYNC` such packets in a row the jump is accepted: the
delay really dropped).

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
(``teleopnet.envelope.open_signed``) verifies the tag over everything before it *before* msgpack
sees a byte (``unsigned``/``bad_tag``), then (given its own ``nonce``) that the packet was signed
over it (``stale_nonce``), runs the replay window on the trailer's (epoch, seq), then decodes and
requires the header to carry the same epoch and sequence number (``auth_mismatch``).
:func:`peek_header` reads the header of a signed packet without the key (the proxy forwards the
bytes untouched).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import msgspec
import numpy as np

from teleopnet import envelope, schemas
from teleopnet.envelope import (
    FUTURE_RESYNC,
    NEWER,
    PROCESS_EPOCH,
    REPLAY_WINDOW,
    TRAILER_BYTES,
    SenderClock,
    Stream,
    WireStats,
)
from teleopnet.errors import WireError
from teleopnet.packet import Packet, Vec
from teleopnet.schemas import MAX_DOF, MAX_STR_LEN, SitePacket

__all__ = [
    "FUTURE_RESYNC",
    "MAX_DOF",
    "MAX_PACKET_BYTES",
    "MAX_STR_LEN",
    "PROCESS_EPOCH",
    "REASONS",
    "REPLAY_WINDOW",
    "TRAILER_BYTES",
    "WIRE_VERSION",
    "Decoder",
    "WireError",
    "WireStats",
    "decode",
    "encode",
    "peek_header",
]

#: bump on any incompatible change of the layout above
WIRE_VERSION: Final = 2
#: a packet larger than this is refused before msgpack sees it
MAX_PACKET_BYTES: Final = 16384
SIDES = ("local", "remote")
#: a packet may claim at most this much more sender time than receiver time passed (s)
MAX_AHEAD_S = 1.0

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
# Final: compiled, these are C statics, not a module-dict lookup per packet
_DECODE: Final = schemas.decoder(SitePacket).decode
_ENCODE: Final = schemas.ENCODER.encode
_FROMITER: Final = np.fromiter
_FLOAT64: Final = np.float64


# -- encode ---------------------------------------------------------------------------------

def encode(packet: Packet, session: str, side: str, epoch: int = PROCESS_EPOCH) -> bytes:
    """The msgpack bytes of ``packet`` (floats as float64, keys in the table's order: a
    :class:`~teleopnet.schemas.SitePacket` encodes its fields in declaration order, the same
    bytes as the map, with fewer objects built)."""
    p = {k: v.tolist() for k, v in packet.payload.items()}
    # the Struct's constructor checks nothing: ``side`` is written as given, as the map did
    return _ENCODE(SitePacket(WIRE_VERSION, session, side,  # type: ignore[arg-type]
                              epoch, packet.seq, float(packet.t_send_s), p))


# -- decode ---------------------------------------------------------------------------------

def _schema(data: Any, signed_ok: bool = False) -> SitePacket:
    """The packet's map, validated against :class:`~teleopnet.schemas.SitePacket` (and its
    version); ``signed_ok``: the map of a signed packet too (the proxy's view, without a key)."""
    envelope.check_size(data, MAX_PACKET_BYTES, "packet", WireError)
    try:
        obj: SitePacket = _DECODE(data)
    except msgspec.ValidationError as e:
        raise _rejected(data, e) from None
    except msgspec.DecodeError as e:
        signed = _is_signed(data)
        if signed and signed_ok:
            return _schema(memoryview(data)[:-TRAILER_BYTES])
        if signed:
            raise WireError("signed", "the peer signs its packets (it runs with --key-file) and "
                                      "this site has no key: give both sites the same "
                                      "--key-file") from None
        msg = " ".join(str(e).split())[:120]
        raise WireError("not_msgpack", f"not a valid msgpack packet ({msg})") from None
    if obj.v != WIRE_VERSION:
        raise _version_error(obj.v)
    if type(obj.t) is not float:  # floats must be floats (``teleopnet.schemas.Float``)
        raise WireError("type", f"sender time 't' is a {type(obj.t).__name__}, not a float")
    return obj


def _is_signed(data: Any) -> bool:
    """Whether undecodable ``data`` is a msgpack map followed by a trailer's worth of bytes (a
    msgpack value has one length: a map that ends there leaves exactly those bytes)."""
    size = len(data) if not isinstance(data, memoryview) else data.nbytes
    if size <= TRAILER_BYTES:
        return False
    try:
        schemas.PROBE.decode(memoryview(data)[:-TRAILER_BYTES])
    except Exception:
        return False
    return True


def _version_error(v: Any) -> WireError:
    if type(v) is not int:
        return WireError("type", f"wire version 'v' is a {type(v).__name__}, not an int")
    return WireError("version", f"peer speaks wire version {v}, this build speaks "
                                f"{WIRE_VERSION}: run the same teleopnet version on both sides")


def _rejected(data: Any, err: msgspec.ValidationError) -> WireError:
    """The error of a map that failed the schema: its version first (whatever else is wrong),
    then the first field msgspec found wrong, named with its bound."""
    try:
        probe = schemas.PROBE.decode(data)
    except Exception:
        probe = None
    if probe is not None:
        if probe.v is msgspec.UNSET:
            return WireError("keys", "packet has no wire version 'v'")
        if probe.v != WIRE_VERSION or type(probe.v) is not int:
            return _version_error(probe.v)
    return WireError(*schemas.rejection(data, err, SitePacket, "packet"))


def peek_header(data: Any) -> tuple[str, str, int, float]:
    """``(session, side, seq, t)`` of a packet, signed or not, validating its map (the proxy's
    view; it cannot check a tag)."""
    obj = _schema(data, signed_ok=True)
    return obj.ses, obj.side, obj.seq, obj.t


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
    obj = _schema(data)
    ses, side = obj.ses, obj.side
    if ses != session:
        raise WireError("session", f"packet of session {schemas.short(ses)}, expected {session!r}")
    if side != expect_side:
        raise WireError("side", f"packet from side {side!r}, expected {expect_side!r}")
    p = obj.p
    if len(p) != len(fields):
        raise _fields_error(p, side, fields)
    # one pass over the names: a missing one is the ``fields`` error; a wrong vector is
    # reported only once every name is known present (the key set is checked first)
    payload: dict[str, Vec] = {}
    for name in fields:
        vals = p.get(name)
        if vals is None:
            raise _fields_error(p, side, fields)
        if len(vals) != n:
            _check_names(p, side, fields)
            raise WireError("dimension", f"payload {name!r} has {len(vals)} entries: this arm has "
                                         f"{n} joints (both sides need the same DOF)")
        for x in vals:
            if type(x) is not float:
                _check_names(p, side, fields)
                raise WireError("type", f"payload {name!r} holds a {type(x).__name__}, not a "
                                        "float")
        payload[name] = _FROMITER(vals, _FLOAT64, n)  # a new array (fewer steps than np.array)
    # the named tuple's own ``__new__`` is a Python function: ``tuple.__new__`` builds the same
    # tuple without its frame
    return obj.ep, tuple.__new__(Packet, (obj.seq, obj.t, payload))


def _fields_error(p: dict[str, Any], side: str, fields: Sequence[str]) -> WireError:
    got = ", ".join(sorted(schemas.short(k) for k in p)) or "nothing"
    return WireError("fields", f"payload has {got}; a {side} half of this controller sends "
                               f"{', '.join(fields)}: run the same --controller on both sides")


def _check_names(p: dict[str, Any], side: str, fields: Sequence[str]) -> None:
    """The ``fields`` error if a name of ``fields`` is missing (``p`` has as many names)."""
    for f in fields:
        if f not in p:
            raise _fields_error(p, side, fields)


class Decoder:
    """The decoder of one receiver: its session, the peer's side, fields and DOF, the stream
    checks (replay window, epochs, sender-time jumps), optionally a key (``auth``), and stats.

    ``new_epoch`` is True right after a packet opened a newer epoch than a previous one (the
    peer restarted: the caller drops what it buffered from the old run and resets its view).
    """

    __slots__ = ("_a_first", "_a_got", "_a_missing", "_a_newest", "_a_recorded", "_counted",
                 "_mask", "auth", "clock", "earlier_missing", "earlier_recorded", "expect_side",
                 "fields", "n", "new_epoch", "nonce", "session", "stats", "stream", "window")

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
        #: the peer's epoch and the replay window of that epoch (``teleopnet.envelope``)
        self.stream = Stream(WireError, window)
        #: the sender-time checks; its ``min_interval_s``: a packet newer than the newest must be
        #: at least this much later in sender time (the runner: 0.95 of the control period; the
        #: genuine sender's ticks are a period apart on its grid): a peer sending faster is cut
        #: to the nominal rate (``too_fast``) instead of feeding the Ṫ estimator and the
        #: wave-energy budget many times per tick
        self.clock = SenderClock(WireError, max_ahead_s, min_interval_s)
        self.stats = WireStats()
        self.new_epoch = False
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
        return {"epoch": self.stream.epoch if started else None,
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
        stream = self.stream
        if self.auth is not None:
            envelope.check_size(data, MAX_PACKET_BYTES, "packet", WireError)
            try:  # the tag before msgpack reads a byte (envelope.open_signed's two steps)
                body, signed_nonce, t_ep, t_seq = self.auth.verify_full(bytes(data))
            except WireError as e:
                if e.reason == "bad_tag" and "bad_tag" not in self.stats.rejected_by_reason:
                    self._diagnose_unsigned(data)  # the first one only: its message is shown
                raise
            envelope.check_nonce(signed_nonce, self.nonce, WireError)
            status = stream.check(t_ep, t_seq)
            try:  # the signed (epoch, seq) passed the stream checks: a rejection is recorded
                ep, pkt = decode_full(body, session=self.session, expect_side=self.expect_side,
                                      fields=self.fields, n=self.n)
                envelope.check_signed_header(ep, pkt.seq, t_ep, t_seq, WireError)
                if status == NEWER and ep == stream.epoch:  # newer than all of this epoch
                    self.clock.check(pkt.seq, pkt.t_send_s, t_recv_s)
            except WireError:
                if t_ep == stream.epoch:
                    self._record(t_seq)
                raise
        else:
            ep, pkt = decode_full(data, session=self.session, expect_side=self.expect_side,
                                  fields=self.fields, n=self.n)
            status = stream.check(ep, pkt.seq)
            try:
                if status == NEWER and ep == stream.epoch:  # newer than all of this epoch
                    self.clock.check(pkt.seq, pkt.t_send_s, t_recv_s)
            except WireError:
                if ep == stream.epoch:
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

    def _commit(self, ep: int, pkt: Packet, t_recv_s: float | None) -> None:
        seq = pkt.seq
        window = self.stream.window
        if ep != self.stream.epoch:
            if self.stream.commit(ep, seq):
                self.new_epoch = True
                self.stats.restarts += 1
                self.earlier_missing += self.missing
                self.earlier_recorded += self._a_recorded
            # the accounting starts over at this number (the bits below it: "below first")
            self._a_first = self._a_newest = seq
            self._a_got, self._a_missing, self._a_recorded = self._mask, 0, 1
            self._counted = True
        elif seq > window.newest:
            window.mark(seq)
            if seq == self._a_newest + 1:  # the accounting's common case, inline: the bit
                got = self._a_got  # leaving is the top one (a full mask stays as it is)
                if got != self._mask:
                    self._a_missing += 1 - (got >> (self.window - 1))
                    self._a_got = ((got << 1) | 1) & self._mask
                self._a_newest = seq
                self._a_recorded += 1
                self._counted = True
            else:
                self._record(seq)
        else:
            window.mark(seq)
            self._record(seq)
            return  # a late packet: the newest's times stay
        self.clock.commit(pkt.t_send_s, t_recv_s)
