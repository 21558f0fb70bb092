"""The operator messages: set-points (operator → local site) and feedback (local site → operators).

This is the *device boundary*: any process that publishes set-points on
``teleop/<session>/operator/setpoint`` (:func:`teleopnet.transport.setpoint_key`) and renders the
feedback of ``teleop/<session>/operator/feedback`` is an operator (the browser station, a haptic
device's driver, a SpaceMouse reader, a script). Both are one msgpack map per Zenoh sample.

Set-point (version :data:`OPERATOR_VERSION`)

===========  ==========================  ===================================================
key          msgpack type                meaning
===========  ==========================  ===================================================
``v``        int                         operator message version (1); checked first
``ses``      str (≤ 64 chars)            session name
``kind``     str ``setpoint``            the message kind
``ep``       int ≥ 0                     the sender's epoch: its wall clock (ns) at start; a
                                         new one is a restarted operator
``seq``      int ≥ 0                     the sender's sequence number (+1 per message)
``t``        float64                     the sender's clock (s, monotonic, any origin)
``mode``     str ``joint`` | ``cartesian``  what ``target`` is
``target``   array of float64            joint: n values (rad, the local arm's joints);
                                         cartesian: 3 values (m), the end-effector position in
                                         the local arm model's world frame; may be empty when
                                         ``engaged`` is false
``engaged``  bool                        true while the person holds the handle; false lets go
===========  ==========================  ===================================================

Feedback (published by the local site at ≥ 100 Hz, off the 1 kHz thread)

===========  ==========================  ===================================================
key          msgpack type                meaning
===========  ==========================  ===================================================
``v`` ...    as above                    ``v``, ``ses``, ``ep``, ``seq``, ``t`` (the local
                                         site's clock f(t), s); ``kind`` = ``feedback``
``mode``     str                         mode of the set-point in use (``joint`` when none)
``engaged``  bool                        the newest set-point is engaged, fresh, and applied
``stale``    bool                        the newest set-point is older than the stale bound
``tau_h``    array of n float64          N·m: the coupling torque applied at the last tick
``force``    array of 3 float64          N: the hand's force at the end effector (Cartesian:
                                         ``K_c(x*−x) − B_c ẋ`` before ``Jᵀ``; joint: the
                                         least-squares force ``(Jᵀ)⁺ τ_h``): what a haptic
                                         device renders
``q``        array of n float64          rad: the local arm's joint positions
``dq``       array of n float64          rad/s: its joint velocities
``x``        array of 3 float64          m: its end-effector position
``target``   array of float64            the smoothed target in use (n rad or 3 m), empty
                                         when none
===========  ==========================  ===================================================

Validation, as the wire format's (``teleopnet.wire``): the size is capped
(:data:`MAX_MESSAGE_BYTES`) before msgpack sees a byte; every msgpack string, array and map is
capped *before* it is decoded, binary and extension types are refused; then the key set, the
types (floats must be floats, bools bools), finiteness, dimensions, mode, kind and session. A
failure raises :class:`OperatorMessageError` (a :class:`~teleopnet.errors.DecodeError`) whose
``reason`` is one of :data:`REASONS`, with a one-line message; nothing else leaves a decoder.

Stream checks (:class:`SetpointDecoder`): per sender epoch a replay window of
:data:`REPLAY_WINDOW` sequence numbers; a repeat is ``replay``, one older than the newest
accepted is ``late`` (a late set-point is useless: the newer one is already in use), one beyond
the window ``old_seq``. An older epoch is ``old_epoch`` (a replayed recording, an operator's
previous run, or a second operator started earlier: the newest operator wins); a newer epoch is
a restarted operator and starts the window over.

Signed messages (``--key-file``): exactly as site packets (``teleopnet.auth``):
``map || epoch (8 B) || seq (8 B) || HMAC-SHA256 tag``; the tag is checked before msgpack reads a
byte (``unsigned`` / ``bad_tag``), and the map's ``ep``/``seq`` must equal the signed ones
(``auth_mismatch``). With a key, an unsigned or forged set-point is counted and never applied.
The ``kind`` field keeps a signed feedback (or site packet) from passing for a set-point.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import msgpack

from teleopnet.wire import TRAILER_BYTES, WireError, WireStats

if TYPE_CHECKING:
    from teleopnet.auth import Authenticator

__all__ = [
    "MAX_MESSAGE_BYTES",
    "MODES",
    "OPERATOR_VERSION",
    "REASONS",
    "Feedback",
    "OperatorMessageError",
    "Setpoint",
    "SetpointDecoder",
    "decode_feedback",
    "decode_setpoint",
    "encode_feedback",
    "encode_setpoint",
]

#: bump on any incompatible change of the tables above
OPERATOR_VERSION = 1
#: a message larger than this is refused before msgpack sees it (a feedback of a 64-DOF arm
#: with a joint target is about 2.6 kB)
MAX_MESSAGE_BYTES = 8192
#: the longest array accepted (refused while parsing)
MAX_DOF = 64
MAX_STR_LEN = 64
MAX_MAP_LEN = 16
#: sequence numbers remembered per epoch
REPLAY_WINDOW = 256
MODES = ("joint", "cartesian")
CARTESIAN_DIM = 3
_T_ABS_MAX = 1e10  # as the wire format: beyond ±1e10 s a timestamp is garbage
_EPOCH_AHEAD_NS = 86_400 * 10**9  # an epoch more than a day ahead of our wall clock is garbage
_HEADER = ("v", "ses", "kind", "ep", "seq", "t")
_SETPOINT_KEYS = frozenset((*_HEADER, "mode", "target", "engaged"))
_FEEDBACK_KEYS = frozenset((*_HEADER, "mode", "engaged", "stale", "tau_h", "force", "q", "dq",
                            "x", "target"))

#: every ``OperatorMessageError.reason``
REASONS = (
    "not_bytes", "too_large", "not_msgpack", "not_map", "version", "keys", "type", "session",
    "kind", "mode", "dimension", "non_finite", "range",
    # stream checks (SetpointDecoder)
    "replay", "late", "old_seq", "old_epoch",
    # signed messages
    "unsigned", "bad_tag", "auth_mismatch",
)


class OperatorMessageError(WireError):
    """An operator message failed validation; ``reason`` is one of :data:`REASONS`."""


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One set-point: ``mode`` ``joint`` (``target`` n rad) or ``cartesian`` (3 m); ``engaged``
    false lets go. ``seq``, ``t_s`` (sender clock, s) and ``epoch`` are the sender's header."""

    mode: str
    target: tuple[float, ...]
    engaged: bool
    seq: int = 0
    t_s: float = 0.0
    epoch: int = 0


@dataclass(frozen=True, slots=True)
class Feedback:
    """What the local site publishes (units in the module's table)."""

    mode: str
    engaged: bool
    stale: bool
    tau_h: tuple[float, ...]
    force: tuple[float, ...]
    q: tuple[float, ...]
    dq: tuple[float, ...]
    x: tuple[float, ...]
    target: tuple[float, ...]
    seq: int = 0
    t_s: float = 0.0
    epoch: int = 0


# -- encode ---------------------------------------------------------------------------------

def _floats(v: Any) -> list[float]:
    return [float(x) for x in v]


def _pack(obj: dict[str, Any], epoch: int, seq: int, auth: Authenticator | None) -> bytes:
    body: bytes = msgpack.packb(obj, use_bin_type=True)
    return body if auth is None else auth.sign(body, epoch, seq)


def encode_setpoint(sp: Setpoint, session: str, auth: Authenticator | None = None) -> bytes:
    """The bytes of ``sp`` (signed with ``auth`` when given)."""
    return _pack({"v": OPERATOR_VERSION, "ses": session, "kind": "setpoint", "ep": sp.epoch,
                  "seq": sp.seq, "t": float(sp.t_s), "mode": sp.mode,
                  "target": _floats(sp.target), "engaged": bool(sp.engaged)},
                 sp.epoch, sp.seq, auth)


def encode_feedback(fb: Feedback, session: str, auth: Authenticator | None = None) -> bytes:
    """The bytes of ``fb`` (signed with ``auth`` when given)."""
    return _pack({"v": OPERATOR_VERSION, "ses": session, "kind": "feedback", "ep": fb.epoch,
                  "seq": fb.seq, "t": float(fb.t_s), "mode": fb.mode,
                  "engaged": bool(fb.engaged), "stale": bool(fb.stale),
                  "tau_h": _floats(fb.tau_h), "force": _floats(fb.force), "q": _floats(fb.q),
                  "dq": _floats(fb.dq), "x": _floats(fb.x), "target": _floats(fb.target)},
                 fb.epoch, fb.seq, auth)


# -- decode ---------------------------------------------------------------------------------

def _short(x: Any) -> str:
    r = repr(x)
    return r if len(r) <= 40 else r[:37] + "..."


def _check_size(data: Any) -> bytes:
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise OperatorMessageError("not_bytes", f"message is a {type(data).__name__}, not bytes")
    b = bytes(data)
    if len(b) > MAX_MESSAGE_BYTES:
        raise OperatorMessageError("too_large", f"message of {len(b)} bytes exceeds "
                                                f"{MAX_MESSAGE_BYTES} bytes")
    return b


def _unpack(data: bytes) -> dict[Any, Any]:
    try:
        obj = msgpack.unpackb(
            data, raw=False, use_list=True, strict_map_key=True,
            max_str_len=MAX_STR_LEN, max_bin_len=0, max_ext_len=0,
            max_array_len=MAX_DOF, max_map_len=MAX_MAP_LEN,
        )
    except msgpack.ExtraData as e:
        raise OperatorMessageError(
            "not_msgpack", f"not a valid msgpack message ({len(e.extra)} bytes after the map; "
                           "a signed message without --key-file?)") from None
    except Exception as e:  # msgpack raises ValueError, TypeError, StackError ...
        msg = " ".join(str(e).split())[:120]
        raise OperatorMessageError(
            "not_msgpack", f"not a valid msgpack message ({type(e).__name__}: {msg})") from None
    if not isinstance(obj, dict):
        raise OperatorMessageError("not_map", f"message is a msgpack {type(obj).__name__}, "
                                              "not a map")
    return obj


def _verify(data: bytes, auth: Authenticator) -> tuple[bytes, int, int]:
    if len(data) <= TRAILER_BYTES:
        raise OperatorMessageError(
            "unsigned", f"message of {len(data)} bytes carries no signature (is the operator "
                        "running with the same --key-file?)")
    try:
        return auth.verify(data)
    except WireError as e:
        raise OperatorMessageError(e.reason, str(e)) from None


def _header(obj: dict[Any, Any], keys: frozenset[str], kind: str, session: str
            ) -> tuple[int, int, float]:
    if "v" not in obj:
        raise OperatorMessageError("keys", "message has no version 'v'")
    v = obj["v"]
    if type(v) is not int:
        raise OperatorMessageError("type", f"version 'v' is a {type(v).__name__}, not an int")
    if v != OPERATOR_VERSION:
        raise OperatorMessageError(
            "version", f"operator message version {v}, this build speaks {OPERATOR_VERSION}: "
                       "update the operator or teleopnet")
    k = obj.get("kind", kind)  # the kind before the keys: a feedback is not a set-point
    if type(k) is not str:
        raise OperatorMessageError("type", f"'kind' is a {type(k).__name__}, not a str")
    if k != kind:
        raise OperatorMessageError("kind", f"message of kind {_short(k)}, expected {kind!r}")
    if obj.keys() != keys:
        missing = sorted(keys - set(obj))
        if missing:
            raise OperatorMessageError("keys", f"message misses key(s) {', '.join(missing)}")
        extra = sorted(_short(k) for k in set(obj) - keys)
        raise OperatorMessageError("keys", f"message has unknown key(s) {', '.join(extra)}")
    ses = obj["ses"]
    if type(ses) is not str:
        raise OperatorMessageError("type", f"session 'ses' is a {type(ses).__name__}, not a str")
    if ses != session:
        raise OperatorMessageError("session", f"message of session {_short(ses)}, expected "
                                              f"{session!r}")
    ep, seq, t = obj["ep"], obj["seq"], obj["t"]
    for name, val in (("epoch 'ep'", ep), ("seq", seq)):
        if type(val) is not int:
            raise OperatorMessageError("type", f"{name} is a {type(val).__name__}, not an int")
        if not 0 <= val < 2**63:
            raise OperatorMessageError("range", f"{name} {val} is outside [0, 2**63)")
    if type(t) is not float:
        raise OperatorMessageError("type", f"sender time 't' is a {type(t).__name__}, not a "
                                           "float")
    if not math.isfinite(t):
        raise OperatorMessageError("non_finite", f"sender time 't' is {t!r}")
    if not -_T_ABS_MAX <= t <= _T_ABS_MAX:
        raise OperatorMessageError("range", f"sender time 't' = {t!r} s is beyond ±1e10 s")
    return ep, seq, t


def _bool(obj: dict[Any, Any], name: str) -> bool:
    b = obj[name]
    if type(b) is not bool:
        raise OperatorMessageError("type", f"{name!r} is a {type(b).__name__}, not a bool")
    return b


def _mode(obj: dict[Any, Any]) -> str:
    m = obj["mode"]
    if type(m) is not str:
        raise OperatorMessageError("type", f"'mode' is a {type(m).__name__}, not a str")
    if m not in MODES:
        raise OperatorMessageError("mode", f"mode {_short(m)} is neither 'joint' nor "
                                           "'cartesian'")
    return m


def _vector(obj: dict[Any, Any], name: str, sizes: tuple[int, ...], what: str
            ) -> tuple[float, ...]:
    vals = obj[name]
    if type(vals) is not list:
        raise OperatorMessageError("type", f"{name!r} is a {type(vals).__name__}, not an array")
    for x in vals:
        if type(x) is not float:
            raise OperatorMessageError("type", f"{name!r} holds a {type(x).__name__}, not a "
                                               "float")
        if x - x != 0.0:  # inf - inf and nan - nan are nan
            raise OperatorMessageError("non_finite", f"{name!r} holds {x!r}")
    if len(vals) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise OperatorMessageError("dimension", f"{name!r} has {len(vals)} entries, expected "
                                                f"{want} ({what})")
    return tuple(vals)


def decode_setpoint(data: Any, session: str, n: int) -> Setpoint:
    """Validate an unsigned set-point for an arm of ``n`` joints (stateless: the stream checks
    and signatures are :class:`SetpointDecoder`'s)."""
    b = _check_size(data)
    return _setpoint(_unpack(b), session, n)


def _setpoint(obj: dict[Any, Any], session: str, n: int) -> Setpoint:
    ep, seq, t = _header(obj, _SETPOINT_KEYS, "setpoint", session)
    mode = _mode(obj)
    engaged = _bool(obj, "engaged")
    dim = n if mode == "joint" else CARTESIAN_DIM
    sizes = (dim,) if engaged else (dim, 0)
    what = (f"the arm has {n} joints" if mode == "joint"
            else "a Cartesian target is an end-effector position x, y, z in m")
    target = _vector(obj, "target", sizes, what)
    return Setpoint(mode, target, engaged, seq, t, ep)


def decode_feedback(data: Any, session: str, auth: Authenticator | None = None) -> Feedback:
    """Validate a feedback message (signed with ``auth``'s key when given). Stateless."""
    b = _check_size(data)
    t_ep = t_seq = -1
    if auth is not None:
        b, t_ep, t_seq = _verify(b, auth)
    obj = _unpack(b)
    ep, seq, t = _header(obj, _FEEDBACK_KEYS, "feedback", session)
    if auth is not None and (ep, seq) != (t_ep, t_seq):
        raise OperatorMessageError("auth_mismatch", f"header epoch/seq {ep}/{seq} differ from "
                                                    f"the signed {t_ep}/{t_seq}")
    mode = _mode(obj)
    engaged, stale = _bool(obj, "engaged"), _bool(obj, "stale")
    tau_h = _vector(obj, "tau_h", tuple(range(1, MAX_DOF + 1)), "one per joint")
    n = len(tau_h)
    q = _vector(obj, "q", (n,), f"tau_h has {n}")
    dq = _vector(obj, "dq", (n,), f"tau_h has {n}")
    force = _vector(obj, "force", (CARTESIAN_DIM,), "a force in N, x, y, z")
    x = _vector(obj, "x", (CARTESIAN_DIM,), "a position in m, x, y, z")
    target = _vector(obj, "target", (0, n if mode == "joint" else CARTESIAN_DIM),
                     "the smoothed target of the mode, or none")
    return Feedback(mode, engaged, stale, tau_h, force, q, dq, x, target, seq, t, ep)


class SetpointDecoder:
    """The local site's set-point decoder: session, DOF, optional key, replay window per
    epoch (module docstring), and :attr:`stats` (``accepted``, ``rejected_by_reason``)."""

    __slots__ = ("_ep", "_max_seq", "_seen", "auth", "n", "new_epoch", "session", "stats",
                 "window")

    def __init__(self, session: str, n: int, auth: Authenticator | None = None,
                 window: int = REPLAY_WINDOW) -> None:
        self.session = session
        self.n = n
        self.auth = auth
        self.window = window
        self.stats = WireStats()
        self.new_epoch = False  #: the last accepted set-point opened a newer epoch
        self._ep = -1
        self._max_seq = -1
        self._seen = 0  # bit i: seq _max_seq − i was accepted

    def decode(self, data: Any) -> Setpoint:
        """Validate and count; :class:`OperatorMessageError` on any problem (nothing else)."""
        self.new_epoch = False
        try:
            sp = self._decode(data)
        except OperatorMessageError as e:
            self.stats.count(e)
            raise
        except Exception as e:  # defence in depth: a bug must not stop the loop
            err = OperatorMessageError("not_msgpack", f"undecodable message "
                                                      f"({type(e).__name__})")
            self.stats.count(err)
            raise err from None
        self.stats.accepted += 1
        return sp

    def _decode(self, data: Any) -> Setpoint:
        b = _check_size(data)
        if self.auth is not None:
            body, t_ep, t_seq = _verify(b, self.auth)  # before msgpack reads a byte
            self._check_stream(t_ep, t_seq)
            sp = _setpoint(_unpack(body), self.session, self.n)
            if (sp.epoch, sp.seq) != (t_ep, t_seq):
                raise OperatorMessageError(
                    "auth_mismatch", f"header epoch/seq {sp.epoch}/{sp.seq} differ from the "
                                     f"signed {t_ep}/{t_seq}")
        else:
            sp = _setpoint(_unpack(b), self.session, self.n)
            self._check_stream(sp.epoch, sp.seq)
        self._commit(sp.epoch, sp.seq)
        return sp

    def _check_stream(self, ep: int, seq: int) -> None:
        if ep < self._ep:
            raise OperatorMessageError(
                "old_epoch", f"set-point of epoch {ep}, older than the current operator's "
                             f"{self._ep} (a replay, or an operator started earlier)")
        if ep > time.time_ns() + _EPOCH_AHEAD_NS:
            raise OperatorMessageError("range", f"epoch {ep} is more than a day ahead of this "
                                                "clock")
        if ep > self._ep:
            return
        d = self._max_seq - seq
        if d < 0:
            return
        if d >= self.window:
            raise OperatorMessageError("old_seq", f"seq {seq} is {d} behind the newest "
                                                  f"{self._max_seq} (window {self.window})")
        if (self._seen >> d) & 1:
            raise OperatorMessageError("replay", f"seq {seq} was already received")
        self._seen |= 1 << d  # seen now: a second copy is a replay
        raise OperatorMessageError("late", f"seq {seq} arrived after the newer {self._max_seq}")

    def _commit(self, ep: int, seq: int) -> None:
        if ep != self._ep:
            if self._ep >= 0:
                self.new_epoch = True
                self.stats.restarts += 1
            self._ep, self._max_seq, self._seen = ep, seq, 1
            return
        shift = seq - self._max_seq  # > 0: _check_stream refused the rest
        self._seen = ((self._seen << shift) | 1) & ((1 << self.window) - 1) \
            if shift < self.window else 1
        self._max_seq = seq
