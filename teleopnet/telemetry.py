"""Decimated telemetry, built off the 1 kHz path, and the loop's tap for recording.

The loop calls :meth:`LoopTap.after_tick` once per tick. It does a few float operations (the
site's shares of the energy terms, the window maxima of jitter and delay), queues the per-tick
message when recording (:class:`teleopnet.recording.writer.McapRecorder`, an O(1) append), and every
``rate_hz / telemetry_hz`` ticks replaces one reference, ``latest``, with a tuple of the
numbers the telemetry needs (a lock-free hand-off: a reference assignment is atomic). Nothing on
the loop formats, serialises, publishes or waits.

:class:`SiteTelemetry` is a background thread that wakes ``telemetry_hz`` times a second (40 by
default), each time in the loop's idle gap right after a tick (:mod:`teleopnet.loop_gap`: on a
timer of its own, by the phase it started at, it could hold the interpreter lock across every
one of its ticks' deadlines), takes ``latest``, derives the rest (clock-corrected delay, loss, CPU,
late-tick rate, alerts, the gain conditions for the measured delay bound), serialises one JSON
object (the typed :class:`~teleopnet.telemetry_schema.SiteTelemetryMessage`, encoded by
``msgspec.json``; with an external plant its ``plant`` object is the site–plant port's
energy, ``teleopnet.plant.port``), publishes it on
``teleop/<session>/<side>/telemetry`` at ``Priority.DATA_LOW`` with ``CongestionControl.DROP``
(a slow dashboard or network loses snapshots, never delays anything), and records it on
``/<side>/telemetry``. It also subscribes to the peer's telemetry, for the peer's clock origin
(so ``delay_s`` is the real one-way delay, not the clock offset) and its measured delay (the
other direction's bound in the gain-condition check).

The gain conditions are those the proofs support (``laws.base.supported``; the tutorial's
printed forms of Props. 9, 10, 12 are weaker and left out), for the measured delay bound: the
age of the newest applied peer sample, ``t − t_send`` clock-corrected, max over 5 s, which
includes the hold through any loss burst (the dashboard's PASSIVE mark reads them).

Alerts: ``gain condition <name> violated for the measured delay bound T̄ = ...``, ``late-tick
burst: N ticks > 1 ms late in the last second``, ``peer lost: ...`` (safe hold, or no packet
for 0.5 s).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import resource
import threading
import time
from collections import deque
from typing import TYPE_CHECKING, Any

import numpy as np

from teleopnet import channels
from teleopnet.loop_gap import LoopGap
from teleopnet.recording.writer import McapRecorder, tick_encoder
from teleopnet.telemetry_schema import (
    ENCODER,
    ChannelTelemetry,
    EnergyTelemetry,
    LoopTelemetry,
    PlantTelemetry,
    ProxyDirectionTelemetry,
    ProxyTelemetryMessage,
    RecorderTelemetry,
    SiteTelemetryMessage,
)

if TYPE_CHECKING:
    from teleopnet.rt_clock import RtClock
    from teleopnet.site import Site

__all__ = ["DEFAULT_HZ", "TELEMETRY_QOS", "LoopTap", "ProxyTelemetry", "SiteTelemetry"]

DEFAULT_HZ = 40.0
PEER_LOST_S = 0.5
LATE_BURST = 10  # late ticks within one second that raise the alert
DELAY_WINDOW_S = 5.0  # the measured delay bound is the max over this window


def _qos() -> dict[str, Any]:
    import zenoh

    return {"priority": zenoh.Priority.DATA_LOW,
            "congestion_control": zenoh.CongestionControl.DROP,
            "reliability": zenoh.Reliability.BEST_EFFORT}


TELEMETRY_QOS = _qos()

STATE_INDEX = {s: i for i, s in enumerate(channels.STATES)}


def unix_origin_ns(t0_mono_ns: int) -> int:
    """The wall-clock instant of a ``CLOCK_MONOTONIC`` instant (ns)."""
    return time.time_ns() - time.monotonic_ns() + t0_mono_ns


class LoopTap:
    """The loop's only telemetry/recording hook. Build it before the loop, call
    :meth:`start` right after ``clock.start()``, then :meth:`after_tick` after each tick."""

    def __init__(self, site: Site, clock: RtClock, decoder: Any, *,
                 recorder: McapRecorder | None = None, telemetry: SiteTelemetry | None = None,
                 telemetry_hz: float = DEFAULT_HZ) -> None:
        self.site, self.clock, self.dec = site, clock, decoder
        self.side = site.side
        self.recorder = recorder
        self.telemetry = telemetry
        self.dt = site.dt_s
        rate = 1.0 / site.dt_s
        self.every = max(1, round(rate / telemetry_hz))
        self.k = 0
        self.jit_max_ns = 0
        self.delay_max = -math.inf
        self.t0_unix_ns = 0
        self.latest: tuple[Any, ...] | None = None
        #: the site–plant port with an external plant (``teleopnet.plant.port``), else None
        self.port: Any = getattr(site.arm, "port", None)
        self._ch = -1
        if recorder is not None:
            self._ch = recorder.add_channel(channels.topic(self.side, "tick"), "tick",
                                            tick_encoder(site.n))

    def start(self, run_meta: dict[str, Any]) -> None:
        """After ``clock.start()``: the clock origin is known; open the recording."""
        self.t0_unix_ns = unix_origin_ns(self.clock.t0_ns)
        meta = dict(run_meta, t0_mono_ns=self.clock.t0_ns, t0_unix_ns=self.t0_unix_ns)
        if self.recorder is not None:
            if self.telemetry is not None:
                self.telemetry.record_channel = self.recorder.add_channel(
                    channels.topic(self.side, "telemetry"), "telemetry")
            self.recorder.start(meta)
        if self.telemetry is not None:
            self.telemetry.begin(self, meta)

    def after_tick(self, t: float) -> None:
        """One tick's bookkeeping, after ``site.tick`` (the energies are the site's own)."""
        site = self.site
        clk = self.clock
        jit = clk.wake_ns - clk.deadline_ns
        if jit > self.jit_max_ns:
            self.jit_max_ns = jit
        newest = site.newest
        peer_t = newest.t_send_s if newest is not None else math.nan
        d = t - peer_t
        if d > self.delay_max:
            self.delay_max = d
        rec = self.recorder
        if rec is not None:
            sm = site.safety
            state = (STATE_INDEX[sm.state] if sm is not None
                     else (1 if newest is not None else 0))
            peer_q = newest.payload.get("q") if newest is not None else None
            est = site.estimator
            rec.put(self._ch, self.t0_unix_ns + round(t * 1e9),
                    (t, site.q, site.dq, site.tau, site.tau_ext, peer_q, peer_t, est.tdot(),
                     est.gamma(t), site.arm.kinetic_energy(site.q, site.dq), site.E_ext_J,
                     site.E_port_J, state, jit / 1e3))
        self.k += 1
        if self.telemetry is not None and self.k % self.every == 0:
            self._snapshot(t, peer_t)

    def _snapshot(self, t: float, peer_t: float) -> None:
        site, clk, st = self.site, self.clock, self.dec.stats
        est = site.estimator
        sm = site.safety
        newest = site.newest
        if sm is not None:
            state, reason = sm.state, sm.reason
        else:
            state, reason = ("running", "") if newest is not None else ("waiting", "")
        self.latest = (
            t, site.q, site.dq, site.tau, site.tau_ext,
            newest.payload.get("q") if newest else None, peer_t,
            newest.seq if newest else -1, est.tdot(), est.gamma(t),
            site.arm.kinetic_energy(site.q, site.dq), site.E_ext_J, site.E_port_J, state, reason,
            st.accepted, st.rejected, clk.ticks, clk.late_ticks, clk.skipped_ticks,
            self.jit_max_ns, self.delay_max, site.newest_arrival_s,
            self.recorder.stats.dropped if self.recorder is not None else None,
            self.port.snapshot() if self.port is not None else None,
        )
        self.jit_max_ns = 0
        self.delay_max = -math.inf

    def stop(self) -> None:
        """Stop the telemetry thread (after the loop, before the Zenoh session closes)."""
        if self.telemetry is not None:
            self.telemetry.stop()

    def finish(self, summary: dict[str, Any] | None) -> dict[str, Any] | None:
        """Finish the recording with the exit summary; its statistics (None: not recording)."""
        self.stop()
        if self.recorder is not None:
            return self.recorder.close(summary)
        return None


class SiteTelemetry:
    """The site's telemetry publisher thread (see the module docstring)."""

    def __init__(self, zsession: Any, session_name: str, side: str, law: Any, gains: Any,
                 delay_bounds: Any, *, hz: float = DEFAULT_HZ) -> None:
        from teleopnet import transport

        self.zs = zsession
        self.session_name = session_name
        self.side = side
        self.peer = transport.peer_of(side)
        self.law, self.gains, self.bounds = law, gains, delay_bounds
        self.period_s = 1.0 / hz
        self.key = transport.telemetry_key(session_name, side)
        self.peer_info: dict[str, Any] = {}
        import zenoh

        self.pub: Any = None
        try:
            self.pub = zsession.declare_publisher(self.key, **TELEMETRY_QOS)
            # drained by this thread, in the loop's gap: a callback would parse JSON in a
            # Zenoh thread at the peer's phase, holding the interpreter lock while ticks are due
            self.sub = zsession.declare_subscriber(
                transport.telemetry_key(session_name, self.peer), zenoh.handlers.RingChannel(4))
        except zenoh.ZError as e:
            transport.close_quietly(self.pub)
            raise transport.TransportError(f"cannot declare the telemetry keys under "
                                           f"{self.key}: {e}") from None
        self.record_channel = -1
        self.published = 0
        self._tap: LoopTap | None = None
        self._meta: dict[str, Any] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="telemetry", daemon=True)
        self._hist: deque[tuple[float, int, int, int]] = deque()  # wall, late, seq, received
        self._delays: deque[tuple[float, float]] = deque()  # wall, delay
        self._cpu = (time.monotonic(), resource.getrusage(resource.RUSAGE_SELF))
        self._cpu_pct: float | None = None
        self.gap: LoopGap | None = None
        self._conds: tuple[tuple[float, float], dict[str, bool], list[str]] | None = None

    def _drain_peer(self) -> None:
        """The peer's newest telemetry message, if any came: keep three numbers of it."""
        newest = None
        s = self.sub.try_recv()
        while s is not None:
            newest = s
            s = self.sub.try_recv()
        if newest is None:
            return
        try:
            m = json.loads(newest.payload.to_bytes())
            self.peer_info = {"t0_unix_ns": int(m["t0_unix_ns"]), "pid": m.get("pid"),
                              "delay_max_s": (m.get("channel") or {}).get("delay_max_s"),
                              "wall": time.monotonic()}
        except (ValueError, KeyError, TypeError):
            pass

    def summary(self) -> dict[str, Any]:
        """For the site's exit summary: snapshots published, and where the thread woke."""
        return {"published": self.published, "hz": 1.0 / self.period_s,
                **(self.gap.summary() if self.gap is not None else {})}

    def begin(self, tap: LoopTap, meta: dict[str, Any]) -> None:
        self._tap = tap
        self._meta = meta
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        from teleopnet.transport import close_quietly

        close_quietly(self.sub, self.pub)

    def _schedule(self, tap: LoopTap) -> LoopGap:
        """Each wake in the loop's idle gap, never while a tick is due (``teleopnet.loop_gap``)."""
        return LoopGap(tap.clock, self.period_s)

    def _run(self) -> None:
        last: Any = None
        tap = self._tap
        if tap is None:
            return
        self.gap = gap = self._schedule(tap)
        while not gap.wait(self._stop):
            with contextlib.suppress(Exception):  # a closed session at exit: no peer news
                self._drain_peer()
            snap = tap.latest
            if snap is None or snap is last:
                continue
            last = snap
            try:
                data = ENCODER.encode(self.build(snap))
                self.pub.put(data)
                self.published += 1
                if tap.recorder is not None and self.record_channel >= 0:
                    tap.recorder.put(self.record_channel, time.time_ns(), data)
            except Exception:  # a closed session at exit, ...: telemetry is best effort
                continue

    def build(self, snap: tuple[Any, ...]) -> SiteTelemetryMessage:
        """The telemetry message of one snapshot (in this thread, never on the loop)."""
        (t, q, dq, tau, tau_ext, peer_q, peer_t, peer_seq, tdot, gamma, ke, e_ext, e_port,
         state, reason, received, rejected, ticks, late, skipped, jit_ns, dmax_raw,
         last_arrival, rec_dropped, port) = snap
        now = time.monotonic()
        tap = self._tap
        t0_self = tap.t0_unix_ns if tap is not None else 0
        dt = tap.dt if tap is not None else 0.0
        channel, late_1s = self._channel(now, t, peer_t, peer_seq, dmax_raw, late, received,
                                         rejected, t0_self, float(tdot), float(gamma))
        conds, alerts = self._conditions(channel.delay_max_s, dt)
        alerts.extend(self._alerts(t, state, received, late_1s, last_arrival))
        return SiteTelemetryMessage(
            kind="site", side=self.side, session=self.session_name,
            controller=self.law.name, scenario=self._meta.get("scenario"), pid=os.getpid(),
            t0_unix_ns=t0_self, wall_unix_s=time.time(), t_s=t, q=q.tolist(), dq=dq.tolist(),
            tau=tau.tolist(), tau_ext=_floats(tau_ext),
            error_norm=float(np.linalg.norm(q - peer_q)) if peer_q is not None else None,
            loop=LoopTelemetry(rate_hz=1.0 / dt if dt else None, ticks=ticks,
                               jitter_max_us=jit_ns / 1e3, late_ticks=late,
                               late_ticks_1s=late_1s, skipped_ticks=skipped,
                               cpu_percent=self._cpu_percent(now)),
            channel=channel,
            energy=EnergyTelemetry(kinetic_J=float(ke), E_ext_J=float(e_ext),
                                   E_port_J=float(e_port),
                                   beta_r=float(self.law.beta_r(self.gains)),
                                   has_channel_energy=bool(self.law.has_channel_energy())),
            gain_conditions=conds, state=state, state_reason=reason, alerts=alerts,
            recorder=None if rec_dropped is None else RecorderTelemetry(dropped=rec_dropped),
            plant=None if port is None else PlantTelemetry(*port))

    def _channel(self, now: float, t: float, peer_t: float, peer_seq: int, dmax_raw: float,
                 late: int, received: int, rejected: int, t0_self: int, tdot: float,
                 gamma: float) -> tuple[ChannelTelemetry, int]:
        """The incoming channel (clock-corrected delays, the 5 s bound, the loss over 1 s)
        and the late ticks of the last second."""
        peer = self.peer_info
        offset = ((t0_self - peer["t0_unix_ns"]) / 1e9 if "t0_unix_ns" in peer else None)
        raw = t - peer_t if math.isfinite(peer_t) else None
        delay = raw + offset if raw is not None and offset is not None else None
        dmax = (dmax_raw + offset if offset is not None and math.isfinite(dmax_raw) else None)
        if dmax is not None:
            self._delays.append((now, dmax))
        while self._delays and self._delays[0][0] < now - DELAY_WINDOW_S:
            self._delays.popleft()
        delay_bound = max((d for _, d in self._delays), default=None)
        # late ticks and loss over the last second
        self._hist.append((now, late, peer_seq, received))
        while len(self._hist) > 2 and self._hist[1][0] <= now - 1.0:
            self._hist.popleft()
        h0 = self._hist[0]
        dseq, drecv = peer_seq - h0[2], received - h0[3]
        loss = max(0.0, 1.0 - drecv / dseq) if dseq > 0 else None
        return ChannelTelemetry(delay_s=delay, delay_raw_s=raw, delay_max_s=delay_bound,
                                tdot=tdot, gamma=gamma, received=received, rejected=rejected,
                                loss=loss, peer_seq=peer_seq), late - h0[1]

    def _cpu_percent(self, now: float) -> float | None:
        """The process's CPU over the last second (%), None during the first second."""
        c0_wall, c0 = self._cpu
        if now - c0_wall >= 1.0:
            c1 = resource.getrusage(resource.RUSAGE_SELF)
            self._cpu_pct = (c1.ru_utime - c0.ru_utime + c1.ru_stime - c0.ru_stime) / (
                now - c0_wall) * 100.0
            self._cpu = (now, c1)
        return self._cpu_pct

    def _conditions(self, delay_bound: float | None, dt: float
                    ) -> tuple[dict[str, bool], list[str]]:
        """The law's supported gain conditions for the measured delay bounds, and the alerts
        of those violated (empty until a bound is measured)."""
        from teleopnet.laws.base import DelayBounds, supported

        if delay_bound is None:
            return {}, []
        mine = delay_bound + dt
        other = self.peer_info.get("delay_max_s")
        b = self.bounds
        if self.side == "local":  # incoming is remote→local: T_r
            T_r, T_l = mine, (other + dt if other is not None else b.T_l)
        else:
            T_l, T_r = mine, (other + dt if other is not None else b.T_r)
        # the measured bound is the age of the newest applied peer sample (t − its sender
        # time, clock-corrected, max over the window): it includes what a sample ages while
        # held through a loss burst. PASSIVE rests on the conditions the proofs support.
        # The gains are fixed, so the verdicts change only with the bounds: evaluated again
        # only when they do (a max over 5 s: most snapshots repeat the previous one).
        cached = self._conds
        if cached is None or cached[0] != (T_l, T_r):
            c_conds: dict[str, bool] = {}
            c_alerts: list[str] = []
            for c in supported(self.law.conditions(self.gains,
                                                   DelayBounds(T_l, T_r, b.variable))):
                c_conds[c.name] = c.holds
                if not c.holds:
                    c_alerts.append(f"gain condition {c.name} violated for the measured "
                                    f"delay bound T̄_l={T_l * 1e3:.0f} ms, "
                                    f"T̄_r={T_r * 1e3:.0f} ms")
            cached = self._conds = ((T_l, T_r), c_conds, c_alerts)
        return dict(cached[1]), list(cached[2])

    @staticmethod
    def _alerts(t: float, state: str, received: int, late_1s: int, last_arrival: float
                ) -> list[str]:
        """The late-tick burst and the lost peer."""
        alerts: list[str] = []
        if late_1s >= LATE_BURST:
            alerts.append(f"late-tick burst: {late_1s} ticks > 1 ms late in the last second")
        silent = t - last_arrival
        if state == "safe-hold" or (received > 0 and silent > PEER_LOST_S):
            alerts.append(f"peer lost: no packet for {silent:.1f} s" if math.isfinite(silent)
                          else "peer lost")
        return alerts


def _floats(x: Any) -> list[float]:
    """A vector (an array, or a list) as a list of floats."""
    return x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]


class ProxyTelemetry:
    """teleop-netem's telemetry thread: per direction, the ground-truth delay it imposes."""

    def __init__(self, zsession: Any, session_name: str, proxy: Any, *, hz: float = 20.0,
                 recorder: McapRecorder | None = None) -> None:
        from teleopnet import transport

        self.proxy = proxy
        self.session_name = session_name
        self.period_s = 1.0 / hz
        self.pub = zsession.declare_publisher(transport.telemetry_key(session_name, "proxy"),
                                              **TELEMETRY_QOS)
        self.recorder = recorder
        self.record_channel = (recorder.add_channel(channels.topic("proxy", "telemetry"),
                                                    "proxy_telemetry")
                               if recorder is not None else -1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="proxy-telemetry", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        from teleopnet.transport import close_quietly

        close_quietly(self.pub)

    def build(self) -> ProxyTelemetryMessage:
        dirs = {}
        for b in self.proxy.bridges:
            st = b.direction.stats
            n = b.imposed_delay.count
            dirs[b.name] = ProxyDirectionTelemetry(
                delay_s=getattr(b, "last_delay_s", None),
                imposed_delay_mean_ms=b.imposed_delay.sum_ns / n / 1e6 if n else None,
                sent=st.sent, dropped=st.dropped, duplicated=st.duplicated,
                delivered=b.published, rejected=b.rejected)
        return ProxyTelemetryMessage(kind="proxy", session=self.session_name, pid=os.getpid(),
                                     wall_unix_s=time.time(), directions=dirs)

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                data = ENCODER.encode(self.build())
                self.pub.put(data)
                if self.recorder is not None:
                    self.recorder.put(self.record_channel, time.time_ns(), data)
            except Exception:
                continue
