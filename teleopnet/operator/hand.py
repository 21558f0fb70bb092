"""The operator's hand: a virtual coupling of the local arm to set-points from an operator process.

A person (through the browser station, a haptic device or a script) publishes set-points
(:mod:`teleopnet.operator.messages`) at 30–100 Hz; the local site offers each accepted one to
:class:`OperatorHand` (:meth:`OperatorHand.offer`), and :meth:`OperatorHand.torque` — the same
interface as :class:`teleopnet.human.Human`, called by ``Site.actuate`` once per tick — returns
``τ_h`` or None (no hand on the arm):

- joint mode: ``τ_h = sat(K_h (q* − q_l), τ_max) − c B_h q̇_l``;
- Cartesian mode: ``τ_h = J(q_l)ᵀ F``, ``F = sat(K_c (x* − x), F_max) − c B_c ẋ`` at the
  end-effector frame (``Arm.ee_position``; ``J`` is Pinocchio's frame Jacobian, linear part,
  ``Arm.ee_jacobian``; ``ẋ = J q̇_l``).

``sat(f, m)`` scales ``f`` down to norm ``m`` (direction kept), and ``c ∈ [0, 1]`` is the largest
share of the damping that keeps the total within the cap (``c = min(1, (m − |f_s|)/|f_d|)``): so
``|τ_h| ≤ max_torque_Nm`` in joint mode and ``|F| ≤ max_force_N`` in Cartesian mode (then
``|τ_h| ≤ σ_max(J) max_force_N``).

Smoothing. ``q*``/``x*`` is not the raw set-point but its image through a critically damped
second-order filter of time constant ``τ = smoothing_s`` (``ÿ = (r − y)/τ² − 2ẏ/τ``, integrated
each tick with semi-implicit Euler, the target's speed capped at ``max_speed_rad_s`` /
``max_speed_m_s``). The smoothed target and its velocity are continuous, so a set-point that
jumps at 30 Hz moves ``y`` by at most ``|Δr| dt/(e τ)`` per tick (the peak speed of the filter's
step response is ``|Δr|/(e τ)``): the 1 kHz torque has no steps. The filter starts where the arm
is (``y = q_l`` or ``x``, ``ẏ = 0``) whenever the hand takes hold (first engaged set-point, after
a let-go, after a change of mode), so taking hold never yanks the arm. It lags the set-points by
about ``2τ`` (0.1 s at the default 0.05 s).

Letting go: ``τ_h = 0`` (``torque`` returns None) when there is no set-point, when the newest is
not ``engaged``, or when it is *stale*: it arrived more than ``stale_after_s`` before the tick
(the receiver's clock; 0.2 s by default: a closed page, a lost connection or a crashed driver
lets go within that). The release itself is a step to zero, as a hand leaving a handle.

A1 (the hand is passive up to a finite energy). The spring term is the gradient of a convex
potential ``Φ(e)`` (quadratic up to the cap, then linear: the saturation keeps the direction),
``e = y − x``, so its power into the arm is ``f_s·ẋ = f_s·ẏ − dΦ/dt``; the damping term
``−c B ẋ`` only dissipates. Each hold starts at ``e = 0`` (``Φ = 0``) and ``Φ ≥ 0``, so over a
hold the energy the hand supplies is at most ``∫ |f_s| |ẏ| dt ≤ F_max · L`` with ``L`` the path
length of the smoothed target, and ``L ≤ v_max T``: at most ``max_force_N · max_speed_m_s · T``
(joint mode: ``max_torque_Nm · max_speed_rad_s · T``) over a run of ``T`` seconds. Bounded force,
bounded target speed, finite run: finite energy, whatever set-points arrive.

In the lockstep simulator nothing publishes set-points: the operator hand applies nothing
(``τ_h = 0``) unless a script calls :meth:`offer` between ticks.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Annotated, Any

import msgspec
import msgspec.inspect
import numpy as np
from msgspec import Meta

from teleopnet.errors import ConfigError
from teleopnet.operator.messages import CARTESIAN_DIM, MODES, Setpoint
from teleopnet.packet import Vec

if TYPE_CHECKING:
    from teleopnet.arm import Arm

__all__ = ["LIMITS", "OperatorHand", "OperatorSpec"]


class OperatorSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The operator hand's coupling (the scenario's ``[operator]`` table). Each value is
    capped (the caps themselves too: a mistyped stiffness must not turn the hand into a
    hammer); the bounds are declared here and checked by ``teleopnet.config.decode``."""

    #: K_h, joint mode
    stiffness_Nm_rad: Annotated[float, Meta(ge=0.0, le=200.0, description="N·m/rad")] = 20.0
    #: B_h, joint mode
    damping_Nms_rad: Annotated[float, Meta(ge=0.0, le=50.0, description="N·m·s/rad")] = 2.0
    #: K_c, Cartesian mode
    stiffness_N_m: Annotated[float, Meta(ge=0.0, le=2000.0, description="N/m")] = 100.0
    #: B_c, Cartesian mode
    damping_Ns_m: Annotated[float, Meta(ge=0.0, le=200.0, description="N·s/m")] = 10.0
    #: cap of |F| (Cartesian mode)
    max_force_N: Annotated[float, Meta(ge=0.0, le=200.0, description="N")] = 20.0
    #: cap of |τ_h| (joint mode)
    max_torque_Nm: Annotated[float, Meta(ge=0.0, le=100.0, description="N·m")] = 10.0
    #: cap of the smoothed Cartesian target's speed
    max_speed_m_s: Annotated[float, Meta(ge=0.0, le=10.0, description="m/s")] = 1.0
    #: cap of the smoothed joint target's speed (norm)
    max_speed_rad_s: Annotated[float, Meta(ge=0.0, le=20.0, description="rad/s")] = 3.0
    #: time constant τ of the set-point filter
    smoothing_s: Annotated[float, Meta(ge=0.005, le=1.0, description="s")] = 0.05
    #: a set-point older than this (since its arrival) lets go
    stale_after_s: Annotated[float, Meta(ge=0.01, le=2.0, description="s")] = 0.2


def _bounds(t: Any) -> tuple[float, float]:
    while isinstance(t, msgspec.inspect.Metadata):
        t = t.type
    return float(t.ge), float(t.le)


#: each OperatorSpec field's ``(lo, hi)``, read back from the schema
LIMITS: dict[str, tuple[float, float]] = {
    f.name: _bounds(f.type)
    for f in msgspec.inspect.type_info(OperatorSpec).fields  # type: ignore[attr-defined]
}


def _sat(f: Vec, m: float) -> Vec:
    """``f`` scaled down to norm ``m`` (kept when shorter)."""
    nf = math.sqrt(float(f.dot(f)))
    return f * (m / nf) if nf > m else f


def _with_damping(f_s: Vec, f_d: Vec, m: float) -> Vec:
    """``f_s + c f_d`` with the largest ``c ∈ [0, 1]`` of the triangle bound within norm ``m``
    (``|f_s| ≤ m`` already)."""
    nd = math.sqrt(float(f_d.dot(f_d)))
    room = m - math.sqrt(float(f_s.dot(f_s)))
    if nd <= room:
        return f_s + f_d
    if room <= 0.0:  # the spring uses the whole cap (or rounds just above it)
        return f_s
    return f_s + f_d * (room / nd)


class OperatorHand:
    """The virtual coupling of the module docstring: explicit state, one :meth:`torque` per
    tick, :meth:`offer` per arrived set-point. After each tick its outputs are readable:
    ``mode``, ``applied`` (a force was applied), ``stale``, ``force`` (Cartesian: F in N; joint
    mode: None, see the feedback), ``target`` (the smoothed target, or None when not holding).
    Arrays are replaced, never written in place (another thread may hold the last ones)."""

    def __init__(self, spec: OperatorSpec, arm: Arm, q0: Vec) -> None:
        self.spec = spec
        self.arm = arm
        self.n = arm.nq
        if q0.shape != (self.n,):
            raise ConfigError(f"initial q has {q0.shape[0]} entries: the arm has {self.n}")
        self._sp: Setpoint | None = None
        self._r: Vec = np.zeros(0)  # the newest set-point's target, as an array
        self._t_recv = -math.inf
        self._t_prev: float | None = None
        self._w = 1.0 / spec.smoothing_s
        self._y: Vec | None = None  # the smoothed target while holding, else None
        self._v: Vec = np.zeros(0)
        # outputs of the last tick
        self.mode = "joint"
        self.applied = False
        self.stale = False
        self.force: Vec | None = None
        self.target: Vec | None = None
        # counts
        self.offered = 0
        self.holds = 0  # times the hand took hold
        self.applied_ticks = 0
        self.stale_releases = 0

    # -- input ------------------------------------------------------------------------------
    def offer(self, sp: Setpoint, t_recv_s: float) -> None:
        """A set-point that arrived at ``t_recv_s`` (this site's clock); the newest wins."""
        if sp.mode not in MODES:
            raise ConfigError(f"set-point mode {sp.mode!r}: choose one of {', '.join(MODES)}")
        dim = self.n if sp.mode == "joint" else CARTESIAN_DIM
        r = np.array(sp.target, dtype=np.float64)
        if sp.engaged and r.shape != (dim,):
            raise ConfigError(f"a {sp.mode} set-point needs {dim} values, got {r.shape[0]}")
        if not np.isfinite(r).all():
            raise ConfigError("set-point target values must be finite")
        self._sp = sp
        self._r = r
        self._t_recv = t_recv_s
        self.offered += 1

    def release(self) -> None:
        """Forget the set-points (e.g. the operator restarted): let go until the next one."""
        self._sp = None
        self._y = None

    # -- one tick ---------------------------------------------------------------------------
    def torque(self, t_s: float, q: Vec, dq: Vec) -> Vec | None:
        """``τ_h`` at ``t_s``, or None when the hand is off the arm (module docstring)."""
        t_prev, self._t_prev = self._t_prev, t_s
        sp = self._sp
        self.stale = sp is not None and t_s - self._t_recv > self.spec.stale_after_s
        if sp is None or not sp.engaged or self.stale:
            if self.stale and self._y is not None:
                self.stale_releases += 1
            self._y = None
            self.applied = False
            self.force = self.target = None
            return None
        s = self.spec
        cart = sp.mode == "cartesian"
        if cart:
            x = self.arm.ee_position(q)
            J = self.arm.ee_jacobian(q)
            now = x
        else:
            now = q
        y = self._y
        if y is None or sp.mode != self.mode:  # take hold where the arm is
            y, v = now, np.zeros(now.shape[0])
            self.mode = sp.mode
            self.holds += 1
        else:
            # critically damped 2nd-order filter toward the set-point, semi-implicit Euler
            dt = min(t_s - t_prev, 0.5 * s.smoothing_s) if t_prev is not None else 0.0
            w = self._w
            v = self._v + dt * (w * w * (self._r - y) - 2.0 * w * self._v)
            v = _sat(v, s.max_speed_m_s if cart else s.max_speed_rad_s)
            y = y + dt * v
        self._y, self._v = y, v
        self.target = y
        self.applied = True
        self.applied_ticks += 1
        if cart:
            f_s = _sat(s.stiffness_N_m * (y - x), s.max_force_N)
            F = _with_damping(f_s, -s.damping_Ns_m * (J @ dq), s.max_force_N)
            self.force = F
            tau: Vec = J.T @ F
            return tau
        f_s = _sat(s.stiffness_Nm_rad * (y - q), s.max_torque_Nm)
        self.force = None
        return _with_damping(f_s, -s.damping_Nms_rad * dq, s.max_torque_Nm)
