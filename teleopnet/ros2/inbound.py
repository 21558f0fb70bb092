"""Operator set-points from ROS 2: a ``sensor_msgs/JointState`` is a joint-mode target, a
``geometry_msgs/PoseStamped`` a Cartesian one; everything else is refused and counted.

What a ROS 2 sample must be to become a set-point (the first failing check is its reason):

==================  ==========================================================================
reason              refused when
==================  ==========================================================================
``type``            the key's type is not the topic's (another message type on the topic)
``type_hash``       the key's RIHS01 hash is not the one of this build's definition
``no_attachment``   the sample has no attachment (rmw_zenoh drops those too)
``bad_attachment``  the attachment is not the 33 bytes of rmw_zenoh's
``too_large``       more than ``MAX_CDR_BYTES`` bytes
``cdr``             the payload is not the CDR of the topic's type (rosbags' rules)
``dimension``       a JointState whose ``position`` has not one entry per ``name``
``missing_joint``   a JointState without one of the arm's joints
``unknown_joint``   a JointState naming a joint the arm does not have (or one twice)
``non_finite``      a NaN or infinite position (joint or Cartesian) or orientation
``frame``           a PoseStamped in another frame than the arm model's world frame
==================  ==========================================================================

A JointState's entries are taken by ``name``, in any order, and put in the arm's joint order
(``velocity`` and ``effort`` are ignored: the set-point is a posture). A PoseStamped's position is
the end-effector target (the project's Cartesian set-point is a position; the orientation is
checked finite and otherwise ignored).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

from teleopnet.errors import WireError
from teleopnet.ros2.cdr import decode_joint_state
from teleopnet.ros2.messages import JOINT_STATE, POSE_STAMPED, Ros2InputError, decode

__all__ = ["REASONS", "Inbound", "joint_target", "pose_target"]

REASONS = ("type", "type_hash", "no_attachment", "bad_attachment", "too_large", "cdr",
           "dimension", "missing_joint", "unknown_joint", "non_finite", "frame")


def _finite(vals: Sequence[float], what: str) -> tuple[float, ...]:
    out = tuple(float(v) for v in vals)
    if not all(math.isfinite(v) for v in out):
        raise Ros2InputError("non_finite", f"{what} {out} is not finite")
    return out


def joint_target(msg: Any, joints: Sequence[str]) -> tuple[float, ...]:
    """The positions of a JointState ``msg`` in the order of ``joints``."""
    names = list(msg.name)
    pos = list(msg.position)
    if len(pos) != len(names):
        raise Ros2InputError("dimension", f"JointState with {len(names)} names and {len(pos)} "
                                          "positions")
    by_name = dict(zip(names, pos, strict=True))
    unknown = [n for n in names if n not in joints]
    if unknown or len(by_name) != len(names):
        what = unknown[0] if unknown else "a repeated name"
        raise Ros2InputError("unknown_joint", f"JointState names {what!r}; the arm's joints are "
                                              f"{', '.join(joints)}")
    missing = [j for j in joints if j not in by_name]
    if missing:
        raise Ros2InputError("missing_joint", f"JointState without joint {missing[0]!r} (the "
                                              f"arm's joints are {', '.join(joints)})")
    return _finite([by_name[j] for j in joints], "joint target")


def pose_target(msg: Any, frame_id: str) -> tuple[float, ...]:
    """The position of a PoseStamped ``msg`` given in ``frame_id``."""
    if msg.header.frame_id != frame_id:
        raise Ros2InputError("frame", f"PoseStamped in frame {msg.header.frame_id[:40]!r}, "
                                      f"expected {frame_id!r} (the arm model's world frame)")
    p, o = msg.pose.position, msg.pose.orientation
    _finite((o.x, o.y, o.z, o.w), "orientation")
    return _finite((p.x, p.y, p.z), "Cartesian target")


class Inbound:
    """Turns samples of the two set-point subscriptions into (mode, target), counting refusals
    by reason (:data:`REASONS`) in :attr:`rejected`."""

    def __init__(self, joints: Sequence[str], frame_id: str) -> None:
        self.joints = tuple(joints)
        self.frame_id = frame_id
        self.accepted = 0
        self.rejected: Counter[str] = Counter()
        self.first: dict[str, str] = {}  #: the first message of each reason

    def accept(self, sub: Any, sample: Any) -> tuple[str, tuple[float, ...]] | None:
        """``sample`` of subscription ``sub`` (a :class:`~teleopnet.ros2.node.Subscription`)
        as a set-point, or None (counted)."""
        try:
            cdr = sub.check(sample)
            if sub.ros_type == JOINT_STATE:  # the hand path (a driver may send at 1 kHz)
                out = ("joint", joint_target(decode_joint_state(cdr), self.joints))
            elif sub.ros_type == POSE_STAMPED:
                out = ("cartesian", pose_target(decode(cdr, POSE_STAMPED), self.frame_id))
            else:  # pragma: no cover - the bridge subscribes to these two only
                raise Ros2InputError("type", f"no set-point from a {sub.ros_type}")
        except WireError as e:
            self.rejected[e.reason] += 1
            self.first.setdefault(e.reason, str(e))
            return None
        self.accepted += 1
        return out
