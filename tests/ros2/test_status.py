"""The session's status as a ROS 2 message (teleopnet.ros2.status, on the bridge's ``status``
topic): levels and values from the sites' telemetry, the golden CDR bytes of the
DiagnosticArray (an encoder written here from the CDR rules, not rosbags'), and its RIHS01 hash
(rosbags' Kilted and Jazzy stores agree)."""

from __future__ import annotations

import struct

import pytest

pytest.importorskip("rosbags")

from teleopnet.ros2 import messages, status

DIAG_HASH = "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e"

TEL = {"kind": "site", "side": "remote", "session": "s1", "controller": "pd-d",
       "scenario": "push-release", "t_s": 12.5, "state": "safe-hold",
       "state_reason": "no state from the plant for 0.100 s (its watchdog)",
       "error_norm": None, "alerts": ["peer lost", "late ticks"],
       "channel": {"delay_s": 0.0125, "delay_max_s": 0.05, "tdot": 0.0},
       "energy": {"kinetic_J": 0.25, "E_ext_J": -1.5, "E_port_J": 3.0, "beta_r": 1.0}}


class Cdr:
    """XCDR1 little-endian from the rules: primitives aligned to their size from the end of
    the encapsulation header; a string is uint32 length (with the NUL), bytes, NUL."""

    def __init__(self) -> None:
        self.b = bytearray()

    def _put(self, fmt: str, v: int) -> Cdr:
        size = struct.calcsize(fmt)
        self.b += b"\0" * (-len(self.b) % size)
        self.b += struct.pack("<" + fmt, v)
        return self

    def u8(self, v: int) -> Cdr:
        return self._put("B", v)

    def u32(self, v: int) -> Cdr:
        return self._put("I", v)

    def i32(self, v: int) -> Cdr:
        return self._put("i", v)

    def string(self, s: str) -> Cdr:
        self.u32(len(s.encode()) + 1)
        self.b += s.encode() + b"\0"
        return self

    def bytes(self) -> bytes:
        return b"\x00\x01\x00\x00" + bytes(self.b)


def test_site_status_from_telemetry() -> None:
    level, name, msg, hw, values = status.site_status("s1", "remote", TEL, 0.1)
    assert (level, name, hw) == (status.ERROR, "teleop/s1/remote", "")
    assert msg == "safe-hold: no state from the plant for 0.100 s (its watchdog)"
    assert [k for k, _ in values] == list(status.KEYS)
    v = dict(values)
    assert (v["state"], v["controller"], v["delay_s"], v["delay_max_s"], v["error_norm"]) == \
        ("safe-hold", "pd-d", "0.0125", "0.05", "")
    assert (v["kinetic_J"], v["E_ext_J"], v["E_port_J"], v["alerts"]) == \
        ("0.25", "-1.5", "3.0", "peer lost; late ticks")
    running = dict(TEL, state="running", state_reason="")
    assert status.site_status("s1", "remote", running, 0.1)[:3] == \
        (status.OK, "teleop/s1/remote", "running")
    assert status.site_status("s1", "local", dict(TEL, state="waiting"), 0.0)[0] == status.WARN
    stale = status.site_status("s1", "remote", running, 2.5)
    assert stale[0] == status.STALE and stale[2] == "no telemetry from the remote site for 2.5 s"
    assert dict(stale[4])["state"] == "running"  # the last known values
    none = status.site_status("s1", "local", None, None)
    assert none[0] == status.STALE and all(v == "" for _, v in none[4])


def test_diagnostic_array_golden_cdr_and_hash() -> None:
    from rosbags.typesys import Stores, get_typestore

    assert messages.type_hash(messages.DIAGNOSTIC_ARRAY) == DIAG_HASH
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(messages.DIAGNOSTIC_ARRAY) == DIAG_HASH
    got = messages.diagnostic_array(1_700_000_002_500_000_000,
                                    [(2, "teleop/s1/remote", "safe-hold: x", "",
                                      [("state", "safe-hold"), ("delay_s", "0.0125")]),
                                     (0, "teleop/s1/local", "running", "", [])])
    want = (Cdr().i32(1_700_000_002).u32(500_000_000).string("")  # header, frame ""
            .u32(2)  # two statuses
            .u8(2).string("teleop/s1/remote").string("safe-hold: x").string("")
            .u32(2).string("state").string("safe-hold").string("delay_s").string("0.0125")
            .u8(0).string("teleop/s1/local").string("running").string("").u32(0).bytes())
    assert got == want
    m = messages.decode(got, messages.DIAGNOSTIC_ARRAY)
    assert [s.level for s in m.status] == [2, 0]
    assert m.status[0].values[1].value == "0.0125"


def test_bridge_status_of_both_sites() -> None:
    """The bridge's ``status_cdr`` (the published bytes) from its newest telemetry (kept as
    the bytes that arrived, parsed at the status's rate)."""
    import json

    from teleopnet.ros2.bridge import Bridge

    b = Bridge.__new__(Bridge)  # only what status_cdr reads
    b.session = "s1"
    b.tel_newest = {"remote": (json.dumps(TEL).encode(), 1_000_000_000)}
    m = messages.decode(b.status_cdr(5, 1_500_000_000), messages.DIAGNOSTIC_ARRAY)
    assert [(s.name, s.level) for s in m.status] == [("teleop/s1/local", status.STALE),
                                                      ("teleop/s1/remote", status.ERROR)]
