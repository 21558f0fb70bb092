"""The deterministic lockstep simulator: both sites and a simulated channel in simulated time.

Each tick ``k`` (``t = k·dt``): the channel releases every packet due by ``t`` in each direction
(``netem.channel.Direction``, the same impairment models the proxy uses); each site ticks with
what arrived (receive → control → actuate → integrate one period) and sends its packet, which
enters the channel at ``t``. A packet therefore reaches the peer's loop at the first tick at or
after ``t + d`` (at least one period later), as in the real-time runtime, so the effective delay
bound is ``T̄ + dt`` — the gain conditions are evaluated with it, plus the hold through a loss
burst (``delay_bounds``). Same seed, same result.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mypy_extensions import mypyc_attr

from netem.channel import Direction
from netem.loss import GilbertElliottLoss, LossModel
from teleopnet.arm import Arm
from teleopnet.energy import EnergyMonitor
from teleopnet.environment import Environment
from teleopnet.errors import ArmError, ConfigError, Diverged
from teleopnet.human import make_hand
from teleopnet.laws import get_law
from teleopnet.laws.base import Condition, DelayBounds, Dissipation, Law
from teleopnet.metrics import finite_or_none as _f
from teleopnet.packet import Packet
from teleopnet.safety import SAFE_HOLD
from teleopnet.scenario import Scenario
from teleopnet.site import Site

#: a run whose joint speed passes this (rad/s) is stopped as diverged
DIVERGED_SPEED_RAD_S = 100.0
ENERGY_EVERY = 5  # evaluate V every this many ticks (the power integrals run every tick)
WARMUP_S = 1.0
#: a packet due within this of a tick is delivered at that tick (float rounding of k·dt + d)
RELEASE_EPS_S = 1e-9  # Ṫ error is scored after this


@mypyc_attr(native_class=False)  # a plain Python class (see native.py)
@dataclass
class Trace:
    """Per-tick arrays of a run (``t`` in s; angles rad; torques N·m; energies J)."""

    t: np.ndarray
    q_l: np.ndarray
    q_r: np.ndarray
    dq_l: np.ndarray
    dq_r: np.ndarray
    tau_l: np.ndarray
    tau_r: np.ndarray
    E: np.ndarray
    E_flight: np.ndarray  # wave energy in flight (first terms of (25)); 0 for non-wave laws
    dV: np.ndarray  # V(t) − V(0), NaN between evaluations
    tdot_l_est: np.ndarray  # local's estimate of Ṫ_r (remote→local)
    tdot_r_est: np.ndarray
    tdot_l_true: np.ndarray
    tdot_r_true: np.ndarray
    hold_l: np.ndarray  # the site was in safe hold at this tick (only with [safety])
    hold_r: np.ndarray


@mypyc_attr(native_class=False)  # a plain Python class (see native.py)
@dataclass
class SimResult:
    controller: str
    scenario: str
    metrics: dict[str, Any]
    trace: Trace
    conditions: list[Condition] = field(default_factory=list)
    diverged: str | None = None
    #: ``energy.shown_terms`` at the end of the run (``teleop sim``'s ``energy_final``): kept out
    #: of ``metrics``, whose keys the golden runs fix
    energy_final: dict[str, Any] = field(default_factory=dict)


#: the quantile of a direction's loss-burst length that the delay bound T̄ covers
LOSS_QUANTILE = 0.999


def burst_quantile(loss: LossModel, q: float = LOSS_QUANTILE) -> int:
    """The smallest n with P(a loss burst is longer than n packets) ≤ 1 − q, for a burst that
    starts in the chain's state whose bursts last longest (so a model whose good state also
    loses, with many short bursts, is not credited with them).

    Gilbert–Elliott: from state s, ``P(L > n) = e_s·Aⁿ·1`` with ``A = P·diag(loss)`` (geometric,
    ``(1 − p_bg)ⁿ``, when loss_good = 0 and loss_bad = 1); Bernoulli p: ``pⁿ``. 0 when nothing is
    lost."""
    if loss.mean_loss_rate() <= 0.0:
        return 0
    if isinstance(loss, GilbertElliottLoss):
        P = np.array([[1.0 - loss.p_gb, loss.p_gb], [loss.p_bg, 1.0 - loss.p_bg]])
        lo = np.array([loss.loss_good, loss.loss_bad])
        A = P * lo  # A[s, s'] = P[s, s']·loss[s']
        starts = [np.eye(2)[i] for i in (0, 1) if lo[i] > 0.0]
    else:  # memoryless: each packet lost with the mean rate
        A, starts = np.array([[loss.mean_loss_rate()]]), [np.array([1.0])]
    worst = 0
    for tail in starts:
        n = 0
        while tail.sum() > 1.0 - q:
            tail, n = tail @ A, n + 1
            if n > 10**7:
                raise ConfigError("loss model: bursts do not end (longer than 10⁷ packets at "
                                  "the 99.9 % quantile); lower the loss rate or loss_bad")
        worst = max(worst, n)
    return worst


def delay_bounds(sc: Scenario) -> DelayBounds:
    """The delay bound T̄ every check uses, per direction: A3's upper bound of the delay model,
    plus one control period (the sampling adds up to one), plus the age a held sample gains
    through a loss burst of the direction's loss model at :data:`LOSS_QUANTILE` (its length in
    packets × the period; the sites send one packet per tick). No loss model: nothing added, and
    the bound says it assumes no loss (``loss_quantile`` None)."""
    dt = sc.dt_s
    l2r, r2l = sc.local_to_remote, sc.remote_to_local
    n_l, n_r = burst_quantile(l2r.loss), burst_quantile(r2l.loss)
    lossy = l2r.loss.mean_loss_rate() > 0 or r2l.loss.mean_loss_rate() > 0
    return DelayBounds(
        T_l=l2r.delay.upper_bound_s() + dt + n_l * dt,
        T_r=r2l.delay.upper_bound_s() + dt + n_r * dt,
        variable=l2r.delay.max_abs_rate() > 0 or r2l.delay.max_abs_rate() > 0,
        hold_l=n_l * dt, hold_r=n_r * dt,
        loss_quantile=LOSS_QUANTILE if lossy else None,
    )


def make_gains(law: type[Law], sc: Scenario) -> Any:
    return law.GainsT.from_mapping(sc.gains.get(law.name, {}), where=f"gains.{law.name}")


def load_arms(sc: Scenario) -> tuple[Arm, Arm]:
    arm_l = Arm.load(sc.arm_local)
    arm_r = Arm.load(sc.arm_remote)  # each site owns its Pinocchio model and data
    if arm_l.nq != arm_r.nq:
        raise ArmError(
            f"local arm {arm_l.name} has {arm_l.nq} joints but remote arm {arm_r.name} has "
            f"{arm_r.nq}: both sides need the same DOF"
        )
    return arm_l, arm_r


def initial_positions(sc: Scenario, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(q_l(0), q_r(0)): the scenario's, or zeros; the remote starts where the local does."""
    q_l = np.array(sc.q_local if sc.q_local is not None else np.zeros(n), dtype=float)
    q_r = np.array(sc.q_remote if sc.q_remote is not None else q_l, dtype=float)
    return q_l, q_r


def build_site(sc: Scenario, law: type[Law], gains: Any, side: str, arm: Arm) -> Site:
    """One side's :class:`Site` as the scenario describes it (the real-time sites use this too)."""
    q_l, q_r = initial_positions(sc, arm.nq)
    b = delay_bounds(sc)
    if side == "local":
        hand = make_hand(sc.human, sc.operator, arm, q_l)
        return Site("local", law, gains, arm, sc.dt_s, q_l, human=hand, policy=sc.policy,
                    safety=sc.safety, delay_bound_s=b.T_r - b.hold_r)
    return Site("remote", law, gains, arm, sc.dt_s, q_r,
                environment=Environment(sc.environment, arm), policy=sc.policy,
                safety=sc.safety, delay_bound_s=b.T_l - b.hold_l)


def build_sites(
    sc: Scenario, law: type[Law], gains: Any, arm_l: Arm, arm_r: Arm
) -> tuple[Site, Site]:
    return (build_site(sc, law, gains, "local", arm_l),
            build_site(sc, law, gains, "remote", arm_r))


def run(sc: Scenario, controller: str | None = None) -> SimResult:
    """Simulate ``sc`` with ``controller`` (default: the scenario's) and score the run."""
    law = get_law(controller or sc.controller)
    gains = make_gains(law, sc)
    arm_l, arm_r = load_arms(sc)
    sc = sc.for_dof(arm_l.nq)
    local, remote = build_sites(sc, law, gains, arm_l, arm_r)
    bounds = delay_bounds(sc)
    conditions = law.conditions(gains, bounds)
    seeds = np.random.SeedSequence(sc.seed).generate_state(2)
    l2r: Direction[Packet] = Direction(sc.local_to_remote, seed=int(seeds[0]),
                                       record_ground_truth=False)
    r2l: Direction[Packet] = Direction(sc.remote_to_local, seed=int(seeds[1]),
                                       record_ground_truth=False)
    dt = sc.dt_s
    N = round(sc.duration_s / dt)
    n = arm_l.nq
    tr = Trace(
        t=np.arange(N) * dt,
        q_l=np.zeros((N, n)), q_r=np.zeros((N, n)), dq_l=np.zeros((N, n)), dq_r=np.zeros((N, n)),
        tau_l=np.zeros((N, n)), tau_r=np.zeros((N, n)), E=np.zeros(N), E_flight=np.zeros(N),
        dV=np.full(N, np.nan),
        tdot_l_est=np.zeros(N), tdot_r_est=np.zeros(N),
        tdot_l_true=np.zeros(N), tdot_r_true=np.zeros(N),
        hold_l=np.zeros(N, dtype=bool), hold_r=np.zeros(N, dtype=bool),
    )
    mon = EnergyMonitor(law, gains, local, remote, N)
    score_tdot = bounds.variable
    vmax2 = DIVERGED_SPEED_RAD_S**2
    diverged: str | None = None
    wall0 = time.perf_counter()
    k_end = N
    for k in range(N):
        t = k * dt
        to_remote = l2r.pop_due(t + RELEASE_EPS_S)
        to_local = r2l.pop_due(t + RELEASE_EPS_S)
        q_l0, q_r0, dq_l0, dq_r0 = local.q, remote.q, local.dq, remote.dq
        tr.q_l[k], tr.q_r[k], tr.dq_l[k], tr.dq_r[k] = q_l0, q_r0, dq_l0, dq_r0
        pkt_l = local.tick(t, to_local)
        pkt_r = remote.tick(t, to_remote)
        l2r.submit(pkt_l, t)
        r2l.submit(pkt_r, t)
        tr.tau_l[k], tr.tau_r[k] = local.tau, remote.tau
        s_l, s_r = mon.after_tick(k, dq_l0, dq_r0, pkt_l, pkt_r)
        if sc.safety is not None:
            tr.hold_l[k] = local.safety is not None and local.safety.state == SAFE_HOLD
            tr.hold_r[k] = remote.safety is not None and remote.safety.state == SAFE_HOLD
        tr.E[k] = mon.E
        tr.E_flight[k] = mon.E_flight
        if k % ENERGY_EVERY == 0:
            tr.dV[k] = mon.evaluate(k)
        if score_tdot and k % 10 == 0:
            tr.tdot_l_est[k] = local.estimator.tdot()
            tr.tdot_r_est[k] = remote.estimator.tdot()
            tr.tdot_l_true[k] = sc.remote_to_local.delay.tdot_true(t)
            tr.tdot_r_true[k] = sc.local_to_remote.delay.tdot_true(t)
        if not (s_l < vmax2 and s_r < vmax2):  # speeds at tick k (NaN fails too)
            bad = "local" if not s_l < vmax2 else "remote"
            speed = math.sqrt(max(s_l, s_r)) if math.isfinite(max(s_l, s_r)) else math.inf
            diverged = str(Diverged(t, f"{bad} joint speed {speed:.3g} rad/s exceeds "
                                       f"{DIVERGED_SPEED_RAD_S:g} rad/s"))
            k_end = k + 1
            break
    wall = time.perf_counter() - wall0
    if k_end < N:
        tr = _truncate(tr, k_end)
    metrics = score(sc, law, tr, conditions, wall, diverged, score_tdot, l2r, r2l)
    metrics.update(dissipation_metrics(law.dissipation(gains, bounds), bounds, tr, dt,
                                       mon.k_ext_last))
    metrics.update(law.extra_metrics(local.half, remote.half))
    shown = {k: _f(v) for k, v in mon.shown_now().items()}
    return SimResult(law.name, sc.name, metrics, tr, conditions, diverged, shown)


def _truncate(tr: Trace, k: int) -> Trace:
    return Trace(**{name: getattr(tr, name)[:k] for name in tr.__dataclass_fields__})


def score(sc: Scenario, law: type[Law], tr: Trace, conditions: list[Condition], wall_s: float,
          diverged: str | None, score_tdot: bool, l2r: Direction[Packet],
          r2l: Direction[Packet]) -> dict[str, Any]:
    dt = sc.dt_s
    N = len(tr.t)
    sim_s = N * dt
    last = slice(max(0, N - round(1.0 / dt)), N)
    speed = np.maximum(np.linalg.norm(tr.dq_l, axis=1), np.linalg.norm(tr.dq_r, axis=1))
    err = np.linalg.norm(tr.q_l - tr.q_r, axis=1)
    dV = tr.dV[~np.isnan(tr.dV)]
    v3_defined = _defines_v3(law)
    tdot_err: float | None = None
    if score_tdot:
        idx = np.arange(0, N, 10)
        idx = idx[idx * dt >= WARMUP_S]
        if idx.size:
            e = np.concatenate([tr.tdot_l_est[idx] - tr.tdot_l_true[idx],
                                tr.tdot_r_est[idx] - tr.tdot_r_true[idx]])
            tdot_err = float(np.sqrt(np.mean(e**2)))
    return {
        "controller": law.name,
        "scenario": sc.name,
        "proposition": law.proposition,
        "seed": sc.seed,
        "arms": {"local": sc.arm_local, "remote": sc.arm_remote},
        "diverged": diverged,
        "final_velocity_norm": _f(speed[last].max()) if N else None,
        "final_position_error": _f(err[last].max()) if N else None,
        "rms_position_error": _f(np.sqrt(np.mean(err**2))) if N else None,
        "max_abs_torque": _f(max(np.abs(tr.tau_l).max(), np.abs(tr.tau_r).max())) if N else None,
        "channel_energy_min": _f(tr.E.min()) if law.has_channel_energy() and N else None,
        # E(t) minus the wave energy in flight: 0 on a constant lossless delay (25), ≥ 0 where
        # γ² ≤ 1 − Ṫ and lost waves are zeroed (the last terms of (25), sampled)
        "channel_energy_beyond_flight_min": (_f((tr.E - tr.E_flight).min())
                                             if law.has_channel_energy() and N else None),
        # max V(t) − V(0): ≤ 0 by construction for the wave laws without position terms (E(t)
        # integrates the same port powers) and for any gains of the delay-coupled ones (V₂
        # holds the hand's work); dissipation_excess_max is the proofs' claim, which can fail
        "lyapunov_increase_max": _f(dV.max()) if v3_defined and dV.size else None,
        # max over s < t of V(t) − V(s): ≈ 0 where the proof gives V̇ ≤ 0 (V non-increasing)
        "lyapunov_rise_max": (_f(np.max(dV - np.minimum.accumulate(dV)))
                              if v3_defined and dV.size else None),
        "gain_conditions": {c.name: c.holds for c in conditions},
        "tdot_rms_error": tdot_err,
        "packets": {
            "local_to_remote": _counts(l2r),
            "remote_to_local": _counts(r2l),
        },
        "sim_s": sim_s,
        "wall_s": wall_s,
        "realtime_factor": sim_s / wall_s if wall_s > 0 else None,
    }


def dissipation_metrics(d: Dissipation | None, bounds: DelayBounds, tr: Trace, dt: float,
                        k_ext_last: int) -> dict[str, Any]:
    """The proof's dissipation inequality (``Law.dissipation``) in the free motion after the
    last tick on which the hand or the wall acted (t₀: the first V evaluation after it):

    ``dissipation_excess_max`` = max over t ≥ t₀ of ``V(t) − V(t₀) + λ_l‖q̇_l‖²_{[t₀,t]} +
    λ_r‖q̇_r‖²_{[t₀,t]} − c_l‖q̇_l‖²_{[t₀−T̄_l,t₀]} − c_r‖q̇_r‖²_{[t₀−T̄_r,t₀]}`` (J), ≤ 0 where
    the inequality holds. Unlike ``V(t) − V(0)`` (whose V₂ holds the hand's work) it can fail
    when the gains leave no positive λ: the arms keep moving, ‖q̇‖² grows, V does not fall.
    ``dissipation_rates``: the λ's, α's and whether both λ > 0 (the proof's hypothesis)."""
    none = {"dissipation_excess_max": None, "dissipation_rates": None}
    if d is None:
        return none
    rates = {"lam_l": d.lam_l, "lam_r": d.lam_r, "alpha_l": d.alpha_l, "alpha_r": d.alpha_r,
             "feasible": d.feasible}
    idx = np.flatnonzero(~np.isnan(tr.dV))
    idx = idx[idx > k_ext_last]
    if idx.size < 2:
        return {"dissipation_excess_max": None, "dissipation_rates": rates}
    # C[k + 1] = Σ_{j ≤ k} dt|q̇(j)|²; V evaluated after tick k is the state at k + 1
    C_l = np.concatenate(([0.0], np.cumsum(dt * np.einsum("ij,ij->i", tr.dq_l, tr.dq_l))))
    C_r = np.concatenate(([0.0], np.cumsum(dt * np.einsum("ij,ij->i", tr.dq_r, tr.dq_r))))
    k0 = int(idx[0])
    back_l = max(0, k0 + 1 - math.ceil(bounds.T_l / dt))
    back_r = max(0, k0 + 1 - math.ceil(bounds.T_r / dt))
    hist = d.c_l * (C_l[k0 + 1] - C_l[back_l]) + d.c_r * (C_r[k0 + 1] - C_r[back_r])
    exc = (tr.dV[idx] - tr.dV[k0] + d.lam_l * (C_l[idx + 1] - C_l[k0 + 1])
           + d.lam_r * (C_r[idx + 1] - C_r[k0 + 1]) - hist)
    return {"dissipation_excess_max": _f(exc.max()), "dissipation_rates": rates}


def _counts(d: Direction[Packet]) -> dict[str, int]:
    st = d.stats
    return {"sent": st.sent, "dropped": st.dropped, "duplicated": st.duplicated,
            "delivered": st.delivered}


def _defines_v3(law: type[Law]) -> bool:
    return any("v3" in c.__dict__ or "lyapunov" in c.__dict__
               for c in law.__mro__ if c is not Law)


