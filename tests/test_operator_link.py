"""The local site's operator link (teleopnet.operator.link), without a network: hostile set-points
drained by the loop are counted by reason and never change a torque; the feedback message of a
snapshot (joint mode: the least-squares end-effector force)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from teleopnet import lockstep
from teleopnet.arm import Arm
from teleopnet.auth import Authenticator
from teleopnet.laws import get_law
from teleopnet.operator.hand import OperatorHand
from teleopnet.operator.link import OperatorLink
from teleopnet.operator.messages import (
    REASONS,
    Feedback,
    Setpoint,
    decode_feedback,
    encode_feedback,
    encode_setpoint,
)
from teleopnet.scenario import load_scenario
from teleopnet.site import Site

SES = "oplink"
KEY = b"0123456789abcdef0123456789abcdef"
EP = 1_700_000_000_000_000_000
SC = load_scenario("operate")
LAW = get_law("pd+d")
GAINS = lockstep.make_gains(LAW, SC)


@dataclass
class _Payload:
    data: bytes

    def to_bytes(self) -> bytes:
        return self.data


@dataclass
class _Sample:
    payload: _Payload


class _Sub:
    def __init__(self) -> None:
        self.q: deque[_Sample] = deque()

    def try_recv(self) -> _Sample | None:
        return self.q.popleft() if self.q else None

    def undeclare(self) -> None:
        pass


class _Pub:
    def __init__(self) -> None:
        self.sent: list[bytes] = []

    def put(self, data: bytes) -> None:
        self.sent.append(data)

    def undeclare(self) -> None:
        pass


class _Session:
    """Just what OperatorLink declares (a ring subscriber, a publisher)."""

    def __init__(self) -> None:
        self.sub = _Sub()
        self.pub = _Pub()

    def declare_subscriber(self, key: str, handler: Any) -> _Sub:
        return self.sub

    def declare_publisher(self, key: str, **qos: Any) -> _Pub:
        return self.pub


def local_site() -> Site:
    return lockstep.build_site(SC, LAW, GAINS, "local", Arm.load("planar2"))


def link_of(site: Site, auth: Authenticator | None) -> tuple[OperatorLink, _Session]:
    zs = _Session()
    assert isinstance(site.human, OperatorHand)
    return OperatorLink(zs, SES, site, site.human, auth=auth), zs  # type: ignore[arg-type]


def genuine(k: int) -> Setpoint:
    """A slow Cartesian circle-ish stream, one set-point every 20 ticks."""
    x0 = np.array([0.6116, 0.0, -0.3115])
    return Setpoint("cartesian", tuple(x0 + 0.05 * np.array([np.sin(k / 7), 0, np.cos(k / 5)])),
                    k % 9 != 8, k, 0.02 * k, EP)


def _hostile(draw: Any, auth: Authenticator | None, k: int) -> bytes:
    good = genuine(k)
    kind = draw(st.sampled_from(["bytes", "field", "session", "feedback", "replay"]
                                + (["unsigned", "forged", "flip"] if auth else [])))
    if kind == "bytes":
        return bytes(draw(st.binary(max_size=200)))
    if kind == "field":  # one field set to a value no field accepts
        m = msgpack.unpackb(encode_setpoint(good, SES))
        m[draw(st.sampled_from(sorted(m)))] = draw(st.sampled_from(
            [None, "x", float("nan"), [float("nan")], [1, 2, 3]]))
        body = msgpack.packb(m, use_bin_type=True)
        return auth.sign(body, EP, k) if auth else body
    if kind == "session":
        return encode_setpoint(good, "other", auth)
    if kind == "feedback":
        fb = Feedback("joint", True, False, (0.0, 0.0), (0.0,) * 3, (0.0, 0.0), (0.0, 0.0),
                      (0.0,) * 3, (), k, 0.0, EP)
        return encode_feedback(fb, SES, auth)
    if kind == "replay":
        if k == 0:
            return b""
        return encode_setpoint(genuine(max(0, k - 1)), SES, auth)
    if kind == "unsigned":
        return encode_setpoint(Setpoint("cartesian", (0.0, 0.0, 0.0), True, k + 1, 0.0, EP), SES)
    if kind == "forged":
        other = Authenticator(b"not the key, but 32 bytes long..")
        return encode_setpoint(Setpoint("cartesian", (0.0, 0.0, 0.0), True, k + 1, 0.0, EP), SES,
                               other)
    data = bytearray(encode_setpoint(good, SES, auth))
    data[draw(st.integers(0, len(data) - 1))] ^= 1 << draw(st.integers(0, 7))
    return bytes(data)


@pytest.mark.parametrize("signed", [False, True])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_hostile_set_points_are_counted_and_never_applied(signed: bool, data: Any) -> None:
    """A reference site gets the genuine set-points, a victim the same interleaved with hostile
    ones (malformed; with a key also unsigned, forged and tampered), all through OperatorLink.poll:
    their torques are identical at every tick, every hostile one is rejected with a reason."""
    auth = Authenticator(KEY) if signed else None
    ref, vic = local_site(), local_site()
    lref, zref = link_of(ref, auth)
    lvic, zvic = link_of(vic, auth)
    n_hostile = 0
    for tick in range(400):
        t = tick * 1e-3
        if tick % 20 == 0:
            k = tick // 20
            good = _Sample(_Payload(encode_setpoint(genuine(k), SES, auth)))
            zref.sub.q.append(good)
            for _ in range(data.draw(st.integers(0, 3))):
                zvic.sub.q.append(_Sample(_Payload(_hostile(data.draw, auth, k))))
                n_hostile += 1
            zvic.sub.q.append(good)
            if k > 0 and data.draw(st.booleans()):  # a hostile one after the genuine, too
                zvic.sub.q.append(_Sample(_Payload(_hostile(data.draw, auth, k))))
                n_hostile += 1
        lref.poll(t)
        lvic.poll(t)
        ref.tick(t)
        vic.tick(t)
        assert np.array_equal(ref.tau_ext, vic.tau_ext) and np.array_equal(ref.q, vic.q)
    st_v = lvic.dec.stats
    assert st_v.accepted == lref.dec.stats.accepted == 20
    assert st_v.rejected == n_hostile
    assert set(st_v.rejected_by_reason) <= set(REASONS)
    assert ref.human.applied_ticks > 0  # type: ignore[union-attr]


def test_first_rejection_per_reason_reported_once(capsys: pytest.CaptureFixture[str]) -> None:
    site = local_site()
    link, zs = link_of(site, Authenticator(KEY))
    for i in range(5):
        zs.sub.q.append(_Sample(_Payload(encode_setpoint(genuine(i), SES))))  # unsigned
        zs.sub.q.append(_Sample(_Payload(b"\xc1" * 20)))  # too short: unsigned
    link.poll(0.0)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(line.startswith("teleop-local: rejected a set-point (")
                                 for line in err)
    assert link.summary()["setpoints_rejected"] == 10 and site.human.offered == 0  # type: ignore


def test_feedback_of_a_snapshot() -> None:
    site = local_site()
    link, _ = link_of(site, None)
    hand = site.human
    assert isinstance(hand, OperatorHand)
    # joint mode: F = (Jᵀ)⁺ τ_h, and Jᵀ F = τ_h for planar2 (J has full column rank)
    for k in range(300):
        if k % 20 == 0:
            hand.offer(Setpoint("joint", (0.5, 0.2), True, k), k * 1e-3)
        site.tick(k * 1e-3)
        link.after_tick(k * 1e-3)
    assert link.latest is not None
    fb = link.feedback(link.latest)
    J = site.arm.ee_jacobian(np.array(fb.q))
    assert fb.mode == "joint" and fb.engaged and not fb.stale
    assert np.allclose(J.T @ np.array(fb.force), fb.tau_h, atol=1e-9)
    assert np.linalg.norm(fb.tau_h) > 0.5 and len(fb.target) == 2
    assert np.allclose(fb.x, site.arm.ee_position(np.array(fb.q)))
    assert decode_feedback(encode_feedback(fb, SES), SES) == fb
    # Cartesian: the hand's own F (before Jᵀ)
    for k in range(300, 400):
        if k % 20 == 0:
            hand.offer(Setpoint("cartesian", (0.55, 0.0, -0.35), True, k), k * 1e-3)
        site.tick(k * 1e-3)
        link.after_tick(k * 1e-3)
    fb = link.feedback(link.latest)  # type: ignore[arg-type]
    assert fb.mode == "cartesian" and hand.force is not None
    J = site.arm.ee_jacobian(np.array(fb.q))
    # (τ_h was computed with J at the tick's start, q is the one after it: 1 ms apart)
    assert np.allclose(J.T @ np.array(fb.force), fb.tau_h, rtol=1e-2) and len(fb.target) == 3
    assert np.allclose(fb.force, hand.force)
    # let go: zero force, no target
    hand.offer(Setpoint("cartesian", (), False), 0.4)
    for k in range(400, 400 + link.every):
        site.tick(k * 1e-3)
        link.after_tick(k * 1e-3)
    fb = link.feedback(link.latest)  # type: ignore[arg-type]
    assert not fb.engaged and fb.force == (0.0, 0.0, 0.0) and fb.target == ()
    assert fb.tau_h == (0.0, 0.0)
