"""Recording a real-time loopback run (``teleop demo --record DIR``): every channel with its
schema, one per-tick message per tick the loop ran, a site killed with SIGKILL leaves a file
readable up to its last flush, and ``teleop report`` on the run agrees with its summary.

Tolerances: the report's position errors come from the per-tick recording, the demo's from its
100 Hz decimated logs; both line the two sites up on their clock origins, so the RMS agrees
within 5 % (+1e-4 rad) and the final error within 1e-3 rad + 20 %. The Ṫ estimate's RMS error
(both directions) agrees with the demo's per-direction figures within 25 % (+0.005): the report
takes the truth from the proxy's recorded delays, the demo from the delay model, and both are
dominated by the same stalls on a loaded machine.
"""

from __future__ import annotations

import itertools
import json
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from teleopnet import channels
from teleopnet.cli import main
from teleopnet.loop_gap import LoopGap
from teleopnet.process import free_tcp_port
from teleopnet.recording.reader import read_recording
from teleopnet.report import FIGURES

from .conftest import unique_session

pytestmark = pytest.mark.integration

DURATION_S = 5.0


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from teleopnet.demo import run_demo
    from teleopnet.demo_supervise import DemoOptions

    d = tmp_path_factory.mktemp("rec")
    o = DemoOptions(scenario="push-release", duration_s=DURATION_S,
                    session=unique_session("rec"), record_dir=str(d / "run"))
    res = run_demo(o)
    assert res.exit_codes == {"teleop-local": 0, "teleop-netem": 0, "teleop-remote": 0}
    return d / "run", res.summary


def test_every_channel_with_its_schema_and_one_message_per_tick(recorded: Any) -> None:
    run, summary = recorded
    expect = {"local": {"/local/tick": "tick", "/local/telemetry": "telemetry"},
              "remote": {"/remote/tick": "tick", "/remote/telemetry": "telemetry"},
              "proxy": {"/proxy/packet": "packet", "/proxy/telemetry": "proxy_telemetry"}}
    for name, topics in expect.items():
        with (run / f"{name}.mcap").open("rb") as f:
            summ = make_reader(f).get_summary()
        assert summ is not None and summ.statistics is not None
        by_topic = {c.topic: c for c in summ.channels.values()}
        assert set(by_topic) == set(topics), name
        for t, kind in topics.items():
            sch = summ.schemas[by_topic[t].schema_id]
            assert sch.encoding == "jsonschema" and by_topic[t].message_encoding == "json"
            assert sch.name == channels.SCHEMAS[kind][0]
            assert json.loads(sch.data) == channels.SCHEMAS[kind][1]
            assert summ.statistics.channel_message_counts[by_topic[t].id] > 0, t
        rec = read_recording(run / f"{name}.mcap")
        assert rec.complete and rec.summary is not None
        if name == "proxy":
            n_pk = len(rec.topic("/proxy/packet"))
            sent = sum(v["sent"] for v in rec.summary["directions"].values())
            assert n_pk == sent
            continue
        site = summary["sites"][name]
        ticks = rec.topic(f"/{name}/tick")
        # one message per tick run: exactly the loop's count (no queue drop at 1 kHz)
        assert len(ticks) == site["ticks"] == rec.summary["ticks"]
        # and the ticks run cover the run's time but for the ticks skipped after stalls
        span = round(ticks[-1]["t_s"] * 1000) + 1
        assert span - len(ticks) == rec.summary["skipped_ticks"]
        assert rec.summary["skipped_ticks"] <= rec.summary["late_ticks"] * 100
        ts = [m["t_s"] for m in ticks]
        assert all(b > a for a, b in itertools.pairwise(ts))
        tel = rec.topic(f"/{name}/telemetry")
        rate = len(tel) / (ts[-1] - ts[0])
        # ~40 Hz, decimated: a snapshot a period of the ticks run (a stalled loop posts fewer;
        # the share of its grid it ran is this machine's, in the same run)
        ran = len(ticks) / span
        assert 20 * ran <= rate <= 45, (rate, ran)
        wakes = site["recorder"]["writer_wakes"]  # the writer worked in the loop's idle gaps
        assert wakes["in_gap"] > 0 and LoopGap.share_in_gap(wakes) >= 0.8, wakes


def test_report_on_the_recording_agrees_with_the_run_summary(recorded: Any,
                                                             tmp_path: Path) -> None:
    run, summary = recorded
    out = tmp_path / "rep"
    files = [str(run / f"{n}.mcap") for n in ("local", "remote", "proxy")]
    assert main(["report", *files, "--out", str(out)]) == 0
    for name in FIGURES:
        assert (out / f"{name}.png").stat().st_size > 5000
    m = json.loads((out / "metrics.json").read_text())
    assert m["rms_position_error"] == pytest.approx(summary["rms_position_error"], rel=0.05,
                                                    abs=1e-4)
    assert m["final_position_error"] == pytest.approx(summary["final_position_error"],
                                                      rel=0.2, abs=1e-3)
    for side in ("local", "remote"):
        assert m["sites"][side]["ticks"] == summary["sites"][side]["ticks"]
        assert m["sites"][side]["late_ticks"] == summary["sites"][side]["late_ticks"]
    for direction, ch in summary["channel"].items():
        # the proxy forwards part of what was sent (it starts after the remote, stops first)
        # and the receiver accepts what the proxy forwarded while it ran
        pk = m["packets"][direction]
        assert ch["delivered"] <= pk["delivered"] <= pk["sent"] <= ch["sent"]
    # Ṫ: the report scores both directions against the proxy's recorded delays, the demo each
    # direction against the delay model; both sample the estimate after the first packet + 1 s
    demo = [ch["tdot_rms_error"] for ch in summary["channel"].values()]
    want = float(np.sqrt(np.mean(np.square(demo))))
    assert m["tdot_rms_error"] == pytest.approx(want, rel=0.25, abs=0.005)


def test_sigkill_leaves_a_file_readable_up_to_its_last_flush(procs: Any,
                                                              tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    port = free_tcp_port()
    p = procs.start("teleop-remote", "sites.remote",
                    ["--direct", "--session", unique_session("kill"), "--listen",
                     f"tcp/127.0.0.1:{port}", "--record", str(path)])
    t_end = time.monotonic() + 20
    n = 0
    while time.monotonic() < t_end:  # until at least ~1 s of ticks reached the disk
        time.sleep(0.2)
        try:
            n = len(read_recording(path).topic("/remote/tick"))
        except Exception:
            n = 0
        if n >= 1000:
            break
    assert n >= 1000
    p.signal(signal.SIGKILL)
    p.popen.wait(10)
    rec = read_recording(path)
    assert not rec.complete  # no summary section: the process never closed it
    ticks = rec.topic("/remote/tick")
    assert len(ticks) >= n
    ts = [m["t_s"] for m in ticks]
    assert all(b > a for a, b in itertools.pairwise(ts))
    assert rec.run["side"] == "remote" and "t0_unix_ns" in rec.run
    out = tmp_path / "rep"  # and the report reads it
    assert main(["report", str(path), "--out", str(out)]) == 0
    assert (out / "positions.png").stat().st_size > 5000
