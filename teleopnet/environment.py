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

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from mypy_extensions import mypyc_attr

from teleopnet.errors import ConfigError
from teleopnet.packet import Vec

if TYPE_CHECKING:
    from teleopnet.arm import Arm

Kind = Literal["free", "joint-wall", "plane"]
KINDS: tuple[str, ...] = ("free", "joint-wall", "plane")


@mypyc_attr(native_class=False)  # a plain Python class (see native.py)
@dataclass(frozen=True, slots=True)
class BoxSpec:
    """One rigid box of the scene: its centre (world frame, m) and full edge lengths (m)."""

    position_m: tuple[float, float, float]
    size_m: tuple[float, float, float]


def _vec3(v: Any, where: str, positive: bool) -> tuple[float, float, float]:
    """Three finite numbers (> 0 when ``positive``), or a one-line ``ConfigError``."""
    bound = " > 0" if positive else ""
    ok = isinstance(v, (list, tuple)) and len(v) == 3 and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
        and (x > 0 or not positive) for x in v)
    if not ok:
        raise ConfigError(f"{where} = {v!r}: must be 3 finite numbers{bound} (x, y, z in m)")
    return (float(v[0]), float(v[1]), float(v[2]))


def _boxes(v: Any) -> tuple[BoxSpec, ...]:
    """``[[environment.boxes]]`` (a list of tables) as specs; one-line errors."""
    if v is None:
        return ()
    if not isinstance(v, (list, tuple)):
        raise ConfigError(f"environment.boxes = {v!r}: must be an array of tables "
                          "([[environment.boxes]] with position_m and size_m)")
    out = []
    for i, b in enumerate(v):
        where = f"environment.boxes[{i}]"
        if isinstance(b, BoxSpec):
            out.append(b)
            continue
        if not isinstance(b, dict):
            raise ConfigError(f"{where} = {b!r}: must be a table with position_m and size_m")
        extra = sorted(set(b) - {"position_m", "size_m"})
        missing = sorted({"position_m", "size_m"} - set(b))
        if extra or missing:
            what = f"unknown key {extra[0]!r}" if extra else f"missing key {missing[0]!r}"
            raise ConfigError(f"{where}: {what}; a box has position_m and size_m")
        out.append(BoxSpec(_vec3(b["position_m"], f"{where}.position_m", False),
                           _vec3(b["size_m"], f"{where}.size_m", True)))
    return tuple(out)


@mypyc_attr(native_class=False)  # a plain Python class (see native.py)
@dataclass(frozen=True, slots=True)
class EnvironmentSpec:
    kind: Kind = "free"
    stiffness: float = 2000.0  #: N·m/rad (joint-wall) or N/m (plane)
    damping: float = 20.0  #: N·m·s/rad or N·s/m
    joint: int = 0
    position_rad: float = 0.3
    side: Literal["upper", "lower"] = "upper"
    point_m: tuple[float, float, float] = (0.5, 0.0, 0.0)
    normal: tuple[float, float, float] = (-1.0, 0.0, 0.0)
    #: rigid boxes (module doc); None or a list of tables as read, a tuple of specs after
    boxes: tuple[BoxSpec, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "boxes", _boxes(self.boxes))
        if self.kind not in KINDS:
            raise ConfigError(f"environment.kind = {self.kind!r}: choose one of {', '.join(KINDS)}")
        for name in ("stiffness", "damping"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"environment.{name} = {v!r}: must be a finite number >= 0")
        if self.side not in ("upper", "lower"):
            raise ConfigError(f"environment.side = {self.side!r}: choose upper or lower")
        if len(self.normal) != 3 or len(self.point_m) != 3:
            raise ConfigError("environment.normal and point_m must have 3 entries (x, y, z)")
        if not math.isclose(sum(c * c for c in self.normal), 1.0, rel_tol=1e-6):
            norm = math.sqrt(sum(c * c for c in self.normal))
            if norm == 0 or not math.isfinite(norm):
                raise ConfigError(f"environment.normal = {list(self.normal)}: must be non-zero")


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
