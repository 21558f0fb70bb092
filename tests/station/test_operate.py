"""Set-points from the page: the handle (Cartesian, engaged while dragging), the sliders (joint,
held until Let go), releasing, the page closing; decoded by the operator's own decoder."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace
from typing import Any

import pytest

from teleopnet.errors import ConfigError
from teleopnet.operator.messages import SetpointDecoder, encode_setpoint
from teleopnet.station.operate import (
    LETGO_REPEATS,
    OperateControls,
    SetpointPublisher,
    check_rate,
)

SESSION = "op-test"


class Sink:
    def __init__(self, n: int) -> None:
        self.dec = SetpointDecoder(SESSION, n)
        self.got: list[Any] = []

    def __call__(self, data: bytes) -> None:
        self.got.append(self.dec.decode(data))


def _pub(n: int = 2) -> tuple[SetpointPublisher, Sink]:
    sink = Sink(n)
    return SetpointPublisher(sink, lambda sp: encode_setpoint(sp, SESSION), n, 50.0), sink


def drain(pub: SetpointPublisher, k: int = 20) -> None:
    for _ in range(k):
        pub.publish_once()


def test_nothing_is_published_before_the_hand_is_on_the_arm() -> None:
    pub, sink = _pub()
    drain(pub)
    assert sink.got == []


def test_a_move_engages_and_a_release_lets_go_a_few_times_then_stops() -> None:
    pub, sink = _pub()
    pub.move("joint", [0.1, 0.2])
    drain(pub, 3)
    assert [(s.mode, s.target, s.engaged) for s in sink.got] == [("joint", (0.1, 0.2), True)] * 3
    assert [s.seq for s in sink.got] == [0, 1, 2]  # one sender epoch, +1 per message
    assert pub.release()
    drain(pub)
    tail = sink.got[3:]
    assert len(tail) == LETGO_REPEATS and not any(s.engaged for s in tail)
    assert sink.dec.stats.accepted == 3 + LETGO_REPEATS


def test_malformed_targets_are_never_published() -> None:
    pub, sink = _pub()
    for mode, target in (("joint", [0.1]), ("joint", [math.nan, 0.0]), ("cartesian", [0.1, 0]),
                         ("polar", [0.1, 0.2])):
        pub.move(mode, target)
    drain(pub)
    assert sink.got == []


def test_release_by_another_client_does_not_let_go() -> None:
    pub, sink = _pub()
    pub.move("cartesian", [0.5, 0.0, 0.1], owner=1)
    assert not pub.release(owner=2)
    drain(pub, 2)
    assert all(s.engaged for s in sink.got)
    assert pub.release(owner=1)


def test_the_thread_publishes_while_engaged() -> None:
    pub, sink = _pub()
    pub.start()
    try:
        pub.move("joint", [0.3, 0.1])
        end = time.monotonic() + 10
        while len(sink.got) < 5 and time.monotonic() < end:
            time.sleep(0.01)
        assert len(sink.got) >= 5 and all(s.engaged for s in sink.got)
    finally:
        pub.stop()
    assert not sink.got[-1].engaged  # stop() lets go first


def test_rate_outside_30_to_100_hz_is_refused() -> None:
    for bad in (10.0, 500.0, math.inf):
        with pytest.raises(ConfigError, match="between 30 and 100"):
            check_rate(bad)


def _controls(server: Any) -> tuple[OperateControls, Sink]:
    pub, sink = _pub()
    return OperateControls(server, pub, [(-3.0, 3.0), (-3.0, 3.0)]), sink


def test_dragging_the_handle_publishes_cartesian_and_releasing_lets_go(server: Any) -> None:
    c, sink = _controls(server)
    h = c.handle

    def ev(phase: str, pos: tuple[float, float, float]) -> Any:
        h.position = pos
        return SimpleNamespace(client_id=7, client=object(), target=h, phase=phase)

    c._on_handle(ev("start", (0.5, 0.0, 0.0)))
    c._on_handle(ev("update", (0.55, 0.0, -0.1)))
    c.pub.publish_once()
    last = sink.got[-1]
    assert last.mode == "cartesian" and last.engaged
    assert last.target == pytest.approx((0.55, 0.0, -0.1))
    c._on_handle(ev("end", (0.55, 0.0, -0.1)))
    drain(c.pub)
    assert not sink.got[-1].engaged
    assert c.pub.state()[2] is False


def test_a_slider_moved_by_a_person_publishes_joint_targets(server: Any) -> None:
    c, sink = _controls(server)
    c.sliders[0].value = 0.7  # set by the server (follow): no client, not a person
    drain(c.pub)
    assert sink.got == []
    c._on_slider(SimpleNamespace(client=object(), client_id=3, target=c.sliders[0]))
    c.pub.publish_once()
    assert sink.got[-1].mode == "joint" and sink.got[-1].engaged
    assert sink.got[-1].target == pytest.approx((0.7, 0.0))
    # the hand holds the posture: following the arm does not overwrite the sliders now
    c.follow([0.1, 0.1], None)
    assert c.sliders[0].value == pytest.approx(0.7)
    c.letgo.value = True  # the Let go button
    for cb in c.letgo._impl.update_cb:
        cb(SimpleNamespace(client=object(), client_id=3, target=c.letgo))
    drain(c.pub)
    assert not sink.got[-1].engaged


def test_closing_the_page_lets_go(server: Any) -> None:
    c, sink = _controls(server)
    c._on_slider(SimpleNamespace(client=object(), client_id=9, target=c.sliders[1]))
    c._on_disconnect(SimpleNamespace(client_id=8))  # another page: still engaged
    assert c.pub.state()[2]
    c._on_disconnect(SimpleNamespace(client_id=9))
    drain(c.pub)
    assert sink.got and not sink.got[-1].engaged
