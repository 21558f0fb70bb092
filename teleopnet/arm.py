"""Pinocchio-backed serial arms: dynamics, an integrator for the lockstep simulator, kinematics
of the end effector and the Slotine–Li regressor used by the adaptive laws (tutorial §6).

The equation of motion is ``M(q) q̈ + C(q, q̇) q̇ + g(q) = τ``. ``C`` is Pinocchio's
``computeCoriolisMatrix``, the Christoffel-symbol factorisation, so ``Ṁ = C + Cᵀ`` (property P2)
and ``C(q, x) y`` is a symmetric bilinear form in ``(x, y)`` for fixed ``q``.

Only arms whose joints are all 1-DOF revolute or prismatic are accepted: then ``nq == nv`` and the
configuration space is a plain vector space, so ``q + dt * v`` is the exact integration of a
configuration (no Lie-group ``integrate`` is needed).

An :class:`Arm` caches one ``pin.Data``: it is not thread-safe (use one ``Arm`` per thread), but
every method returns fresh arrays that never alias Pinocchio's workspace.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from teleopnet.errors import ArmError
from teleopnet.native import TWIN_OFF, extension

Vec = npt.NDArray[np.float64]

__all__ = ["BUILTIN_ARMS", "Arm", "Vec"]

BUILTIN_ARMS: tuple[str, ...] = ("planar2", "sample6")
_LOAD_HINT = "use planar2, sample6 or a path to a .urdf file"

# 1-DOF joints whose configuration is a single real number (nq == nv == 1).
_ACCEPTED_JOINTS = frozenset(
    {
        "JointModelRX",
        "JointModelRY",
        "JointModelRZ",
        "JointModelRevoluteUnaligned",
        "JointModelPX",
        "JointModelPY",
        "JointModelPZ",
        "JointModelPrismaticUnaligned",
    }
)
_N_DYN = 10  # dynamic parameters per body: m, m·c (3), I at the joint origin (6)


def _native_module() -> Any | None:
    """``teleopnet._rk4``, the optional C++ RK4 step (teleopnet/_rk4.cpp), or None: when it was
    not built (no compiler at install time), when ``TELEOPNET_NATIVE=0``, when ``Arm._rk4`` or
    ``Arm.add_gravity`` changed since it was built beside them (``native.extension``), or when
    it was compiled against another Pinocchio release than the one imported (it passes its Model
    to that library's ABA; the run-time ``pin`` is not pinned for it). Imported after
    `import pinocchio`: the loader reuses its libraries (no rpath needed).
    """
    native = extension("teleopnet._rk4", Arm._rk4, Arm.add_gravity)  # their twins, as they were
    if native is None:
        return None
    if native.PINOCCHIO_VERSION != pin.__version__:
        TWIN_OFF["teleopnet._rk4"] = (f"built for Pinocchio {native.PINOCCHIO_VERSION}, "
                                      f"{pin.__version__} imported")
        return None
    return native


def _native_rk4(model: pin.Model) -> Any | None:
    """A ``teleopnet._rk4.Rk4`` holding a copy of ``model`` and its own Data, or None (see
    :func:`_native_module`)."""
    native = _native_module()
    if native is None:
        return None
    try:
        return native.Rk4(model.saveToString())
    except (RuntimeError, ValueError):  # a model it cannot take: the Python step does
        return None


def _one_line(text: object, limit: int = 200) -> str:
    """Collapse an exception text to one short line."""
    line = " ".join(str(text).split())
    return line if len(line) <= limit else line[: limit - 3] + "..."


def _model_problem(model: pin.Model) -> str | None:
    """Why ``model`` is not accepted as an arm, or None if it is."""
    if model.njoints < 2 or model.nq == 0:
        return "the model has no joints"
    for jid in range(1, model.njoints):
        joint = model.joints[jid]
        kind = joint.shortname()
        if kind not in _ACCEPTED_JOINTS or joint.nq != 1 or joint.nv != 1:
            hint = (
                " (a continuous joint: give it limits and type revolute)" if "RUB" in kind else ""
            )
            return (
                f"joint '{model.names[jid]}' is {kind}{hint}; only 1-DOF revolute or prismatic "
                "joints are supported"
            )
        inertia = model.inertias[jid]
        mass = float(inertia.mass)
        link = f"the link moved by joint '{model.names[jid]}'"
        if not (math.isfinite(mass) and mass >= 0.0):
            return f"{link} has mass {mass:g} kg; a URDF <mass value> must be finite and >= 0"
        rot = np.asarray(inertia.inertia, dtype=np.float64)
        if not np.all(np.isfinite(rot)):
            return f"{link} has a non-finite <inertia>"
        eig = np.linalg.eigvalsh(rot)
        if eig[0] < -1e-12 * max(1.0, float(eig[-1])):
            return (f"{link} has an <inertia> that is not positive semi-definite (eigenvalues "
                    f"{', '.join(f'{e:.3g}' for e in eig)} kg·m²)")
    return None


class Arm:
    """A serial arm with 1-DOF revolute/prismatic joints, backed by a Pinocchio model.

    Attributes: ``name``, ``model``, ``data`` (the cached workspace), ``nq`` (``== nv``),
    ``effort_limit`` and ``velocity_limit`` (shape ``(nq,)``, taken from the model, i.e. from the
    URDF ``<limit effort=... velocity=...>``) and ``ee_frame_id`` (the end-effector frame: the last
    frame of the model unless another one is named).

    Array arguments are joint-space vectors of shape ``(nq,)``. :meth:`step` is the hot path of the
    simulator: pass it float64 arrays (other inputs work but take a slower validating path).
    """

    name: str
    model: pin.Model
    data: pin.Data
    nq: int
    effort_limit: Vec
    velocity_limit: Vec
    ee_frame_id: int

    def __init__(self, name: str, model: pin.Model, ee_frame: str | None = None) -> None:
        """Wrap ``model``; raises :class:`ArmError` if a joint is not 1-DOF revolute/prismatic
        or if ``ee_frame`` names no frame of the model."""
        problem = _model_problem(model)
        if problem is not None:
            raise ArmError(f"arm '{name}': {problem}")
        if ee_frame is None:
            ee_frame_id = model.nframes - 1
        else:
            if not model.existFrame(ee_frame):
                raise ArmError(f"arm '{name}' has no frame named '{ee_frame}'")
            ee_frame_id = model.getFrameId(ee_frame)
        self.name = name
        self.model = model
        self.data = model.createData()
        self.nq = int(model.nq)
        self.effort_limit = np.array(model.effortLimit, dtype=np.float64)
        self.velocity_limit = np.array(model.velocityLimit, dtype=np.float64)
        self.ee_frame_id = int(ee_frame_id)
        self._zero = np.zeros(self.nq)  # read-only use: Pinocchio never writes its inputs
        # The C++ RK4 (same operations as _rk4, same bits; a copy of the model taken now) or None
        self._native = _native_rk4(model)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        del state["_native"]  # not picklable; rebuilt from the model
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._native = _native_rk4(self.model)

    @property
    def native(self) -> bool:
        """Whether :meth:`step` runs the compiled RK4 (``teleopnet._rk4``) rather than
        :meth:`_rk4`, its Python reference (``TELEOPNET_NATIVE=0`` forces Python)."""
        return self._native is not None

    # ------------------------------------------------------------------ loading
    @classmethod
    def load(cls, spec: str, ee_frame: str | None = None) -> Arm:
        """Load ``"planar2"`` (the URDF shipped in ``teleopnet/data``), ``"sample6"``
        (``pinocchio.buildSampleModelManipulator()``) or a path to a ``.urdf`` file.

        ``SPEC*S`` (e.g. ``planar2*10``) is that arm with every body's mass and inertia
        multiplied by ``S > 0``: the same geometry and limits, ``M(q)``, ``C(q, q̇)`` and
        ``g(q)`` all × S, so the same law sees an arm S times heavier (the inertia study of
        ``teleop sweep``). A file whose name contains ``*`` is loaded as a file.

        The arm is named ``planar2``, ``sample6``, the file's stem, or ``NAME*S``. Unknown
        names, missing files, unparsable URDF and unsupported joints raise :class:`ArmError`
        with the message ``cannot load arm 'X': <why>; use planar2, sample6 or a path to a
        .urdf file``.
        """

        def fail(why: str) -> ArmError:
            return ArmError(f"cannot load arm '{spec}': {why}; {_LOAD_HINT}")

        base, star, factor = spec.rpartition("*")
        if star and base and not Path(spec).exists():
            return cls._scaled(base, factor, ee_frame, fail)
        if spec == "sample6":
            name, model = "sample6", pin.buildSampleModelManipulator()
        else:
            if spec == "planar2":
                name = "planar2"
                try:
                    xml = resources.files("teleopnet").joinpath("data/planar2.urdf").read_text()
                except OSError as exc:  # a broken installation
                    raise fail(f"packaged planar2.urdf unreadable ({_one_line(exc)})") from exc
            else:
                path = Path(spec)
                looks_like_path = path.suffix.lower() == ".urdf" or "/" in spec or "\\" in spec
                if not path.exists():
                    raise fail("no such file" if looks_like_path else "unknown arm name")
                if not path.is_file():
                    raise fail("not a file")
                name = path.stem
                try:
                    xml = path.read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError) as exc:
                    raise fail(f"cannot read the file ({_one_line(exc)})") from exc
            try:
                model = pin.buildModelFromXML(xml)
            except (ValueError, RuntimeError) as exc:
                raise fail(f"not a valid URDF ({_one_line(exc)})") from exc
        problem = _model_problem(model)
        if problem is not None:
            raise fail(problem)
        if ee_frame is not None and not model.existFrame(ee_frame):
            raise fail(f"no frame named '{ee_frame}'")
        return cls(name, model, ee_frame)

    @classmethod
    def _scaled(cls, base: str, factor: str, ee_frame: str | None, fail: Any) -> Arm:
        """``base`` loaded, its inertias × ``factor`` (see :meth:`load`)."""
        try:
            s = float(factor)
        except ValueError:
            s = math.nan
        if not (math.isfinite(s) and s > 0):
            raise fail(f"the inertia scale after '*' must be a number > 0, got {factor!r}")
        arm = cls.load(base, ee_frame)
        scaled = arm.with_parameters(s * arm.dynamic_parameters())
        scaled.name = f"{arm.name}*{factor}"
        return scaled

    def with_parameters(self, theta: npt.ArrayLike) -> Arm:
        """A copy of this arm whose body inertias are set from the dynamic-parameter vector
        ``theta`` (same layout as :meth:`dynamic_parameters`), e.g. to build a "wrong model".

        Raises :class:`ArmError` if ``theta`` has the wrong shape, is not finite, or a body has a
        non-positive mass or a rotational inertia about its centre of mass that is not positive
        semi-definite.
        """
        th = np.asarray(theta, dtype=np.float64)
        n_bodies = self.model.njoints - 1
        if th.shape != (_N_DYN * n_bodies,):
            raise ArmError(
                f"arm '{self.name}': theta must have shape ({_N_DYN * n_bodies},), got {th.shape}"
            )
        if not np.all(np.isfinite(th)):
            raise ArmError(f"arm '{self.name}': theta is not finite")
        model = pin.Model(self.model)
        for i in range(n_bodies):
            pi = th[_N_DYN * i : _N_DYN * (i + 1)]
            if not pi[0] > 0.0:
                raise ArmError(f"arm '{self.name}': body {i + 1} mass must be > 0, got {pi[0]}")
            inertia = pin.Inertia.FromDynamicParameters(pi)
            eig = np.linalg.eigvalsh(inertia.inertia)
            if eig[0] < -1e-12 * max(1.0, float(eig[-1])):
                raise ArmError(
                    f"arm '{self.name}': body {i + 1} inertia about its centre of mass is not "
                    f"positive semi-definite (eigenvalues {eig})"
                )
            model.inertias[i + 1] = inertia
        arm = type(self)(self.name, model)
        arm.ee_frame_id = self.ee_frame_id
        return arm

    def __repr__(self) -> str:
        return f"Arm(name={self.name!r}, nq={self.nq})"

    # ------------------------------------------------------------------ input checking
    def _vec(self, x: npt.ArrayLike, what: str) -> Vec:
        arr = np.asarray(x, dtype=np.float64)
        if arr.shape != (self.nq,):
            raise ArmError(
                f"arm '{self.name}': {what} must have shape ({self.nq},), got {arr.shape}"
            )
        return arr

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: npt.ArrayLike) -> Vec:
        """The full symmetric inertia matrix ``M(q)`` (``crba`` is only guaranteed to fill the
        upper triangle, so it is symmetrised from it)."""
        M = pin.crba(self.model, self.data, self._vec(q, "q"))
        upper = np.triu(M)
        return upper + np.triu(M, 1).T

    def coriolis_matrix(self, q: npt.ArrayLike, v: npt.ArrayLike) -> Vec:
        """Pinocchio's Christoffel ``C(q, v)``: ``Ṁ = C + Cᵀ``."""
        return np.array(
            pin.computeCoriolisMatrix(self.model, self.data, self._vec(q, "q"), self._vec(v, "v"))
        )

    def gravity(self, q: npt.ArrayLike) -> Vec:
        """The generalised gravity torque ``g(q)`` (the torque that holds the arm still)."""
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, self._vec(q, "q")))

    def add_gravity(self, u: Vec, q: Vec) -> None:
        """``u += g(q)`` in place (the sites' hot path: float64 ``(nq,)`` arrays, no copy of
        Pinocchio's result and no validation; :meth:`gravity` is the checked form). The
        compiled step's copy of the model does it when it runs (:attr:`native`: the same
        Pinocchio function and the same addition, the same bits, ~3× cheaper)."""
        nat = self._native
        if nat is not None:
            try:
                nat.add_gravity(u, q)
                return
            except (TypeError, ValueError):
                pass  # not a float64 (nq,) array of the caller's: the Python path below
        u += pin.computeGeneralizedGravity(self.model, self.data, q)

    def forward_dynamics(self, q: npt.ArrayLike, v: npt.ArrayLike, tau: npt.ArrayLike) -> Vec:
        """``q̈ = M⁻¹ (τ − C q̇ − g)`` by the articulated-body algorithm."""
        return np.array(
            pin.aba(
                self.model,
                self.data,
                self._vec(q, "q"),
                self._vec(v, "v"),
                self._vec(tau, "tau"),
            )
        )

    def step(self, q: Vec, v: Vec, tau: Vec, dt_s: float) -> tuple[Vec, Vec]:
        """Integrate ``M q̈ + C q̇ + g = τ`` over ``dt_s`` with ``τ`` held constant (zero-order
        hold of the control torque); returns the new ``(q, v)`` as fresh arrays.

        Integrator: one classical Runge–Kutta 4 step on ``pin.aba`` (four ABA calls).
        Measured on the uncontrolled, undamped arm (τ = 0, gravity on) at dt = 1 ms over 10 s of
        simulated time, the total-energy error relative to the energy exchanged (max kinetic
        energy) is 2.5e-8 on planar2 from q = (0.5, -0.3) at rest (<= 1e-7 from random states)
        and 3e-10 on sample6 from q = (0.5, -0.3, 0.4, 0.2, -0.6, 0.3) at rest: four orders
        below the 0.1 % requirement. Measured cost: ~11.5 µs per step on planar2, ~17 µs on sample6.
        Alternatives measured: midpoint RK2 costs ~6 µs but its error is 1.4e-4 to 4e-4 after
        10 s (7e-4 after 30 s, up to 2.7e-3 relative to |E| when the potential sits near zero) —
        too thin a margin, and it slowly *injects* energy (|R(iωh)| > 1), which is the wrong
        side for a passivity test bed; RK4 is slightly dissipative for small ωh. Semi-implicit
        Euler (~3 µs) misses the bound by ~60x (6e-2), 4 sub-steps (~10-14 µs) still 1.4e-2.
        The cost is dominated by the per-call overhead of NumPy and the bindings (one ABA call is
        ~0.8 µs on planar2), so the step reuses its temporaries in place. The compiled step
        (:attr:`native`, teleopnet/_rk4.cpp: the same operations in C++, the same bits) takes
        ~2.6 µs on planar2 and ~7 µs on sample6.
        """
        if not dt_s > 0.0:
            raise ArmError(f"arm '{self.name}': dt_s must be > 0, got {dt_s}")
        rk4 = self._rk4 if self._native is None else self._native.step
        try:
            return rk4(q, v, tau, dt_s)
        except (TypeError, ValueError, AttributeError):
            # Lists, wrong shapes or dtypes: validate (raises ArmError on a wrong shape) and retry.
            return rk4(self._vec(q, "q"), self._vec(v, "v"), self._vec(tau, "tau"), dt_s)

    def _rk4(self, q: Vec, v: Vec, tau: Vec, dt: float) -> tuple[Vec, Vec]:
        """One RK4 step in Python: the reference of teleopnet/_rk4.cpp, which repeats these
        operations in this order (tests/test_native_rk4.py holds both to the same bits)."""
        model, data, aba = self.model, self.data, pin.aba
        if q.shape != v.shape:  # would broadcast silently in the in-place arithmetic below
            raise ValueError("shape mismatch")
        h = 0.5 * dt
        a1 = aba(model, data, q, v, tau)  # aba returns a fresh array each call
        hv = h * v
        v2 = h * a1
        v2 += v
        a2 = aba(model, data, q + hv, v2, tau)  # stage 2 at (q + h v, v + h a1)
        v3 = h * a2
        v3 += v
        q3 = h * v2
        q3 += q
        a3 = aba(model, data, q3, v3, tau)  # stage 3 at (q + h v2, v + h a2)
        q4 = dt * v3
        q4 += q
        v4 = dt * a3
        v4 += v
        a4 = aba(model, data, q4, v4, tau)  # stage 4 at (q + dt v3, v + dt a3)
        # v' = v + dt/6 (a1 + 2 a2 + 2 a3 + a4); q' = q + dt/6 (v + 2 v2 + 2 v3 + v4), which
        # with v2 = v + h a1, v3 = v + h a2, v4 = v + dt a3 is q + dt v + dt²/6 (a1 + a2 + a3)
        a1 += a2
        a1 += a3
        a2 += a3
        a2 += a1
        a2 += a4
        a2 *= dt / 6.0
        a2 += v
        a1 *= dt * dt / 6.0
        hv *= 2.0
        a1 += hv
        a1 += q
        return a1, a2

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, q: npt.ArrayLike, v: npt.ArrayLike) -> float:
        """``½ q̇ᵀ M(q) q̇``."""
        return float(
            pin.computeKineticEnergy(self.model, self.data, self._vec(q, "q"), self._vec(v, "v"))
        )

    def potential_energy(self, q: npt.ArrayLike) -> float:
        """Gravitational potential energy, zero at height 0 of the world frame
        (``∂P/∂q = g(q)``)."""
        return float(pin.computePotentialEnergy(self.model, self.data, self._vec(q, "q")))

    # ------------------------------------------------------------------ end effector
    def ee_position(self, q: npt.ArrayLike) -> Vec:
        """World position, shape (3,), of the end-effector frame."""
        pin.forwardKinematics(self.model, self.data, self._vec(q, "q"))
        placement = pin.updateFramePlacement(self.model, self.data, self.ee_frame_id)
        return np.array(placement.translation, dtype=np.float64)

    def ee_jacobian(self, q: npt.ArrayLike) -> Vec:
        """Linear part, shape (3, nq), of the end-effector frame Jacobian in the
        LOCAL_WORLD_ALIGNED convention: ``d ee_position / dt = J(q) q̇``."""
        J = pin.computeFrameJacobian(
            self.model,
            self.data,
            self._vec(q, "q"),
            self.ee_frame_id,
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )
        return np.array(J[:3, :], dtype=np.float64)

    # ------------------------------------------------------------------ regressor
    def dynamic_parameters(self) -> Vec:
        """θ: the stacked ``inertia.toDynamicParameters()`` of every body, 10 per joint
        ``[m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` (inertia about the joint
        frame origin), the vector ``pin.computeJointTorqueRegressor`` multiplies."""
        return np.concatenate(
            [
                np.asarray(self.model.inertias[j].toDynamicParameters(), dtype=np.float64)
                for j in range(1, self.model.njoints)
            ]
        )

    def regressor(
        self,
        q: npt.ArrayLike,
        v: npt.ArrayLike | None,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        a: npt.ArrayLike,
        with_gravity: bool = True,
    ) -> Vec:
        """The Slotine–Li regressor ``Y`` (shape ``(nq, 10 * nq)``) with
        ``Y @ θ == M(q) a + C(q, x) y + g(q)`` (``g`` omitted if ``with_gravity=False``), θ as in
        :meth:`dynamic_parameters`.

        ``v`` is accepted for the interface ``regressor(q, v, x, y, a)`` but unused (may be
        None): the Coriolis term is ``C(q, x) y``; pass ``x = q̇`` for the usual ``C(q, q̇) y``.

        Pinocchio's regressor gives ``R(q, w, b) θ = M b + h(w) + g`` with ``h(w) = C(q, w) w``.
        ``C(q, x) y`` is a symmetric bilinear form (Christoffel C), so by polarisation
        ``C(q, x) y = ¼ [h(x + y) − h(x − y)]`` and hence
        ``M a + C(q, x) y = ¼ [R(q, x + y, 4a) − R(q, x − y, 0)]`` (gravity cancels), plus
        ``R(q, 0, 0) = g``-regressor when asked: two or three calls instead of five.
        """
        del v  # unused, see the docstring
        qq = self._vec(q, "q")
        xx = self._vec(x, "x")
        yy = self._vec(y, "y")
        aa = self._vec(a, "a")
        reg, model, data = pin.computeJointTorqueRegressor, self.model, self.data
        Y = np.array(reg(model, data, qq, xx + yy, 4.0 * aa), dtype=np.float64)
        Y -= reg(model, data, qq, xx - yy, self._zero)
        Y *= 0.25
        if with_gravity:
            Y += reg(model, data, qq, self._zero, self._zero)
        return Y

    def gravity_regressor(self, q: npt.ArrayLike) -> Vec:
        """``G(q)`` (shape ``(nq, 10 * nq)``) with ``G @ θ == g(q)``: one regressor call."""
        return np.array(
            pin.computeJointTorqueRegressor(
                self.model, self.data, self._vec(q, "q"), self._zero, self._zero
            ),
            dtype=np.float64,
        )
