"""``teleop demo``: remote, proxy and local on loopback, a progress display, and a summary.

The demo starts ``teleop-remote`` listening on a Zenoh endpoint (a free TCP port on 127.0.0.1
unless ``--listen`` is given; printed, so other peers — a dashboard, a recorder, a test — can
join with ``--connect``), then ``teleop-netem`` and ``teleop-local`` connected to it (Zenoh's
gossip meshes the three peers; no ``zenohd``). Each is a subprocess (``python -m ...``) whose
``READY`` line the demo waits for. It runs ``--duration`` seconds (default: until Ctrl-C), then
stops everything (SIGINT; SIGTERM, then SIGKILL after timeouts) and prints a summary computed
from what the processes wrote on exit: each site's decimated log (``--log``), the proxy's
per-packet ground truth and the exit summaries. The sites exchange nothing but their control
packets; the figures that need both sides (position error, channel energy) line up the two logs
on ``CLOCK_MONOTONIC``, which is shared by the processes of one host.

Summary (``--json``: one JSON object):

- ``sites.<side>``: ``ticks``, ``late_ticks`` (> 1 ms late), ``skipped_ticks``,
  ``period_jitter_p50_us``/``p99_us``/``max_us``, ``cpu_percent`` and more;
- ``channel.<direction>``: ``sent`` (by the sender), ``delivered`` (accepted by the receiver),
  ``dropped`` (by the impairment), ``rejected`` (failed validation, proxy + receiver),
  ``one_way_delay_p50_ms``/``p99_ms`` (sender tick → proxy release, from the proxy's ground
  truth), ``end_to_end_delay_p50_ms`` (sender tick → receiver's loop), ``tdot_rms_error`` (the
  receiver's online Ṫ estimate, logged at 100 Hz, against the imposed delay model's Ṫ at the
  receiver time, after 1 s);
- ``final_position_error`` (max ``|q_l − q_r|`` over the last second), ``rms_position_error``,
  ``channel_energy_min`` (wave laws), as the lockstep simulator computes them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.errors import ConfigError, TeleopError
from teleopnet.metrics import align_on_local, tracking_metrics
from teleopnet.process import (
    Proc,
    add_safety_arguments,
    connectable,
    die_with_parent,
    free_tcp_port,
    stop_all,
)

__all__ = ["DemoOptions", "add_parser", "analyze", "cmd_demo", "run_demo"]

WARMUP_S = 1.0  # Ṫ errors are scored after the first packet + this


# -- processes ------------------------------------------------------------------------------

# -- the demo's private folder ---------------------------------------------------------------
#
# Without --log-dir the sites' logs and the proxy's ground truth go to a ``teleop-demo-*`` folder
# in the temp directory, removed when the demo ends (also on SIGINT, SIGTERM, SIGHUP). A demo
# killed with SIGKILL cannot remove it: its children get SIGTERM (PR_SET_PDEATHSIG) and stop, and
# the folder is removed by the next ``teleop demo``. Which folders are stale is told by a lock,
# not by a pid (pids are reused): the demo holds an exclusive ``flock`` on ``.lock`` in its folder
# and passes that descriptor to its children, so the lock is free only once the demo *and* every
# child that could still write there are gone.

TMP_PREFIX = "teleop-demo-"
_LOCK = ".lock"
_UNLOCKED_GRACE_S = 60.0  # a folder without .lock younger than this may be starting up


class DemoTmp:
    """The demo's private temp folder, locked while the demo (or a child) runs."""

    def __init__(self) -> None:
        import fcntl
        import os

        self.path = Path(tempfile.mkdtemp(prefix=TMP_PREFIX))
        self.lock_fd = os.open(self.path / _LOCK, os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(self.lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def cleanup(self) -> None:
        import os
        import shutil

        shutil.rmtree(self.path, ignore_errors=True)
        if self.lock_fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self.lock_fd)
            self.lock_fd = -1


def clean_stale_tmp(root: Path | None = None) -> list[Path]:
    """Remove the ``teleop-demo-*`` folders of this user whose demo and children are gone
    (their lock is free); returns what was removed."""
    import fcntl
    import os
    import shutil

    removed: list[Path] = []
    base = root if root is not None else Path(tempfile.gettempdir())
    for d in base.glob(f"{TMP_PREFIX}*"):
        try:
            st = d.lstat()
            if not d.is_dir() or d.is_symlink() or st.st_uid != os.getuid():
                continue
            try:
                fd = os.open(d / _LOCK, os.O_RDWR)
            except FileNotFoundError:  # made by an older version, or being made right now
                if time.time() - st.st_mtime < _UNLOCKED_GRACE_S:
                    continue
                shutil.rmtree(d, ignore_errors=True)
                removed.append(d)
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue  # a running demo (or its children)
            finally:
                os.close(fd)
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
        except OSError:
            continue
    return removed


def _check_out_dir(path: str, flag: str) -> Path:
    """``path`` exists as a directory or can be made: else a one-line ConfigError (nothing is
    created here)."""
    from teleopnet.argtypes import check_output_dir

    return check_output_dir(path, flag)


# -- the demo -------------------------------------------------------------------------------

@dataclass
class DemoOptions:
    scenario: str = "push-release"
    controller: str | None = None
    arm: str | None = None
    duration_s: float | None = None
    session: str = "demo"
    listen: list[str] = field(default_factory=list)
    connect: list[str] = field(default_factory=list)
    zenoh_config: str | None = None
    delay_ms: float | None = None
    jitter_ms: float | None = None
    loss: float | None = None
    seed: int | None = None
    rate_hz: float | None = None
    sched_fifo: bool = False
    log_dir: str | None = None
    record_dir: str | None = None  # --record DIR: local.mcap, remote.mcap, proxy.mcap there
    key_file: str | None = None  # both sites sign and verify (the proxy forwards untouched)
    tdpa: bool = False
    wave_loss: str | None = None
    site_args: list[str] = field(default_factory=list)
    #: the sites' --log and the proxy's --ground-truth (kept in memory, written at exit: the
    #: summary's delays, Ṫ and tracking figures); off for long runs (teleop bench soak), where
    #: they grow by ~90 MB/h per site and ~360 MB/h in the proxy
    analysis_logs: bool = True


@dataclass
class DemoResult:
    summary: dict[str, Any]
    exit_codes: dict[str, int]
    endpoint: str
    log_dir: Path
    fault: str | None = None  # a process stopped on its own during the run (exit status 1)


def _common_args(o: DemoOptions) -> list[str]:
    a = ["--scenario", o.scenario, "--session", o.session]
    if o.zenoh_config:
        a += ["--zenoh-config", o.zenoh_config]
    return a


def _site_args(o: DemoOptions) -> list[str]:
    a: list[str] = []
    if o.controller:
        a += ["--controller", o.controller]
    if o.arm:
        a += ["--arm", o.arm]
    if o.rate_hz:
        a += ["--rate-hz", repr(o.rate_hz)]
    if o.sched_fifo:
        a += ["--sched-fifo"]
    if o.key_file:
        a += ["--key-file", o.key_file]
    if o.tdpa:
        a += ["--tdpa"]
    if o.wave_loss:
        a += ["--wave-loss", o.wave_loss]
    return a + list(o.site_args)


def proxy_args(o: DemoOptions) -> list[str]:
    a: list[str] = ["--key-file", o.key_file] if o.key_file else []
    for flag, v in (("--delay-ms", o.delay_ms), ("--jitter-ms", o.jitter_ms),
                    ("--loss", o.loss), ("--seed", o.seed)):
        if v is not None:
            a += [flag, repr(v)]
    if o.sched_fifo:  # the proxy's release thread too
        a += ["--sched-fifo"]
    return a


def validate(o: DemoOptions) -> tuple[Any, Any, dict[str, Any]]:
    """Load the scenario, law and impairment specs here, so a bad value is one line before
    any process starts. Returns (scenario, law, specs by direction)."""
    from teleopnet.arm import Arm
    from teleopnet.laws import get_law
    from teleopnet.netem_cli import build_parser as proxy_parser
    from teleopnet.netem_cli import direction_specs
    from teleopnet.scenario import load_scenario
    from teleopnet.transport import check_endpoint, check_session_name

    check_session_name(o.session)
    if o.key_file:
        from teleopnet.auth import key_file_warning, load_key

        load_key(o.key_file)  # a missing or empty key: one line before anything starts
        if kw := key_file_warning(o.key_file):  # the sites warn on stderr, which we keep
            print(f"teleop demo: warning: {kw}", file=sys.stderr)
    for e in o.listen:
        check_endpoint(e, "--listen")
    for e in o.connect:
        check_endpoint(e, "--connect")
    from teleopnet.transport import zenoh_config

    zenoh_config(o.listen, o.connect, o.zenoh_config)  # a missing or unparsable file: one line
    for d, flag in ((o.log_dir, "--log-dir"), (o.record_dir, "--record")):
        if d:
            _check_out_dir(d, flag)
    sc = load_scenario(o.scenario)
    law = get_law(o.controller or sc.controller)
    if o.arm:
        Arm.load(o.arm)
    if o.rate_hz is not None:
        sc = sc.with_overrides(rate_hz=o.rate_hz)
    pargs = proxy_parser().parse_args(_common_args(o) + proxy_args(o))
    specs, _, _ = direction_specs(pargs)
    return sc, law, specs


def run_demo(o: DemoOptions, on_tick: Callable[[float, list[Proc]], bool] | None = None,
             on_endpoint: Callable[[str], None] | None = None) -> DemoResult:
    """Start remote, proxy and local; run; stop; analyse. ``on_tick(elapsed_s, procs)`` is
    called ~5 times a second and returns False to stop early."""
    sc, law, specs = validate(o)
    clean_stale_tmp()  # the folders of demos killed with SIGKILL
    from teleopnet.argtypes import make_output_dir

    rec_dir = make_output_dir(o.record_dir, "--record") if o.record_dir else None
    tmp: DemoTmp | None = None
    if o.log_dir:
        log_dir = make_output_dir(o.log_dir, "--log-dir")
    else:
        tmp = DemoTmp()
        log_dir = tmp.path
    try:
        return _run_demo(o, sc, law, specs, log_dir, rec_dir,
                         () if tmp is None else (tmp.lock_fd,), on_tick, on_endpoint)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _run_demo(o: DemoOptions, sc: Any, law: Any, specs: Any, log_dir: Path,
              rec_dir: Path | None, fds: Sequence[int],
              on_tick: Callable[[float, list[Proc]], bool] | None,
              on_endpoint: Callable[[str], None] | None) -> DemoResult:
    py = [sys.executable, "-m"]
    paths = {k: log_dir / f"{k}.npz" for k in ("local", "remote", "ground_truth")}

    def log(name: str, flag: str) -> list[str]:  # the in-memory logs the summary is made of
        return [flag, str(paths[name])] if o.analysis_logs else []

    def rec(side: str) -> list[str]:
        return ["--record", str(rec_dir / f"{side}.mcap")] if rec_dir is not None else []
    procs: list[Proc] = []
    codes: dict[str, int] = {}
    fault: str | None = None
    try:
        endpoint = ""
        for attempt in range(3):
            endpoint = o.listen[0] if o.listen else f"tcp/127.0.0.1:{free_tcp_port()}"
            flags = [x for e in (o.listen or [endpoint]) for x in ("--listen", e)]
            flags += [x for e in o.connect for x in ("--connect", e)]
            remote = Proc("teleop-remote",
                          [*py, "sites.remote", *_common_args(o), *flags, *_site_args(o),
                           *log("remote", "--log"), *rec("remote")],
                          log_dir / "remote.stderr", pass_fds=fds)
            try:
                remote.wait_ready()
            except TeleopError:
                remote.stop()
                if o.listen or attempt == 2 or "in use" not in remote.stderr_tail():
                    raise
                continue  # the free port was taken meanwhile: pick another
            procs.append(remote)
            break
        if on_endpoint:
            on_endpoint(endpoint)
        ep = connectable(endpoint)
        # the proxy also listens, on the remote endpoint's protocol (tcp, or tls with the
        # config's certificates; user/password auth covers every link), and the local connects
        # to both: Zenoh's gossip alone once left the local and the proxy unlinked for 15 s
        # (tests/integration)
        to_proxy: list[str] = []
        proto = ep.partition("/")[0]
        if proto in ("tcp", "tls"):
            proxy_ep = f"{proto}/127.0.0.1:{free_tcp_port()}"
            to_proxy = ["--connect", proxy_ep]
        proxy = Proc("teleop-netem",
                     [*py, "netem.proxy", *_common_args(o), "--connect", ep,
                      *(["--listen", to_proxy[1]] if to_proxy else []), *proxy_args(o),
                      *log("ground_truth", "--ground-truth"), *rec("proxy")],
                     log_dir / "proxy.stderr", pass_fds=fds)
        procs.append(proxy)
        proxy.wait_ready()
        local = Proc("teleop-local",
                     [*py, "sites.local", *_common_args(o), "--connect", ep, *to_proxy,
                      *_site_args(o), "--wait-peer", "15", *log("local", "--log"),
                      *rec("local")],
                     log_dir / "local.stderr", pass_fds=fds)
        procs.append(local)
        local.wait_ready()
        t0 = time.monotonic()
        while True:
            el = time.monotonic() - t0
            if o.duration_s is not None and el >= o.duration_s:
                break
            dead = [p for p in procs if not p.alive()]
            if dead:  # a fault, not bad input: the summary of the others, then exit status 1
                fault = (f"{dead[0].name} stopped with status {dead[0].popen.returncode} during "
                         f"the run: {dead[0].stderr_tail()}")
                break
            if on_tick is not None and not on_tick(el, procs):
                break
            time.sleep(0.2)
    finally:
        # stop the local first (the human), then the others
        codes = stop_all(list(reversed(procs)))
    summary = analyze(paths["local"], paths["remote"], paths["ground_truth"],
                      {p.name: p.summary for p in procs}, specs, law.has_channel_energy())
    summary.update(scenario=sc.name, controller=law.name, session=o.session, endpoint=endpoint,
                   exit_codes=codes, fault=fault)
    return DemoResult(summary, codes, endpoint, log_dir, fault)


# -- analysis -------------------------------------------------------------------------------

def _load(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    with np.load(path) as f:
        d = {k: f[k] for k in f.files}
    d["meta"] = json.loads(str(d["meta"]))
    return d


def _pct(x: np.ndarray, p: float, scale: float = 1.0) -> float | None:
    return float(np.percentile(x, p) * scale) if x.size else None


SITE_KEYS = ("ticks", "late_ticks", "skipped_ticks", "stalls", "period_jitter_p50_us",
             "period_jitter_p99_us", "period_jitter_p999_us", "period_jitter_max_us",
             "lateness_p50_us", "lateness_p99_us", "lateness_max_us", "tick_busy_p50_us",
             "tick_busy_p99_us", "cpu_percent", "sent", "seq_next",
             "received", "rejected", "rejected_by_reason", "rx_seq", "ignored_old",
             "waves_lost_ticks", "waves_scaled_ticks", "wave_loss", "wave_loss_source",
             "sched_fifo", "fault", "coupled", "t0_mono_ns", "last_deadline_ns", "rate_hz",
             "telemetry", "recorder", "operator")


def analyze(local_log: Path, remote_log: Path, ground_truth: Path | None,
            summaries: dict[str, dict[str, Any] | None], specs: dict[str, Any] | None,
            has_channel_energy: bool) -> dict[str, Any]:
    """The demo's summary from the sites' logs, the proxy's ground truth and the exit lines."""
    logs = {"local": _load(local_log), "remote": _load(remote_log)}
    gt = _load(ground_truth) if ground_truth is not None else None
    sums = {"local": summaries.get("teleop-local"), "remote": summaries.get("teleop-remote")}
    psum = summaries.get("teleop-netem")
    out: dict[str, Any] = {"sites": {}, "channel": {}}
    for side in ("local", "remote"):
        s = sums[side] or {}
        out["sites"][side] = {k: s.get(k) for k in SITE_KEYS}
    if psum:
        dirs = psum.get("directions", {})
        out["proxy"] = {
            "cpu_percent": psum.get("cpu_percent"),
            **{f"{d}_release_error_{q}_us": dirs.get(d, {}).get(f"release_error_{q}_us")
               for d in ("local_to_remote", "remote_to_local") for q in ("p50", "p99", "max")},
        }
    t0 = {side: (lg["meta"]["t0_mono_ns"] / 1e9 if lg else None) for side, lg in logs.items()}
    for src, dst in (("local", "remote"), ("remote", "local")):
        name = f"{src}_to_{dst}"
        ssum, dsum = sums[src] or {}, sums[dst] or {}
        pd = (psum or {}).get("directions", {}).get(name, {})
        ch: dict[str, Any] = {
            "sent": ssum.get("sent"),
            "delivered": dsum.get("received"),
            "dropped": pd.get("dropped"),
            "duplicated": pd.get("duplicated"),
            "rejected": (dsum.get("rejected") or 0) + (pd.get("rejected") or 0),
            "proxy_received": pd.get("sent"),
            "proxy_released": pd.get("delivered"),
        }
        if ch["proxy_received"]:
            ch["loss_rate"] = (ch["dropped"] or 0) / ch["proxy_received"]
        if gt is not None and t0[src] is not None:
            rel = gt[f"{name}_release_actual"]
            ok = ~gt[f"{name}_dropped"] & np.isfinite(rel)
            owd = rel[ok] - (t0[src] + gt[f"{name}_t_send"][ok])
            imposed = rel[ok] - gt[f"{name}_arrival"][ok]
            ch.update(one_way_delay_p50_ms=_pct(owd, 50, 1e3),
                      one_way_delay_p99_ms=_pct(owd, 99, 1e3),
                      one_way_delay_mean_ms=float(owd.mean() * 1e3) if owd.size else None,
                      imposed_delay_mean_ms=float(imposed.mean() * 1e3) if imposed.size else None,
                      sender_to_proxy_p50_ms=_pct(gt[f"{name}_arrival"][ok]
                                                  - (t0[src] + gt[f"{name}_t_send"][ok]), 50, 1e3),
                      release_error_p50_us=_pct(rel[ok] - gt[f"{name}_release_scheduled"][ok],
                                                50, 1e6),
                      release_error_p99_us=_pct(rel[ok] - gt[f"{name}_release_scheduled"][ok],
                                                99, 1e6))
        rl, t_src, t_dst = logs[dst], t0[src], t0[dst]
        if rl is not None and t_src is not None and t_dst is not None:
            e2e = (t_dst + rl["rx_t_recv"]) - (t_src + rl["rx_t_send"])
            ch["end_to_end_delay_p50_ms"] = _pct(e2e, 50, 1e3)
            ch["end_to_end_delay_p99_ms"] = _pct(e2e, 99, 1e3)
            ch["tdot_rms_error"] = _tdot_error(rl, t_dst, t_src,
                                               specs.get(name) if specs else None)
        out["channel"][name] = ch
    out.update(_tracking(logs, t0, has_channel_energy))
    out["has_channel_energy"] = has_channel_energy  # a wave law (its channel holds energy)
    return out


def _tdot_error(rl: dict[str, Any], t0_dst: float, t0_src: float, spec: Any) -> float | None:
    """RMS of the receiver's Ṫ estimate against the delay model's Ṫ at the receiver time (in
    the sender's clock, the model's time axis), after the first packet + WARMUP_S."""
    if spec is None or rl["t"].size == 0:
        return None
    got = np.isfinite(rl["peer_t"])
    if not got.any():
        return None
    t_first = rl["t"][np.argmax(got)]
    idx = np.nonzero(rl["t"] >= t_first + WARMUP_S)[0]
    if idx.size == 0:
        return None
    t_recv_in_sender = t0_dst + rl["t"][idx] - t0_src
    truth = np.array([spec.delay.tdot_true(float(t)) for t in t_recv_in_sender])
    return float(np.sqrt(np.mean((rl["tdot"][idx] - truth) ** 2)))


def _tracking(logs: dict[str, Any], t0: dict[str, float | None], has_E: bool) -> dict[str, Any]:
    loc, rem = logs["local"], logs["remote"]
    res: dict[str, Any] = {"final_position_error": None, "rms_position_error": None,
                           "channel_energy_min": None, "overlap_s": None}
    if loc is None or rem is None or loc["t"].size < 2 or rem["t"].size < 2:
        return res
    assert t0["local"] is not None and t0["remote"] is not None
    al = align_on_local(t0["local"] + loc["t"], t0["remote"] + rem["t"], q=rem["q"],
                        E_port=rem["E_port"])
    if al is None:
        return res
    m, ts, r = al
    E = None
    if has_E:
        E_l, E_r = loc["E_port"][m], r["E_port"]
        E = (E_l - E_l[0]) - (E_r - E_r[0])
    res.update(tracking_metrics(ts, loc["q"][m], r["q"], E=E))
    return res


# -- command line ---------------------------------------------------------------------------

def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``teleop demo`` on the ``teleop`` command's subparsers."""
    from teleopnet.argtypes import nonneg_float, rate_hz, run_seconds, tcp_port

    d = subparsers.add_parser(
        "demo", help="run remote, proxy and local on loopback and print a summary",
        description="Start teleop-remote, teleop-netem and teleop-local on this host over Zenoh "
                    "(no zenohd), run, stop cleanly and print a summary.")
    d.add_argument("--scenario",
                   help="shipped scenario name or .toml path (default: push-release; with "
                        "--view: operate)")
    d.add_argument("--controller", help="control law (see `teleop controllers`)")
    d.add_argument("--arm", help="arm for both sides: planar2, sample6 or a .urdf path")
    d.add_argument("--duration", type=run_seconds, metavar="S",
                   help="seconds to run (default: until Ctrl-C)")
    d.add_argument("--session", default="demo", help="session name (default: demo)")
    d.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint the remote listens on, for other peers to join (default: a "
                        "free port on tcp/127.0.0.1)")
    d.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="also connect to this Zenoh peer or router (repeatable)")
    d.add_argument("--zenoh-config", metavar="FILE.json5", help="Zenoh configuration file for all "
                                                                "three processes")
    d.add_argument("--delay-ms", type=nonneg_float, help="override the scenario's delay (both "
                                                         "directions)")
    d.add_argument("--jitter-ms", type=nonneg_float, help="uniform jitter with --delay-ms")
    d.add_argument("--loss", type=nonneg_float, metavar="P", help="Bernoulli loss (both "
                                                                 "directions)")
    d.add_argument("--seed", type=int, help="impairment seed")
    d.add_argument("--rate-hz", type=rate_hz, help="control rate of both sites")
    d.add_argument("--sched-fifo", action="store_true", help="sites' loops under SCHED_FIFO")
    d.add_argument("--log-dir", metavar="DIR", help="keep the logs and ground truth there")
    d.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    d.add_argument("--record", metavar="DIR",
                   help="record the three processes to DIR/local.mcap, remote.mcap, proxy.mcap "
                        "(see teleop report)")
    add_safety_arguments(d)  # --key-file, --tdpa, --wave-loss: passed to both sites
    d.add_argument("--no-dash", action="store_true",
                   help="no live dashboard (default: teleop dash runs while the demo does, "
                        "when stdout is a terminal)")
    d.add_argument("--view", action="store_true",
                   help="also start the operator station (teleop view) and print its URL; "
                        "runs until Ctrl-C unless --duration is given")
    d.add_argument("--view-port", type=tcp_port, default=None, metavar="PORT",
                   help="port of the station's page with --view; in use: an error (default: "
                        "8080, or the next free one when 8080 is taken; 0: any free)")
    d.set_defaults(func=cmd_demo)
    return d


def cmd_demo(args: argparse.Namespace) -> int:
    """Run the demo from parsed arguments; 0 if every process exited cleanly."""
    if args.seed is not None and args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: must be >= 0")
    if args.scenario is None:  # the station's scenario is one whose hand is the operator
        args.scenario = "operate" if args.view else "push-release"
    if args.view and args.view_port is not None:  # asked for: free, or one line before we start
        from teleopnet.station.live import check_port

        check_port(VIEW_HOST, args.view_port, "--view-port")
    o = DemoOptions(scenario=args.scenario, controller=args.controller, arm=args.arm,
                    duration_s=args.duration, session=args.session, listen=args.listen,
                    connect=args.connect, zenoh_config=args.zenoh_config,
                    delay_ms=args.delay_ms, jitter_ms=args.jitter_ms, loss=args.loss,
                    seed=args.seed, rate_hz=args.rate_hz, sched_fifo=args.sched_fifo,
                    log_dir=args.log_dir, record_dir=args.record, key_file=args.key_file,
                    tdpa=args.tdpa, wave_loss=args.wave_loss)
    stop = {"flag": False, "started": False}

    def on_stop_signal(signum: int, frame: Any) -> None:
        # SIGINT (Ctrl-C), SIGTERM, SIGHUP: stop the processes cleanly, print the summary and
        # remove the private folder; while they are still starting, abandon the start
        first = not stop["flag"]
        stop["flag"] = True
        if first and not stop["started"]:
            raise DemoInterrupted(signal.Signals(signum).name)

    old = {sig: signal.signal(sig, on_stop_signal) for sig in STOP_SIGNALS}
    quiet = bool(args.json)
    from rich.console import Console

    console = Console(stderr=quiet)
    live_ctx: Any = contextlib.nullcontext()
    status: Any = None
    dash = _DashChild(o.session) if (not quiet and console.is_terminal and not args.no_dash
                                      and not args.view) else None  # the page has the status
    if not quiet and console.is_terminal and dash is None:
        status = console.status("starting remote, proxy and local ...")
        live_ctx = status

    endpoint_seen = [""]
    view = (_ViewChild(o.session, args.scenario, args.view_port, to_stderr=quiet)
            if args.view else None)

    def on_endpoint(ep: str) -> None:
        endpoint_seen[0] = ep
        if not quiet:
            console.print(f"teleop demo: remote listening on [bold]{ep}[/] — other peers can "
                          f"join with --connect {connectable(ep)} (session {o.session!r})")

    last_print = [-math.inf]  # not in a terminal: a line when the run starts, then every 5 s

    def on_tick(el: float, procs: list[Proc]) -> bool:
        stop["started"] = True  # from here a stop signal ends the run with its summary
        if stop["flag"]:
            return False
        if view is not None and view.popen is None:
            view.start(endpoint_seen[0])
        if dash is not None:
            if dash.popen is None:
                dash.start(endpoint_seen[0])
            elif dash.popen.poll() is not None:  # q in the dashboard: stop the demo
                return False
            return True
        left = "" if o.duration_s is None else f" of {o.duration_s:g} s"
        text = f"running {el:5.1f} s{left} — {', '.join(p.name for p in procs)} (Ctrl-C stops)"
        if status is not None:
            status.update(text)
        elif not quiet and el - last_print[0] >= 5.0:
            last_print[0] = el
            print(text, flush=True)
        return True

    try:
        with live_ctx:
            res = run_demo(o, on_tick=on_tick, on_endpoint=on_endpoint)
    except DemoInterrupted as e:
        print(f"teleop demo: stopped by {e} while starting; nothing was run", file=sys.stderr)
        return 130
    finally:
        stop["started"] = True  # no DemoInterrupted from here on
        if view is not None:
            view.stop()
        if dash is not None:
            dash.stop()
    try:
        if args.json:
            print(json.dumps(res.summary), flush=True)
        else:
            _print_summary(console, res.summary)
    except OSError:  # SIGHUP: the terminal is gone
        pass
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if res.fault:
        print(f"teleop demo: error: {res.fault}", file=sys.stderr)
        return 1
    bad = {k: v for k, v in res.exit_codes.items() if v != 0}
    if bad:
        print(f"teleop demo: warning: not every process exited cleanly: {bad}", file=sys.stderr)
        return 1
    return 0


#: the address the station of ``--view`` serves its page on (teleop view's default)
VIEW_HOST = "127.0.0.1"

#: the signals that stop a demo cleanly (with its summary)
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class DemoInterrupted(TeleopError):
    """A stop signal arrived while the processes were starting."""


class _DashChild:
    """``teleop dash`` as a child on the demo's terminal (its own process: the dashboard's
    rendering never shares an interpreter with anything else)."""

    def __init__(self, session: str) -> None:
        self.session = session
        self.popen: subprocess.Popen[bytes] | None = None

    def start(self, endpoint: str) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "teleopnet.dash", "--session", self.session, "--connect",
             connectable(endpoint)], preexec_fn=die_with_parent)

    def stop(self) -> None:
        p = self.popen
        if p is None:
            return
        for sig, timeout in ((signal.SIGINT, 5.0), (signal.SIGKILL, 5.0)):
            if p.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError):
                p.send_signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout)


class _ViewChild(_DashChild):
    """``teleop view`` beside the demo's processes (``--view``): it prints its URL on the
    demo's stdout; its own process, stopped with the demo."""

    def __init__(self, session: str, scenario: str, port: int | None,
                 to_stderr: bool = False) -> None:
        super().__init__(session)
        self.scenario = scenario
        self.port = port
        self.to_stderr = to_stderr  # --json: stdout carries the summary only

    def start(self, endpoint: str) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "teleopnet.station.cli", "--session", self.session,
             "--connect", connectable(endpoint), "--scenario", self.scenario,
             *([] if self.port is None else ["--port", str(self.port)]),
             "--host", VIEW_HOST], preexec_fn=die_with_parent,
            stdin=subprocess.DEVNULL, stdout=sys.stderr if self.to_stderr else None)


def _print_summary(console: Any, s: dict[str, Any]) -> None:
    """The summary tables; they fit 80 columns (a piped or default terminal): units in the
    headings, no vertical rules, the title and the closing figures on their own lines."""
    from rich import box
    from rich.table import Table

    def f(v: Any, nd: int = 4) -> str:
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:.{nd}g}"
        return f"{v}"

    def us(v: Any) -> str:
        return "—" if v is None else f"{v:.0f}"

    console.print(f"teleop demo: {s['controller']} on {s['scenario']} (session {s['session']})",
                  overflow="fold")
    t = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 1, 0, 0))
    t.add_column("\nsite", no_wrap=True)
    for col in ("\nticks", "late\n> 1 ms", "\nskipped", "jitter\np50 µs", "\np99 µs", "\nmax µs",
                "\nCPU %"):
        t.add_column(col, justify="right", no_wrap=True)
    for side, v in s["sites"].items():
        t.add_row(side, f(v["ticks"]), f(v["late_ticks"]), f(v["skipped_ticks"]),
                  us(v["period_jitter_p50_us"]), us(v["period_jitter_p99_us"]),
                  us(v["period_jitter_max_us"]), f(v["cpu_percent"], 3))
    console.print(t)
    c = Table(box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 1, 0, 0))
    c.add_column("\nchannel", no_wrap=True)
    for col in ("\nsent", "\ndelivered", "\ndropped", "\nrejected", "delay\np50 ms", "\np99 ms",
                "Ṫ RMS\nerror"):
        c.add_column(col, justify="right", no_wrap=True)
    for name, v in s["channel"].items():
        c.add_row(name.replace("_to_", "→"), f(v["sent"]), f(v["delivered"]), f(v["dropped"]),
                  f(v["rejected"]), f(v.get("one_way_delay_p50_ms")),
                  f(v.get("one_way_delay_p99_ms")), f(v.get("tdot_rms_error"), 3))
    console.print(c)
    e_min = s.get("channel_energy_min")
    energy = ("n/a (no wave channel)" if s.get("has_channel_energy") is False
              else "—" if e_min is None else f"{f(e_min)} J")
    console.print(f"final position error {f(s['final_position_error'])} rad, RMS "
                  f"{f(s['rms_position_error'])} rad", overflow="fold")
    console.print(f"min channel energy {energy}", overflow="fold")
    sides = s["sites"]
    modes = {v.get("wave_loss") for v in sides.values()}
    if s.get("has_channel_energy") and len(modes) == 1 and None not in modes:
        # a wave law: what the sites did with lost waves (site.py), as both ran it
        src = {v.get("wave_loss_source") for v in sides.values()}
        lost = " / ".join(f(v.get("waves_lost_ticks")) for v in sides.values())
        scaled = " / ".join(f(v.get("waves_scaled_ticks")) for v in sides.values())
        console.print(f"lost waves: {modes.pop()} ({', '.join(sorted(map(str, src)))})",
                      overflow="fold")
        console.print(f"  {' / '.join(sides)}: {lost} ticks past the wave hold, {scaled} "
                      "scaled down", overflow="fold")
    console.print(f"proxy CPU {f((s.get('proxy') or {}).get('cpu_percent'), 3)} %")
    for line in _legend(s):
        console.print(line, overflow="fold", style="dim")


def _late_share(v: dict[str, Any]) -> str:
    """The share of a site's ticks that woke > 1 ms late, in %."""
    ticks, late = v.get("ticks"), v.get("late_ticks")
    if not ticks or late is None:
        return "—"
    pct = 100.0 * late / ticks
    return f"{pct:.1f} %" if pct >= 1 else f"{pct:.2f} %"


def _legend(s: dict[str, Any]) -> list[str]:
    """The three lines under the summary: what the figures a first reader asks about count
    (each fits 80 columns)."""
    late = ", ".join(f"{side} {_late_share(v)}" for side, v in s["sites"].items())
    return ["delivered < sent, 0 dropped: in flight at stop, or sent before the peer was up",
            "Ṫ RMS error: the receiver's Ṫ estimate vs the imposed delay's Ṫ, after 1 s",
            f"late: ticks that woke > 1 ms after their deadline: {late}"]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m teleopnet.demo``: the demo without the ``teleop`` command."""
    from teleopnet.argtypes import OneLineParser

    p = OneLineParser(prog="teleop")
    sub = p.add_subparsers(dest="command", required=True)
    add_parser(sub)
    args = p.parse_args(["demo", *(argv if argv is not None else sys.argv[1:])])
    try:
        return cmd_demo(args)
    except TeleopError as e:
        print(f"teleop demo: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
