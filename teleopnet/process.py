"""Process plumbing shared by the project's processes (``teleop-local``/``-remote``,
``teleop-netem``) and the commands that start them (``teleop demo``, ``bench``, ``soak``):

- the Zenoh command-line flags every process takes, and the sites' safety flags;
- the stop flag set by SIGINT/SIGTERM, and the one-line JSON exit summary;
- child-process supervision: :class:`Proc` (a child whose stdout gives ``READY`` and the
  summary), :func:`stop_all`, :func:`die_with_parent`, :func:`free_tcp_port`, :func:`connectable`.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import json
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

from teleopnet.errors import TeleopError
from teleopnet.site import WAVE_LOSSES

__all__ = ["READY_TIMEOUT_S", "Proc", "StopFlag", "add_safety_arguments", "add_zenoh_arguments",
           "connectable", "die_with_parent", "emit_summary", "free_tcp_port", "run_main",
           "stop_all"]

READY_TIMEOUT_S = 30.0
PR_SET_PDEATHSIG = 1


# -- command line ---------------------------------------------------------------------------

def add_zenoh_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--session", default="default",
                   help="session name: the Zenoh keys are teleop/<session>/... (default: default)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable)")
    p.add_argument("--zenoh-config", metavar="FILE.json5",
                   help="Zenoh JSON5 configuration for anything else (routers, TLS, ACL); the "
                        "flags are applied on top")


def add_safety_arguments(p: argparse.ArgumentParser) -> None:
    """--key-file, --tdpa, --wave-loss (see teleopnet.auth, teleopnet.tdpa, teleopnet.site)."""
    p.add_argument("--key-file", metavar="FILE",
                   help="pre-shared key: sign every packet with HMAC-SHA256 and drop packets "
                        "without a valid tag (the same file on both sites; e.g. "
                        "`openssl rand -hex 32 > teleop.key`)")
    p.add_argument("--tdpa", action="store_true",
                   help="time-domain passivity controller on the channel (both sites)")
    p.add_argument("--wave-loss", choices=WAVE_LOSSES,
                   help="what a lost wave becomes (default: the scenario's, else "
                        "energy-bounded in the real-time sites, zero in teleop sim)")


# -- the site -------------------------------------------------------------------------------


# -- stop and exit summary ---------------------------------------------------------------------

class StopFlag:
    """Set by SIGINT/SIGTERM; the loop polls it every tick."""

    def __init__(self) -> None:
        self.set = False
        self.signal: int | None = None

    def install(self) -> None:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handler)

    def _handler(self, signum: int, frame: Any) -> None:
        self.set = True
        self.signal = signum


def run_main(prog: str, parser: argparse.ArgumentParser,
             run: Callable[[argparse.Namespace, StopFlag], int],
             argv: Sequence[str] | None = None) -> int:
    """A process's entry point: parse ``argv`` (a bad flag is argparse's one line, exit 2),
    install the stop signals, ``run(args, stop)``; a :class:`~teleopnet.errors.TeleopError`
    is one line on stderr and exit status 2."""
    args = parser.parse_args(argv)
    stop = StopFlag()
    stop.install()
    try:
        return run(args, stop)
    except TeleopError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2


def emit_summary(prog: str, summary: dict[str, Any], path: str | None) -> bool:
    """Write the exit summary to ``--summary-json PATH`` (if given), then print it as one JSON
    line on stdout; False (with a one-line error) when the file cannot be written."""
    line = json.dumps(summary)
    if path:
        try:
            Path(path).write_text(line + "\n", encoding="utf-8")
        except OSError as e:
            print(f"{prog}: error: cannot write --summary-json {path!r}: {e.strerror or e}",
                  file=sys.stderr)
            return False
    print(line, flush=True)
    return True


# -- child processes ----------------------------------------------------------------------------

def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port free at the time of the call (the OS picks it)."""
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _load_prctl() -> Any:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").prctl
    except (OSError, AttributeError):
        return None


_PRCTL = _load_prctl()  # loaded in the parent: the child only calls it


def die_with_parent() -> None:
    """In the child before exec: get SIGTERM if the demo dies (so nothing is left running)."""
    if _PRCTL is not None:
        _PRCTL(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)


class Proc:
    """A child process whose stdout is read line by line: ``READY`` and the JSON summary."""

    def __init__(self, name: str, argv: Sequence[str], stderr_path: Path,
                 env: dict[str, str] | None = None, new_session: bool = True,
                 pass_fds: Sequence[int] = ()) -> None:
        self.name = name
        self.argv = list(argv)
        self.stderr_path = stderr_path
        self._stderr: IO[bytes] = stderr_path.open("wb")
        self.ready = threading.Event()
        self.lines: list[str] = []
        self.summary: dict[str, Any] | None = None
        self.signals_sent: list[int] = []
        self.popen = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=self._stderr, stdin=subprocess.DEVNULL,
            env=env, start_new_session=new_session, preexec_fn=die_with_parent,
            pass_fds=tuple(pass_fds),
        )
        self._reader = threading.Thread(target=self._read, name=f"{name}-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None
        for raw in self.popen.stdout:
            line = raw.decode("utf-8", "replace").rstrip("\n")
            self.lines.append(line)
            if line.startswith("READY "):
                self.ready.set()
            elif line.startswith("{"):
                with contextlib.suppress(ValueError):
                    self.summary = json.loads(line)
        self.ready.set()  # EOF: wake any waiter (it checks poll())

    def wait_ready(self, timeout_s: float = READY_TIMEOUT_S) -> None:
        """Block until the READY line; a one-line TeleopError if the process exits first."""
        ok = self.ready.wait(timeout_s)
        ready = any(x.startswith("READY") for x in self.lines)
        if ok and not ready:  # stdout closed without READY: the process is exiting
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.popen.wait(5.0)
        if self.popen.poll() is not None and not ready:
            raise TeleopError(f"{self.name} exited with status {self.popen.returncode} before "
                              f"it was ready: {self.stderr_tail()}")
        if not ok:
            raise TeleopError(f"{self.name} not ready after {timeout_s:g} s: "
                              f"{self.stderr_tail()}")

    def stderr_tail(self, n: int = 3) -> str:
        with contextlib.suppress(OSError):
            if not self._stderr.closed:  # closed once the process was stopped
                self._stderr.flush()
            text = self.stderr_path.read_text(encoding="utf-8", errors="replace").strip()
            if text:
                return " | ".join(text.splitlines()[-n:])
        return "(no output on stderr)"

    def alive(self) -> bool:
        return self.popen.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                self.popen.send_signal(sig)
                self.signals_sent.append(sig)

    def stop(self, int_timeout_s: float = 8.0, term_timeout_s: float = 3.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit status (negative: a signal)."""
        for sig, timeout in ((signal.SIGINT, int_timeout_s), (signal.SIGTERM, term_timeout_s),
                             (signal.SIGKILL, 5.0)):
            if sig not in self.signals_sent:  # a second SIGINT could land in the child's
                self.signal(sig)  # interpreter shutdown (default handler: exit status -2)
            try:
                self.popen.wait(timeout)
                break
            except subprocess.TimeoutExpired:
                continue
        self._reader.join(timeout=2.0)
        self._stderr.close()
        return int(self.popen.returncode if self.popen.returncode is not None else -9)


def stop_all(procs: Sequence[Proc], int_timeout_s: float = 8.0) -> dict[str, int]:
    """Send SIGINT to all at once, then stop each (escalating); exit statuses by name."""
    for p in procs:
        p.signal(signal.SIGINT)
    return {p.name: p.stop(int_timeout_s) for p in procs}


def connectable(endpoint: str) -> str:
    """The endpoint a local peer connects to for a listener on ``endpoint``."""
    proto, _, addr = endpoint.partition("/")
    host, _, port = addr.rpartition(":")
    host = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}.get(host, host)
    return f"{proto}/{host}:{port}"
