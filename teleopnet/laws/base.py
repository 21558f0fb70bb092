"""The law interface: a law is a pair of halves, one per site, each a small object with explicit
state and a pure ``step``.

``step(meas, peer) -> (tau, payload)``:

- ``meas``: the site's own arm at this tick (``t_s``, ``q``, ``dq``);
- ``peer``: the newest packet received from the peer (values already passed through the site's
  receive policy: waves zeroed or held on loss, positions held) and the delay-rate estimate γ of
  the incoming direction (Remark 4);
- ``tau``: the tutorial's controller torque ``τ_l`` or ``τ_r`` (A2 form: gravity is added by the
  site, and the local torque is *subtracted* from the local arm's dynamics, eq. 1);
- ``payload``: the named vectors to send to the peer this tick.

A step does no I/O and reads no clock. The same objects run in the lockstep simulator and in the
real-time site processes.

Sampling (common to every law): the controller runs at the tick ``t_k = k·dt``; it samples its own
``q(t_k), q̇(t_k)``, uses the newest peer sample received by ``t_k`` (that sample *is* the delayed
signal ``x(t − T(t))`` of the tutorial: sender time ``f(t − T(t))``), and its torque is held over
``[t_k, t_k + dt)`` by the physics. Internal integrators (``q̃ = ∫(q̇ − q̇_s)``) are forward-Euler
at the tick: the value used at ``t_k`` integrates up to ``t_k``, then advances by ``dt``.
"""

from __future__ import annotations

import inspect
import math
import re
import sys
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, TypeVar, get_type_hints

import msgspec
import msgspec.structs
import numpy as np
from msgspec import Meta

from teleopnet.config import decode
from teleopnet.packet import Vec

if TYPE_CHECKING:
    from teleopnet.arm import Arm

Side = Literal["local", "remote"]


@dataclass(slots=True)
class Measurement:
    """The site's own arm at a tick: time (site clock, s), joint positions (rad) and
    velocities (rad/s)."""

    t_s: float
    q: Vec
    dq: Vec


@dataclass(slots=True)
class PeerView:
    """What the receive path hands the law at a tick.

    ``values`` holds the newest peer payload by name (before any packet arrives: waves and
    velocities are zero, positions are the receiver's own initial position, so the coupling starts
    at rest). ``gamma`` is ``√(1 − Ṫ̂)`` for the incoming direction, (24); the constant-delay laws
    ignore it.
    """

    values: dict[str, Vec]
    gamma: float = 1.0
    tdot: float = 0.0
    received: bool = False


#: the largest float: as a gain's upper bound it means "finite" (NaN and ±Inf fail it)
_MAX = sys.float_info.max
#: a unit as the ``#:`` comment of a gain names it (``N·m/rad``, ``1/s``, ...)
_UNIT = re.compile(r"(?:1|N|m|s|rad|kg|J|Hz|W)(?:[·/](?:N|m|s|rad|kg|J|Hz|W)²?)*")
_SCHEMAS: dict[type, type[msgspec.Struct]] = {}
G = TypeVar("G", bound="Gains")


@dataclass(frozen=True, slots=True)
class Gains:
    """Base of every law's gains, a frozen dataclass of named fields with defaults (the laws
    read them every tick as plain attributes).

    The scenario's ``[gains."<law>"]`` table is validated against :meth:`schema`, derived from
    the fields once: a ``float`` is finite and > 0 (≥ 0 if listed in ``NONNEGATIVE``), in the
    unit its ``#:`` comment ends with; a ``bool`` is true or false; a field annotated
    ``Annotated[float, msgspec.Meta(...)]`` keeps its own bounds. Units: stiffness N·m/rad,
    damping N·m·s/rad, impedance b N·m·s/rad."""

    NONNEGATIVE: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def schema(cls) -> type[msgspec.Struct]:
        """The gains table as a ``msgspec.Struct`` (built once per class)."""
        if cls not in _SCHEMAS:
            hints = get_type_hints(cls, include_extras=True)
            units = gain_units(cls)
            spec: list[tuple[str, Any, Any]] = []
            for f in fields(cls):
                t = hints[f.name]
                if t is float:
                    unit = units.get(f.name)
                    t = (Annotated[float, Meta(ge=0.0, le=_MAX, description=unit)]
                         if f.name in cls.NONNEGATIVE else
                         Annotated[float, Meta(gt=0.0, le=_MAX, description=unit)])
                spec.append((f.name, t, f.default))
            _SCHEMAS[cls] = msgspec.defstruct(f"{cls.__name__}Table", spec, frozen=True,
                                              forbid_unknown_fields=True)
        return _SCHEMAS[cls]

    @classmethod
    def from_mapping(cls: type[G], values: Any, where: str = "gains") -> G:
        """The gains of a TOML table (``where`` names it in the one-line error)."""
        table = decode(cls.schema(), values, where)
        return cls(**msgspec.structs.asdict(table))

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def gain_units(gains: type) -> dict[str, str]:
    """Field → unit, read from the ``#:`` comment of each field of ``gains``: the last
    comma-separated part that starts with a unit (``#: local stiffness, N·m/rad``); a field
    whose comment names no unit is left out."""
    try:
        src = inspect.getsource(gains)
    except (OSError, TypeError):
        return {}
    out: dict[str, str] = {}
    for m in re.finditer(r"^\s*(\w+)\s*:\s*[\w.]+\s*=.*?#:\s*(.*)$", src, re.M):
        for chunk in reversed(m.group(2).split(",")[1:]):
            word = chunk.strip().split(" ")[0]
            if _UNIT.fullmatch(word):
                out[m.group(1)] = word
                break
    return out


@dataclass(frozen=True, slots=True)
class DelayBounds:
    """Known delays (A3): ``T_l`` local→remote, ``T_r`` remote→local, upper bounds ``T̄`` (s).

    ``T_l``/``T_r`` are the bounds every check uses: the age the newest sample a site applies
    can reach. ``hold_l``/``hold_r`` say how much of that is the hold during a loss burst (the
    non-wave laws hold the last position and velocity between packets, so a lost sample ages
    on): the burst length at ``loss_quantile`` times the period (0 and None: the direction's
    loss model loses nothing, so the bound assumes no loss).
    """

    T_l: float
    T_r: float
    variable: bool = False
    hold_l: float = 0.0
    hold_r: float = 0.0
    loss_quantile: float | None = None


@dataclass(frozen=True, slots=True)
class Condition:
    """A proposition's sufficient gain condition evaluated for given gains and delay bounds.

    ``margin`` is ``lhs − rhs`` of the strict inequality ``lhs > rhs`` (or ``≥``), so it holds
    when ``margin > 0`` (``≥ 0`` for non-strict). ``min_damping`` is the smallest equal damping
    ``B_l = B_r`` that would satisfy it with the other gains unchanged (None where no damping
    enters the condition).

    ``basis`` says where the condition comes from: ``"printed"`` (as the tutorial prints it, but
    its proof does not support it), ``"proof"`` (what the proposition's own proof supports,
    where that differs from the printed statement) or ``"both"`` (printed and supported by the
    proof). A passivity/stability verdict uses the conditions whose basis is ``"proof"`` or
    ``"both"`` (:func:`supported`).
    """

    name: str
    text: str
    holds: bool
    lhs: float
    rhs: float
    min_damping: float | None = None
    #: False for an assumption on the channel that no gain can meet (§6: a constant delay)
    gain: bool = True
    basis: str = "both"

    @property
    def margin(self) -> float:
        return self.lhs - self.rhs


CONDITION_BASES = ("printed", "proof", "both")


def supported(conditions: list[Condition]) -> list[Condition]:
    """The conditions a verdict rests on: those the proofs support (basis ``proof`` or ``both``)."""
    return [c for c in conditions if c.basis != "printed"]


def damping_condition(
    name: str, text: str, B_l: float, B_r: float, coeff: float, T_l: float, T_r: float, KK: float,
    basis: str = "both",
) -> Condition:
    """``coeff·B_l·B_r > (T̄_l² + T̄_r²)·KK``: the printed form of (19), Props. 9, 10 and 12."""
    lhs = coeff * B_l * B_r
    rhs = (T_l**2 + T_r**2) * KK
    return Condition(
        name=name, text=text, holds=lhs > rhs, lhs=lhs, rhs=rhs,
        min_damping=math.sqrt(rhs / coeff), basis=basis,
    )


def proof_condition(name: str, text: str, B_l: float, B_r: float, K_l: float, K_r: float,
                    T_l: float, T_r: float, K_d: float = 0.0) -> Condition:
    """What the proofs of Props. 9, 10 and 12 (and Cor. 11, 13) support.

    They end with ``V(t) − V(0) ≤ −λ_l‖q̇_l‖² − λ_r‖q̇_r‖²`` (see :func:`delay_dissipation`);
    positive α_l, α_r with λ_l, λ_r > 0 exist exactly when ``X > 0``, ``Y > 0`` and
    ``X·Y > (T̄_l + T̄_r)²`` with ``X = 2B_l'/K_l``, ``Y = 2B_r'/K_l`` (the product of the two
    inequalities is ``u + T̄_l² + T̄_r² + T̄_l²T̄_r²/u`` with ``u = α_lα_r``, smallest
    ``(T̄_l + T̄_r)²`` at ``u = T̄_lT̄_r``, where a split of u meets both). Stated on the
    printed condition's scale: ``(2B_l + K_dδ)(2B_r − K_dδ·K_r/K_l) > (T̄_l + T̄_r)²·K_l·K_r``
    with ``δ = 1 − K_l/K_r`` (0 without K_d or when ``K_l = K_r``, leaving
    ``4B_lB_r > (T̄_l + T̄_r)²K_lK_r``).
    ``min_damping`` solves it for ``B_l = B_r``."""
    a = K_d * (1.0 - K_l / K_r)  # the K_d share the proof moves onto λ_l (Young, weight 1)
    c = K_d * (K_r / K_l - 1.0)  # ... and takes off λ_r (on the B_r scale)
    f_l, f_r = 2.0 * B_l + a, 2.0 * B_r - c
    both = f_l > 0 and f_r > 0
    lhs = f_l * f_r if both else -abs(f_l * f_r)  # a product of two negatives is no margin
    rhs = (T_l + T_r) ** 2 * K_l * K_r
    holds = both and lhs > rhs
    # (2B + a)(2B − c) = R, the larger root in x = 2B (it exceeds both c and −a)
    x = 0.5 * ((c - a) + math.sqrt((a + c) ** 2 + 4.0 * rhs))
    return Condition(name=name, text=text, holds=holds, lhs=lhs, rhs=rhs, min_damping=0.5 * x,
                     basis="proof")


@dataclass(frozen=True, slots=True)
class Dissipation:
    """The dissipation inequality a proof ends with, in free motion from ``t₀`` (after the
    release, so V₂ is constant):

    ``V(t) − V(t₀) ≤ −λ_l‖q̇_l‖²_{[t₀,t]} − λ_r‖q̇_r‖²_{[t₀,t]}
    + c_l‖q̇_l‖²_{[t₀−T̄_l,t₀]} + c_r‖q̇_r‖²_{[t₀−T̄_r,t₀]}``

    (Lemma 2 applied on ``[t₀, t]`` reaches back one delay: the ``c`` terms; 0 for the laws
    whose V̇ ≤ 0). λ's are the weights of V's own terms (the remote side's times β_r), with
    the α's named. ``feasible``: both λ > 0, the proof's hypothesis."""

    lam_l: float
    lam_r: float
    c_l: float = 0.0
    c_r: float = 0.0
    alpha_l: float | None = None
    alpha_r: float | None = None

    @property
    def feasible(self) -> bool:
        return self.lam_l > 0 and self.lam_r > 0


def delay_dissipation(B_l: float, B_r: float, K: float, T_l: float, T_r: float) -> Dissipation:
    """λ_l = B_l − (K/2)(α_l + T̄_l²/α_r), λ_r = B_r − (K/2)(α_r + T̄_r²/α_l) at the α's that
    maximise min(λ_l, λ_r) (Props. 6, 9, 12; Prop. 10 with its K_d shares already in B_l, B_r,
    all on V's scale). ``c_l = K T̄_l²/(2α_r)``, ``c_r = K T̄_r²/(2α_l)``."""
    grid = np.geomspace(1e-4, 1e2, 241)
    al, ar = np.meshgrid(grid, grid, indexing="ij")
    lam_l = B_l - 0.5 * K * (al + T_l**2 / ar)
    lam_r = B_r - 0.5 * K * (ar + T_r**2 / al)
    i, j = np.unravel_index(int(np.argmax(np.minimum(lam_l, lam_r))), al.shape)
    a_l, a_r = float(grid[i]), float(grid[j])
    return Dissipation(lam_l=float(lam_l[i, j]), lam_r=float(lam_r[i, j]),
                       c_l=0.5 * K * T_l**2 / a_r, c_r=0.5 * K * T_r**2 / a_l,
                       alpha_l=a_l, alpha_r=a_r)


@dataclass(slots=True)
class CouplingState:
    """What the energy monitor gives a law to evaluate its coupling storage V₃ (lockstep only:
    it needs both sides). ``E`` is the channel energy of (25); ``window_l``/``window_r`` are
    ``∫_{t−T_l}^t |q̇_l|²`` and ``∫_{t−T_r}^t |q̇_r|²``."""

    q_l: Vec
    q_r: Vec
    E: float
    local: Half
    remote: Half
    window_l: float = 0.0
    window_r: float = 0.0


class Half(ABC):
    """One site's half of a law. Subclasses set ``side`` and implement ``step``."""

    side: ClassVar[Side]

    def __init__(self, gains: Any, arm: Arm, dt_s: float) -> None:
        self.gains = gains
        self.arm = arm
        self.dt_s = dt_s
        self.n = arm.nq
        #: q̇_sᵀτ_s at the last step (power into the channel port; 0 for non-wave laws).
        self.port_power = 0.0

    def reset(self, meas: Measurement) -> None:  # noqa: B027 - optional hook
        """Called once before the first step with the initial measurement."""

    @abstractmethod
    def step(self, meas: Measurement, peer: PeerView) -> tuple[Vec, dict[str, Vec]]:
        """(own measurement, newest peer data) → (torque τ_i, payload to send)."""

    def state(self) -> dict[str, Any]:
        """Internal state for telemetry and V₃ (integrators, scattered velocities ...)."""
        return {}


@dataclass(slots=True)
class LawInfo:
    """Table-1 facts about a law (what the tutorial claims), used by tests and reports."""

    constant_delay: bool = True
    variable_delay: bool = False
    position_tracking: bool = False
    scattering: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


class Law:
    """A registered control law: its halves, gains, packet layout, claims and conditions."""

    name: ClassVar[str]
    proposition: ClassVar[str]
    summary: ClassVar[str]
    GainsT: ClassVar[type[Gains]]
    Local: ClassVar[type[Half]]
    Remote: ClassVar[type[Half]]
    LOCAL_SENDS: ClassVar[tuple[str, ...]]
    REMOTE_SENDS: ClassVar[tuple[str, ...]]
    #: payload names that are scattering waves (get the wave loss policy)
    WAVE_FIELDS: ClassVar[frozenset[str]] = frozenset()
    #: A2: gravity pre-compensated by the site (False for the adaptive laws, §6)
    GRAVITY_COMPENSATED: ClassVar[bool] = True
    #: the law scales received signals by γ (variable-delay laws)
    USES_GAMMA: ClassVar[bool] = False
    INFO: ClassVar[LawInfo] = LawInfo()

    @classmethod
    def conditions(cls, gains: Any, delays: DelayBounds) -> list[Condition]:
        """The proposition's sufficient conditions (empty: any positive gains)."""
        return []

    @classmethod
    def v3(cls, gains: Any, s: CouplingState) -> float | None:
        """The coupling storage V₃ of the proposition's proof (None where none is given)."""
        return None

    @classmethod
    def lyapunov(cls, gains: Any, s: CouplingState) -> float | None:
        """The proposition's whole V where it is not (2)'s ``V₁ + V₂ + V₃`` (§6: V₁ in the
        reference velocities, V₂ the parameter storage), for free motion: the energy monitor
        restarts it after every tick on which the hand or the wall acted. None: use (2)."""
        return None

    @classmethod
    def dissipation(cls, gains: Any, delays: DelayBounds) -> Dissipation | None:
        """The proof's dissipation inequality for these gains and bounds (None: no rate given,
        e.g. §6, whose V is in the reference velocities)."""
        return None

    @classmethod
    def beta_r(cls, gains: Any) -> float:
        """Weight β_r of the remote side's energy in V (β_l = 1), from the proposition's proof."""
        return 1.0

    @classmethod
    def extra_metrics(cls, local: Half, remote: Half) -> dict[str, Any]:
        """Law-specific figures added to a run's metrics (e.g. parameter errors of §6)."""
        return {}

    @classmethod
    def has_channel_energy(cls) -> bool:
        return bool(cls.WAVE_FIELDS)


def zeros(n: int) -> Vec:
    return np.zeros(n)
