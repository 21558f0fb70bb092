"""One side of the teleoperator: its arm, its half of the law, its Ṫ estimator and receive policy.

The same ``Site`` runs in the lockstep simulator and in the real-time processes (``sites/``): the
caller owns the clock and the channel, and calls ``tick(t_s, received)`` once per control period
with the packets that arrived since the last tick. A tick is:

1. *receive*: every arrived packet feeds the Ṫ estimator (Remark 4); the newest by sender time
   wins, older ones (reordered, duplicated) are ignored;
   every sequence number is used at most once (``teleopnet.envelope.ReplayWindow``, the
   receivers' one window: a duplicate or a packet too late for the window of
   :data:`SEQ_WINDOW` counts as ignored);
2. *peer view*: the newest payload; a wave older than ``wave_hold_s`` at the receiver is lost
   and, with ``wave_loss = "zero"`` (the simulator's default, passive under loss; the
   real-time sites default to ``energy-bounded``, see :data:`REALTIME_WAVE_LOSS`), replaced by
   the zero wave; with ``"hold"`` the last wave is repeated (not passive, Remark 5: for
   comparison only); with ``"energy-bounded"`` the last wave is held, or scaled down, only
   while the wave energy received so far covers what it would output (below);
3. *control*: the law half's pure ``step`` → torque τ_i and the payload to send; with
   ``tdpa = true`` the time-domain passivity controller (``teleopnet.tdpa``) then adds just the
   damping that keeps the two-port's observed energy ≥ 0;
4. *actuate*: A2 gravity pre-compensation and the sign of eq. (1): the local arm receives
   ``g_l − τ_l`` (its torque is subtracted), the remote arm ``τ_r + g_r``; plus the human's
   ``τ_h`` (local) or the environment's ``−τ_e`` (remote). The arm integrates one period with the
   torque held (``Arm.step``).

Energy-bounded wave reconstruction. A wave sample ``s`` stands for the energy ``½|s|² dt`` its
sender put into the channel for one period (power ``½(|s⁺|² − |s⁻|²)``, (13)). The site keeps a
budget: every newly received wave sample (also a reordered one that is never applied, each once)
credits ``½|s|² dt``; every tick debits what the wave it applies releases, ``½|s_out|² dt`` (before
the γ of (24), which only lowers it). When the fresh wave is missing the last one is held while
the budget covers it, then scaled so that it uses exactly the rest, then zero. So the energy a
site takes out of the channel never exceeds the energy that reached it, which never exceeds what
the peer put in: the channel energy (25) stays ≥ 0 under any loss, reordering or duplication.

Peer restarts: :meth:`Site.reset_peer` (the real-time loop calls it when the decoder sees a new
epoch of the peer, or the peer's liveliness token disappears) forgets the peer's packets, the Ṫ
estimate, the budget and the TDPA observers, and puts the site in safe hold (with a safety
layer), from which it resumes through the ramp when the new peer's packets arrive.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from teleopnet.delay_rate import DelayRateEstimator
from teleopnet.envelope import ReplayWindow
from teleopnet.errors import ConfigError
from teleopnet.laws.base import Half, Law, Measurement, PeerView, Side
from teleopnet.packet import Packet, Vec
from teleopnet.safety import RUNNING, SAFE_HOLD, SafetyConfig, SafetyMonitor, all_finite
from teleopnet.site_config import (  # noqa: F401 - re-exported: the [site] table's schema
    DEFAULT_WAVE_LOSS,
    REALTIME_WAVE_LOSS,
    WAVE_LOSSES,
    ReceivePolicy,
    WaveLoss,
)
from teleopnet.tdpa import FIELD as TDPA_FIELD
from teleopnet.tdpa import PassivityController

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable

    from teleopnet.arm import Arm
    from teleopnet.environment import Environment
    from teleopnet.human import Hand

#: sequence numbers a site remembers to use each packet at most once
SEQ_WINDOW = 256


class Site:
    """Arm + law half + receive path of one side. See the module docstring for a tick."""

    def __init__(
        self,
        side: Side,
        law: type[Law],
        gains: Any,
        arm: Arm,
        dt_s: float,
        q0: Vec,
        *,
        human: Hand | None = None,
        environment: Environment | None = None,
        policy: ReceivePolicy | None = None,
        safety: SafetyConfig | None = None,
        delay_bound_s: float = 0.0,
    ) -> None:
        self.side = side
        self.law = law
        self.arm = arm
        self.dt_s = dt_s
        self.n = arm.nq
        if q0.shape != (self.n,):
            raise ConfigError(f"initial q_{side} has {q0.shape[0]} entries: the arm has {self.n}")
        self.policy = policy or ReceivePolicy()
        half_cls = law.Local if side == "local" else law.Remote
        self.gains = gains
        self.half: Half = half_cls(gains, arm, dt_s)
        self.sends = law.LOCAL_SENDS if side == "local" else law.REMOTE_SENDS
        self.receives = law.REMOTE_SENDS if side == "local" else law.LOCAL_SENDS
        self.tdpa: PassivityController | None = None
        if self.policy.tdpa:
            self.tdpa = PassivityController(side, self.n, dt_s)
            self.sends = (*self.sends, TDPA_FIELD)
            self.receives = (*self.receives, TDPA_FIELD)
        self.waves = tuple(k for k in self.receives if k in law.WAVE_FIELDS)
        self.gravity_compensated = law.GRAVITY_COMPENSATED
        self.human = human
        self.environment = environment
        self.estimator = DelayRateEstimator(self.policy.delay_rate)
        self.q = q0.astype(float).copy()
        self.dq = np.zeros(self.n)
        self.seq = 0
        # receive state
        self.newest: Packet | None = None
        self.newest_arrival_s = -math.inf
        self.received = 0
        self.ignored_old = 0
        self.waves_lost_ticks = 0
        self.waves_scaled_ticks = 0  # energy-bounded: the held wave was scaled down
        self.peer_resets = 0
        self._window = ReplayWindow(SEQ_WINDOW)  # each sequence number used once
        self._budget = 0.0  # energy-bounded: wave energy received and not yet output
        self._newest_wave_energy = 0.0  # energy-bounded: ½ dt Σ|s|² of the newest's waves
        self._energy_bounded = self.policy.wave_loss == "energy-bounded"
        # last tick's outputs (telemetry, energy bookkeeping)
        self.tau = np.zeros(self.n)  # the tutorial's τ_i
        self._no_ext = np.zeros(self.n)
        self.tau_ext = self._no_ext  # τ_h (local) or τ_e (remote) of the last tick
        self.ext_active = False  # the hand or the wall applied a force at the last tick
        #: energy taken from the hand, E_h = −∫q̇_lᵀτ_h (local), or given to the environment,
        #: E_e = ∫q̇_rᵀτ_e (remote), so far (5), J: each tick adds the held torque's work
        #: τᵀ(q_{k+1} − q_k)
        self.E_ext_J = 0.0
        self._ext_sign = -1.0 if side == "local" else 1.0
        #: ∫q̇_sᵀτ_s so far: energy into this side's channel port, J (E(t) of (25) is the
        #: local's minus the remote's)
        self.E_port_J = 0.0
        self.u = np.zeros(self.n)  # total actuator torque applied to the arm
        self.dq_prev = np.zeros(self.n)
        self._defaults = {
            k: (self.q.copy() if k == "q" else np.zeros(self.n)) for k in self.receives
        }
        self.view = PeerView(values=dict(self._defaults))
        self._applied: Packet | None = None  # the packet whose payload is in self.view
        self._zeroed = False  # its waves were replaced by zeros (lost)
        self._meas = Measurement(0.0, self.q, self.dq)
        self.half.reset(self._meas)
        self.safety: SafetyMonitor | None = None
        if safety is not None and safety.enabled:
            timeout = safety.watchdog_timeout_s or (delay_bound_s + 0.1)
            self.safety = SafetyMonitor(safety, side, arm, timeout)

    # -- receive -----------------------------------------------------------------------------
    def receive(self, t_recv_s: float, packet: Packet) -> None:
        """Feed one arrived packet (any order, duplicates allowed: each is used once)."""
        if not self._window.take(packet.seq):
            self.ignored_old += 1  # a duplicate, or too late to tell
            return
        self.received += 1
        self.estimator.update(t_recv_s, packet.t_send_s)
        e = 0.0
        if self._energy_bounded:
            pl = packet.payload
            for k in self.waves:
                w = pl[k]
                e += 0.5 * self.dt_s * float(w.dot(w))
            self._budget += e
        if self.newest is None or packet.t_send_s > self.newest.t_send_s:
            self.newest = packet
            self.newest_arrival_s = t_recv_s
            self._newest_wave_energy = e
        else:
            self.ignored_old += 1

    def reset_peer(self, t_s: float, reason: str) -> None:
        """The peer restarted or is gone: forget its packets and go to safe hold (module doc)."""
        self.peer_resets += 1
        if self.safety is not None:
            self.safety.enter_hold(t_s, reason, self.q, self.newest_arrival_s)
        self.newest = None
        self._applied = None
        self._zeroed = False
        self._window.reset()
        self._budget = 0.0
        self.view.values.update(self._defaults)
        self.view.received = False
        self.estimator = DelayRateEstimator(self.policy.delay_rate)
        if self.tdpa is not None:
            self.tdpa.reset()

    def _bound_waves(self, newest: Packet) -> None:
        """Energy-bounded reconstruction: the view's waves within the budget (module doc)."""
        view, pl = self.view, newest.payload
        e = self._newest_wave_energy  # ½ dt Σ|s|² of its waves, computed on receive
        if e <= self._budget:
            self._budget -= e
            for k in self.waves:
                view.values[k] = pl[k]
            return
        c = math.sqrt(self._budget / e) if self._budget > 0.0 else 0.0
        self._budget = 0.0
        self.waves_scaled_ticks += 1
        for k in self.waves:
            view.values[k] = c * pl[k]

    def _peer_view(self, t_s: float) -> PeerView:
        view = self.view
        newest = self.newest
        if newest is not None and self._energy_bounded:
            if newest is not self._applied:
                view.values.update(newest.payload)
                view.received = True
                self._applied = newest
            elif self.waves and t_s - self.newest_arrival_s > self.policy.wave_hold_s:
                self.waves_lost_ticks += 1
            if self.waves:
                self._bound_waves(newest)
        elif newest is not None:
            if newest is not self._applied:
                view.values.update(newest.payload)
                view.received = True
                self._applied = newest
                self._zeroed = False
            elif self.waves and t_s - self.newest_arrival_s > self.policy.wave_hold_s:
                self.waves_lost_ticks += 1
                if self.policy.wave_loss == "zero" and not self._zeroed:
                    for k in self.waves:
                        view.values[k] = self._defaults[k]
                    self._zeroed = True
        if self.law.USES_GAMMA:
            est = self.estimator
            view.tdot = est.tdot()
            view.gamma = est.gamma(t_s)
        return view

    # -- one control period -----------------------------------------------------------------
    def tick(self, t_s: float, arrived: Iterable[Packet] = (),
             send: Callable[[Packet], Any] | None = None) -> Packet:
        """Run one control period at ``t_s`` (this site's clock) with the packets that arrived
        since the last tick (received at ``t_s``: the loop drains its buffer at the tick), and
        return the packet to send. ``send(packet)``, if given, is called with it as soon as it
        is computed, before the arm is integrated (the real-time loop publishes from there:
        the integration's ~50 µs stay out of the one-way latency; the packet is the same)."""
        for pkt in arrived:
            self.receive(t_s, pkt)
        sm = self.safety
        if sm is not None:
            sm.update(t_s, self.newest_arrival_s, self.q, self.dq)
        view = self._peer_view(t_s)
        meas = self._meas
        meas.t_s, meas.q, meas.dq = t_s, self.q, self.dq
        tau, payload = self.half.step(meas, view)
        if sm is not None:
            tau, payload = self._supervise(sm, t_s, tau, payload)
        pc = self.tdpa
        if pc is not None:
            tau = pc.step(tau, self.dq, view.values[TDPA_FIELD])
            payload[TDPA_FIELD] = pc.E_in.copy()
        self.tau = tau
        pkt = Packet(self.seq, t_s, payload)
        self.seq += 1
        if send is not None:
            send(pkt)
        self.actuate(t_s, tau)
        return pkt

    def _supervise(self, sm: SafetyMonitor, t_s: float, tau: Vec,
                   payload: dict[str, Vec]) -> tuple[Vec, dict[str, Vec]]:
        """Safety layer: never apply a non-finite torque; safe hold; resume ramp."""
        if not (all_finite(tau) and all(map(all_finite, payload.values()))):
            sm.nonfinite += 1
            sm.enter_hold(t_s, "the law produced a non-finite torque: not applied, law state "
                               "reset", self.q, self.newest_arrival_s)
            half_cls = type(self.half)
            self.half = half_cls(self.gains, self.arm, self.dt_s)
            self.half.reset(self._meas)
            _, payload = self.half.step(self._meas, self.view)
            payload = {k: (v if np.isfinite(v).all() else np.zeros(self.n))  # never send NaN
                       for k, v in payload.items()}
        if sm.state == SAFE_HOLD:
            return sm.hold_torque(self.q, self.dq), payload
        if sm.state == RUNNING:
            s = sm.blend(t_s)
            if s < 1.0:
                return s * tau + (1.0 - s) * sm.hold_torque(self.q, self.dq), payload
        return tau, payload

    def actuate(self, t_s: float, tau: Vec) -> None:
        """Apply τ_i to the simulated arm with A2 and eq. (1)'s signs, and integrate a period."""
        q, dq = self.q, self.dq
        if self.side == "local":
            u = -tau  # eq. (1): τ_l is subtracted
            ext = self.human.torque(t_s, q, dq) if self.human is not None else None
        else:
            u = tau.copy()
            ext = self.environment.torque(q, dq) if self.environment is not None else None
        if self.gravity_compensated:
            self.arm.add_gravity(u, q)  # A2: u += g(q)
        sm = self.safety
        if sm is not None:
            if not all_finite(u):  # e.g. gravity of a corrupted state: never applied
                sm.nonfinite += 1
                sm.enter_hold(t_s, "non-finite actuator torque: not applied", q,
                              self.newest_arrival_s)
                u = np.zeros(self.n)
            u = sm.clip(u)  # actuator limits
        if ext is None:
            total = u
            self.ext_active = False
            self.tau_ext = self._no_ext
        else:
            self.ext_active = True
            self.tau_ext = ext
            total = u + ext if self.side == "local" else u - ext  # +τ_h, or −τ_e (eq. 1)
        self.q, self.dq = self.arm.step(q, dq, total, self.dt_s)
        if ext is not None:
            self.E_ext_J += self._ext_sign * float(ext.dot(self.q - q))
        self.E_port_J += self.dt_s * self.half.port_power
