"""The bridge's JointState of a site telemetry sample (``joint_state_of_telemetry``: four fields
decoded with msgspec, the hand CDR path) gives the bytes of the full path it replaces (the whole
JSON parsed, rosbags' CDR) for random samples; what is not a telemetry sample is a ValueError,
counted by the bridge and never published."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

pytest.importorskip("rosbags")

import msgspec
from hypothesis import given, settings
from hypothesis import strategies as st

from teleopnet.ros2 import messages
from teleopnet.ros2.bridge import Bridge, Counts, joint_state_of_telemetry

JOINTS = ("joint1", "joint2", "joint3")
VALUE = st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.none())


def full_path(data: bytes, joints: tuple[str, ...]) -> bytes:
    """What the bridge did before: the whole JSON, rosbags' CDR (null → NaN by numpy)."""
    tel = json.loads(data)
    stamp = round(float(tel["wall_unix_s"]) * 1e9)
    return messages.joint_state(stamp, joints, tel["q"], tel["dq"], tel["tau"])


def sample(q: list[Any], dq: list[Any], tau: list[Any], wall: float, **more: Any) -> bytes:
    """A telemetry sample as the sites encode it (msgspec: a float that is not finite is
    null), with the fields the bridge skips."""
    return msgspec.json.encode({"kind": "site", "side": "local", "session": "s",
                                "wall_unix_s": wall, "t_s": 1.0, "q": q, "dq": dq, "tau": tau,
                                "tau_ext": [0.0] * len(q), "state": "running",
                                "channel": {"delay_s": 0.01}, "alerts": ["x"], **more})


@settings(max_examples=200, deadline=None)
@given(vals=st.lists(st.tuples(VALUE, VALUE, VALUE), min_size=3, max_size=3),
       wall=st.floats(0.0, 2.1e9))
def test_the_bytes_of_the_full_path(vals: list[tuple[Any, Any, Any]], wall: float) -> None:
    q, dq, tau = (list(c) for c in zip(*vals, strict=True))
    data = sample(q, dq, tau, wall)
    tel, cdr = joint_state_of_telemetry(data, JOINTS)
    assert cdr == full_path(data, JOINTS)
    assert tel.q == q and tel.wall_unix_s == wall


def test_a_real_sample_and_nan_joints() -> None:
    data = sample([0.1, math.nan, -0.3], [0.0, 1.0, 2.0], [1.5, -0.5, math.inf],
                  1_766_000_000.123456)
    assert b"null" in data
    _, cdr = joint_state_of_telemetry(data, JOINTS)
    assert cdr == full_path(data, JOINTS)
    m = messages.decode(cdr, messages.JOINT_STATE)
    assert math.isnan(m.position[1]) and math.isnan(m.effort[2]) and list(m.name) == \
        list(JOINTS)
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == \
        divmod(round(1_766_000_000.123456 * 1e9), 10**9)


BAD = {
    "not JSON": b"{",
    "not UTF-8": b'{"q": "\xff"}',
    "not an object": b"[1, 2]",
    "no q": sample([0.0] * 3, [0.0] * 3, [0.0] * 3, 1.0).replace(b'"q"', b'"Q"'),
    "q not numbers": sample(["a", "b", "c"], [0.0] * 3, [0.0] * 3, 1.0),
    "q a string": sample("abc", [0.0] * 3, [0.0] * 3, 1.0),  # type: ignore[arg-type]
    "q one joint short": sample([0.0] * 2, [0.0] * 3, [0.0] * 3, 1.0),
    "dq one joint more": sample([0.0] * 3, [0.0] * 4, [0.0] * 3, 1.0),
    "tau one joint short": sample([0.0] * 3, [0.0] * 3, [0.0] * 2, 1.0),
    "wall null": sample([0.0] * 3, [0.0] * 3, [0.0] * 3, math.nan),
    "wall infinite": sample([0.0] * 3, [0.0] * 3, [0.0] * 3, 1.0).replace(
        b'"wall_unix_s":1.0', b'"wall_unix_s":1e400'),
    "wall past a double in ns": sample([0.0] * 3, [0.0] * 3, [0.0] * 3, 1e300),
    "wall past int32 seconds": sample([0.0] * 3, [0.0] * 3, [0.0] * 3, 3e9),
}


@pytest.mark.parametrize("what", list(BAD))
def test_what_is_not_telemetry_is_a_value_error(what: str) -> None:
    with pytest.raises(ValueError):
        joint_state_of_telemetry(BAD[what], JOINTS)


def test_the_bridge_counts_them_and_publishes_nothing() -> None:
    b = Bridge.__new__(Bridge)  # only what _joint_state uses
    b.counts, b.joints, b.tel_newest = Counts(), {"local": JOINTS}, {}
    for data in BAD.values():
        b._joint_state("local", data)
    assert b.counts.telemetry_rejected == len(BAD) and not b.counts.published
    assert b.tel_newest == {}
