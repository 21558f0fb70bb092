"""``teleop bench soak`` (issue 13, part 2): the demo pair with recording and the dashboard,
watched for slow failures. CI runs the 2-minute case the issue asks for (the 60-minute figures
are in docs/reliability.md), asserting the relations that must hold whatever the length: no fd
growth, a bounded RSS growth after the warm-up, every grid point of each site's tick grid
accounted for, every packet sent accounted for exactly per direction (``sent = before the
receiver's first + delivered + rejected − uncounted + missing + after its newest``, from the
sender's count and the receiver's sequence accounting), the proxy's counters consistent (no
residual below zero), the recordings' size as predicted from their rate."""

from __future__ import annotations

import pytest

from teleopnet.soak import print_soak, run_soak

pytestmark = pytest.mark.integration


def test_soak_two_minute_relations() -> None:
    out = run_soak(2.0, sample_s=3.0, warmup_s=40.0)
    print_soak(out)
    assert out["fault"] is None and set(out["exit_codes"].values()) == {0}, out["exit_codes"]
    assert set(out["processes"]) == {"teleop-remote", "teleop-netem", "teleop-local",
                                     "teleop-dash"}
    for name, p in out["processes"].items():
        # a per-tick leak of 100 bytes would be 8 MB in these 80 s
        assert p["rss_growth_after_warmup_mb"] < 10.0, (name, p)
        assert p["fds_max_after_warmup"] <= p["fds_at_warmup"] + 2, (name, p)
    for side, s in out["sites"].items():
        assert s["ticks_plus_skipped"] == s["grid_points"], (side, s)
    for d, c in out["channel"].items():
        assert c["consistent"], (d, c)
        assert c["first"] is not None and c["seq_next"] == c["sent"], (d, c)
        assert c["accounted"] == c["sent"] and c["exact"], (d, c)  # every packet, once
        assert c["before_first"] >= 0 and c["after_newest"] >= 0, (d, c)
        # push-release drops nothing: what is missing was lost in the receive ring or Zenoh
        assert c["dropped"] == 0 and c["lost_on_the_way"] == c["missing"] >= 0, (d, c)
    for f in ("local.mcap", "remote.mcap", "proxy.mcap"):
        r = out["recording"][f]
        assert r["exists"] and 0.7 <= r["ratio"] <= 1.4, (f, r)
