"""The supervision of ``teleop demo``'s three processes: start, watch, stop.

``teleop-remote`` starts first, listening on a Zenoh endpoint (a free TCP port on 127.0.0.1 unless
``--listen`` is given; a port taken meanwhile is retried), then ``teleop-netem`` and
``teleop-local`` connected to it (Zenoh's gossip meshes the three peers; no ``zenohd``). Each is a
subprocess (``python -m ...``, a :class:`~teleopnet.process.Proc`) whose ``READY`` line is waited
for. They run until the duration, a stop asked by the caller, or one of them stopping on its own
(a fault), then all are stopped (SIGINT; SIGTERM, then SIGKILL after timeouts), the local first.

With ``--plant mujoco`` a ``teleop-plant`` (``sites/plant.py``, MuJoCo) runs the arm of each side
of ``--plant-side`` (``remote`` by default, ``local`` or ``both``): it starts right after its site
has started (the remote's plant once the remote listens; the local's before the local), connected
to the remote's endpoint, and is waited for (``READY plant <side> <session>``); its site runs
with ``--plant external``. Its exit summary is in the demo's (``plants``).

The logs the summary is made of go to a private temp folder unless ``--log-dir`` is given
(:class:`DemoTmp`).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from teleopnet.errors import TeleopError
from teleopnet.process import Proc, connectable, free_tcp_port, stop_all

__all__ = [
    "TMP_PREFIX",
    "DemoOptions",
    "DemoTmp",
    "Supervised",
    "clean_stale_tmp",
    "common_args",
    "plant_name",
    "proxy_args",
    "run_processes",
]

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
        self.path = Path(tempfile.mkdtemp(prefix=TMP_PREFIX))
        self.lock_fd = os.open(self.path / _LOCK, os.O_CREAT | os.O_RDWR, 0o600)
        fcntl.flock(self.lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def cleanup(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)
        if self.lock_fd >= 0:
            with contextlib.suppress(OSError):
                os.close(self.lock_fd)
            self.lock_fd = -1


def clean_stale_tmp(root: Path | None = None) -> list[Path]:
    """Remove the ``teleop-demo-*`` folders of this user whose demo and children are gone
    (their lock is free); returns what was removed."""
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


# -- the options and the command lines they make ------------------------------------------------

@dataclass
class DemoOptions:
    """What ``teleop demo`` runs (its flags); None: the scenario's value."""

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
    #: ``mujoco``: the arm of each side of ``plant_side`` is a ``teleop-plant`` (None: in-process)
    plant: str | None = None
    plant_side: str = "remote"  # local, remote or both

    def plant_sides(self) -> tuple[str, ...]:
        """The sides whose arm is a ``teleop-plant`` (none without ``plant``)."""
        if self.plant is None:
            return ()
        return ("local", "remote") if self.plant_side == "both" else (self.plant_side,)


def common_args(o: DemoOptions) -> list[str]:
    """The flags all three processes take (scenario, session, Zenoh configuration)."""
    a = ["--scenario", o.scenario, "--session", o.session]
    if o.zenoh_config:
        a += ["--zenoh-config", o.zenoh_config]
    return a


def _site_args(o: DemoOptions) -> list[str]:
    """The flags both sites take (law, arm, rate, scheduler, safety, ``site_args``)."""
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
    """The proxy's own flags (key, impairment overrides, scheduler)."""
    a: list[str] = ["--key-file", o.key_file] if o.key_file else []
    for flag, v in (("--delay-ms", o.delay_ms), ("--jitter-ms", o.jitter_ms),
                    ("--loss", o.loss), ("--seed", o.seed)):
        if v is not None:
            a += [flag, repr(v)]
    if o.sched_fifo:  # the proxy's release thread too
        a += ["--sched-fifo"]
    return a


@dataclass
class Supervised:
    """What a supervised run left: the processes (their exit summaries), their exit statuses,
    the remote's endpoint, a fault, and where the sites' logs and the ground truth are."""

    procs: list[Proc]
    codes: dict[str, int]
    endpoint: str
    fault: str | None
    logs: dict[str, Path]  # local, remote, ground_truth: ``.npz`` files (absent: not written)


class _Argv:
    """The three processes' command lines (``python -m sites.remote ...``)."""

    def __init__(self, o: DemoOptions, log_dir: Path, rec_dir: Path | None) -> None:
        self.o = o
        self.rec_dir = rec_dir
        self.logs = {k: log_dir / f"{k}.npz" for k in ("local", "remote", "ground_truth")}

    def _log(self, name: str, flag: str) -> list[str]:  # the in-memory logs of the summary
        return [flag, str(self.logs[name])] if self.o.analysis_logs else []

    def _rec(self, side: str) -> list[str]:
        return ["--record", str(self.rec_dir / f"{side}.mcap")] if self.rec_dir is not None \
            else []

    def _external(self, side: str) -> list[str]:  # the site's arm is a teleop-plant
        return ["--plant", "external"] if side in self.o.plant_sides() else []

    def remote(self, endpoint: str) -> list[str]:
        o = self.o
        flags = [x for e in (o.listen or [endpoint]) for x in ("--listen", e)]
        flags += [x for e in o.connect for x in ("--connect", e)]
        return [sys.executable, "-m", "sites.remote", *common_args(o), *flags, *_site_args(o),
                *self._external("remote"), *self._log("remote", "--log"), *self._rec("remote")]

    def plant(self, side: str, ep: str) -> list[str]:
        """``teleop-plant`` for ``side``'s arm (the sites' arm, rate and key)."""
        o = self.o
        a = ["--arm", o.arm] if o.arm else []
        a += ["--rate-hz", repr(o.rate_hz)] if o.rate_hz else []
        a += ["--key-file", o.key_file] if o.key_file else []
        a += ["--sched-fifo"] if o.sched_fifo else []
        return [sys.executable, "-m", "sites.plant", "--side", side, *common_args(o),
                "--connect", ep, *a]

    def proxy(self, ep: str, to_proxy: list[str]) -> list[str]:
        return [sys.executable, "-m", "netem.proxy", *common_args(self.o), "--connect", ep,
                *(["--listen", to_proxy[1]] if to_proxy else []), *proxy_args(self.o),
                *self._log("ground_truth", "--ground-truth"), *self._rec("proxy")]

    def local(self, ep: str, to_proxy: list[str]) -> list[str]:
        return [sys.executable, "-m", "sites.local", *common_args(self.o), "--connect", ep,
                *to_proxy, *_site_args(self.o), *self._external("local"), "--wait-peer", "15",
                *self._log("local", "--log"), *self._rec("local")]


def run_processes(o: DemoOptions, log_dir: Path, rec_dir: Path | None, fds: Sequence[int],
                  on_tick: Callable[[float, list[Proc]], bool] | None,
                  on_endpoint: Callable[[str], None] | None) -> Supervised:
    """Start remote, proxy and local; run; stop them all (module doc). ``fds`` are passed to
    the children (the private folder's lock); ``on_tick(elapsed_s, procs)`` is called ~5 times
    a second and returns False to stop early; ``on_endpoint`` hears the remote's endpoint."""
    argv = _Argv(o, log_dir, rec_dir)
    procs: list[Proc] = []
    codes: dict[str, int] = {}
    fault: str | None = None
    endpoint = ""
    try:
        endpoint = _start_remote(o, argv, log_dir, fds, procs)
        if on_endpoint:
            on_endpoint(endpoint)
        if "remote" in o.plant_sides():
            _start_plant(argv, "remote", connectable(endpoint), log_dir, fds, procs)
        _start_proxy_and_local(argv, connectable(endpoint), log_dir, fds, procs)
        fault = _watch(o, procs, on_tick)
    finally:
        # stop the local first (the human), then the others
        codes = stop_all(list(reversed(procs)))
    return Supervised(procs, codes, endpoint, fault, argv.logs)


def _start_remote(o: DemoOptions, argv: _Argv, log_dir: Path, fds: Sequence[int],
                  procs: list[Proc]) -> str:
    """Start the remote and wait for it; a free port taken meanwhile: another (3 tries).
    Returns its endpoint; the remote is in ``procs`` once ready."""
    endpoint = ""
    for attempt in range(3):
        endpoint = o.listen[0] if o.listen else f"tcp/127.0.0.1:{free_tcp_port()}"
        remote = Proc("teleop-remote", argv.remote(endpoint), log_dir / "remote.stderr",
                      pass_fds=fds)
        try:
            remote.wait_ready()
        except TeleopError:
            remote.stop()
            if o.listen or attempt == 2 or "in use" not in remote.stderr_tail():
                raise
            continue  # the free port was taken meanwhile: pick another
        procs.append(remote)
        break
    return endpoint


def _start_proxy_and_local(argv: _Argv, ep: str, log_dir: Path, fds: Sequence[int],
                           procs: list[Proc]) -> None:
    """Start the proxy, then the local, each waited for (each in ``procs`` from its start)."""
    # the proxy also listens, on the remote endpoint's protocol (tcp, or tls with the
    # config's certificates; user/password auth covers every link), and the local connects
    # to both: Zenoh's gossip alone once left the local and the proxy unlinked for 15 s
    # (tests/integration)
    to_proxy: list[str] = []
    proto = ep.partition("/")[0]
    if proto in ("tcp", "tls"):
        to_proxy = ["--connect", f"{proto}/127.0.0.1:{free_tcp_port()}"]
    proxy = Proc("teleop-netem", argv.proxy(ep, to_proxy), log_dir / "proxy.stderr",
                 pass_fds=fds)
    procs.append(proxy)
    proxy.wait_ready()
    if "local" in argv.o.plant_sides():
        _start_plant(argv, "local", ep, log_dir, fds, procs)
    local = Proc("teleop-local", argv.local(ep, to_proxy), log_dir / "local.stderr",
                 pass_fds=fds)
    procs.append(local)
    local.wait_ready()


def _start_plant(argv: _Argv, side: str, ep: str, log_dir: Path, fds: Sequence[int],
                 procs: list[Proc]) -> None:
    """Start ``side``'s ``teleop-plant`` connected to ``ep`` and wait for it (in ``procs``
    from its start, named :func:`plant_name`)."""
    plant = Proc(plant_name(side), argv.plant(side, ep), log_dir / f"plant-{side}.stderr",
                 pass_fds=fds)
    procs.append(plant)
    plant.wait_ready()


def plant_name(side: str) -> str:
    """The name of ``side``'s ``teleop-plant`` among the demo's processes."""
    return f"teleop-plant-{side}"


def _watch(o: DemoOptions, procs: list[Proc],
           on_tick: Callable[[float, list[Proc]], bool] | None) -> str | None:
    """Run until the duration, ``on_tick`` says stop, or a process stops on its own: then
    that fault (the others' summary follows, then exit status 1)."""
    t0 = time.monotonic()
    while True:
        el = time.monotonic() - t0
        if o.duration_s is not None and el >= o.duration_s:
            return None
        dead = [p for p in procs if not p.alive()]
        if dead:
            return (f"{dead[0].name} stopped with status {dead[0].popen.returncode} during "
                    f"the run: {dead[0].stderr_tail()}")
        if on_tick is not None and not on_tick(el, procs):
            return None
        time.sleep(0.2)
