"""The soak's exact per-direction accounting (``teleopnet.soak.channel_accounting``), on the
figures of a real 2-minute soak (load 10) and on variations of them: one packet counted twice or
lost uncounted anywhere makes it inexact."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from teleopnet.soak import channel_accounting

# local_to_remote of a 2-minute soak: 3834 packets never reached the proxy (Zenoh dropped them
# on the loaded host), 73 were in its queue at the stop, 2398 were lost in the remote's ring
CH = {"sent": 97063, "proxy_received": 93229, "dropped": 0, "proxy_released": 93156,
      "delivered": 90758, "rejected": 0}
SENDER = {"sent": 97063, "seq_next": 97063}
RECEIVER = {"received": 90758, "rejected": 0,
            "rx_seq": {"epoch": 1, "first": 0, "newest": 96964, "missing": 6207, "recorded": 90758,
                       "uncounted": 0, "earlier_epochs_missing": 0,
                       "earlier_epochs_recorded": 0}}


def acc(ch: dict[str, Any] = CH, sender: dict[str, Any] = SENDER,
        receiver: dict[str, Any] = RECEIVER) -> dict[str, Any]:
    return channel_accounting(ch, sender, receiver)


def test_a_real_soak_direction_is_exact() -> None:
    a = acc()
    assert a["exact"] and a["consistent"] and a["accounted"] == 97063
    assert (a["before_first"], a["after_newest"]) == (0, 98)
    assert a["lost_on_the_way"] == 6207
    assert (a["not_reaching_proxy"], a["queued_at_proxy_stop"],
            a["released_not_delivered"]) == (3834, 73, 2398)


@pytest.mark.parametrize("where, key, delta", [
    ("rx_seq", "missing", 1), ("rx_seq", "missing", -1), ("rx_seq", "first", 1),
    ("rx_seq", "newest", -1), ("rx_seq", "uncounted", 1), ("ch", "delivered", 1),
    ("receiver", "rejected", 1), ("ch", "sent", 1),
])
def test_one_packet_off_anywhere_is_not_exact(where: str, key: str, delta: int) -> None:
    ch, sender, receiver = copy.deepcopy(CH), copy.deepcopy(SENDER), copy.deepcopy(RECEIVER)
    target = {"rx_seq": receiver["rx_seq"], "ch": ch, "receiver": receiver}[where]
    target[key] += delta
    if (where, key) == ("receiver", "rejected"):
        ch["rejected"] += delta  # the demo's channel figure includes the receiver's
    assert not acc(ch, sender, receiver)["exact"]


def test_rejections_and_duplicates_balance() -> None:
    """10 rejected after the stream checks (recorded), 5 duplicates (uncounted replays), 2 lost
    at the proxy (impairment): still exact, the ring's losses what remains."""
    ch, receiver = copy.deepcopy(CH), copy.deepcopy(RECEIVER)
    ch.update(dropped=2, rejected=15, delivered=90743)
    receiver.update(rejected=15, received=90743)
    receiver["rx_seq"].update(uncounted=5, missing=6212)
    a = acc(ch, SENDER, receiver)
    assert a["exact"] and a["lost_on_the_way"] == 6210


def test_a_restarted_sender_or_a_sent_count_off_its_numbering_is_not_exact() -> None:
    receiver = copy.deepcopy(RECEIVER)
    receiver["rx_seq"]["earlier_epochs_recorded"] = 10
    assert not acc(receiver=receiver)["exact"]
    assert not acc(sender={"sent": 97063, "seq_next": 97064})["exact"]


def test_nothing_received() -> None:
    a = acc(ch={**CH, "delivered": 0}, receiver={"received": 0, "rejected": 0,
                                                 "rx_seq": {"first": None, "newest": None,
                                                            "missing": 0, "uncounted": 0}})
    assert a["exact"] and a["before_first"] == 97063 and a["lost_on_the_way"] is None
