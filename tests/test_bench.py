"""``teleop bench sim --json`` prints one JSON object with a row per (arm, controller) and the
issue-10 target beside each real-time factor; the bare baselines' packet codec."""

from __future__ import annotations

import json
import subprocess
import sys

from teleopnet.bench_baselines import PACKET, unpack_probe


def test_bench_sim_json_prints_one_json_object() -> None:
    r = subprocess.run([sys.executable, "-m", "teleopnet.cli", "bench", "sim", "--duration",
                        "0.2", "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)  # the whole of stdout: no table
    rows = {(x["arm"], x["controller"]): x for x in out["rows"]}
    assert set(rows) == {(a, c) for a in ("planar2", "sample6")
                         for c in ("pd+d", "scattering-tracking-vtd")}
    for (arm, _), x in rows.items():
        assert x["realtime_factor_median"] >= x["realtime_factor_min"] > 0
        assert x["cpu_realtime_factor_median"] > 0
        assert x["target"] == {"planar2": 30.0, "sample6": 15.0}[arm]
        assert x["met"] == (x["realtime_factor_median"] >= x["target"])
    assert out["duration_s"] == 0.2 and "loadavg_1min_before" in out


def test_bare_exchange_packet_is_teleop_sized_and_round_trips() -> None:
    data = PACKET.pack(12345, 6.789)
    assert len(data) == 60  # a teleop packet of two 2-vectors is ~60-70 bytes of msgpack
    assert unpack_probe(data) == (12345, 6.789)
