"""The parameter estimate shared by the adaptive laws of §6 (one implementation of (33)).

Each adaptive half owns one :class:`ParameterEstimate`: the estimate ``θ̂`` (Pinocchio's dynamic
parameters, 10 per body, layout of :meth:`teleopnet.arm.Arm.dynamic_parameters`), the Slotine–Li
regressor of (35) and the update law (33) ``θ̂̇ = Γ Yᵀ v`` with ``Γ = Gamma·I``.

Regressor: ``Y θ = M(q) λ a + C(q, q̇) λ y − g(q)`` (35), built from
:meth:`~teleopnet.arm.Arm.regressor` (``M a + C(q, x) y``) and
:meth:`~teleopnet.arm.Arm.gravity_regressor`. ``with_gravity = False`` drops the ``−g`` term
for the schemes that pre-compensate gravity (A2, Remark 12). The regressor itself has no
parameters: the half never reads the arm's true θ except once, to build the deliberately wrong
initial model ``θ̂(0) = theta0_scale · θ`` (every mass and inertia scaled: ``1.3`` is "masses 30 %
too large", with the centres of mass unchanged).

Sampling: ``Y`` is evaluated at the tick with the tick's measurement and the newest received
peer data; the torque uses ``θ̂(t_k)``; then ``θ̂`` advances by forward Euler,
``θ̂(t_k + dt) = θ̂(t_k) + dt Γ Yᵀ v``.

Reported parameter error (``parameter_error_initial`` / ``_final`` in a run's metrics): the norm,
over both sides, of the component of ``θ̂ − θ`` in the row space of the law's regressor — the
identifiable combinations (base parameters), i.e. exactly the part of the error that changes a
torque. The complement (e.g. the inertia about axes a planar arm never turns about) is invisible
to every regressor and cannot converge. The row space is spanned numerically from the regressor
at 40 pseudo-random states (fixed seed), by SVD.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from teleopnet.laws.base import Half, Law
from teleopnet.packet import Vec

if TYPE_CHECKING:
    from teleopnet.arm import Arm


class ParameterEstimate:
    """θ̂ of one side and its update (33)."""

    def __init__(self, arm: Arm, Gamma: float, theta0_scale: float, lam: float, dt_s: float,
                 with_gravity: bool) -> None:
        self.arm = arm
        self.Gamma, self.lam, self.dt_s = Gamma, lam, dt_s
        self.with_gravity = with_gravity
        self.theta0 = theta0_scale * arm.dynamic_parameters()
        self.theta = self.theta0.copy()
        self.last_step = np.zeros_like(self.theta)  # the last update, to score V at its tick
        self._basis: Vec | None = None

    def regressor(self, q: Vec, dq: Vec, y: Vec, a: Vec) -> Vec:
        """``Y`` with ``Y θ = M λa + C(q, q̇) λy − g`` (35) (no ``−g`` without gravity)."""
        lam = self.lam
        Y = self.arm.regressor(q, None, dq, lam * y, lam * a, with_gravity=False)
        if self.with_gravity:
            Y -= self.arm.gravity_regressor(q)
        return Y

    def update(self, Y: Vec, v: Vec) -> None:
        """(33): ``θ̂ ← θ̂ + dt Γ Yᵀ v``."""
        step = (self.dt_s * self.Gamma) * (Y.T @ v)
        self.theta += step
        self.last_step = step

    def storage(self) -> float:
        """``½ θ̃ᵀ Γ⁻¹ θ̃`` (V₂ of §6.1) at the last tick (before its update), against the arm's
        true parameters (lockstep only)."""
        err = self.arm.dynamic_parameters() - (self.theta - self.last_step)
        return 0.5 * float(err @ err) / self.Gamma

    def identifiable_error(self, theta_hat: Vec) -> float:
        """``‖P (θ̂ − θ)‖`` with P the projector on the regressor's row space (see above)."""
        if self._basis is None:  # computed once per estimate (an SVD of 40 regressors)
            self._basis = identifiable_basis(self.arm, self.with_gravity)
        return float(np.linalg.norm(self._basis @ (theta_hat - self.arm.dynamic_parameters())))


def identifiable_basis(arm: Arm, with_gravity: bool, samples: int = 40) -> Vec:
    """Orthonormal rows spanning the regressor's row space (the identifiable combinations)."""
    rng = np.random.default_rng(12345)
    n = arm.nq
    rows = []
    for _ in range(samples):
        q, x, y, a = (rng.uniform(-2.0, 2.0, n) for _ in range(4))
        Y = arm.regressor(q, None, x, y, a, with_gravity=False)
        if with_gravity:
            Y = Y - arm.gravity_regressor(q)
        rows.append(Y)
    _, s, vt = np.linalg.svd(np.vstack(rows), full_matrices=False)
    rank = int(np.sum(s > 1e-9 * s[0]))
    return np.asarray(vt[:rank])


class EstimatingHalf(Half):
    """A half that owns a :class:`ParameterEstimate` built from the law's gains (``Gamma``,
    ``theta0_scale``, ``lam``); ``sign`` is −1 on the remote (35), ``WITH_GRAVITY`` whether
    g is in the regressor (only Prop. 16: no A2)."""

    sign: ClassVar[float] = 1.0
    WITH_GRAVITY: ClassVar[bool] = False

    def __init__(self, gains: Any, arm: Arm, dt_s: float) -> None:
        super().__init__(gains, arm, dt_s)
        self.est = ParameterEstimate(arm, gains.Gamma, gains.theta0_scale, gains.lam, dt_s,
                                     with_gravity=self.WITH_GRAVITY)


class AdaptiveLaw(Law):
    """The adaptive laws' common metrics: ``parameter_error_initial`` / ``_final``."""

    @classmethod
    def extra_metrics(cls, local: Half, remote: Half) -> dict[str, Any]:
        assert isinstance(local, EstimatingHalf) and isinstance(remote, EstimatingHalf)
        return parameter_metrics(local.est, remote.est)


def parameter_metrics(local: ParameterEstimate, remote: ParameterEstimate) -> dict[str, float]:
    """``parameter_error_initial`` / ``parameter_error_final`` of a run (both sides)."""
    def both(which: str) -> float:
        e_l = local.identifiable_error(getattr(local, which))
        e_r = remote.identifiable_error(getattr(remote, which))
        return float(np.hypot(e_l, e_r))

    return {"parameter_error_initial": both("theta0"), "parameter_error_final": both("theta")}
