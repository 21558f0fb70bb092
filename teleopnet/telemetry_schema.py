"""The telemetry messages as ``msgspec.Struct``\\ s: each field's JSON type, unit and bound in one
declaration, encoded by :data:`ENCODER` (``msgspec.json``, in C).

- :class:`SiteTelemetryMessage`: a site's decimated snapshot (``teleopnet.telemetry``), on
  ``teleop/<session>/<side>/telemetry`` and the recording's ``/<side>/telemetry``;
- :class:`ProxyTelemetryMessage`: teleop-netem's, on ``teleop/<session>/proxy/telemetry``.

The declaration order is the JSON key order; the keys and types are those of
``docs/protocol.md`` (Telemetry), whose reader test decodes live messages by the page. Each
field's ``Meta(description=...)`` is its unit and meaning; :func:`json_schema` turns a message
into the JSON Schema of its MCAP channel (``teleopnet.channels``). The JSON is standard: a
float that is not finite (no value yet, or unbounded) is ``null`` (msgspec's rule, the same as
``teleopnet.recording.writer.json_bytes``); strings are UTF-8 as the site holds them.

Telemetry is published, never received as a command: the readers (dashboard, station, ROS 2
bridge) decode the JSON as a plain object and tolerate a missing key, so the Structs carry no
decode-side constraints beyond the types.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import msgspec
from msgspec import Meta

__all__ = [
    "ENCODER",
    "ChannelTelemetry",
    "EnergyTelemetry",
    "LoopTelemetry",
    "PlantTelemetry",
    "ProxyDirectionTelemetry",
    "ProxyTelemetryMessage",
    "RecorderTelemetry",
    "SiteTelemetryMessage",
    "json_schema",
]


def _d(text: str) -> Meta:
    return Meta(description=text)


OptFloat = float | None
Joints = list[float]
SiteState = Literal["waiting", "running", "safe-hold"]


class LoopTelemetry(msgspec.Struct):
    """``loop``: the control loop."""

    rate_hz: Annotated[OptFloat, _d("the control rate (Hz)")]
    ticks: Annotated[int, _d("ticks run")]
    jitter_max_us: Annotated[float, _d(
        "the worst wake-up lateness since the previous snapshot (µs)")]
    late_ticks: Annotated[int, _d("ticks woken more than 1 ms late, since start")]
    late_ticks_1s: Annotated[int, _d("of those, in the last second")]
    skipped_ticks: Annotated[int, _d("ticks skipped after a stall")]
    cpu_percent: Annotated[OptFloat, _d(
        "the process's CPU over the last second (%), null during the first second")]


class ChannelTelemetry(msgspec.Struct):
    """``channel``: the incoming channel."""

    delay_s: Annotated[OptFloat, _d(
        "age of the newest peer packet, clock offset removed (s); null until the peer's "
        "telemetry and a packet have arrived")]
    delay_raw_s: Annotated[OptFloat, _d(
        "t_s − the newest peer packet's t, clock offset included (s)")]
    delay_max_s: Annotated[OptFloat, _d(
        "the measured delay bound: max of the clock-corrected delay over 5 s (s)")]
    tdot: Annotated[float, _d("Ṫ estimate of the incoming direction (Remark 4)")]
    gamma: Annotated[float, _d("γ = √(1 − Ṫ̂) of the incoming direction (24), in (0, 1]")]
    received: Annotated[int, _d("peer packets accepted")]
    rejected: Annotated[int, _d("peer packets rejected")]
    loss: Annotated[OptFloat, _d(
        "fraction of peer sequence numbers missing over the last second, in [0, 1]")]
    peer_seq: Annotated[int, _d("the newest peer packet's seq, −1 before any")]


class EnergyTelemetry(msgspec.Struct):
    """``energy``: the energy terms of the two-port (the tutorial's V)."""

    kinetic_J: Annotated[float, _d("½q̇ᵀM(q)q̇ of this arm (J), ≥ 0")]
    E_ext_J: Annotated[float, _d("E_h (local) or E_e (remote): this side's part of V₂ (J)")]
    E_port_J: Annotated[float, _d("the energy into this side's channel port (J)")]
    beta_r: Annotated[float, _d("the weight β_r of the remote side's energy in V")]
    has_channel_energy: Annotated[bool, _d(
        "whether the law has a channel energy E(t) (the wave laws)")]


class PlantTelemetry(msgspec.Struct):
    """``plant``: the site–plant port, with an external plant (``--plant external``)."""

    mode: Annotated[Literal["effort", "impedance"], _d("what the site sends the plant")]
    tdpa: Annotated[bool, _d("the TDPA passivity controller runs on the port (--plant-tdpa)")]
    status: Annotated[str, _d(
        "the newest state's status (waiting, running, hold), empty before any state")]
    E_port_J: Annotated[float, _d(
        "the energy into the plant through the port (J), gravity compensation left out: "
        "effort Σ τ_sent·q̇_returned·Δt measured at the site (what the TDPA observes), "
        "impedance E_plant_J; negative beyond the plant's initial kinetic energy: the link "
        "created energy")]
    E_plant_J: Annotated[float, _d(
        "the energy the plant reports it received (J): Σ τ_applied·q̇·Δt over its states, "
        "gravity compensation left out")]
    tdpa_dissipated_J: Annotated[float, _d(
        "the work of the TDPA's damping on the port (J), ≥ 0; 0 without TDPA")]
    tdpa_active_ticks: Annotated[int, _d("ticks on which the TDPA added damping")]
    stale_ticks: Annotated[int, _d("ticks run on the watchdog, without a fresh state")]


class RecorderTelemetry(msgspec.Struct):
    """``recorder``: while recording."""

    dropped: Annotated[int, _d("messages not recorded (a full queue, or after a stop)")]


class SiteTelemetryMessage(msgspec.Struct):
    """A site's telemetry snapshot (``docs/protocol.md``, Site telemetry)."""

    kind: Annotated[Literal["site"], _d("message kind")]
    side: Annotated[str, _d("local or remote")]
    session: Annotated[str, _d("the session name")]
    controller: Annotated[str, _d("the control law's name")]
    scenario: Annotated[str | None, _d("the scenario's name")]
    pid: Annotated[int, _d("the site's process id")]
    t0_unix_ns: Annotated[int, _d(
        "the wall-clock instant (ns since 1970) of the site's clock t_s = 0")]
    wall_unix_s: Annotated[float, _d("when the snapshot was built (s since 1970)")]
    t_s: Annotated[float, _d("the site's clock (s)")]
    q: Annotated[Joints, _d("joint positions (rad), one per joint")]
    dq: Annotated[Joints, _d("joint velocities (rad/s), one per joint")]
    tau: Annotated[Joints, _d("the law's torque (N·m), one per joint")]
    tau_ext: Annotated[Joints, _d(
        "τ_h (local: the hand) or τ_e (remote: the environment) applied at the last tick "
        "(N·m); with an external plant that measures one, its contact torque")]
    error_norm: Annotated[OptFloat, _d(
        "‖q − peer_q‖ (rad); null before the first peer packet and for laws without q")]
    loop: LoopTelemetry
    channel: ChannelTelemetry
    energy: EnergyTelemetry
    gain_conditions: Annotated[dict[str, bool], _d(
        "the law's sufficient conditions for the measured delay bound: name → holds")]
    state: Annotated[SiteState, _d("the site's state")]
    state_reason: Annotated[str, _d("why (empty when running)")]
    alerts: Annotated[list[str], _d("active alerts")]
    recorder: Annotated[RecorderTelemetry | None, _d("while recording (--record), else null")]
    plant: Annotated[PlantTelemetry | None, _d(
        "the site–plant port with an external plant, else null")]


class ProxyDirectionTelemetry(msgspec.Struct):
    """One direction of the proxy."""

    delay_s: Annotated[OptFloat, _d(
        "the delay drawn for the newest packet (s); null when it was dropped or none came")]
    imposed_delay_mean_ms: Annotated[OptFloat, _d("the mean delay actually imposed (ms)")]
    sent: Annotated[int, _d("packets received from the sender")]
    dropped: Annotated[int, _d("dropped by the loss model")]
    duplicated: Annotated[int, _d("duplicated")]
    delivered: Annotated[int, _d("published to the receiver")]
    rejected: Annotated[int, _d("refused: bad header, wrong session or side, or a bad tag")]


class ProxyTelemetryMessage(msgspec.Struct):
    """teleop-netem's telemetry snapshot (``docs/protocol.md``, Proxy telemetry)."""

    kind: Annotated[Literal["proxy"], _d("message kind")]
    session: Annotated[str, _d("the session name")]
    pid: Annotated[int, _d("the proxy's process id")]
    wall_unix_s: Annotated[float, _d("when the snapshot was built (s since 1970)")]
    directions: Annotated[dict[str, ProxyDirectionTelemetry], _d(
        "local_to_remote and remote_to_local")]


def _enc_hook(obj: Any) -> Any:
    """What msgspec does not encode itself: numpy scalars and arrays as numbers and lists,
    anything else as its ``str`` (the rule of ``json_bytes``)."""
    item = getattr(obj, "tolist", None)  # a numpy scalar or array
    if item is not None:
        return item()
    return str(obj)


#: the telemetry encoder: compact JSON, non-finite floats as null
ENCODER = msgspec.json.Encoder(enc_hook=_enc_hook)


def json_schema(message: type) -> dict[str, Any]:
    """The JSON Schema (2020-12) of a telemetry message, for its MCAP channel."""
    _, defs = msgspec.json.schema_components([message])
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            **defs[message.__name__], "$defs": defs}
