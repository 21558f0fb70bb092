"""The session's status as a ROS 2 message: one ``diagnostic_msgs/DiagnosticArray`` with one
``DiagnosticStatus`` per site, built from the sites' telemetry (``docs/protocol.md``,
"Telemetry"), so ``ros2 topic echo``, ``rqt_robot_monitor`` and the diagnostic aggregator read it
with no custom type.

Per site (``local``, ``remote``):

- ``level``: ``OK`` (0) running, ``WARN`` (1) waiting, ``ERROR`` (2) safe-hold, ``STALE`` (3)
  no telemetry for :data:`STALE_S` (or none yet);
- ``name``: ``teleop/<session>/<side>``; ``message``: the state, and its reason after ``: ``
  (``safe-hold: no state from the plant for 0.100 s (its watchdog)``), or why it is stale;
  ``hardware_id``: empty;
- ``values``, always these keys in this order (:data:`KEYS`), every value a string: ``state``,
  ``state_reason``, ``controller`` (the law), ``scenario``, ``t_s`` (the site's clock, s),
  ``delay_s`` (the clock-corrected delay estimate of the incoming channel, s), ``delay_max_s``
  (its 5 s bound, s), ``error_norm`` (‖q − peer q‖, rad), ``kinetic_J``, ``E_ext_J``,
  ``E_port_J`` (the energy terms, J), ``alerts`` (``; ``-separated). Numbers are Python's
  shortest round-trip form (``repr``), a telemetry ``null`` (no value yet) is the empty string;
  booleans ``true``/``false``. A stale site keeps its last known values.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["ERROR", "KEYS", "LEVELS", "OK", "STALE", "STALE_S", "WARN", "site_status"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
#: the level of each telemetry ``state``
LEVELS = {"running": OK, "waiting": WARN, "safe-hold": ERROR}
#: a site whose newest telemetry is older than this is STALE (the telemetry's default pace is
#: 40 Hz: 40 snapshots missed)
STALE_S = 1.0
KEYS = ("state", "state_reason", "controller", "scenario", "t_s", "delay_s", "delay_max_s",
        "error_norm", "kinetic_J", "E_ext_J", "E_port_J", "alerts")
_CHANNEL = ("delay_s", "delay_max_s")
_ENERGY = ("kinetic_J", "E_ext_J", "E_port_J")


def _text(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "; ".join(_text(x) for x in v)
    return str(v)


def _values(tel: Mapping[str, Any]) -> list[tuple[str, str]]:
    ch, en = tel.get("channel") or {}, tel.get("energy") or {}
    out = []
    for k in KEYS:
        v = ch.get(k) if k in _CHANNEL else en.get(k) if k in _ENERGY else tel.get(k)
        out.append((k, _text(v)))
    return out


def site_status(session: str, side: str, tel: Mapping[str, Any] | None, age_s: float | None
                ) -> tuple[int, str, str, str, list[tuple[str, str]]]:
    """(level, name, message, hardware_id, values) of ``side``'s site from its newest
    telemetry ``tel``, received ``age_s`` seconds ago (None: none yet), module doc."""
    name = f"teleop/{session}/{side}"
    if tel is None or age_s is None:
        return STALE, name, f"no telemetry from the {side} site yet", "", \
            [(k, "") for k in KEYS]
    values = _values(tel)
    if age_s > STALE_S:
        return STALE, name, f"no telemetry from the {side} site for {age_s:.1f} s", "", values
    state, reason = str(tel.get("state", "")), str(tel.get("state_reason") or "")
    level = LEVELS.get(state, STALE)
    return level, name, f"{state}: {reason}" if reason else state, "", values
