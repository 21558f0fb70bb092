"""The typed schemas of the messages on the wire, as ``msgspec.Struct``\\ s: each field's msgpack
type, its unit and its bound, decoded and validated by msgspec (in C) in one pass.

- :class:`SitePacket`: a site's packet (``teleopnet.wire``);
- :class:`SetpointMessage`, :class:`FeedbackMessage`: the operator messages
  (``teleopnet.operator.messages``).

Each field's ``Meta(description=...)`` is its documentation (unit, bound); :func:`field_doc`
reads it back for the one-line error of a rejected message. Bounds msgspec cannot know (the
arm's DOF, a mode's dimension, the session, the version) are checked by the decoders after
msgspec, with their own messages. Floats must be floats: msgspec would read a msgpack int where a
float is declared as that float, so a float field is declared ``float | int`` (:data:`Float`)
and the decoders refuse the int (``type``, :func:`first_int`); a bool, a string, ``nil``,
binary or extension data fails msgspec itself; a float must be finite (NaN and ±Inf fail the
bound).

The byte layout (keys in this order, floats as float64) is what the encoders write: the
declaration order below is the wire order, and this module is not compiled (msgspec Structs are
Python classes).
"""

from __future__ import annotations

import sys
from functools import cache
from typing import Annotated, Any, Literal, get_type_hints

import msgspec
from msgspec import Meta

__all__ = [
    "MAX_DOF",
    "MAX_STR_LEN",
    "FeedbackMessage",
    "SetpointMessage",
    "SitePacket",
    "field_doc",
    "validation_reason",
]

#: the longest vector accepted
MAX_DOF = 64
#: the longest string (a session name, a payload name)
MAX_STR_LEN = 64
#: the most names in a site packet's payload
MAX_PAYLOAD_NAMES = 16
#: beyond ±1e10 s a sender's timestamp is garbage (as the Ṫ estimator)
T_ABS_MAX = 1e10
_FLOAT_MAX = sys.float_info.max

Version = Annotated[int, Meta(description="the message version; checked first")]
Session = Annotated[str, Meta(max_length=MAX_STR_LEN,
                              description="the session name (at most 64 characters)")]
Epoch = Annotated[int, Meta(ge=0, le=2**63 - 1, description=(
    "the sender's epoch: its wall clock in ns since 1970 at start, an int in [0, 2**63)"))]
Seq = Annotated[int, Meta(ge=0, le=2**63 - 1, description=(
    "the sender's sequence number, +1 per message, an int in [0, 2**63)"))]
SenderTime = Annotated[Annotated[float, Meta(ge=-T_ABS_MAX, le=T_ABS_MAX)] | int, Meta(
    description="the sender's clock in s, a finite float within ±1e10 s")]
#: a finite float (NaN and ±Inf fail the bound); the int branch is refused by the decoders
Float = Annotated[float, Meta(ge=-_FLOAT_MAX, le=_FLOAT_MAX)] | int
Vector = Annotated[list[Float], Meta(max_length=MAX_DOF)]
Mode = Annotated[Literal["joint", "cartesian"], Meta(description="'joint' or 'cartesian'")]
PayloadName = Annotated[str, Meta(max_length=MAX_STR_LEN)]
TauH = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N·m: the coupling torque applied at the last tick, one finite float per joint"))]
Force = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "N: the hand's force at the end effector, x, y, z"))]
JointPositions = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "rad: the local arm's joint positions, one per joint"))]
JointVelocities = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "rad/s: the local arm's joint velocities, one per joint"))]
Position = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "m: the end-effector position, x, y, z"))]
SmoothedTarget = Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
    "the smoothed target in use (n rad or 3 m), empty when none"))]


class SitePacket(msgspec.Struct, forbid_unknown_fields=True):
    """A site's packet: one per control period (``teleopnet.wire``'s table)."""

    v: Version
    ses: Session
    side: Annotated[Literal["local", "remote"], Meta(description="the sender's side, "
                                                                 "'local' or 'remote'")]
    ep: Epoch
    seq: Seq
    t: SenderTime
    p: Annotated[dict[PayloadName, Vector], Meta(max_length=MAX_PAYLOAD_NAMES, description=(
        "the law's payload: each name its half sends, a vector of the arm's DOF of finite "
        "floats"))]


class SetpointMessage(msgspec.Struct, forbid_unknown_fields=True):
    """An operator's set-point (``teleopnet.operator.messages``' table)."""

    v: Version
    ses: Session
    kind: Annotated[Literal["setpoint"], Meta(description="'setpoint'")]
    ep: Epoch
    seq: Seq
    t: SenderTime
    mode: Mode
    target: Annotated[list[Float], Meta(max_length=MAX_DOF, description=(
        "joint: n finite floats, rad (the local arm's joints); cartesian: x, y, z in m, the "
        "end-effector position in the local arm model's world frame; empty when let go"))]
    engaged: Annotated[bool, Meta(description="true while the person holds the handle")]


class FeedbackMessage(msgspec.Struct, forbid_unknown_fields=True):
    """The local site's feedback to operators (``teleopnet.operator.messages``' table)."""

    v: Version
    ses: Session
    kind: Annotated[Literal["feedback"], Meta(description="'feedback'")]
    ep: Epoch
    seq: Seq
    t: SenderTime
    mode: Mode
    engaged: Annotated[bool, Meta(description="the newest set-point is engaged and applied")]
    stale: Annotated[bool, Meta(description="the newest set-point is older than the bound")]
    tau_h: TauH
    force: Force
    q: JointPositions
    dq: JointVelocities
    x: Position
    target: SmoothedTarget


class VersionProbe(msgspec.Struct):
    """The version and kind of any map (the decoders read it only after a rejection: the
    version is reported first, then the kind, whatever else is wrong)."""

    v: Any = msgspec.UNSET
    kind: Any = msgspec.UNSET


@cache
def decoder(schema: type) -> msgspec.msgpack.Decoder[Any]:
    """The msgpack decoder of ``schema`` (one per schema)."""
    return msgspec.msgpack.Decoder(schema)


#: the msgpack encoder of every message (maps in insertion order, floats as float64, ints in
#: their shortest form: the same bytes as ``msgpack.packb(..., use_bin_type=True)``)
ENCODER = msgspec.msgpack.Encoder()
PROBE = msgspec.msgpack.Decoder(VersionProbe)


@cache
def _docs(schema: type) -> dict[str, str]:
    out: dict[str, str] = {}
    for name, hint in get_type_hints(schema, include_extras=True).items():
        for meta in getattr(hint, "__metadata__", ()):
            if isinstance(meta, Meta) and meta.description:
                out[name] = meta.description
    return out


def field_doc(schema: type, name: str) -> str:
    """The documentation of field ``name`` of ``schema`` (unit and bound), or ''."""
    return _docs(schema).get(name, "")


#: a rejected Literal field's reason
_LITERAL_REASONS = {"kind": "kind", "mode": "mode", "side": "side"}
#: fields whose float bound is finiteness (a NaN or ±Inf fails it)
_FINITE_FIELDS = frozenset({"p", "target", "tau_h", "force", "q", "dq", "x"})


def first_int(vals: list[Any]) -> Any:
    """The first int among ``vals`` (the decoded vector of a :data:`Float` field), else None."""
    for x in vals:
        if type(x) is not float:
            return x
    return None


def _one_line(text: str, limit: int = 160) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def validation_reason(err: msgspec.ValidationError) -> tuple[str, str, str]:
    """``(reason, field, what)`` of a msgspec validation error: the reason it is counted under,
    the top-level field it is at ('' for the map itself) and msgspec's description of the
    failure (e.g. "Expected `int`, got `str`"), on one line."""
    text, _, path = str(err).partition(" - at `")
    text, path = _one_line(text), path.rstrip("`")
    field = path[2:].split(".")[0].split("[")[0] if path.startswith("$.") else ""
    if path.startswith("key"):  # "key` in `$...": a map key of the wrong type
        return "keys", field, text
    if text.startswith(("Object missing required field", "Object contains unknown field")):
        return "keys", field, text
    if text.startswith("Invalid enum value"):
        return _LITERAL_REASONS.get(field, "range"), field, text
    if not path and text.startswith("Expected `object`"):
        return "not_map", field, text
    if " of length " in text:
        return ("dimension" if text.startswith("Expected `array`") else "range"), field, text
    if " >= " in text or " <= " in text:
        return ("non_finite" if field in _FINITE_FIELDS else "range"), field, text
    return "type", field, text


def rejection(data: Any, err: msgspec.ValidationError, schema: type, noun: str
              ) -> tuple[str, str]:
    """``(reason, message)`` of ``data`` that failed ``schema``: the field, its value (when
    it is a top-level scalar), what msgspec found, and the field's documented bound — one line.
    Runs only for a rejected message (it decodes ``data`` once more, untyped)."""
    reason, field, what = validation_reason(err)
    if reason == "not_map":
        return reason, f"{noun} is not a msgpack map ({what})"
    if reason == "keys":
        where = f" {field!r}" if field else ""
        return reason, f"{noun}{where} key set: {what}"
    value = ""
    try:
        raw = msgspec.msgpack.decode(data)
        v = raw.get(field) if isinstance(raw, dict) else None
    except Exception:
        v = None
    if isinstance(v, (int, float, str)):
        value = f" = {_one_line(repr(v), 40)}"
        if type(v) is float and v - v != 0.0:  # nan − nan and inf − inf are nan
            reason = "non_finite"
    doc = field_doc(schema, field)
    return reason, f"{noun} field {field!r}{value}: {what}" + (f" ({doc})" if doc else "")


def short(x: Any) -> str:
    """``repr(x)`` cut to 40 characters, for a one-line error."""
    r = repr(x)
    return r if len(r) <= 40 else r[:37] + "..."


class Family:
    """One family of versioned messages that share a key set ``v``, ``ses``, ``kind`` (the
    operator messages, the plant messages): its error class, version and the words of its
    errors. :meth:`parse` is the one way a message of the family is decoded: msgspec against
    its schema, then the version and the session; a message msgspec refuses is reported by
    :meth:`rejected` (the version first, then the kind, whatever else is wrong, then the first
    field msgspec found wrong, with its documented bound)."""

    def __init__(self, error: type[Exception], version: int, name: str, peer: str) -> None:
        self.error = error  #: a ``WireError`` subclass: ``error(reason, message)``
        self.version = version
        self.name = name  #: e.g. "operator message"
        self.peer = peer  #: who to update on a version mismatch, e.g. "the operator"

    def version_error(self, v: Any) -> Exception:
        if type(v) is not int:
            return self.error("type", f"version 'v' is a {type(v).__name__}, not an int")
        return self.error("version", f"{self.name} version {v}, this build speaks "
                                     f"{self.version}: update {self.peer} or teleopnet")

    def rejected(self, data: bytes, err: msgspec.ValidationError, schema: type, noun: str,
                 kind: str) -> Exception:
        try:
            probe = PROBE.decode(data)
        except Exception:
            probe = None
        if probe is not None:
            if probe.v is msgspec.UNSET:
                return self.error("keys", "message has no version 'v'")
            if type(probe.v) is not int or probe.v != self.version:
                return self.version_error(probe.v)
            k = probe.kind
            if k is not msgspec.UNSET and type(k) is not str:
                return self.error("type", f"'kind' is a {type(k).__name__}, not a str")
            if k is not msgspec.UNSET and k != kind:
                return self.error("kind", f"message of kind {short(k)}, expected {kind!r}")
        return self.error(*rejection(data, err, schema, noun))

    def parse(self, data: bytes, schema: type, noun: str, kind: str, session: str) -> Any:
        """``data`` decoded as ``schema`` (a message of kind ``kind``, called ``noun`` in
        errors), of this family's version and of ``session``; ``self.error`` otherwise."""
        try:
            m = decoder(schema).decode(data)
        except msgspec.ValidationError as e:
            raise self.rejected(data, e, schema, noun, kind) from None
        except msgspec.DecodeError as e:
            msg = " ".join(str(e).split())[:120]
            hint = "; a signed message without --key-file?" if "trailing" in msg else ""
            raise self.error("not_msgpack", f"not a valid msgpack message ({msg}{hint})"
                             ) from None
        if m.v != self.version:
            raise self.version_error(m.v)
        if m.ses != session:
            raise self.error("session", f"message of session {short(m.ses)}, expected "
                                        f"{session!r}")
        return m
