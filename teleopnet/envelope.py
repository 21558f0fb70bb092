"""The envelope of every message a teleopnet process receives: what a site packet
(``teleopnet.wire``) and an operator message (``teleopnet.operator.messages``) share.

A message is one msgpack map whose header is ``v`` (version), ``ses`` (session), ``ep`` (the
sender's *epoch*: its wall clock in ns when it started), ``seq`` (its sequence number, +1 per
message) and ``t`` (its clock, s); the schemas of the maps are ``teleopnet.schemas``. Signed
(``--key-file``), the map is followed by the trailer of ``teleopnet.auth``::

    map || receiver nonce (16 bytes) || epoch (u64 BE) || seq (u64 BE) || HMAC-SHA256 tag (32)

What this module does, the same way for every message:

1. *size*: a message larger than its cap is refused before anything reads it
   (:func:`check_size`: ``not_bytes``, ``too_large``);
2. *trailer* (:func:`open_signed`): the tag is verified over everything before it *before*
   msgpack sees a byte (``unsigned``: too short to carry one, ``bad_tag``), then the nonce:
   given the receiver's own, a message signed over another is ``stale_nonce`` (a recording made
   before the receiver restarted); the trailer's (epoch, seq) then go to the stream checks, and
   the decoded header must carry the same ones (:func:`check_signed_header`: ``auth_mismatch``).
   :func:`seal` is the sender's side (the tag over the receiver's nonce);
3. *stream* (:class:`Stream`): per sender epoch a :class:`ReplayWindow` of
   :data:`REPLAY_WINDOW` sequence numbers accepts each number at most once (a repeat is
   ``replay``, one older than the window ``old_seq``); a message of an older epoch is
   ``old_epoch`` (a replayed recording, a leftover of the sender's previous run); a newer epoch
   is a restarted sender and starts the window over; a new epoch more than a day ahead of this
   clock is ``range`` (the clock is read for a new epoch only: the current one passed it);
4. *sender time* (:class:`SenderClock`, site packets): a message newer than all so far must not
   go back in sender time (``time_backwards``), must come at least ``min_interval_s`` of sender
   time after the newest (``too_fast``: a peer sending faster than the control rate), and must
   not claim more sender time than receiver time passed plus ``max_ahead_s`` (``time_future``;
   after :data:`FUTURE_RESYNC` in a row the jump is taken as real: the delay dropped).

Every rejection raises a :class:`~teleopnet.errors.WireError` (of the class the caller names)
with a ``reason`` and a one-line message; :class:`WireStats` counts them by reason. The reasons
of :data:`SECURITY_REASONS` are never merged with another: each is its own counter.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Final, TypeVar

from teleopnet.auth import NO_NONCE, TRAILER_BYTES
from teleopnet.errors import WireError

T = TypeVar("T")

if TYPE_CHECKING:
    from teleopnet.auth import Authenticator

__all__ = [
    "FUTURE_RESYNC",
    "PROCESS_EPOCH",
    "REPLAY_WINDOW",
    "SECURITY_REASONS",
    "TRAILER_BYTES",
    "ReplayWindow",
    "SenderClock",
    "Stream",
    "WireStats",
    "check_nonce",
    "check_signed_header",
    "check_size",
    "open_signed",
    "seal",
]

#: this process's epoch: its wall clock (ns since 1970) at start, the ``ep`` of what it sends
PROCESS_EPOCH = time.time_ns()
#: sequence numbers remembered per epoch (a late message up to this many behind is accepted once)
REPLAY_WINDOW: Final = 256
#: a sender's epoch may be at most this far ahead of the receiver's wall clock (ns)
EPOCH_AHEAD_NS: Final = 86_400 * 10**9
#: after this many consecutive ``time_future`` messages of one epoch the jump is taken as real
#: (a delay that dropped by more than ``max_ahead_s`` at once) instead of locking out
FUTURE_RESYNC: Final = 200
#: the reasons of a rejection that say something about the sender's authenticity or freshness:
#: each is a counter of its own in every decoder's stats, never coarsened
SECURITY_REASONS = ("unsigned", "bad_tag", "stale_nonce", "signed", "auth_mismatch", "replay",
                    "late", "old_seq", "old_epoch", "time_backwards", "time_future", "too_fast")

#: :meth:`ReplayWindow.status` of a sequence number (Final: compiled, constants, not lookups)
NEWER: Final = 0  # newer than every number seen (or the first)
LATE: Final = 1  # inside the window, not seen yet
REPEAT: Final = 2  # seen already
OUTSIDE: Final = 3  # older than the window: too late to tell


class WireStats:
    """Accepted and rejected message counts, rejections by reason; the last message per reason;
    the sender's restarts; the messages left out of a sequence accounting (``uncounted``,
    ``teleopnet.wire.Decoder``)."""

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

    def decode(self, decode: Callable[[Any], T], data: Any, error: type[WireError]) -> T:
        """``decode(data)``, counted: accepted, or refused by its reason; anything else raised
        inside (a bug) becomes ``error("not_msgpack")`` — defence in depth: a receiving loop
        sees only ``error`` and never stops. (``teleopnet.wire.Decoder`` keeps its own copy:
        it also keeps the sequence accounting's ``uncounted``.)"""
        try:
            m = decode(data)
        except error as e:
            self.count(e)
            raise
        except Exception as e:
            err = error("not_msgpack", f"undecodable message ({type(e).__name__})")
            self.count(err)
            raise err from None
        self.accepted += 1
        return m

    def as_dict(self) -> dict[str, Any]:
        return {"accepted": self.accepted, "rejected": self.rejected,
                "rejected_by_reason": dict(self.rejected_by_reason),
                "peer_restarts": self.restarts}


def check_size(data: Any, max_bytes: int, noun: str, error: type[WireError]) -> None:
    """The type and size of a message, before anything else reads it (``noun``: ``packet``,
    ``message``)."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise error("not_bytes", f"{noun} is a {type(data).__name__}, not bytes")
    size = len(data) if not isinstance(data, memoryview) else data.nbytes
    if size > max_bytes:
        raise error("too_large", f"{noun} of {size} bytes exceeds {max_bytes} bytes")


# -- the signed trailer ---------------------------------------------------------------------

def seal(body: bytes, auth: Authenticator | None, epoch: int, seq: int,
         nonce: bytes = NO_NONCE) -> bytes:
    """``body`` as sent: unchanged without a key, else with its trailer signed over the
    receiver's ``nonce`` (:data:`~teleopnet.auth.NO_NONCE` before it is known)."""
    return body if auth is None else auth.sign(body, epoch, seq, nonce)


def open_signed(data: bytes, auth: Authenticator, nonce: bytes | None,
                error: type[WireError]) -> tuple[bytes, int, int]:
    """``(body, epoch, seq)`` of a signed message: the tag first (``unsigned``, ``bad_tag``;
    nothing has read the body yet), then, given the receiver's own ``nonce``, the nonce it was
    signed over (``stale_nonce``); ``nonce=None`` accepts any (the operator messages, the
    proxy)."""
    try:
        body, signed_nonce, epoch, seq = auth.verify_full(data)
    except WireError as e:
        if error is WireError:
            raise
        raise error(e.reason, str(e)) from None  # the caller's subclass, the same words
    check_nonce(signed_nonce, nonce, error)
    return body, epoch, seq


def check_nonce(signed_nonce: bytes, nonce: bytes | None, error: type[WireError]) -> None:
    """The nonce a message was signed over must be the receiver's own (``stale_nonce``);
    ``nonce=None`` accepts any. :func:`open_signed`'s second step, after the tag (the site
    packets' decoder calls the two steps itself: one frame less on a forgery's rejection)."""
    if nonce is not None and signed_nonce != nonce:
        raise error("stale_nonce", "packet signed for another run of this site (a replayed "
                                   "recording, or a sender that has not yet seen this site's "
                                   "new nonce)")


def check_signed_header(ep: int, seq: int, t_ep: int, t_seq: int,
                        error: type[WireError]) -> None:
    """The decoded header's (epoch, seq) must be the signed trailer's (``auth_mismatch``)."""
    if ep != t_ep or seq != t_seq:
        raise error("auth_mismatch", f"header epoch/seq {ep}/{seq} differ from the signed "
                                     f"{t_ep}/{t_seq}")


# -- the stream -------------------------------------------------------------------------------

class ReplayWindow:
    """Each sequence number at most once: the newest number seen and, for the :attr:`size`
    numbers up to it, which were seen (bit i: ``newest − i``). A number older than the window is
    :data:`OUTSIDE` (too late to tell whether it was seen). The one window of every receiver:
    the decoders' (per sender epoch) and the site's (each packet used once)."""

    __slots__ = ("_mask", "_seen", "newest", "size")

    def __init__(self, size: int = REPLAY_WINDOW) -> None:
        self.size = size
        self._mask = (1 << size) - 1
        self.newest = -1  # nothing seen
        self._seen = 0

    def reset(self) -> None:
        """Forget every number (nothing seen)."""
        self.newest, self._seen = -1, 0

    def restart(self, seq: int) -> None:
        """Start over at ``seq``, seen (a new sender epoch)."""
        self.newest, self._seen = seq, 1

    def status(self, seq: int) -> int:
        """:data:`NEWER`, :data:`LATE`, :data:`REPEAT` or :data:`OUTSIDE` (nothing changes)."""
        d = self.newest - seq
        if d < 0:
            return NEWER
        if d >= self.size:
            return OUTSIDE
        return REPEAT if (self._seen >> d) & 1 else LATE

    def mark(self, seq: int) -> None:
        """Record ``seq`` as seen (a newer one slides the window)."""
        d = self.newest - seq
        if d < 0:
            s = -d
            if s != 1 or self._seen != self._mask:  # a full window stays full sliding by one
                self._seen = ((self._seen << s) | 1) & self._mask if s < self.size else 1
            self.newest = seq
        elif d < self.size:
            self._seen |= 1 << d

    def take(self, seq: int) -> bool:
        """Record ``seq`` if it is new (newer, or late inside the window): True; False for a
        repeat or one older than the window."""
        d = self.newest - seq  # status and mark in one (the site's per-packet call)
        if d < 0:
            s = -d
            if s != 1 or self._seen != self._mask:  # as :meth:`mark`
                self._seen = ((self._seen << s) | 1) & self._mask if s < self.size else 1
            self.newest = seq
            return True
        if d >= self.size or (self._seen >> d) & 1:
            return False
        self._seen |= 1 << d
        return True


class Stream:
    """One sender's stream as a receiver sees it: the sender's current epoch and the
    :class:`ReplayWindow` of that epoch (module doc, 3). ``old_epoch_message`` is the one line
    of an ``old_epoch`` rejection (``{ep}``: the message's epoch, ``{cur}``: the current one)."""

    __slots__ = ("epoch", "error", "old_epoch_message", "window")

    def __init__(self, error: type[WireError], window: int = REPLAY_WINDOW,
                 old_epoch_message: str = "packet of the peer's epoch {ep}, older than its "
                                          "current {cur} (a replay or a previous run)") -> None:
        self.error = error
        self.window = ReplayWindow(window)
        self.epoch = -1  # no message yet
        self.old_epoch_message = old_epoch_message

    def check(self, ep: int, seq: int) -> int:
        """Raise ``old_epoch``, ``range``, ``old_seq`` or ``replay``; else the number's
        :meth:`ReplayWindow.status` (:data:`NEWER` for a new epoch). Changes nothing."""
        if ep < self.epoch:
            raise self.error("old_epoch", self.old_epoch_message.format(ep=ep, cur=self.epoch))
        if ep > self.epoch:  # a new (or the first) epoch: the window starts over
            # the clock is read only here: the current epoch passed this bound when it was new
            if ep > time.time_ns() + EPOCH_AHEAD_NS:
                raise self.error("range", f"epoch {ep} is more than a day ahead of this clock")
            return NEWER
        st = self.window.status(seq)
        if st == OUTSIDE:
            w = self.window
            raise self.error("old_seq", f"seq {seq} is {w.newest - seq} behind the newest "
                                        f"{w.newest} (window {w.size})")
        if st == REPEAT:
            raise self.error("replay", f"seq {seq} was already received")
        return st

    def check_newest(self, ep: int, seq: int) -> None:
        """:meth:`check` for a stream where only the newest message counts (set-points, plant
        messages): a number inside the window but older than the newest accepted is ``late``
        (the newer one is in use) and is remembered, so a second copy is ``replay``."""
        if self.check(ep, seq) == LATE:
            window = self.window
            window.mark(seq)
            raise self.error("late", f"seq {seq} arrived after the newer {window.newest}")

    def commit(self, ep: int, seq: int) -> bool:
        """Record an accepted message; True when it opened a newer epoch than an earlier one
        (the sender restarted)."""
        if ep != self.epoch:
            restarted = self.epoch >= 0
            self.epoch = ep
            self.window.restart(seq)
            return restarted
        self.window.mark(seq)
        return False


class SenderClock:
    """The sender-time checks of one stream (module doc, 4) for a message newer than all so
    far of the current epoch; :meth:`commit` records the newest's sender and receiver times."""

    __slots__ = ("_future_run", "error", "max_ahead_s", "min_interval_s", "t_recv", "t_send")

    def __init__(self, error: type[WireError], max_ahead_s: float,
                 min_interval_s: float = 0.0) -> None:
        self.error = error
        self.max_ahead_s = max_ahead_s
        self.min_interval_s = min_interval_s
        self.t_send = -math.inf
        self.t_recv = -math.inf
        self._future_run = 0

    def check(self, seq: int, t: float, t_recv_s: float | None) -> None:
        """``time_backwards``, ``too_fast`` or ``time_future`` (``seq`` only names it)."""
        t0 = self.t_send
        if t < t0:
            raise self.error("time_backwards", f"seq {seq} has sender time {t:.6f} s, before "
                                               f"the newest packet's {t0:.6f} s")
        if t - t0 < self.min_interval_s:
            raise self.error("too_fast", f"seq {seq} is {(t - t0) * 1e3:.3f} ms of sender time "
                                         "after the newest packet: the peer sends faster than "
                                         "the control rate (run both sites at the same "
                                         "--rate-hz)")
        if t_recv_s is not None and (t - t0) - (t_recv_s - self.t_recv) > self.max_ahead_s:
            self._future_run += 1
            if self._future_run >= FUTURE_RESYNC:
                self._future_run = 0
                return
            raise self.error("time_future", f"sender time jumped {t - t0:.3f} s ahead in "
                                            f"{t_recv_s - self.t_recv:.3f} s")

    def commit(self, t: float, t_recv_s: float | None) -> None:
        """The newest message's times (a new epoch's first one too)."""
        self.t_send = t
        self.t_recv = t_recv_s if t_recv_s is not None else -math.inf
        self._future_run = 0
