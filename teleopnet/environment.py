"""The environment the remote arm touches (A1: passive).

``τ_e`` enters the remote dynamics as ``M_r q̈_r + C_r q̇_r = τ_r − τ_e`` (eq. 1 with A2).

- ``free``: ``τ_e = 0``;
- ``joint-wall``: a unilateral stiff, damped wall on one joint at ``position_rad`` (``side`` upper
  or lower): while penetrating by ``p > 0``, the wall pushes back with ``max(0, K p + B ṗ)``
  (never pulls: unilateral);
- ``plane``: a Cartesian plane through ``point_m`` with unit ``normal`` pointing to free space;
  the end effector's frame origin penetrating by ``d > 0`` feels
  ``F = n·max(0, K d − B n·ṗ)``, mapped to joints as ``τ_e = −J(q)ᵀ F``.

The wall is a spring–damper that only pushes, hence passive: its stored energy is ``½K p²``.

``boxes`` (``[[environment.boxes]]``, each ``position_m`` — its centre in the world frame — and
``size_m`` — its full edge lengths along x, y, z): rigid obstacles, with the wall above, built
as MuJoCo geometry by the external plant (``teleopnet.plant.mujoco_arm``). The in-process arm
has no geometry: it feels the wall's spring and no box.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from teleopnet.errors import ConfigError
from teleopnet.packet import Vec

# the ``[environment]`` schema lives in a module mypyc does not compile (its docstring says why)
from teleopnet.site_config import KINDS, BoxSpec, EnvironmentSpec, Kind, Side

if TYPE_CHECKING:
    from teleopnet.arm import Arm

__all__ = ["KINDS", "BoxSpec", "Environment", "EnvironmentSpec", "Kind", "Side"]


class Environment:
    """Evaluates ``τ_e`` for the remote arm, and the wall's stored energy."""

    def __init__(self, spec: EnvironmentSpec, arm: Arm) -> None:
        self.spec = spec
        self.arm = arm
        self.n = arm.nq
        if spec.kind == "joint-wall" and not 0 <= spec.joint < self.n:
            raise ConfigError(
                f"environment.joint = {spec.joint}: the arm has joints 0..{self.n - 1}"
            )
        nrm = np.asarray(spec.normal, dtype=float)
        self.normal = nrm / np.linalg.norm(nrm)
        self.point = np.asarray(spec.point_m, dtype=float)
        self.in_contact = False

    def torque(self, q: Vec, dq: Vec) -> Vec | None:
        """``τ_e`` at this state, or None out of contact (no force)."""
        s = self.spec
        self.in_contact = False
        if s.kind == "free":
            return None
        if s.kind == "joint-wall":
            j = s.joint
            sign = 1.0 if s.side == "upper" else -1.0
            pen = sign * (q[j] - s.position_rad)
            if pen <= 0:
                return None
            push = max(0.0, s.stiffness * pen + s.damping * sign * dq[j])
            tau = np.zeros(self.n)
            tau[j] = sign * push
            self.in_contact = True
            return tau
        p = self.arm.ee_position(q)
        d = -float(np.dot(self.normal, p - self.point))
        if d <= 0:
            return None
        J = self.arm.ee_jacobian(q)
        vn = float(np.dot(self.normal, J @ dq))
        f = max(0.0, s.stiffness * d - s.damping * vn)
        self.in_contact = True
        return -(J.T @ (f * self.normal))

    def stored_energy(self, q: Vec) -> float:
        """½K·penetration²: the wall's spring energy (for the V₂ bookkeeping)."""
        s = self.spec
        if s.kind == "joint-wall":
            sign = 1.0 if s.side == "upper" else -1.0
            pen = max(0.0, sign * (q[s.joint] - s.position_rad))
            return 0.5 * s.stiffness * pen * pen
        if s.kind == "plane":
            d = max(0.0, -float(np.dot(self.normal, self.arm.ee_position(q) - self.point)))
            return 0.5 * s.stiffness * d * d
        return 0.0
