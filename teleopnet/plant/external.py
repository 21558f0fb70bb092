"""The site's side of the plant boundary (``teleop-local``/``teleop-remote --plant external``).

Three pieces, chosen once when the site is built (the in-process path runs none of them):

- :class:`PlantLink`: the Zenoh subscriber of the plant's states (a callback that only keeps
  the bytes and wakes the loop) and the publisher of the site's commands;
- :class:`PlantClock`: the site's clock when a plant keeps time. ``wait()`` returns when a
  valid state arrives (decoded and checked by ``teleopnet.plant.messages.PlantDecoder``:
  refused ones are counted by reason, never used); its own timer is only the watchdog: with no
  valid state for ``timeout_s`` it returns anyway and, until states return, ticks at the
  site's period. The site's time ``t`` stays on the period grid, at least one period after the
  previous tick (the peer's sender-time checks hold);
- :class:`ExternalArm`: the site's ``Arm`` (the same Pinocchio model, which the laws, the
  safety layer and the telemetry read) whose :meth:`~ExternalArm.step` publishes the command
  instead of integrating: an effort ``τ`` (the torque the in-process arm would integrate), or
  an impedance around the state the tick used (``q_d = q``, ``q̇_d = q̇``, the flags' ``K``,
  ``B``, ``τ_ff = τ``). With a plant that compensates gravity (state ``gcomp``), ``g(q)`` is
  taken out of the command.

:func:`plant_tick` wraps ``Site.tick``: a fresh state becomes the site's ``(q, q̇)`` before
the tick, and its measured external torque (``tau_ext``, when the plant has one and it is not
zero) is added to the tick's ``tau_ext`` after it (what the telemetry and the station's contact
arrow show); with no state (the plant is gone or not yet there) the site is put in the existing
safe hold, re-entered each tick so the peer's packets alone cannot resume it, and sends no
command (it would answer no state: the plant, its commands stopped, holds); when states
return the hold ends as every hold does — through the resume ramp on the peer's next packet.
Each fresh state and each command also go through the site's
:class:`~teleopnet.plant.port.PlantPort` (the port's energy; the TDPA with ``--plant-tdpa``).
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from teleopnet.arm import Arm
from teleopnet.auth import NO_NONCE
from teleopnet.errors import ConfigError, WireError
from teleopnet.plant.flags import link_keys
from teleopnet.plant.messages import (
    PlantDecoder,
    PlantStateMessage,
    encode_command,
    rate_ratio,
)
from teleopnet.plant.port import PlantPort
from teleopnet.rt_clock import Histogram
from teleopnet.safety import SAFE_HOLD

if TYPE_CHECKING:
    from teleopnet.arm import Vec
    from teleopnet.auth import Authenticator

__all__ = ["ExternalArm", "PlantClock", "PlantLink", "plant_tick"]

#: a tick that wakes more than this after its grid point is late (as ``RtClock``'s default)
LATE_NS = 1_000_000
#: state samples kept between two ticks (the newest valid one is used)
STATE_RING = 16


class PlantLink:
    """The state subscriber and the command publisher of ``side``'s plant on ``session``."""

    def __init__(self, zs: Any, session: str, side: str, via_proxy: bool = False) -> None:
        from teleopnet import transport

        self.command_key, self.state_key = link_keys(session, side, via_proxy)
        self.samples: deque[bytes] = deque(maxlen=STATE_RING)
        self.arrived = threading.Event()
        self.pub: Any = None
        self.sub: Any = None
        try:
            self.pub = zs.declare_publisher(self.command_key, **transport.CONTROL_QOS)
            self.sub = zs.declare_subscriber(self.state_key, self._on_state)
        except Exception as e:
            self.close()
            raise transport.TransportError(f"cannot declare {self.command_key} / "
                                           f"{self.state_key}: {' '.join(str(e).split())}"
                                           ) from None

    def _on_state(self, sample: Any) -> None:
        """(Zenoh thread) keep the bytes, wake the loop; nothing else runs here."""
        self.samples.append(sample.payload.to_bytes())
        self.arrived.set()

    def close(self) -> None:
        from teleopnet import transport

        transport.close_quietly(self.sub, self.pub)
        self.sub = self.pub = None


class PlantClock:
    """The site's clock driven by the plant's states (module doc): the attributes of
    ``teleopnet.rt_clock.RtClock`` the loop, the telemetry and the background threads read
    (``RtClock`` is compiled: it cannot be subclassed). ``state``: the newest valid state of
    this tick, None when it ticked on the watchdog."""

    def __init__(self, rate_hz: float, timeout_s: float, decoder: PlantDecoder,
                 clock_ns: Callable[[], int] = time.monotonic_ns, prog: str = "teleop") -> None:
        self.prog = prog
        self.period_ns = round(1e9 / rate_hz)
        self.timeout_ns = round(timeout_s * 1e9)
        self.decoder = decoder
        self._clock = clock_ns
        self.link: PlantLink | None = None
        self.port: PlantPort | None = None  # the site–plant port (its figures in the summary)
        self.via_proxy = False  # the link runs through teleop-netem (--plant-via-proxy)
        self.state: PlantStateMessage | None = None
        self.fresh = False  # the previous tick had a state
        self.seen = False  # a state ever arrived
        self.stale_ticks = 0
        self.first_reason: dict[str, str] = {}  # the first refusal of each reason
        self.started = False
        self.t0_ns = self.deadline_ns = self.wake_ns = self.idle_ns = 0
        self.ticks = self.late_ticks = self.skipped_ticks = 0
        self.lateness = Histogram()
        self.period_error = Histogram()
        self._prev_wake_ns = 0
        self._t_ns = -self.period_ns  # the previous tick's t, ns on the grid
        #: site ticks per plant state (a slower plant: ``rate_ratio``); of the newest state,
        #: ``held`` ticks so far beyond its own (``held_ticks`` in all)
        self.ratio = 1
        self.held = self.held_ticks = 0

    @property
    def period_s(self) -> float:
        return self.period_ns / 1e9

    @property
    def next_deadline_ns(self) -> int:
        """The next tick's grid point (the background threads' idle-gap estimate)."""
        return self.deadline_ns + self.period_ns

    def start(self) -> int:
        now = self._clock()
        self.t0_ns = self._prev_wake_ns = now
        self.started = True
        return now

    def _take(self) -> PlantStateMessage | None:
        """The newest valid state among those arrived (the others are counted and dropped)."""
        link = self.link
        if link is None:
            return None
        link.arrived.clear()  # before draining: a sample appended meanwhile sets it again
        newest: PlantStateMessage | None = None
        samples, decode = link.samples, self.decoder.decode
        while samples:
            try:
                newest = decode(samples.popleft())
            except WireError as e:
                if e.reason not in self.first_reason:  # the first of each reason, once
                    self.first_reason[e.reason] = str(e)
                    print(f"{self.prog}: refused a plant state ({e.reason}): {e}",
                          file=sys.stderr)
        return newest

    def wait(self) -> float:
        """Block until a valid state or the watchdog (module doc); the tick's ``t``, s."""
        if not self.started:
            self.start()
        P = self.period_ns
        now = self._clock()
        self.idle_ns = now
        if self.fresh and self.held < self.ratio - 1:  # a slower plant: its state holds on
            self.held += 1
            self.held_ticks += 1
            due = self.t0_ns + self._t_ns + P  # this tick's grid point
            if now < due:
                time.sleep((due - now) / 1e9)
                now = self._clock()
        else:
            self.held = 0
            limit = self._prev_wake_ns + (self.timeout_ns if self.fresh else P)
            state = self._take()
            while state is None and now < limit:
                if self.link is not None:
                    self.link.arrived.wait((limit - now) / 1e9)
                else:
                    time.sleep((limit - now) / 1e9)
                state = self._take()
                now = self._clock()
            self.state = state
            self.fresh = state is not None
            if state is None:
                self.stale_ticks += 1
            else:
                self.seen = True
                self.ratio = rate_ratio(state.dt, P / 1e9) or 1
        t_ns = max(self._t_ns + P, (now - self.t0_ns) // P * P)
        if self.ticks:  # grid points passed without a tick (states bunched, or none came)
            self.skipped_ticks += (t_ns - self._t_ns) // P - 1
        self._t_ns = t_ns
        self.deadline_ns = self.t0_ns + t_ns
        late = now - self.deadline_ns
        self.lateness.add(late)
        if late > LATE_NS:
            self.late_ticks += 1
        if self.ticks:
            self.period_error.add(abs(now - self._prev_wake_ns - P))
        self.wake_ns = self._prev_wake_ns = now
        self.ticks += 1
        return t_ns / 1e9

    def summary(self) -> dict[str, Any]:
        """The keys of ``RtClock.summary`` (the wake's jitter against the states' pace)."""
        pe, la = self.period_error.summary(), self.lateness.summary()
        return {"ticks": self.ticks, "late_ticks": self.late_ticks,
                "skipped_ticks": self.skipped_ticks, "stalls": 0, "longest_stall_ms": 0.0,
                **{f"period_jitter_{k[:-3]}_us": v for k, v in pe.items() if k != "mean_us"},
                **{f"lateness_{k[:-3]}_us": v for k, v in la.items() if k != "mean_us"}}

    def plant_summary(self) -> dict[str, Any]:
        st = self.decoder.stats.as_dict()
        out = {"states_accepted": st["accepted"], "states_rejected": st["rejected"],
               "states_rejected_by_reason": st["rejected_by_reason"],
               "plant_restarts": st["peer_restarts"], "stale_ticks": self.stale_ticks,
               "rate_ratio": self.ratio, "held_ticks": self.held_ticks,
               "timeout_s": self.timeout_ns / 1e9}
        port = self.port
        if port is not None:  # the site–plant port's energy at exit (the telemetry's plant)
            mode, tdpa, _, e_port, e_plant, diss, active, _ = port.snapshot()
            out.update(mode=mode, tdpa=tdpa, E_port_J=e_port, E_plant_J=e_plant,
                       tdpa_dissipated_J=diss, tdpa_active_ticks=active)
        return out


class ExternalArm(Arm):
    """The site's arm when a plant runs it (module doc): every model method is the in-process
    arm's; :meth:`step` publishes the command and returns the state unchanged (the plant's next
    state replaces it)."""

    session: str
    side: str
    put: Callable[[bytes], Any] | None
    auth: Authenticator | None
    epoch: int
    impedance: tuple[Vec, Vec] | None
    ref: int
    gcomp: bool
    t_s: float
    cmd_seq: int
    nonce: bytes  # the plant's receiver nonce (its newest state's): commands are signed over it
    port: PlantPort | None
    adds_gravity: bool
    stale: bool  # this tick has no fresh state: no command (the plant's own hold takes over)
    _g: Vec
    _zero_g: Vec

    @classmethod
    def of(cls, arm: Arm, session: str, side: str, epoch: int,
           auth: Authenticator | None = None, impedance: tuple[float, float] | None = None,
           port: PlantPort | None = None, adds_gravity: bool = True) -> ExternalArm:
        """``arm`` (its model, limits and compiled step shared, not copied) as an external
        arm; ``impedance = (K, B)`` sends impedance commands with those gains on every joint,
        None effort commands; ``port`` measures the site–plant port (and runs its TDPA);
        ``adds_gravity``: the site's torques carry ``g(q)`` (A2)."""
        ext = cls.__new__(cls)
        ext.__dict__.update(arm.__dict__)
        ext.session, ext.side, ext.epoch, ext.auth = session, side, epoch, auth
        ext.put = None  # the command publisher, once the Zenoh session is open
        ext.impedance = None if impedance is None else (np.full(arm.nq, float(impedance[0])),
                                                        np.full(arm.nq, float(impedance[1])))
        ext.ref = 0
        ext.gcomp = False
        ext.t_s = 0.0
        ext.cmd_seq = 0
        ext.nonce = NO_NONCE
        ext.port, ext.adds_gravity = port, adds_gravity
        ext.stale = False
        ext._g, ext._zero_g = np.zeros(arm.nq), np.zeros(arm.nq)
        return ext

    def with_parameters(self, theta: Any) -> Arm:
        """A plain in-process :class:`Arm` with those parameters (a law's model; it never
        commands the plant)."""
        plain = Arm(self.name, self.model)
        plain.ee_frame_id = self.ee_frame_id
        return plain.with_parameters(theta)

    def step(self, q: Vec, v: Vec, tau: Vec, dt_s: float) -> tuple[Vec, Vec]:
        """Publish the command for the state ``(q, v)`` (module doc); returns it unchanged.
        With a :class:`~teleopnet.plant.port.PlantPort` the port's energy is counted and, in
        effort mode with its TDPA, the torque is the passivity controller's. On a tick
        without a fresh state (:attr:`stale`: the watchdog's) nothing is sent: a command
        would answer no state (the site's hold torque on a frozen ``q``, ``q̇`` is a constant
        torque), and the plant, its commands stopped, applies its own hold."""
        if self.stale:
            return q, v
        port, imp = self.port, self.impedance
        if port is not None:
            g = self._g
            g.fill(0.0)
            if self.adds_gravity:
                self.add_gravity(g, q)  # the site's A2 term, left out of the port's torque
            tau_port = tau - g
            out = port.command(tau_port, v) if imp is None else tau_port
            if self.gcomp:  # the plant adds g(q) itself
                tau, port.g_sent = out, self._zero_g
            else:
                if out is not tau_port:  # the TDPA's damping (else τ as it was, bit for bit)
                    tau = out + g
                port.g_sent = g.copy()
        elif self.gcomp:  # the plant adds g(q) itself
            tau = tau - self.gravity(q)
        data = encode_command(self.session, self.side, self.epoch, self.cmd_seq, self.t_s,
                              self.ref, tau, None if imp is None else (q, v, imp[0], imp[1]),
                              self.auth, nonce=self.nonce)
        self.cmd_seq += 1
        put = self.put
        if put is not None and (self.auth is None or self.nonce != NO_NONCE):  # acceptable
            put(data)
        return q, v


def plant_tick(site: Any, clock: PlantClock, arm: ExternalArm,
               tick: Callable[[float, Any, Any], Any]) -> Callable[[float, Any, Any], Any]:
    """``Site.tick`` with the plant's state in front (module doc)."""
    timeout_s = clock.timeout_ns / 1e9
    lost = False  # the site holds because of the plant

    def run(t: float, arrived: Any, send: Any) -> Any:
        nonlocal lost
        st = clock.state
        sm = site.safety
        port = arm.port
        if port is not None:
            port.tick(t)
        if st is not None:
            site.q = np.array(st.q)
            site.dq = np.array(st.dq)
            arm.ref, arm.gcomp, arm.nonce = st.seq, st.gcomp, clock.decoder.peer_nonce
            if port is not None and not clock.held:  # once per state; before this
                port.state(st)  # tick's command replaces port.g_sent
            if lost and sm is not None:  # back: the peer's next packet resumes (the ramp)
                sm.enter_hold(t, "the plant's states are back", site.q, site.newest_arrival_s)
            lost = False
        else:
            if port is not None:
                port.stale_ticks += 1
            if sm is not None:
                why = (f"no state from the plant for {timeout_s:.3f} s (its watchdog)"
                       if clock.seen else "waiting for the plant's first state")
                # an arrival time no packet reaches: only the plant's return ends this hold
                # (re-entered each tick: a peer restart's hold must not end it; since: kept)
                since = sm.since_s if lost and sm.state == SAFE_HOLD else t
                sm.enter_hold(since, why, site.q, math.inf)
                lost = True
        arm.t_s = t
        arm.stale = st is None
        out = tick(t, arrived, send)
        if st is not None and len(st.tau_ext) == site.n and any(st.tau_ext):
            # the plant measures the external torque (a contact): the tick's τ_h or τ_e as
            # the telemetry and the station show it, beside the site's own environment's
            site.tau_ext = site.tau_ext + np.array(st.tau_ext)
        return out

    return run


def external_site(site: Any, session: str, side: str, auth: Authenticator | None,
                  args: Any, nonce: bytes | None = None) -> PlantClock:
    """Make ``site`` run an external plant (``--plant external``): its arm becomes an
    :class:`ExternalArm`; returns the :class:`PlantClock` that replaces its timer."""
    from teleopnet.envelope import PROCESS_EPOCH

    imp = ((args.plant_stiffness, args.plant_damping) if args.plant_mode == "impedance"
           else None)
    tdpa = bool(getattr(args, "plant_tdpa", False))
    if tdpa and args.plant_mode != "effort":
        raise ConfigError("--plant-tdpa runs the TDPA on an effort port: use it with "
                          "--plant-mode effort (impedance closes its spring-damper at the "
                          "plant, without the link's delay)")
    port = PlantPort(site.n, site.dt_s, args.plant_mode, tdpa)
    site.arm = ExternalArm.of(site.arm, session, side, PROCESS_EPOCH, auth, imp, port,
                              site.gravity_compensated)
    # the plant is the arm's world: teleop-plant builds the scenario's environment as MuJoCo
    # geometry, a robot touches the real one; the site adds no spring wall of its own
    site.environment = None
    sm = site.safety
    timeout = args.plant_timeout_s or (sm.timeout_s if sm is not None else 0.1)
    dec = PlantDecoder(PlantStateMessage, session, side, site.n, auth=auth, dt_s=site.dt_s,
                       nonce=nonce)  # the site's receiver nonce: states over another refused
    clock = PlantClock(1.0 / site.dt_s, timeout, dec, prog=f"teleop-{side}")
    clock.port = port
    clock.via_proxy = bool(getattr(args, "plant_via_proxy", False))
    return clock


def attach(zs: Any, session: str, side: str, clock: PlantClock, arm: ExternalArm) -> PlantLink:
    """Declare the plant link on ``zs`` and connect the clock and the arm to it."""
    link = PlantLink(zs, session, side, clock.via_proxy)
    clock.link = link
    arm.put = link.pub.put
    return link
