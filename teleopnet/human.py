"""The human operator (A1: passive), a spring–damper toward a scripted set-point.

``τ_h = K_h (q* (t) − q_l) − B_h q̇_l`` while the hand is on the arm, zero otherwise. Profiles of
the set-point ``q*``, relative to the arm's initial position ``q₀``:

- ``none``: no hand, ``τ_h = 0``;
- ``step``: ``q* = q₀ + offset`` from ``start_s`` until ``release_s`` (default: never);
- ``hold-release``: the same, with ``release_s`` the moment the hand lets go (``push-release``);
- ``sine``: ``q* = q₀ + amplitude·sin(2π f (t − start_s))`` between ``start_s`` and ``release_s``;
- ``operator``: a person or a device drives the arm: set-points arrive from an operator process
  and :class:`teleopnet.operator.hand.OperatorHand` couples the arm to them (its own
  ``[operator]`` table, :class:`~teleopnet.operator.hand.OperatorSpec`; the fields above are
  unused). :func:`make_hand` builds the right one.

The hand supplies finite energy (it lets go or its set-point is bounded; the operator hand's force
and target speed are capped), so A1 holds.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Protocol

import numpy as np

from teleopnet.errors import ConfigError
from teleopnet.packet import Vec
from teleopnet.site_config import PROFILES, HumanSpec, Profile

__all__ = ["PROFILES", "Hand", "Human", "HumanSpec", "Profile", "make_hand"]

if TYPE_CHECKING:
    from teleopnet.arm import Arm
    from teleopnet.operator.hand import OperatorSpec

class Hand(Protocol):
    """What ``Site.actuate`` calls once per tick: ``τ_h``, or None while off the arm."""

    def torque(self, t_s: float, q: Vec, dq: Vec) -> Vec | None: ...


class Human:
    """Evaluates ``τ_h`` for the local arm at a tick."""

    def __init__(self, spec: HumanSpec, q0: Vec) -> None:
        n = q0.shape[0]
        self.spec = spec
        self.q0 = q0.copy()
        self.offset = _vector(spec.offset_rad, n, "human.offset_rad")
        self.amplitude = _vector(spec.amplitude_rad, n, "human.amplitude_rad")
        self._zero = np.zeros(n)
        self._fixed = self.q0 + self.offset  # the set-point of step / hold-release

    def engaged(self, t_s: float) -> bool:
        s = self.spec
        return s.profile not in ("none", "operator") and s.start_s <= t_s < s.release_s

    def setpoint(self, t_s: float) -> Vec:
        s = self.spec
        if s.profile == "sine":
            return self.q0 + self.amplitude * math.sin(2 * math.pi * s.freq_hz * (t_s - s.start_s))
        return self._fixed

    def torque(self, t_s: float, q: Vec, dq: Vec) -> Vec | None:
        """``τ_h`` at ``t_s``, or None while the hand is off the arm (no force)."""
        s = self.spec
        if s.profile in ("none", "operator") or not s.start_s <= t_s < s.release_s:
            return None
        sp = self._fixed if s.profile != "sine" else self.setpoint(t_s)
        return s.stiffness_Nm_rad * (sp - q) - s.damping_Nms_rad * dq


def make_hand(spec: HumanSpec, operator: OperatorSpec, arm: Arm, q0: Vec) -> Hand:
    """The local site's hand: an :class:`~teleopnet.operator.hand.OperatorHand` for the
    ``operator`` profile, else the scripted :class:`Human`."""
    if spec.profile == "operator":
        from teleopnet.operator.hand import OperatorHand

        return OperatorHand(operator, arm, q0)
    return Human(spec, q0)


def _vector(values: tuple[float, ...], n: int, where: str) -> Vec:
    if not values:
        return np.zeros(n)
    if len(values) != n:
        raise ConfigError(f"{where} has {len(values)} entries: the arm has {n} joints")
    return np.asarray(values, dtype=float)  # (finite: the [human] schema bounds each entry)
