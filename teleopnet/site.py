"""One side of the teleoperator: its arm, its half of the law, its Ṫ estimator and receive policy.

The same ``Site`` runs in the lockstep simulator and in the real-time processes (``sites/``): the
caller owns the clock and the channel, and calls ``tick(t_s, received)`` once per control period
with the packets that arrived since the last tick. A tick is:

1. *receive*: every arrived packet feeds the Ṫ estimator (Remark 4); the newest by sender time
   wins, older ones (reordered, duplicated) are ignored;
2. *peer view*: the newest payload; a wave older than ``wave_hold_s`` at the receiver is lost
   and, with ``wave_loss = "zero"`` (the default, passive), replaced by the zero wave; with
   ``"hold"`` the last wave is repeated (not passive, Remark 5: for comparison only);
3. *control*: the law half's pure ``step`` → torque τ_i and the payload to send;
4. *actuate*: A2 gravity pre-compensation and the sign of eq. (1): the local arm receives
   ``g_l − τ_l`` (its torque is subtracted), the remote arm ``τ_r + g_r``; plus the human's
   ``τ_h`` (local) or the environment's ``−τ_e`` (remote). The arm integrates one period with the
   torque held (``Arm.step``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from teleopnet.delay_rate import DelayRateConfig, DelayRateEstimator
from teleopnet.errors import ConfigError
from teleopnet.laws.base import Half, Law, Measurement, PeerView, Side
from teleopnet.packet import Packet, Vec
from teleopnet.safety import RUNNING, SAFE_HOLD, SafetyConfig, SafetyMonitor

if TYPE_CHECKING:
    from collections.abc import Iterable

    from teleopnet.arm import Arm
    from teleopnet.environment import Environment
    from teleopnet.human import Human

WaveLoss = Literal["zero", "hold"]


@dataclass(frozen=True, slots=True)
class ReceivePolicy:
    """How a site treats the peer's packets.

    ``wave_hold_s``: how long after its arrival a wave sample stays valid (s). It covers the
    sender period stretched by a growing delay and the jitter between arrivals; past it the
    sample counts as lost. ``wave_loss``: what a lost wave becomes (``zero``: passive;
    ``hold``: repeat the last one, not passive).
    """

    wave_loss: WaveLoss = "zero"
    wave_hold_s: float = 0.004
    delay_rate: DelayRateConfig = field(default_factory=DelayRateConfig)

    def __post_init__(self) -> None:
        if self.wave_loss not in ("zero", "hold"):
            raise ConfigError(f"site.wave_loss = {self.wave_loss!r}: choose zero or hold")
        if not (math.isfinite(self.wave_hold_s) and self.wave_hold_s > 0):
            raise ConfigError(f"site.wave_hold_s = {self.wave_hold_s!r}: must be > 0 (seconds)")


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
        human: Human | None = None,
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
        # last tick's outputs (telemetry, energy bookkeeping)
        self.tau = np.zeros(self.n)  # the tutorial's τ_i
        self._no_ext = np.zeros(self.n)
        self.tau_ext = self._no_ext  # τ_h (local) or τ_e (remote) of the last tick
        self.ext_active = False  # the hand or the wall applied a force at the last tick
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
        """Feed one arrived packet (any order, duplicates allowed)."""
        self.received += 1
        self.estimator.update(t_recv_s, packet.t_send_s)
        if self.newest is None or packet.t_send_s > self.newest.t_send_s:
            self.newest = packet
            self.newest_arrival_s = t_recv_s
        else:
            self.ignored_old += 1

    def _peer_view(self, t_s: float) -> PeerView:
        view = self.view
        newest = self.newest
        if newest is not None:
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
    def tick(self, t_s: float, arrived: Iterable[Packet] = ()) -> Packet:
        """Run one control period at ``t_s`` (this site's clock) with the packets that arrived
        since the last tick (received at ``t_s``: the loop drains its buffer at the tick), and
        return the packet to send."""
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
        self.tau = tau
        self.actuate(t_s, tau)
        pkt = Packet(self.seq, t_s, payload)
        self.seq += 1
        return pkt

    def _supervise(self, sm: SafetyMonitor, t_s: float, tau: Vec,
                   payload: dict[str, Vec]) -> tuple[Vec, dict[str, Vec]]:
        """Safety layer: never apply a non-finite torque; safe hold; resume ramp."""
        if not (np.isfinite(tau).all() and all(np.isfinite(v).all() for v in payload.values())):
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
            u += self.arm.gravity(q)  # A2
        if self.safety is not None:
            u = self.safety.clip(u)  # actuator limits
        self.u = u
        if ext is None:
            total = u
            self.ext_active = False
            self.tau_ext = self._no_ext
        else:
            self.ext_active = True
            self.tau_ext = ext
            total = u + ext if self.side == "local" else u - ext  # +τ_h, or −τ_e (eq. 1)
        self.q, self.dq = self.arm.step(q, dq, total, self.dt_s)
