"""``teleop view`` on a running session: the live operator station.

It joins the session as one more Zenoh peer (``--session``, ``--connect``, ``--listen``,
``--zenoh-config``, exactly as ``teleop dash``), so it may run on a third host, and

- subscribes to the sites' and the proxy's telemetry (``teleop/<session>/*/telemetry``), their
  liveliness tokens and the operator feedback (``teleop/<session>/operator/feedback``), each
  into a Zenoh ``RingChannel`` (keep the newest, never block the network threads): nothing runs
  in a Zenoh callback;
- a background thread polls the rings ``--hz`` times a second (default 50, at least 30), folds
  the telemetry into the dashboard's model (:class:`teleopnet.dash.Dashboard`: the same
  running / safe hold / peer lost and PASSIVE / NOT PASSIVE verdicts as ``teleop dash``), and
  updates the scene: the local arm from the feedback's ``q`` (≥ 100 Hz; its telemetry when no
  feedback is heard), the remote from its telemetry, the set-point, the felt force (feedback
  ``force``) and the contact force (the remote's ``tau_ext``: with an external plant that
  measures one, its contact torque); the plots every 100 ms (the energy plot with the site–plant
  port's, ``plant.E_port_J``), the status every 250 ms (with a line per site–plant port);
- publishes set-points from the drag handle and the joint sliders (:mod:`.operate`).

The station never touches the control keys: a slow page or network costs the sites nothing but
the telemetry they publish anyway (DATA_LOW, dropped under congestion).
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import io
import json
import math
import signal
import socket
import sys
import threading
import time
from typing import Any

from teleopnet.dash import plant_port_text
from teleopnet.energy import SHOWN_SUM_KEY
from teleopnet.errors import ConfigError

__all__ = ["DEFAULT_PORT", "LiveFeed", "LiveStation", "add_status", "check_port", "open_server",
           "run_live"]

#: the page's port when none is asked for (taken: the next free one)
DEFAULT_PORT = 8080

RING = 64  # samples kept per subscription between two polls (telemetry 40 Hz, feedback 100+)
FEEDBACK_FRESH_S = 0.3  # the local arm is drawn from the feedback while it is this fresh
PLOT_PERIOD_S = 0.1  # one plot sample per 100 ms (15 s window: 150 points)
STATUS_PERIOD_S = 0.5
FOLLOW_PERIOD_S = 0.2  # the handle and sliders follow the arm (while the hand is off)


def _side_of(key: str) -> str:
    parts = str(key).split("/")
    return parts[2] if len(parts) >= 4 else ""


class LiveFeed:
    """The station's subscriptions, each into a ``RingChannel`` that :meth:`poll` drains."""

    def __init__(self, zs: Any, session: str, auth: Any = None) -> None:
        import zenoh

        from teleopnet import transport

        self.session = session
        self.auth = auth
        self._ents: list[Any] = []
        self.tel = zs.declare_subscriber(f"teleop/{session}/*/telemetry",
                                         zenoh.handlers.RingChannel(RING))
        self._ents.append(self.tel)
        self.fb = zs.declare_subscriber(transport.feedback_key(session),
                                        zenoh.handlers.RingChannel(RING))
        self._ents.append(self.fb)
        self.alive: Any = None
        try:
            self.alive = zs.liveliness().declare_subscriber(
                transport.alive_key(session, "*"), zenoh.handlers.RingChannel(RING),
                history=True)
            self._ents.append(self.alive)
        except zenoh.ZError:
            pass
        self.feedback: Any = None
        self.feedback_rx = -math.inf
        self.feedback_count = 0
        self.feedback_rejected = 0

    def poll(self, dash: Any, now: float) -> list[Any]:
        """Drain the rings into ``dash``; returns the feedback messages received."""
        import zenoh

        from teleopnet.operator.messages import decode_feedback

        s = self.tel.try_recv()
        while s is not None:
            try:
                msg = json.loads(s.payload.to_bytes())
            except ValueError:
                msg = None
            if isinstance(msg, dict):
                dash.on_telemetry(_side_of(str(s.key_expr)), msg, now)
            s = self.tel.try_recv()
        if self.alive is not None:
            s = self.alive.try_recv()
            while s is not None:
                dash.on_alive(_side_of(str(s.key_expr)), s.kind == zenoh.SampleKind.PUT)
                s = self.alive.try_recv()
        fbs = []
        s = self.fb.try_recv()
        while s is not None:
            try:
                fbs.append(decode_feedback(s.payload.to_bytes(), self.session, self.auth))
            except Exception:  # malformed or unsigned: counted, never drawn
                self.feedback_rejected += 1
            s = self.fb.try_recv()
        if fbs:
            self.feedback = fbs[-1]
            self.feedback_rx = now
            self.feedback_count += len(fbs)
        return fbs

    def close(self) -> None:
        from teleopnet import transport

        transport.close_quietly(*self._ents)


class LiveStation:
    """The update thread: rings → dashboard model → scene, plots, status."""

    def __init__(self, server: Any, scene: Any, feed: LiveFeed, dash: Any,
                 controls: Any = None, hz: float = 50.0, plot_hz: float = 2.0, *,
                 status: Any = None, plots: Any = None) -> None:
        self.server = server
        self.scene = scene
        self.feed = feed
        self.dash = dash
        self.controls = controls
        self.period_s = 1.0 / hz
        # the panels: built by run_live before the scene and the Zenoh session (a page opened
        # meanwhile shows them from its first frame), else here
        self.status = status if status is not None else add_status(server, feed.session)
        self.plots = plots if plots is not None else live_plots(server)
        self.plot_period_s = 1.0 / plot_hz
        self._next_flush = 0.0
        self._status_text = ""
        self.frames = 0
        self.frame_hz = 0.0
        self.felt_N = 0.0
        self.contact_N = 0.0
        self._t0 = time.monotonic()
        self._next_plot = self._next_status = self._next_follow = 0.0
        self._fps_mark = (time.monotonic(), 0)
        self._last_q: dict[str, tuple[float, ...]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="station", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            try:
                self.update(time.monotonic())
            except Exception as e:  # never let one bad message end the station
                print(f"teleop view: warning: update failed: {type(e).__name__}: {e}",
                      file=sys.stderr)
            nxt += self.period_s
            delay = nxt - time.monotonic()
            if delay < 0:
                nxt = time.monotonic()
            elif self._stop.wait(delay):
                break

    def _changed(self, side: str, q: Any) -> bool:
        key = tuple(round(float(x), 5) for x in q)
        if self._last_q.get(side) == key:
            return False
        self._last_q[side] = key
        return True

    def update(self, now: float) -> None:
        """One frame (also called directly by the tests)."""
        d, sc = self.dash, self.scene
        self.feed.poll(d, now)
        with d.lock:
            ml = d.views["local"].msg if d.status("local", now) == "live" else None
            mr = d.views["remote"].msg if d.status("remote", now) == "live" else None
        # (no server.atomic() here: it holds back every message to every page while the frame
        # is built, and on a loaded host a page then waits for minutes to get its first state)
        # the 3-D part only while a page shows it (viser registers a page at its first camera
        # message); the plots and the status always
        q_l = self._frame(now, ml, mr) if self.server.get_clients() else None
        self.frames += 1
        t0, f0 = self._fps_mark
        if now - t0 >= 1.0:
            self.frame_hz = (self.frames - f0) / (now - t0)
            self._fps_mark = (now, self.frames)
        if self.controls is not None and now >= self._next_follow:
            self._next_follow = now + FOLLOW_PERIOD_S
            self.controls.follow(q_l, sc.local.ee_world() - sc.local.offset
                                 if q_l is not None else None)
        if now >= self._next_plot:
            self._next_plot = now + PLOT_PERIOD_S
            self._plot(now, ml, mr)
        if now >= self._next_flush:
            self._next_flush = now + self.plot_period_s
            self.plots.flush()
        if now >= self._next_status:
            self._next_status = now + STATUS_PERIOD_S
            fb_age = now - self.feed.feedback_rx
            extra = [f"session {self.feed.session} · view {self.frame_hz:.0f} Hz · feedback "
                     + (f"{fb_age * 1e3:.0f} ms old" if math.isfinite(fb_age) else "none")
                     + f" · felt {self.felt_N:.1f} N · contact {self.contact_N:.1f} N"]
            with d.lock:  # the site–plant ports (--plant external), beside the energy
                extra += [f"plant {s}: {line}" for s in ("local", "remote")
                          if d.status(s, now) == "live"
                          and (line := plant_port_text(d.views[s].msg)) is not None]
            with d.lock:
                text = _status(d, now, extra)
            if text != self._status_text:
                self._status_text = self.status.content = text

    def _frame(self, now: float, ml: Any, mr: Any) -> Any:
        """The scene's part of a frame; returns the local q drawn."""
        sc = self.scene
        fb = self.feed.feedback
        fresh = fb is not None and now - self.feed.feedback_rx < FEEDBACK_FRESH_S
        q_l = fb.q if fresh else (ml or {}).get("q")
        if q_l is not None and self._changed("local", q_l):
            sc.show_local(q_l)
        q_r = (mr or {}).get("q")
        if q_r is not None and self._changed("remote", q_r):
            sc.show_remote(q_r)
        mode, target, engaged = (self.controls.pub.state() if self.controls is not None
                                 else ("", (), False))
        if engaged:
            sc.show_setpoint(mode, target)
        elif fresh and fb.engaged:
            sc.show_setpoint(fb.mode, fb.target)
        else:
            sc.show_setpoint(None, None)
        self.felt_N = sc.show_felt_force(fb.force if fresh and fb.engaged else None)
        self.contact_N = sc.show_contact_force((mr or {}).get("tau_ext"))
        return q_l

    def _plot(self, now: float, ml: Any, mr: Any) -> None:
        d = self.dash
        with d.lock:
            pm = d.views["proxy"].msg if d.status("proxy", now) == "live" else None
            e = d.energy(now)
        dirs = (pm or {}).get("directions") or {}

        def truth(direction: str) -> float | None:
            v = (dirs.get(direction) or {}).get("delay_s")
            return None if v is None else 1e3 * float(v)

        def est(m: Any) -> float | None:
            v = ((m or {}).get("channel") or {}).get("delay_s")
            return None if v is None else 1e3 * float(v)

        heard = ml is not None or mr is not None  # (no site yet: the plots' note stays)
        self.plots.append(now - self._t0, {
            "error": (ml or {}).get("error_norm"),
            "delay_rl": est(ml), "delay_rl_proxy": truth("remote_to_local"),
            "delay_lr": est(mr), "delay_lr_proxy": truth("local_to_remote"),
            "tdot_l": ((ml or {}).get("channel") or {}).get("tdot"),
            "tdot_r": ((mr or {}).get("channel") or {}).get("tdot"),
            "E": e["E"] if e else None, SHOWN_SUM_KEY: e[SHOWN_SUM_KEY] if e else None,
            "E_plant_port": _plant_port_J(ml, mr),
            "felt": self.felt_N if heard else None,
            "contact": self.contact_N if heard else None})


def _plant_port_J(ml: Any, mr: Any) -> float | None:
    """The site–plant port's energy (J) of the remote's plant, else the local's (the plot's
    series; None without an external plant)."""
    for m in (mr, ml):
        pl = (m or {}).get("plant")
        if isinstance(pl, dict) and isinstance(pl.get("E_port_J"), (int, float)):
            return float(pl["E_port_J"])
    return None


def _status(d: Any, now: float, extra: list[str]) -> str:
    from teleopnet.station.plots import WAITING_NOTE, status_html

    if all(d.status(s, now) == "waiting" for s in ("local", "remote", "proxy")):
        extra = [f"{WAITING_NOTE}: nothing heard from session {d.session} yet", *extra]
    return status_html(d, now, extra)


def add_status(server: Any, session: str) -> Any:
    """The Status panel (its first content: the waiting note)."""
    import html

    from teleopnet.station.plots import WAITING_NOTE

    with server.gui.add_folder("Status", order=0):
        return server.gui.add_html(f"<i>{WAITING_NOTE}: nothing heard from session "
                                   f"{html.escape(session)} yet</i>")


def live_plots(server: Any) -> Any:
    from teleopnet.station.plots import WAITING_NOTE, Plots

    return Plots(server, window=round(15.0 / PLOT_PERIOD_S),
                 waiting=f"{WAITING_NOTE}: the plots start with the sites' first telemetry")


def _port_fix(flag: str) -> str:
    """The fix every port error of the station names."""
    return f"choose another {flag} or omit {flag} for a free one"


def check_port(host: str, port: int, flag: str = "--port") -> None:
    """A port the user asked for must be free: else a one-line ConfigError naming it (viser
    itself would silently serve on the next free one). 0 (any free port) passes."""
    if port == 0:
        return
    fix = _port_fix(flag)
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            s.bind((host, port))
        except OSError as e:
            if e.errno == errno.EADDRINUSE:
                raise ConfigError(f"{flag} {port}: port {port} is in use on {host}; {fix}"
                                  ) from None
            raise ConfigError(f"{flag} {port}: cannot serve on {host}:{port} "
                              f"({e.strerror or e}); {fix}") from None


def open_server(host: str, port: int | None, flag: str = "--port") -> Any:
    """A viser server on ``host:port``. ``port`` None (not asked for): :data:`DEFAULT_PORT`, or
    the next free one when it is taken; 0: any free port; another port must be free (else a
    one-line ConfigError). viser's own banner is not printed: the station prints its URL once,
    when the page is ready."""
    import viser

    if port is not None:
        check_port(host, port, flag)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            server = viser.ViserServer(host=host, port=DEFAULT_PORT if port is None else port,
                                       verbose=False)
    except OSError as e:
        raise ConfigError(f"--host {host} {flag} {port}: cannot serve the station there "
                          f"({e.strerror or e}); {_port_fix(flag)}") from None
    if port not in (None, 0) and server.get_port() != port:  # taken since the check
        stop_server(server)
        check_port(host, int(port), flag)  # its one-line error
        raise ConfigError(f"{flag} {port}: port {port} was taken on {host}; {_port_fix(flag)}")
    return server


def stop_server(server: Any) -> None:
    """Stop viser without its "Server stopped" line on stdout."""
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def url_of(server: Any, host: str) -> str:
    shown = "127.0.0.1" if host in ("0.0.0.0", "") else ("[::1]" if host == "::" else host)
    return f"http://{shown}:{server.get_port()}/"


class _Stop:
    def __init__(self) -> None:
        self.event = threading.Event()

    def install(self) -> None:
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda *_: self.event.set())


def run_live(args: argparse.Namespace) -> int:
    from teleopnet import transport
    from teleopnet.arm import Arm
    from teleopnet.auth import NO_NONCE, Authenticator
    from teleopnet.dash import Dashboard
    from teleopnet.operator.messages import encode_setpoint
    from teleopnet.scenario import load_scenario
    from teleopnet.station.operate import OperateControls, SetpointPublisher, check_rate
    from teleopnet.station.scene import Scene, SceneOptions, joint_ranges

    name = transport.check_session_name(args.session)
    check_rate(args.setpoint_hz)
    if not 30.0 <= args.hz <= 240.0:
        raise ConfigError(f"--hz {args.hz:g}: give a view rate between 30 and 240 Hz")
    sc = load_scenario(args.scenario)
    arm_l = args.arm or sc.arm_local
    arm_r = args.arm or sc.arm_remote
    arm = Arm.load(arm_l)
    auth = Authenticator.from_file(args.key_file) if args.key_file else None
    cfg = transport.zenoh_config(args.listen, args.connect, args.zenoh_config)
    stop = _Stop()
    stop.install()
    server = open_server(args.host, args.port)
    zs: Any = None
    feed: LiveFeed | None = None
    station: LiveStation | None = None
    sp: SetpointPublisher | None = None
    pub: Any = None
    watch: Any = None  # the local site's receiver nonce (signed set-points go over it)
    try:
        # the panels first (status, operate, plots, each with its waiting note): the page may
        # be opened while the scene is drawn and the Zenoh session opens (seconds on a loaded
        # host), and it shows them from its first frame
        server.gui.configure_theme(control_width="large", dark_mode=False,
                                   show_share_button=False)
        server.gui.main_panel.dock_right()  # beside the 3-D view, not over it
        status = add_status(server, name)
        controls = None
        if not args.watch_only:
            def put(data: bytes) -> None:  # the publisher is declared once Zenoh is open
                if pub is not None:
                    pub.put(data)

            def encode(s: Any) -> bytes:
                return encode_setpoint(s, name, auth, NO_NONCE if watch is None else watch.nonce)

            sp = SetpointPublisher(put, encode, arm.nq,
                                   args.setpoint_hz)
            controls = OperateControls(server, sp, joint_ranges(arm), handle_scale=None)
        plots = live_plots(server)
        scene = Scene(server, arm_l, arm_r, sc.environment, SceneOptions(layout=args.layout))
        if controls is not None:
            controls.add_handle(max(0.15, 0.35 * scene.reach_m))
        zs = transport.open_session(cfg)
        feed = LiveFeed(zs, name, auth)
        if sp is not None:
            if auth is not None:
                watch = transport.NonceWatch(zs, name)
            pub = zs.declare_publisher(transport.setpoint_key(name), **transport.OPERATOR_QOS)
            sp.start()
        station = LiveStation(server, scene, feed, Dashboard(name, args.lost_after), controls,
                              hz=args.hz, status=status, plots=plots)
        station.start()
        url = url_of(server, args.host)  # the one line with the URL (READY: for scripts)
        print(f"teleop view: the operator station of session {name} is ready (Ctrl-C stops); "
              "open in a browser:", flush=True)
        print(f"READY view {name} {url}", flush=True)
        stop.event.wait(args.duration)
    finally:
        if sp is not None:
            sp.stop()  # let go before leaving
        if station is not None:
            station.stop()
        if feed is not None:
            feed.close()
        if watch is not None:
            watch.close()
        transport.close_quietly(pub, zs)
        stop_server(server)
    return 0
