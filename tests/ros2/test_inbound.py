"""Bad input from ROS 2 never becomes a set-point (teleopnet.ros2.inbound): each case is counted
under its reason, and the good messages around them are the only ones accepted. Samples are
made here with the key, payload and attachment a Zenoh sample has; the subscriptions are real
(a Zenoh session in this process, no peers)."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest

pytest.importorskip("rosbags")

from teleopnet import transport
from teleopnet.ros2 import messages, names
from teleopnet.ros2.attachment import encode_attachment
from teleopnet.ros2.inbound import Inbound
from teleopnet.ros2.node import Node, Subscription

JOINTS = ("joint1", "joint2")
GID = bytes(16)


@dataclass
class _Bytes:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class Sample:
    key_expr: str
    payload: _Bytes
    attachment: _Bytes | None


@pytest.fixture(scope="module")
def subs() -> Iterator[tuple[Subscription, Subscription]]:
    zs = transport.open_session(transport.zenoh_config(["tcp/127.0.0.1:0"]))
    node = Node(zs, "inbound_test", "/teleop", 0)
    try:
        yield (node.subscription("operator/joint_setpoint", messages.JOINT_STATE),
               node.subscription("operator/pose_setpoint", messages.POSE_STAMPED))
    finally:
        node.close()
        transport.close_quietly(zs)


def sample(sub: Subscription, cdr: bytes, *, key: str | None = None,
           attachment: bytes | None = encode_attachment(0, 0, GID)) -> Sample:
    return Sample(key or sub.key, _Bytes(cdr), None if attachment is None else _Bytes(attachment))


def js(names_: list[str], pos: list[float]) -> bytes:
    return messages.joint_state(0, names_, pos)


def test_good_set_points_in_the_arm_order(subs: Any) -> None:
    j, p = subs
    inb = Inbound(JOINTS, "world")
    assert inb.accept(j, sample(j, js(["joint2", "joint1"], [0.6, 0.9]))) == \
        ("joint", (0.9, 0.6))
    assert inb.accept(p, sample(p, messages.pose_stamped(0, "world", (0.5, 0.0, -0.2)))) == \
        ("cartesian", (0.5, 0.0, -0.2))
    assert inb.accepted == 2 and not inb.rejected


def test_bad_input_is_counted_by_reason_and_never_accepted(subs: Any) -> None:
    j, p = subs
    inb = Inbound(JOINTS, "world")
    good = js(list(JOINTS), [0.1, 0.2])
    wrong_hash = j.key.rsplit("/", 1)[0] + "/RIHS01_" + "0" * 64
    wrong_type = names.topic_key(0, "/teleop/operator/joint_setpoint", messages.POSE_STAMPED,
                                 messages.type_hash(messages.POSE_STAMPED))
    cases = {
        "cdr": sample(j, good[:-5]),
        "type_hash": sample(j, good, key=wrong_hash),
        "type": sample(j, good, key=wrong_type),
        "no_attachment": sample(j, good, attachment=None),
        "bad_attachment": sample(j, good, attachment=b"\0" * 17),
        "non_finite": sample(j, js(list(JOINTS), [math.nan, 0.0])),
        "missing_joint": sample(j, js(["joint1"], [0.1])),
        "unknown_joint": sample(j, js(["joint1", "joint2", "joint9"], [0.1, 0.2, 0.3])),
        "dimension": sample(j, js(list(JOINTS), [0.1])),
        "frame": sample(p, messages.pose_stamped(0, "base_link", (0.5, 0.0, 0.0))),
        "too_large": sample(j, b"\0" * (messages.MAX_CDR_BYTES + 1)),
    }
    subs_of = {"frame": p}
    for reason, s in cases.items():
        assert inb.accept(subs_of.get(reason, j), s) is None, reason
        assert inb.rejected[reason] == 1, (reason, dict(inb.rejected))
    inf_pose = sample(p, messages.pose_stamped(0, "world", (math.inf, 0.0, 0.0)))
    assert inb.accept(p, inf_pose) is None and inb.rejected["non_finite"] == 2
    assert inb.accepted == 0
    assert sum(inb.rejected.values()) == len(cases) + 1
    assert "joint9" in inb.first["unknown_joint"] and "joint2" in inb.first["missing_joint"]
