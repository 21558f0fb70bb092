"""The plant messages: the arm's state (plant → site) and the site's command (site → plant).

Both are one msgpack map per Zenoh sample on ``teleop/<session>/<side>/plant/state`` and
``teleop/<session>/<side>/plant/command`` (``teleopnet.transport.plant_state_key`` /
``plant_command_key``), written on the project's message layer: the typed schemas below
(``msgspec`` in the style of ``teleopnet.schemas``), the size cap, the signed trailer, the
epoch and the replay window of ``teleopnet.envelope``. Signed (``--key-file``), a plant message
carries the trailer of ``teleopnet.auth`` over the *receiver's* nonce, a random 16 bytes drawn
per run: a state over the site's (its liveliness token ``teleop/<session>/<side>/nonce/<epoch>/
<hex>``, which the plant follows with ``teleopnet.transport.NonceWatch``), a command over the
plant's (the ``nonce`` each of its states carries). A message signed over another nonce is
``stale_nonce``: a recording of an earlier run is never used by a freshly started receiver.

State (:class:`PlantStateMessage`, version :data:`PLANT_VERSION`): ``v``, ``ses``, ``kind``
(``plant-state``), ``side``, ``ep`` (the plant's epoch), ``seq`` (+1 per tick), ``t`` (the
plant's time, s: ``seq × dt`` of its simulation or its hardware clock), ``dt`` (its period, s),
``q`` (rad), ``dq`` (rad/s), ``tau`` (N·m: the joint torque it applied over the period that
ended at this state, its own gravity compensation excluded), ``tau_ext`` (N·m: the measured
external joint torque τ_e, the environment's push in the sign of eq. (1); empty when the plant
measures none), ``gcomp`` (the plant adds ``g(q)`` itself: commands exclude it) and ``status``
(``waiting``: no command yet, holding; ``running``: applying commands; ``hold``: the commands
stopped for its hold timeout, holding) and ``nonce`` (the plant's receiver nonce of this run,
32 lowercase hex digits: the site signs its commands over it).

Command (:class:`PlantCommandMessage`): ``v``, ``ses``, ``kind`` (``plant-command``), ``side``,
``ep`` (the site's epoch), ``seq``, ``t`` (the site's clock), ``ref`` (the ``seq`` of the state
it answers: the plant's command age is its own seq minus ``ref``), ``mode`` and the reference:
``impedance``: ``q_d``, ``dq_d``, ``K``, ``B`` and ``tau``, the plant closing
``τ = K(q_d − q) + B(q̇_d − q̇) + τ`` at its own rate (K, B per joint, ≥ 0); ``effort``: ``tau``
only (``q_d``, ``dq_d``, ``K``, ``B`` empty).

A receiver checks, in this order: the size (:data:`MAX_PLANT_BYTES`); with a key the tag
(``unsigned``, ``bad_tag``), the nonce it was signed over (``stale_nonce``, given the
receiver's own) and the stream on the trailer's (epoch, seq); the map against its schema (key
set, types, bounds: ``keys``, ``type``, ``range``, ``non_finite``), the version, the kind, the
session, the side, floats being floats, every vector's dimension (``dimension``: another DOF);
without a key the stream (``replay``, ``old_seq``, ``old_epoch``, and ``late``: older than the
newest accepted, which is already in use). A refused message raises
:class:`PlantMessageError`, is counted by reason in the decoder's :class:`WireStats` and never
used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

import msgspec
import numpy as np
from msgspec import Meta

from teleopnet import envelope, schemas
from teleopnet.auth import NO_NONCE
from teleopnet.envelope import REPLAY_WINDOW, Stream, WireStats
from teleopnet.errors import WireError
from teleopnet.schemas import MAX_DOF, Epoch, Float, SenderTime, Seq, Session, Version

if TYPE_CHECKING:
    from teleopnet.auth import Authenticator

__all__ = [
    "MAX_PLANT_BYTES",
    "MAX_RATE_RATIO",
    "MODES",
    "PLANT_VERSION",
    "REASONS",
    "STATUSES",
    "PlantCommandMessage",
    "PlantDecoder",
    "PlantMessageError",
    "PlantStateMessage",
    "StateWriter",
    "encode_command",
    "encode_state",
    "rate_ratio",
]

#: bump on any incompatible change of the tables of the module doc
PLANT_VERSION = 2
#: a plant message larger than this is refused before msgpack sees it (a 64-DOF impedance
#: command is about 3 kB)
MAX_PLANT_BYTES = 8192
#: a plant's period may span at most this many of its site's periods (the site then ticks that
#: many times per state, holding it: ``rate_ratio``)
MAX_RATE_RATIO = 10
MODES = ("impedance", "effort")
STATUSES = ("waiting", "running", "hold")

#: every ``PlantMessageError.reason``
REASONS = (
    "not_bytes", "too_large", "not_msgpack", "not_map", "version", "keys", "type", "session",
    "side", "kind", "mode", "dimension", "non_finite", "range",
    "replay", "late", "old_seq", "old_epoch",
    "unsigned", "bad_tag", "stale_nonce", "auth_mismatch",
)

Side = Annotated[Literal["local", "remote"], Meta(description="the arm's side, 'local' or "
                                                              "'remote'")]


JointPositions = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "rad: the joint positions, one per joint"))]
JointVelocities = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "rad/s: the joint velocities, one per joint"))]
AppliedTorque = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N·m: the joint torque applied over the last period, one per joint"))]
ExternalTorque = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N·m: the measured external joint torque, one per joint, or empty"))]
RefPositions = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "rad: the reference positions (impedance), or empty"))]
RefVelocities = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "rad/s: the reference velocities (impedance), or empty"))]
Stiffness = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N·m/rad: the stiffness per joint, >= 0 (impedance), or empty"))]
Damping = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N·m·s/rad: the damping per joint, >= 0 (impedance), or empty"))]
CommandTorque = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N·m: the feed-forward (impedance) or the whole (effort) joint torque"))]
Nonce = Annotated[str, Meta(pattern="^[0-9a-f]{32}$", description=(
    "the plant's receiver nonce, 32 lowercase hex digits"))]
Period = Annotated[Annotated[float, Meta(gt=0.0, le=1.0)] | int, Meta(
    description="s: the plant's period, a float in (0, 1]")]


class PlantStateMessage(msgspec.Struct, forbid_unknown_fields=True):
    """One state of the arm, published by the plant each of its ticks (module doc)."""

    v: Version
    ses: Session
    kind: Annotated[Literal["plant-state"], Meta(description="'plant-state'")]
    side: Side
    ep: Epoch
    seq: Seq
    t: SenderTime
    dt: Period
    q: JointPositions
    dq: JointVelocities
    tau: AppliedTorque
    tau_ext: ExternalTorque
    gcomp: Annotated[bool, Meta(description="the plant adds g(q) itself")]
    status: Annotated[Literal["waiting", "running", "hold"], Meta(
        description="'waiting', 'running' or 'hold'")]
    nonce: Nonce


class PlantCommandMessage(msgspec.Struct, forbid_unknown_fields=True):
    """The site's command for the plant: an impedance reference or an effort (module doc)."""

    v: Version
    ses: Session
    kind: Annotated[Literal["plant-command"], Meta(description="'plant-command'")]
    side: Side
    ep: Epoch
    seq: Seq
    t: SenderTime
    ref: Annotated[int, Meta(ge=0, le=2**63 - 1, description=(
        "the seq of the plant state this command answers, an int in [0, 2**63)"))]
    mode: Annotated[Literal["impedance", "effort"], Meta(description="'impedance' or "
                                                                     "'effort'")]
    q_d: RefPositions
    dq_d: RefVelocities
    K: Stiffness
    B: Damping
    tau: CommandTorque


class PlantMessageError(WireError):
    """A plant message failed validation; ``reason`` is one of :data:`REASONS`."""


# -- encode ---------------------------------------------------------------------------------

def _floats(v: Any) -> list[float]:
    if type(v) is np.ndarray:  # the plant's and the site's vectors: one C call
        return v.astype(np.float64, copy=False).tolist()
    return [float(x) for x in v]


class StateWriter:
    """The encoder of one plant's states (session, side, epoch, period fixed): the state's map
    is built once, in the wire order of the module doc, and :meth:`encode` overwrites its
    changing values in place (a plant encodes one state a tick: no new map each time)."""

    __slots__ = ("_body", "_nonce", "epoch")

    def __init__(self, session: str, side: str, epoch: int, dt_s: float) -> None:
        self.epoch = epoch
        self._body: dict[str, Any] = {
            "v": PLANT_VERSION, "ses": session, "kind": "plant-state", "side": side,
            "ep": epoch, "seq": 0, "t": 0.0, "dt": float(dt_s), "q": [], "dq": [], "tau": [],
            "tau_ext": [], "gcomp": False, "status": "", "nonce": NO_NONCE.hex()}
        self._nonce = NO_NONCE  # the plant nonce whose hex the map holds

    def encode(self, seq: int, t_s: float, q: Any, dq: Any, tau: Any, tau_ext: Any,
               gcomp: bool, status: str, auth: Authenticator | None = None, *,
               plant_nonce: bytes = NO_NONCE, nonce: bytes = NO_NONCE) -> bytes:
        """The bytes of one state (as :func:`encode_state`)."""
        body = self._body
        if plant_nonce is not self._nonce:  # once per run
            self._nonce = plant_nonce
            body["nonce"] = plant_nonce.hex()
        body["seq"] = seq
        body["t"] = float(t_s)
        body["q"] = _floats(q)
        body["dq"] = _floats(dq)
        body["tau"] = _floats(tau)
        body["tau_ext"] = _floats(tau_ext)
        body["gcomp"] = bool(gcomp)
        body["status"] = status
        return envelope.seal(schemas.ENCODER.encode(body), auth, self.epoch, seq, nonce)


def encode_state(session: str, side: str, epoch: int, seq: int, t_s: float, dt_s: float,
                 q: Any, dq: Any, tau: Any, tau_ext: Any, gcomp: bool, status: str,
                 auth: Authenticator | None = None, *, plant_nonce: bytes = NO_NONCE,
                 nonce: bytes = NO_NONCE) -> bytes:
    """The bytes of one state, carrying ``plant_nonce`` (the plant's receiver nonce, which
    the site signs its commands over), signed with ``auth`` when given over ``nonce`` (the
    site's receiver nonce; :data:`~teleopnet.auth.NO_NONCE` before the plant has seen it).
    A sender of many states keeps one :class:`StateWriter` instead."""
    return StateWriter(session, side, epoch, dt_s).encode(
        seq, t_s, q, dq, tau, tau_ext, gcomp, status, auth, plant_nonce=plant_nonce,
        nonce=nonce)


def encode_command(session: str, side: str, epoch: int, seq: int, t_s: float, ref: int,
                   tau: Any, impedance: tuple[Any, Any, Any, Any] | None = None,
                   auth: Authenticator | None = None, *, nonce: bytes = NO_NONCE) -> bytes:
    """The bytes of one command: effort ``tau``, or with ``impedance = (q_d, dq_d, K, B)`` an
    impedance reference with feed-forward ``tau`` (signed with ``auth`` when given, over
    ``nonce``: the plant's receiver nonce, the ``nonce`` of the state it answers)."""
    q_d, dq_d, K, B = impedance if impedance is not None else ((), (), (), ())
    body = schemas.ENCODER.encode({
        "v": PLANT_VERSION, "ses": session, "kind": "plant-command", "side": side,
        "ep": epoch, "seq": seq, "t": float(t_s), "ref": int(ref),
        "mode": "impedance" if impedance is not None else "effort", "q_d": _floats(q_d),
        "dq_d": _floats(dq_d), "K": _floats(K), "B": _floats(B), "tau": _floats(tau)})
    return envelope.seal(body, auth, epoch, seq, nonce)


def rate_ratio(plant_dt_s: float, site_dt_s: float) -> int | None:
    """How many site periods one plant period spans: a whole number in 1..
    :data:`MAX_RATE_RATIO` (within 1e-6 of it), else None (a plant faster than its site, or
    off the site's grid). A 500 Hz plant beside a 1 kHz site: 2."""
    r = plant_dt_s / site_dt_s
    m = round(r)
    return m if 1 <= m <= MAX_RATE_RATIO and abs(r - m) <= 1e-6 * m else None


# -- decode ---------------------------------------------------------------------------------

_KINDS: dict[type, str] = {PlantStateMessage: "plant-state",
                           PlantCommandMessage: "plant-command"}
_NOUNS: dict[type, str] = {PlantStateMessage: "plant state",
                           PlantCommandMessage: "plant command"}
#: vector fields: a bound they fail is a NaN or ±Inf
_VECTORS = frozenset({"q", "dq", "tau", "tau_ext", "q_d", "dq_d", "K", "B"})


class _PlantFamily(schemas.Family):
    """The plant messages' decoding (``teleopnet.schemas.Family``); a vector's only bound is
    finiteness, so a vector that fails one is ``non_finite``."""

    def rejected(self, data: bytes, err: msgspec.ValidationError, schema: type, noun: str,
                 kind: str) -> Exception:
        e = super().rejected(data, err, schema, noun, kind)
        if getattr(e, "reason", None) == "range" and \
                schemas.validation_reason(err)[1] in _VECTORS:
            return PlantMessageError("non_finite", str(e))
        return e


_FAMILY = _PlantFamily(PlantMessageError, PLANT_VERSION, "plant message", "the plant")


def _floats_only(m: Any, names: tuple[str, ...]) -> None:
    """Floats must be floats (``teleopnet.schemas.Float``): no int in ``t`` or a vector."""
    if type(m.t) is not float:
        raise PlantMessageError("type", f"time 't' is a {type(m.t).__name__}, not a float")
    for name in names:
        x = schemas.first_int(getattr(m, name))
        if x is not None:
            raise PlantMessageError("type", f"{name!r} holds a {type(x).__name__}, not a float")


def _dims(m: Any, n: int, names: tuple[str, ...], optional: tuple[str, ...] = ()) -> None:
    for name in names:
        k = len(getattr(m, name))
        if k != n and not (k == 0 and name in optional):
            also = " or none" if name in optional else ""
            raise PlantMessageError("dimension", f"{name!r} has {k} entries, expected {n}"
                                                 f"{also} (the arm has {n} joints)")


def _check_state(m: PlantStateMessage, n: int) -> None:
    names = ("q", "dq", "tau", "tau_ext")
    _floats_only(m, names)
    if type(m.dt) is not float:
        raise PlantMessageError("type", f"period 'dt' is a {type(m.dt).__name__}, not a float")
    _dims(m, n, names, optional=("tau_ext",))


def _check_command(m: PlantCommandMessage, n: int) -> None:
    names = ("q_d", "dq_d", "K", "B", "tau")
    _floats_only(m, names)
    if m.mode == "impedance":
        _dims(m, n, names)
        for name in ("K", "B"):
            if min(getattr(m, name)) < 0.0:
                raise PlantMessageError("range", f"{name!r} has a negative gain: an impedance "
                                                 "is passive only with K, B >= 0")
    else:
        _dims(m, n, ("tau",))
        _dims(m, 0, ("q_d", "dq_d", "K", "B"))


_CHECKS: dict[type, Any] = {PlantStateMessage: _check_state,
                            PlantCommandMessage: _check_command}


class PlantDecoder:
    """A receiver of one plant stream (``schema``: :class:`PlantStateMessage` at the site,
    :class:`PlantCommandMessage` at the plant) for ``side``'s arm of ``n`` joints: session,
    side, DOF, a state's period (given ``dt_s``, the site's: a whole multiple of it,
    :func:`rate_ratio`; ``range`` otherwise), optional key, the
    stream checks (one sender epoch at a time, each seq once; a message older than the newest
    accepted is ``late``) and :attr:`stats`. ``nonce``: the receiver's own nonce of this run
    (signed mode): a message signed over another is ``stale_nonce``; None accepts any.
    :attr:`peer_nonce`: (states) the plant's nonce of the newest accepted state, the nonce
    to sign commands over (:data:`~teleopnet.auth.NO_NONCE` before any)."""

    __slots__ = ("_peer_hex", "auth", "dt_s", "n", "new_epoch", "nonce", "peer_nonce", "schema",
                 "session", "side", "stats", "stream")

    def __init__(self, schema: type, session: str, side: str, n: int,
                 auth: Authenticator | None = None, window: int = REPLAY_WINDOW,
                 dt_s: float | None = None, nonce: bytes | None = None) -> None:
        if schema not in _KINDS:
            raise TypeError(f"not a plant message schema: {schema!r}")
        self.schema = schema
        self.session = session
        self.side = side
        self.n = n
        self.auth = auth
        self.dt_s = dt_s  # the site's period: a state's is a whole multiple of it, when given
        self.nonce = nonce
        self.peer_nonce = NO_NONCE
        self._peer_hex = ""
        self.stats = WireStats()
        self.new_epoch = False  #: the last accepted message opened a newer epoch
        self.stream = Stream(PlantMessageError, window, old_epoch_message=(
            "message of epoch {ep}, older than the sender's current {cur} (a replay or a "
            "previous run)"))

    def decode(self, data: Any) -> Any:
        """The validated message (a ``schema`` Struct); :class:`PlantMessageError` on any
        problem, counted by reason (nothing else leaves it)."""
        self.new_epoch = False
        return self.stats.decode(self._decode, data, PlantMessageError)

    def _decode(self, data: Any) -> Any:
        envelope.check_size(data, MAX_PLANT_BYTES, "message", PlantMessageError)
        b = bytes(data)
        if self.auth is not None:  # the tag before msgpack reads a byte
            b, t_ep, t_seq = envelope.open_signed(b, self.auth, self.nonce, PlantMessageError)
            self.stream.check_newest(t_ep, t_seq)
            m = self._parse(b)
            envelope.check_signed_header(m.ep, m.seq, t_ep, t_seq, PlantMessageError)
        else:
            m = self._parse(b)
            self.stream.check_newest(m.ep, m.seq)
        if self.stream.commit(m.ep, m.seq):
            self.new_epoch = True
            self.stats.restarts += 1
        if self.schema is PlantStateMessage and m.nonce != self._peer_hex:  # once per run
            self._peer_hex = m.nonce
            self.peer_nonce = bytes.fromhex(m.nonce)
        return m

    def _parse(self, data: bytes) -> Any:
        schema = self.schema
        m = _FAMILY.parse(data, schema, _NOUNS[schema], _KINDS[schema], self.session)
        if m.side != self.side:
            raise PlantMessageError("side", f"message of the {m.side} arm, expected the "
                                            f"{self.side}'s")
        _CHECKS[schema](m, self.n)
        dt = self.dt_s
        if dt is not None and rate_ratio(m.dt, dt) is None:
            raise PlantMessageError("range", f"the plant runs at {1.0 / m.dt:g} Hz, this site "
                                             f"at {1.0 / dt:g} Hz: the plant's period must be "
                                             f"1 to {MAX_RATE_RATIO} of the site's (e.g. 500 Hz "
                                             "beside 1 kHz), or give both the same --rate-hz")
        return m
