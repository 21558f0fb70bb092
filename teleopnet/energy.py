"""Energy monitor: the terms of the general Lyapunov-like function (2), per tick.

- ``V₁ = ½q̇_lᵀM_l q̇_l + β_r·½q̇_rᵀM_r q̇_r``, the kinetic energies (3);
- ``V₂ = E_h + β_r E_e`` with ``E_h = −∫q̇_lᵀτ_h`` and ``E_e = ∫q̇_rᵀτ_e`` (5), the energy taken
  from the human and given to the environment (A1);
- ``E(t) = ∫(q̇_lsᵀτ_ls − q̇_rsᵀτ_rs)`` the channel energy of (25) for the wave schemes, and
  beside it the wave energy in flight, ``½∫_{t−T_l(t)}^t|s_l⁺|² + ½∫_{t−T_r(t)}^t|s_r⁻|²`` (the
  first two terms of (25)): the waves sent that the peer has not yet applied. On a constant
  delay without loss E(t) equals it (25); with γ, loss or a variable delay the difference is
  (25)'s last terms in sampled form, ``½Σ(|s|² delivered) − ½Σ(|γs|² applied)``, ≥ 0 when
  γ² ≤ 1 − Ṫ and lost waves are zeroed;
- ``V₃`` the law's coupling storage (``Law.v3``), and ``V = V₁ + V₂ + V₃``;
- or, for the laws of §6 (``Law.lyapunov``), the proposition's own V (``½vᵀMv + ½θ̃ᵀΓ⁻¹θ̃ + V₃``),
  stated for free motion: its reference ``V(0)`` restarts at every evaluation after a tick on
  which the hand or the wall acted, so ``V(t) − V(0)`` covers the free motion after a release.

Sampled-data bookkeeping: torques are held over a tick, so the work a held torque does over the
tick is exactly ``τᵀ(q_{k+1} − q_k)``; that is what ``E_h`` and ``E_e`` integrate. The channel's
port powers are those of the tick (``Half.port_power``), times ``dt``. The delay-window integrals
of (28) use the real age of the newest sample each side has received (the simulator knows it).

What is shown (the dashboard, the station, ``teleop report``, ``teleop sim``): the same quantity
under the same name everywhere, :data:`SHOWN_SUM` ``= V₁ + (V₂ − κ) + E(t)``, with E(t) only for
the wave laws, from :func:`shown_terms`. It is *not* the paper's V, for two reasons, and is
labelled for what it is rather than completed:

- A1's κ is not known to the code. A1 only asserts that some κ_l, κ_r ≥ 0 exist
  (``E_h = −∫q̇_lᵀτ_h + κ_l ≥ 0``); the code integrates the works without them. The hand models
  give no bound it could use: the ``sine`` and ``operator`` hands supply finite energy only
  because the run ends or their force and speed are capped (a bound that grows with the run),
  and the ``hold-release`` spring's bound, ½K_h|q* − q(t_start)|², depends on where the arm is
  when the hand takes it, which the real-time sites do not publish. Inventing a κ would only
  shift the curve. So after a push the sum settles near minus the work the hand did (≈ −3.35 J
  on p+d/push-release); the paper's V adds κ (and V₃) to it and stays ≥ 0.
- V₃ is left out (the channel's E(t) aside): the coupling springs ½K|q_l − q_r|² or ½K|q̃|², the
  delay windows of (28) and §6's parameter storage need the law's gains and internal state,
  which the telemetry and the recordings do not carry. Only the simulator has them.

The paper's V (κ cancels in a difference, V₃ included) is what the simulator scores:
:meth:`EnergyMonitor.evaluate` returns ``V(t) − V(0)``, the source of ``lyapunov_increase_max``
and ``lyapunov_rise_max``. The PASSIVE / NOT PASSIVE mark reads neither: it is about E(t) and the
gain conditions (``teleopnet.dash``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from teleopnet.laws.base import CouplingState

if TYPE_CHECKING:
    from teleopnet.laws.base import Law
    from teleopnet.site import Site

#: the name of the sum every display shows (what it is, see the module's docstring)
SHOWN_SUM = "V₁+V₂+E−κ"
#: the name of the V₂ every display shows: E_h + β_r E_e without A1's κ_l + β_r κ_r
SHOWN_V2 = "V₂−κ"
#: why the sum is not the paper's V, for the displays with room for it
SHOWN_NOTE = "A1's κ and V₃'s coupling terms left out: not the paper's V ≥ 0"
#: the keys of :func:`shown_terms` (``teleop sim --json``'s and ``metrics.json``'s
#: ``energy_final``, the dashboard's and the station's series)
SHOWN_KEYS = ("V1", "V2_without_kappa", "E", "V1_V2_E_without_kappa")
#: the sum's key
SHOWN_SUM_KEY = SHOWN_KEYS[3]


def shown_terms(V1: Any, V2: Any, E: Any) -> dict[str, Any]:
    """V₁ (3), V₂ − κ (5 without A1's κ), E(t) (25; None without channel energy) and their sum
    :data:`SHOWN_SUM`, keyed by :data:`SHOWN_KEYS`; floats or NumPy arrays alike."""
    return {"V1": V1, "V2_without_kappa": V2, "E": E,
            SHOWN_SUM_KEY: V1 + V2 + (0.0 if E is None else E)}


class EnergyMonitor:
    def __init__(self, law: type[Law], gains: Any, local: Site, remote: Site, n_ticks: int) -> None:
        self.law, self.gains = law, gains
        self.local, self.remote = local, remote
        self.dt = local.dt_s
        self.beta_r = law.beta_r(gains)
        self.E = 0.0
        self.E_flight = 0.0
        self.has_E = law.has_channel_energy()
        waves = law.WAVE_FIELDS
        self.wave_l = next((f for f in law.LOCAL_SENDS if f in waves), None)
        self.wave_r = next((f for f in law.REMOTE_SENDS if f in waves), None)
        # cumulative ½∫|s|² of the waves each side sent, indexed by tick (the in-flight energy);
        # lists of floats, not arrays: read and written one element a tick, where a NumPy
        # scalar's indexing and arithmetic cost ~0.1 µs each (the same IEEE additions)
        self.sent_l: list[float] = [0.0] * (n_ticks + 2)
        self.sent_r: list[float] = [0.0] * (n_ticks + 2)
        #: the last tick on which the hand or the wall acted (-1: never): free motion after it
        self.k_ext_last = -1
        # cumulative ∫|q̇|² per side, indexed by tick, for the windows of (28)
        self.cum_l: list[float] = [0.0] * (n_ticks + 2)
        self.cum_r: list[float] = [0.0] * (n_ticks + 2)
        self.V0: float | None = None
        self.V = 0.0
        self.V1 = 0.0
        self.V2 = 0.0
        self.V3: float | None = None
        #: the law gives its own free-motion V (``Law.lyapunov``, §6)
        self.own_v = any("lyapunov" in c.__dict__ for c in law.__mro__ if c.__name__ != "Law")
        self.ext_seen = False  # the hand or the wall acted since the last evaluation

    @property
    def E_h(self) -> float:
        """Energy taken from the hand so far (5), J."""
        return self.local.E_ext_J

    @property
    def E_e(self) -> float:
        """Energy given to the environment so far (5), J."""
        return self.remote.E_ext_J

    def after_tick(self, k: int, dq_l_prev: Any, dq_r_prev: Any, sent_l: Any = None,
                   sent_r: Any = None) -> tuple[float, float]:
        """Account for tick k (the sites hold their state at k+1 and last tick's torques);
        ``sent_l``/``sent_r``: the packets the sites sent at tick k (for the in-flight wave
        energy). Returns |q̇_l(k)|², |q̇_r(k)|² (the simulator's divergence check reuses them)."""
        loc, rem, dt = self.local, self.remote, self.dt
        if loc.ext_active or rem.ext_active:  # E_h, E_e: integrated by the sites (Site.E_ext_J)
            self.ext_seen = True
            self.k_ext_last = k
        if self.has_E:
            self.E += dt * (loc.half.port_power - rem.half.port_power)
            if self.wave_l and self.wave_r:
                self.sent_l[k + 1] = self.sent_l[k] + _half_sq(sent_l, self.wave_l, dt)
                self.sent_r[k + 1] = self.sent_r[k] + _half_sq(sent_r, self.wave_r, dt)
                j_l = self._applied(rem, k)  # what the remote applied of the local's waves
                j_r = self._applied(loc, k)
                self.E_flight = (self.sent_l[k + 1] - self.sent_l[j_l]
                                 + self.sent_r[k + 1] - self.sent_r[j_r])
        s_l = float(dq_l_prev.dot(dq_l_prev))
        s_r = float(dq_r_prev.dot(dq_r_prev))
        self.cum_l[k + 1] = self.cum_l[k] + dt * s_l
        self.cum_r[k + 1] = self.cum_r[k] + dt * s_r
        return s_l, s_r

    def evaluate(self, k: int) -> float:
        """V(t) − V(0) after tick k (costs two kinetic energies: call it decimated)."""
        loc, rem = self.local, self.remote
        if self.own_v:  # §6: V of the proposition, free motion: restarted while forces act
            V = self.law.lyapunov(self.gains, self.coupling_state(k)) or 0.0
            if self.ext_seen or self.V0 is None:
                self.ext_seen = False
                self.V0 = V
            self.V = V
            return V - self.V0
        self.V1 = loc.arm.kinetic_energy(loc.q, loc.dq) + self.beta_r * rem.arm.kinetic_energy(
            rem.q, rem.dq)
        self.V2 = self.E_h + self.beta_r * self.E_e
        self.V3 = self.law.v3(self.gains, self.coupling_state(k))
        self.V = self.V1 + self.V2 + (self.V3 or 0.0)
        if self.V0 is None:
            self.V0 = self.V
        return self.V - self.V0

    def shown_now(self) -> dict[str, Any]:
        """:func:`shown_terms` of the sites' present state (once per run, not on the tick)."""
        loc, rem, b = self.local, self.remote, self.beta_r
        V1 = loc.arm.kinetic_energy(loc.q, loc.dq) + b * rem.arm.kinetic_energy(rem.q, rem.dq)
        return shown_terms(V1, self.E_h + b * self.E_e, self.E if self.has_E else None)

    def _applied(self, site: Site, k: int) -> int:
        """One past the tick index of the newest sample ``site`` has received by tick k."""
        nw = site.newest
        return 0 if nw is None else min(k + 1, max(0, round(nw.t_send_s / self.dt) + 1))

    def coupling_state(self, k: int) -> CouplingState:
        dt = self.dt
        loc, rem = self.local, self.remote
        # the remote holds q̇_l(t − T_l(t)): the window is what is still in flight
        j_l = 0 if rem.newest is None else min(k + 1, max(0, round(rem.newest.t_send_s / dt) + 1))
        j_r = 0 if loc.newest is None else min(k + 1, max(0, round(loc.newest.t_send_s / dt) + 1))
        w_l = self.cum_l[k + 1] - self.cum_l[j_l]
        w_r = self.cum_r[k + 1] - self.cum_r[j_r]
        return CouplingState(q_l=loc.q, q_r=rem.q, E=self.E, local=loc.half, remote=rem.half,
                             window_l=w_l, window_r=w_r)


def _half_sq(pkt: Any, name: str, dt: float) -> float:
    """½·dt·|s|² of the wave ``name`` in a sent packet (0: nothing sent)."""
    if pkt is None:
        return 0.0
    s = pkt.payload[name]
    return 0.5 * dt * float(s.dot(s))
