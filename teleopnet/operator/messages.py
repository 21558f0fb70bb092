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
(:data:`MAX_MESSAGE_BYTES`) before msgpack sees a byte (``teleopnet.envelope.check_size``); then
the map against its schema (``teleopnet.schemas.SetpointMessage`` / ``FeedbackMessage``,
msgspec in one pass: the key set, each field's type and bound, strings ≤ 64 characters, arrays
≤ 64 entries, finite floats, binary and extension types refused), the version and the kind
(reported first, whatever else is wrong), the session, floats being floats (no ints, no bools)
and the dimensions. A failure raises :class:`OperatorMessageError` (a
:class:`~teleopnet.errors.DecodeError`) whose ``reason`` is one of :data:`REASONS`, with a
one-line message naming the field, its value and its bound; nothing else leaves a decoder.

Stream checks (:class:`SetpointDecoder`, ``teleopnet.envelope.Stream``: the one replay window and
epoch rules of every receiver): per sender epoch a replay window of :data:`REPLAY_WINDOW`
sequence numbers; a repeat is ``replay``, one older than the newest accepted is ``late`` (a late
set-point is useless: the newer one is already in use), one beyond the window ``old_seq``. An
older epoch is ``old_epoch`` (a replayed recording, an operator's previous run, or a second
operator started earlier: the newest operator wins); a newer epoch is a restarted operator and
starts the window over.

Signed messages (``--key-file``): the trailer of site packets (``teleopnet.auth``,
``teleopnet.envelope``): ``map || nonce (16 B) || epoch (8 B) || seq (8 B) || HMAC-SHA256 tag
(32 B)``. A set-point is signed over the local site's receiver nonce (its liveliness token
``teleop/<session>/local/nonce/<epoch>/<hex>``, followed by ``teleopnet.transport.NonceWatch``):
the site refuses one over another nonce (``stale_nonce``: a recording of an operator made
before the site's run started), so an operator's first set-points, before it has seen the
token, are refused. Feedback is signed over 16 zero bytes (``teleopnet.auth.NO_NONCE``: many
operators read it). The tag is checked before msgpack reads a byte (``unsigned`` /
``bad_tag``), and the map's ``ep``/``seq`` must equal the signed ones
(``auth_mismatch``). With a key, an unsigned or forged set-point is counted and never applied.
The ``kind`` field keeps a signed feedback (or site packet) from passing for a set-point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from teleopnet import envelope, schemas
from teleopnet.auth import NO_NONCE
from teleopnet.envelope import REPLAY_WINDOW, Stream, WireStats
from teleopnet.errors import WireError
from teleopnet.schemas import MAX_DOF, FeedbackMessage, SetpointMessage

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
MODES = ("joint", "cartesian")
CARTESIAN_DIM = 3

#: every ``OperatorMessageError.reason``
REASONS = (
    "not_bytes", "too_large", "not_msgpack", "not_map", "version", "keys", "type", "session",
    "kind", "mode", "dimension", "non_finite", "range",
    # stream checks (SetpointDecoder)
    "replay", "late", "old_seq", "old_epoch",
    # signed messages
    "unsigned", "bad_tag", "stale_nonce", "auth_mismatch",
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


def _pack(obj: dict[str, Any], epoch: int, seq: int, auth: Authenticator | None,
          nonce: bytes = NO_NONCE) -> bytes:
    return envelope.seal(schemas.ENCODER.encode(obj), auth, epoch, seq, nonce)


def encode_setpoint(sp: Setpoint, session: str, auth: Authenticator | None = None,
                    nonce: bytes = NO_NONCE) -> bytes:
    """The bytes of ``sp`` (signed with ``auth`` when given, over the local site's receiver
    ``nonce``: ``teleopnet.transport.NonceWatch`` follows it)."""
    return _pack({"v": OPERATOR_VERSION, "ses": session, "kind": "setpoint", "ep": sp.epoch,
                  "seq": sp.seq, "t": float(sp.t_s), "mode": sp.mode,
                  "target": _floats(sp.target), "engaged": bool(sp.engaged)},
                 sp.epoch, sp.seq, auth, nonce)


def encode_feedback(fb: Feedback, session: str, auth: Authenticator | None = None) -> bytes:
    """The bytes of ``fb`` (signed with ``auth`` when given)."""
    return _pack({"v": OPERATOR_VERSION, "ses": session, "kind": "feedback", "ep": fb.epoch,
                  "seq": fb.seq, "t": float(fb.t_s), "mode": fb.mode,
                  "engaged": bool(fb.engaged), "stale": bool(fb.stale),
                  "tau_h": _floats(fb.tau_h), "force": _floats(fb.force), "q": _floats(fb.q),
                  "dq": _floats(fb.dq), "x": _floats(fb.x), "target": _floats(fb.target)},
                 fb.epoch, fb.seq, auth)


# -- decode ---------------------------------------------------------------------------------

_NOUNS: dict[type, str] = {SetpointMessage: "set-point", FeedbackMessage: "feedback"}


def _check_size(data: Any) -> bytes:
    envelope.check_size(data, MAX_MESSAGE_BYTES, "message", OperatorMessageError)
    return bytes(data)


#: the operator messages' decoding, version and errors (``teleopnet.schemas.Family``)
_FAMILY = schemas.Family(OperatorMessageError, OPERATOR_VERSION, "operator message",
                         "the operator")


def _parse(data: bytes, schema: type, session: str) -> Any:
    """``data`` validated against ``schema`` (a :class:`SetpointMessage` or
    :class:`FeedbackMessage`), its version and session."""
    noun = _NOUNS[schema]
    obj = _FAMILY.parse(data, schema, noun, noun.replace("-", ""), session)
    if type(obj.t) is not float:  # floats must be floats (``teleopnet.schemas.Float``)
        raise OperatorMessageError("type", f"sender time 't' is a {type(obj.t).__name__}, not a "
                                           "float")
    return obj


def _vector(vals: list[float], name: str, sizes: tuple[int, ...], what: str
            ) -> tuple[float, ...]:
    """A vector's entries are floats (the schema checked they are finite numbers) and its
    dimension one of ``sizes``."""
    x = schemas.first_int(vals)
    if x is not None:
        raise OperatorMessageError("type", f"{name!r} holds a {type(x).__name__}, not a float")
    if len(vals) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise OperatorMessageError("dimension", f"{name!r} has {len(vals)} entries, expected "
                                                f"{want} ({what})")
    return tuple(vals)


def decode_setpoint(data: Any, session: str, n: int) -> Setpoint:
    """Validate an unsigned set-point for an arm of ``n`` joints (stateless: the stream checks
    and signatures are :class:`SetpointDecoder`'s)."""
    return _setpoint(_check_size(data), session, n)


def _setpoint(data: bytes, session: str, n: int) -> Setpoint:
    m: SetpointMessage = _parse(data, SetpointMessage, session)
    dim = n if m.mode == "joint" else CARTESIAN_DIM
    sizes = (dim,) if m.engaged else (dim, 0)
    what = (f"the arm has {n} joints" if m.mode == "joint"
            else "a Cartesian target is an end-effector position x, y, z in m")
    target = _vector(m.target, "target", sizes, what)
    return Setpoint(m.mode, target, m.engaged, m.seq, m.t, m.ep)


def decode_feedback(data: Any, session: str, auth: Authenticator | None = None) -> Feedback:
    """Validate a feedback message (signed with ``auth``'s key when given). Stateless."""
    b = _check_size(data)
    t_ep = t_seq = -1
    if auth is not None:
        b, t_ep, t_seq = envelope.open_signed(b, auth, None, OperatorMessageError)
    m: FeedbackMessage = _parse(b, FeedbackMessage, session)
    if auth is not None:
        envelope.check_signed_header(m.ep, m.seq, t_ep, t_seq, OperatorMessageError)
    tau_h = _vector(m.tau_h, "tau_h", tuple(range(1, MAX_DOF + 1)), "one per joint")
    n = len(tau_h)
    q = _vector(m.q, "q", (n,), f"tau_h has {n}")
    dq = _vector(m.dq, "dq", (n,), f"tau_h has {n}")
    force = _vector(m.force, "force", (CARTESIAN_DIM,), "a force in N, x, y, z")
    x = _vector(m.x, "x", (CARTESIAN_DIM,), "a position in m, x, y, z")
    target = _vector(m.target, "target", (0, n if m.mode == "joint" else CARTESIAN_DIM),
                     "the smoothed target of the mode, or none")
    return Feedback(m.mode, m.engaged, m.stale, tau_h, force, q, dq, x, target, m.seq, m.t,
                    m.ep)


class SetpointDecoder:
    """The local site's set-point decoder: session, DOF, optional key, the stream checks
    (``teleopnet.envelope.Stream``: the replay window per epoch; module docstring) with one
    policy of its own — a set-point older than the newest accepted is ``late`` (the newer one
    is in use) — and :attr:`stats` (``accepted``, ``rejected_by_reason``)."""

    __slots__ = ("auth", "n", "new_epoch", "nonce", "session", "stats", "stream", "window")

    def __init__(self, session: str, n: int, auth: Authenticator | None = None,
                 window: int = REPLAY_WINDOW, nonce: bytes | None = None) -> None:
        self.session = session
        self.n = n
        self.auth = auth
        #: the local site's receiver nonce: a signed set-point over another is ``stale_nonce``
        #: (a recording of an operator of an earlier run of this site); None accepts any
        self.nonce = nonce
        self.window = window
        self.stats = WireStats()
        self.new_epoch = False  #: the last accepted set-point opened a newer epoch
        self.stream = Stream(OperatorMessageError, window, old_epoch_message=(
            "set-point of epoch {ep}, older than the current operator's {cur} (a replay, or "
            "an operator started earlier)"))

    def decode(self, data: Any) -> Setpoint:
        """Validate and count; :class:`OperatorMessageError` on any problem (nothing else)."""
        self.new_epoch = False
        return self.stats.decode(self._decode, data, OperatorMessageError)

    def _decode(self, data: Any) -> Setpoint:
        b = _check_size(data)
        if self.auth is not None:  # the tag before msgpack reads a byte
            body, t_ep, t_seq = envelope.open_signed(b, self.auth, self.nonce,
                                                     OperatorMessageError)
            self.stream.check_newest(t_ep, t_seq)
            sp = _setpoint(body, self.session, self.n)
            envelope.check_signed_header(sp.epoch, sp.seq, t_ep, t_seq, OperatorMessageError)
        else:
            sp = _setpoint(b, self.session, self.n)
            self.stream.check_newest(sp.epoch, sp.seq)
        if self.stream.commit(sp.epoch, sp.seq):
            self.new_epoch = True
            self.stats.restarts += 1
        return sp
