"""Two hosts: ``teleop-remote`` in one network namespace and ``teleop-local`` in another,
joined by a veth pair (a private 10.213.x.0/24), with and without ``teleop-netem`` (the proxy
runs on the local's "host"). This is the two-host recipe of the README's "Running the sites
yourself" section::

    remote host:  teleop-remote --listen tcp/0.0.0.0:PORT [--direct]
    local host:   teleop-local  --connect tcp/REMOTE:PORT [--direct]
    (proxy, here on the local host: teleop-netem --connect tcp/REMOTE:PORT --listen
     tcp/LOCAL:PORT2, and the local also --connect tcp/LOCAL:PORT2)

Needs root and ``ip netns`` (skipped otherwise). The namespaces get unique names and are deleted
afterwards, even on failure (their processes are killed first). CLOCK_MONOTONIC is shared by
network namespaces, so the two sites' logs still line up for the tracking figures.

Tracking is checked as in test_loopback: RMS position error within 20 % of the lockstep
simulator's for the same configuration (with the proxy: the scenario's 100 ms; ``--direct``: the
veth's own sub-millisecond delay, simulated as zero delay), final error ≤ 1e-3 rad.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from netem.channel import DirectionSpec
from teleopnet import lockstep
from teleopnet.demo_analysis import analyze
from teleopnet.process import free_tcp_port

from ._analysis import rt_scenario
from .conftest import Procs, unique_session

pytestmark = pytest.mark.integration

SCENARIO = "push-release"
RUN_S = 6.0


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10)


class NetnsPair:
    def __init__(self) -> None:
        tag = f"{os.getpid() % 100000}"
        self.ns = (f"teleop-it-r{tag}", f"teleop-it-l{tag}")
        self.dev = (f"tvr{tag}", f"tvl{tag}")
        sub = f"10.213.{os.getpid() % 250}"
        self.addr = (f"{sub}.1", f"{sub}.2")

    def create(self) -> None:
        for ns in self.ns:
            r = _ip("netns", "add", ns)
            if r.returncode != 0:
                raise RuntimeError(f"ip netns add {ns}: {r.stderr.strip()}")
        steps = [
            ("link", "add", self.dev[0], "netns", self.ns[0], "type", "veth", "peer", "name",
             self.dev[1], "netns", self.ns[1]),
        ]
        for ns, dev, addr in zip(self.ns, self.dev, self.addr, strict=True):
            steps += [("-n", ns, "link", "set", "lo", "up"),
                      ("-n", ns, "addr", "add", f"{addr}/24", "dev", dev),
                      ("-n", ns, "link", "set", dev, "up")]
        for s in steps:
            r = _ip(*s)
            if r.returncode != 0:
                raise RuntimeError(f"ip {' '.join(s)}: {r.stderr.strip()}")
        for ns in self.ns:  # a process can be started inside (mount namespaces allowed)
            r = _ip("netns", "exec", ns, "true")
            if r.returncode != 0:
                raise RuntimeError(f"ip netns exec {ns} true: {r.stderr.strip()}")

    def delete(self) -> None:
        for ns in self.ns:
            r = _ip("netns", "pids", ns)
            for pid in r.stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            _ip("netns", "del", ns)

    def exec_prefix(self, i: int) -> list[str]:
        return ["ip", "netns", "exec", self.ns[i]]


@pytest.fixture
def netns_pair() -> Iterator[NetnsPair]:
    if os.geteuid() != 0:
        pytest.skip("needs root to create network namespaces (ip netns)")
    if shutil.which("ip") is None:
        pytest.skip("the `ip` command (iproute2) is not installed")
    pair = NetnsPair()
    try:
        try:
            pair.create()
        except (RuntimeError, OSError, subprocess.SubprocessError) as e:
            pytest.skip(f"cannot create network namespaces here: {e}")
        yield pair
    finally:
        pair.delete()
        left = [ns for ns in pair.ns if ns in _ip("netns", "list").stdout]
        assert not left, f"network namespaces left behind: {left}"


@pytest.mark.parametrize("via_proxy", [False, True], ids=["direct", "proxy"])
def test_two_hosts_track(netns_pair: NetnsPair, procs: Procs, tmp_path: Path,
                         via_proxy: bool) -> None:
    pair = netns_pair
    session = unique_session("2h")
    port = free_tcp_port()  # free on the host; the remote's namespace has no other listener
    remote_ep = f"tcp/{pair.addr[0]}:{port}"
    common = ["--scenario", SCENARIO, "--session", session]
    site = [*common, "--telemetry-hz", "0"]
    direct = [] if via_proxy else ["--direct"]
    logs = {side: tmp_path / f"{side}.npz" for side in ("local", "remote")}
    gt = tmp_path / "gt.npz"
    procs.start("teleop-remote", "sites.remote",
                [*site, *direct, "--listen", f"tcp/0.0.0.0:{port}", "--log",
                 str(logs["remote"])], prefix=pair.exec_prefix(0))
    to_proxy: list[str] = []
    if via_proxy:
        # the proxy listens too and the local connects to it explicitly: relying on Zenoh's
        # gossip alone to link the local with the proxy failed once in ~6 runs here (the
        # local saw no subscriber of its output for 15 s)
        proxy_ep = f"tcp/{pair.addr[1]}:{free_tcp_port()}"
        procs.start("teleop-netem", "netem.proxy",
                    [*common, "--connect", remote_ep, "--listen", proxy_ep,
                     "--ground-truth", str(gt)], prefix=pair.exec_prefix(1))
        to_proxy = ["--connect", proxy_ep]
    local = procs.start("teleop-local", "sites.local",
                        [*site, *direct, "--connect", remote_ep, *to_proxy, "--wait-peer", "15",
                         "--duration", str(RUN_S), "--log", str(logs["local"])],
                        prefix=pair.exec_prefix(1))
    assert local.popen.wait(RUN_S + 30) == 0, local.stderr_tail()
    codes = procs.stop()
    assert set(codes.values()) == {0}, codes
    sums = {p.name: p.summary for p in procs.procs}
    out = analyze(logs["local"], logs["remote"], gt if via_proxy else None, sums, None,
                  has_channel_energy=False)
    for side in ("local", "remote"):
        s = sums[f"teleop-{side}"]
        assert s is not None and s["fault"] is None and s["received"] > 0.8 * RUN_S * 1000, s

    sc: Any = rt_scenario(SCENARIO)
    if not via_proxy:
        sc = dataclasses.replace(sc, local_to_remote=DirectionSpec(),
                                 remote_to_local=DirectionSpec())
    sim = lockstep.run(sc.with_overrides(duration_s=round(out["overlap_s"], 3))).metrics
    rms, want = out["rms_position_error"], sim["rms_position_error"]
    print(f"two hosts ({'proxy' if via_proxy else 'direct'}): RMS position error {rms:.4f} rad, "
          f"lockstep {want:.4f} rad; final {out['final_position_error']:.2e} rad; "
          f"end-to-end delay p50 "
          f"{out['channel']['local_to_remote'].get('end_to_end_delay_p50_ms')} ms")
    assert abs(rms - want) <= 0.2 * want, (rms, want)
    assert out["final_position_error"] <= 1e-3
