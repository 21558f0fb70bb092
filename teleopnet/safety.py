"""Safe states and limits of a site: the watchdog, the safe hold, the resume ramp, torque limits.

A site runs a small state machine (``SafetyMonitor``) around its law half:

- ``waiting``: no valid packet from the peer yet. The law runs (its peer view is at rest) but
  nothing couples the arms.
- ``running``: valid packets arrive; the law's torque is applied (scaled by the resume ramp).
- ``safe-hold``: entered when no valid packet arrived for ``watchdog_timeout_s`` (default: the
  delay bound plus 100 ms), or when the law produced a non-finite torque (the torque is never
  applied; the law half is rebuilt from a clean state), or when a joint exceeded its velocity
  limit. The remote *damps to rest and holds* (``τ_r = −K_hold (q_r − q_hold) − B_hold q̇_r``,
  ``q_hold`` where it entered the hold); the local *stops reflecting force* (only a light damping
  ``B_local`` remains). Both are passive. The reason is kept for telemetry.
- When fresh packets return (and the torque is finite) the site goes back to ``running`` and the
  law's torque is blended in over ``resume_ramp_s`` (``τ = s·τ_law + (1 − s)·τ_hold``, ``s`` from 0
  to 1), so a large position error accumulated during the hold does not produce a jolt.

Torque limits clip the total actuator torque (law + gravity compensation) per joint to the arm's
effort limits (URDF ``<limit effort>``, read by Pinocchio into ``model.effortLimit``) unless
overridden; clipped ticks are counted. The velocity limits are ``model.velocityLimit``. A
non-finite actuator torque (after gravity compensation) is never applied either.

Where it runs: the real-time sites (``teleop-local``/``teleop-remote``) always run it, with
``SafetyConfig()`` defaults when the scenario has no ``[safety]`` table (so the watchdog is on,
at the delay bound + 100 ms); the lockstep simulator runs it when the table is present. Besides
the watchdog, the hold is entered when the peer restarted (a new epoch on the wire) or its
process is gone (its Zenoh liveliness token dropped): ``Site.reset_peer``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from teleopnet.errors import ConfigError
from teleopnet.packet import Vec
from teleopnet.site_config import SafetyConfig

__all__ = ["RUNNING", "SAFE_HOLD", "WAITING", "SafetyConfig", "SafetyMonitor", "all_finite"]

if TYPE_CHECKING:
    from teleopnet.arm import Arm

WAITING, RUNNING, SAFE_HOLD = "waiting", "running", "safe-hold"


class SafetyMonitor:
    """The state machine of one site (pure logic; the site calls it every tick)."""

    def __init__(self, cfg: SafetyConfig, side: str, arm: Arm, timeout_s: float) -> None:
        n = arm.nq
        self.cfg = cfg
        self.side = side
        self.timeout_s = timeout_s
        self.tau_max = _limits(cfg.torque_limit_Nm, arm.effort_limit, n, "torque_limit_Nm")
        self.v_max = _limits(cfg.velocity_limit_rad_s, arm.velocity_limit, n,
                             "velocity_limit_rad_s")
        # the same limits as plain floats: the per-tick checks run on ``tolist()`` of a 2- or
        # 6-vector, ~5× cheaper than NumPy's ``(np.abs(x) > lim).any()`` at this size
        self._tau_max_l: list[float] = self.tau_max.tolist()
        self._v_max_l: list[float] = self.v_max.tolist()
        self.state = WAITING
        self.reason = "waiting for the peer's first packet"
        self.since_s = 0.0
        self.q_hold: Vec | None = None
        self.ramp_start_s = -math.inf
        self.holds = 0
        self.clipped_ticks = 0
        self.nonfinite = 0
        self._hold_seen_arrival = -math.inf

    def enter_hold(self, t_s: float, reason: str, q: Vec, last_arrival_s: float) -> None:
        if self.state != SAFE_HOLD:
            self.holds += 1
            self.q_hold = q.copy()
        self.state, self.reason, self.since_s = SAFE_HOLD, reason, t_s
        self._hold_seen_arrival = last_arrival_s

    def update(self, t_s: float, last_arrival_s: float, q: Vec, dq: Vec) -> None:
        """Watchdog and velocity limit, before the law runs."""
        age = t_s - last_arrival_s
        if self.state == WAITING:
            if age <= self.timeout_s:
                self.state, self.reason, self.since_s = RUNNING, "", t_s
                self.ramp_start_s = t_s
            return
        for j, (x, lim) in enumerate(zip(dq.tolist(), self._v_max_l, strict=True)):
            if abs(x) > lim:  # the first joint over its limit (NaN is never over)
                self.enter_hold(t_s, f"joint {j} speed {abs(x):.3g} rad/s over its limit "
                                     f"{lim:.3g} rad/s", q, last_arrival_s)
                return
        if self.state == RUNNING and age > self.timeout_s:
            self.enter_hold(t_s, f"no valid packet from the peer for {age:.3f} s "
                                 f"(watchdog {self.timeout_s:.3f} s)", q, last_arrival_s)
        elif self.state == SAFE_HOLD and last_arrival_s > self._hold_seen_arrival \
                and age <= self.timeout_s:
            self.state, self.reason, self.since_s = RUNNING, "", t_s
            self.ramp_start_s = t_s
            self.q_hold = None

    def hold_torque(self, q: Vec, dq: Vec) -> Vec:
        """The tutorial-convention τ_i of the safe state (the site applies it like a law's)."""
        c = self.cfg
        if self.side == "remote":
            q_hold = self.q_hold if self.q_hold is not None else q
            return -c.hold_stiffness * (q - q_hold) - c.hold_damping * dq  # added to the arm
        return c.local_damping * dq  # subtracted from the arm (eq. 1): a light damping

    def blend(self, t_s: float) -> float:
        """Resume-ramp factor s ∈ [0, 1] of the law's torque."""
        r = self.cfg.resume_ramp_s
        if r <= 0:
            return 1.0
        return min(1.0, max(0.0, (t_s - self.ramp_start_s) / r))

    def clip(self, u: Vec) -> Vec:
        for x, lim in zip(u.tolist(), self._tau_max_l, strict=True):
            if abs(x) > lim:
                self.clipped_ticks += 1
                return np.clip(u, -self.tau_max, self.tau_max)
        return u


def all_finite(a: Vec) -> bool:
    """``np.isfinite(a).all()`` for a 1-D vector, on plain floats (~5× cheaper for 2–6
    entries; any other shape takes NumPy's path)."""
    if a.ndim != 1:
        return bool(np.isfinite(a).all())
    return all(map(_isfinite, a.tolist()))


_isfinite = math.isfinite


def _limits(override: tuple[float, ...], urdf: Vec, n: int, name: str) -> Vec:
    if override:
        if len(override) != n:
            raise ConfigError(f"safety.{name} has {len(override)} entries: the arm has {n} joints")
        return np.asarray(override, dtype=float)
    lim = np.asarray(urdf, dtype=float).copy()
    lim[~(np.isfinite(lim) & (lim > 0))] = np.inf  # a URDF without limits: no clipping
    return lim
