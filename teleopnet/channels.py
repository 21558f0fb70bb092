"""The recorded and telemetry channels: topic names and JSON schemas, one definition for all.

The real-time sites, the proxy and the lockstep simulator write the same channels (MCAP topics,
``teleopnet.recording``) and publish the same telemetry (Zenoh
``teleop/<session>/<side>/telemetry``, ``teleopnet.telemetry``); the dashboard and ``teleop
report`` read them. Every message is one JSON object (``message_encoding = "json"``) with a JSON
Schema (``encoding = "jsonschema"``), which Foxglove opens as it is.

Topics (``<side>`` is ``local`` or ``remote``):

- ``/<side>/tick``: one message per control tick (the per-tick channel, see :data:`TICK_FIELDS`);
- ``/<side>/telemetry``: the decimated telemetry snapshot the site publishes (~40 Hz);
- ``/proxy/packet``: one message per packet the proxy handled (its ground truth);
- ``/proxy/telemetry``: the proxy's decimated telemetry (ground-truth delays per direction).

Times: ``t_s`` is the site's clock (seconds since its first deadline, ``rt_clock``); a file's
metadata ``run`` record carries ``t0_unix_ns`` (the wall-clock instant of ``t_s = 0``) and
``t0_mono_ns`` (the same instant on ``CLOCK_MONOTONIC``), which line the files of one run up.
MCAP ``log_time`` is ``t0_unix_ns + t_s`` (ns). ``delay_raw_s = t_s − peer_t_send_s`` mixes in the
two sites' clock offset; ``delay_s = delay_raw_s + (t0_self − t0_peer)`` (``t0_unix_ns``) is the
delay, as exact as the hosts' wall clocks agree (one host: exact).
"""

from __future__ import annotations

import json
from typing import Any

from teleopnet.telemetry_schema import ProxyTelemetryMessage, SiteTelemetryMessage, json_schema

__all__ = [
    "PROXY_PACKET_FIELDS",
    "SCHEMAS",
    "STATES",
    "TICK_FIELDS",
    "fix_nonfinite",
    "schema_json",
    "tick_template",
    "topic",
]

#: site states, as ``teleopnet.safety`` names them (the tick message carries the index)
STATES = ("waiting", "running", "safe-hold")


def _num(desc: str, unit: str = "") -> dict[str, Any]:
    return {"type": ["number", "null"], "description": desc + (f" ({unit})" if unit else "")}


def _vec(desc: str, unit: str = "") -> dict[str, Any]:
    return {"type": ["array", "null"], "items": {"type": ["number", "null"]},
            "description": desc + (f" ({unit})" if unit else "")}


#: per-tick fields of ``/<side>/tick``: name → (kind, description, unit); kind "vec" is one
#: entry per joint. The order is the order of the JSON object.
TICK_FIELDS: dict[str, tuple[str, str, str]] = {
    "t_s": ("num", "site clock at the tick", "s"),
    "q": ("vec", "joint positions", "rad"),
    "dq": ("vec", "joint velocities", "rad/s"),
    "tau": ("vec", "the law's torque τ_i (tutorial convention, eq. 1)", "N·m"),
    "tau_ext": ("vec", "τ_h (local) or τ_e (remote) applied at this tick", "N·m"),
    "peer_q": ("vec", "newest received peer position (laws whose packets carry q; else null)",
               "rad"),
    "error": ("vec", "tracking error q − peer_q (17)/(27) (null without peer_q)", "rad"),
    "peer_t_send_s": ("num", "sender time f(t − T(t)) of the newest peer packet", "s"),
    "delay_raw_s": ("num", "t_s − peer_t_send_s (includes the clock offset of the two sites)",
                    "s"),
    "tdot": ("num", "Ṫ estimate of the incoming direction (Remark 4)", ""),
    "gamma": ("num", "γ = √(1 − Ṫ̂) of the incoming direction (24)", ""),
    "kinetic_J": ("num", "½q̇ᵀM(q)q̇ of this arm (its part of V₁, (3))", "J"),
    "E_ext_J": ("num", "E_h = −∫q̇_lᵀτ_h (local) or E_e = ∫q̇_rᵀτ_e (remote), its part of V₂ (5)",
                "J"),
    "E_port_J": ("num", "∫q̇_sᵀτ_s: energy into this side's channel port; E(t) of (25) is "
                        "local − remote", "J"),
    "state": ("int", "0 waiting for peer, 1 running, 2 safe hold (teleopnet.safety)", ""),
    "lateness_us": ("num", "wake-up lateness of the tick against its deadline", "µs"),
}

#: per-packet fields of ``/proxy/packet``
PROXY_PACKET_FIELDS: dict[str, tuple[str, str, str]] = {
    "direction": ("str", "local_to_remote or remote_to_local", ""),
    "seq": ("int", "the packet's sequence number", ""),
    "t_send_s": ("num", "sender time f(t) carried by the packet", "s"),
    "arrival_s": ("num", "arrival at the proxy, CLOCK_MONOTONIC", "s"),
    "delay_s": ("num", "delay drawn by the impairment model (null: dropped)", "s"),
    "dropped": ("bool", "dropped by the loss model", ""),
    "duplicated": ("bool", "duplicated", ""),
}


def _schema_of(title: str, fields: dict[str, tuple[str, str, str]]) -> dict[str, Any]:
    props: dict[str, Any] = {}
    for name, (kind, desc, unit) in fields.items():
        if kind == "vec":
            props[name] = _vec(desc, unit)
        elif kind == "num":
            props[name] = _num(desc, unit)
        elif kind == "int":
            props[name] = {"type": "integer", "description": desc}
        elif kind == "bool":
            props[name] = {"type": "boolean", "description": desc}
        else:
            props[name] = {"type": "string", "description": desc}
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": title,
            "type": "object", "properties": props, "required": list(fields)}


def _titled(schema: dict[str, Any], title: str) -> dict[str, Any]:
    return {**schema, "title": title}


#: topic suffix → (schema name, schema)
SCHEMAS: dict[str, tuple[str, dict[str, Any]]] = {
    "tick": ("teleopnet.Tick", _schema_of("teleopnet.Tick", TICK_FIELDS)),
    # the telemetry's, generated from its typed messages (units and bounds in each field's
    # description; teleopnet.telemetry_schema)
    "telemetry": ("teleopnet.SiteTelemetry", _titled(json_schema(SiteTelemetryMessage),
                                                     "teleopnet.SiteTelemetry")),
    "proxy_telemetry": ("teleopnet.ProxyTelemetry",
                        _titled(json_schema(ProxyTelemetryMessage), "teleopnet.ProxyTelemetry")),
    "packet": ("teleopnet.ProxyPacket", _schema_of("teleopnet.ProxyPacket", PROXY_PACKET_FIELDS)),
}


def topic(side: str, kind: str) -> str:
    """The MCAP topic of ``kind`` (tick, telemetry, packet) for ``side`` (local, remote,
    proxy)."""
    return f"/{side}/{kind}"


def schema_json(kind: str) -> bytes:
    """The JSON Schema of ``kind`` (a :data:`SCHEMAS` key), as bytes for an MCAP schema record."""
    return json.dumps(SCHEMAS[kind][1], ensure_ascii=False).encode("utf-8")


def tick_template(n: int) -> str:
    """A ``%``-format template of one tick message for an ``n``-joint arm: the writer thread
    fills it from a flat tuple of floats (C-speed, no dict per tick). NaN/inf become ``null``
    (:func:`fix_nonfinite`)."""
    parts = []
    for name, (kind, _, _) in TICK_FIELDS.items():
        if kind == "vec":
            parts.append(f'"{name}":[' + ",".join(["%.9g"] * n) + "]")
        elif kind == "int":
            parts.append(f'"{name}":%d')
        else:
            parts.append(f'"{name}":%.12g')
    return "{" + ",".join(parts) + "}"


def fix_nonfinite(text: str) -> str:
    """Make a ``%g``-formatted message valid JSON: ``nan``/``inf`` → ``null`` (no field name
    contains these letters in that order)."""
    if "nan" not in text and "inf" not in text:
        return text
    return text.replace("-inf", "null").replace("inf", "null").replace("nan", "null")
