"""The typed schemas of a site's scenario tables: ``[human]``, ``[site]`` (with
``[site.delay_rate]``), ``[safety]`` and ``[environment]`` (with ``[[environment.boxes]]``), as
``msgspec.Struct``\\ s.

Each field is declared once here, with its unit (the ``description``) and its bounds
(``Meta``); :func:`teleopnet.config.decode` turns a TOML table into the Struct in one pass and a
refused value into the one line ``<table>.<key> = <value>: <allowed> (<unit>)``. Only the checks
across fields are code, in ``__post_init__`` (:func:`teleopnet.config.invalid`).

Why a module of its own: the code that uses these tables (``teleopnet.human``,
``teleopnet.site``, ``teleopnet.delay_rate``, ``teleopnet.safety``, ``teleopnet.environment``)
is compiled by mypyc, and a Struct declared in a compiled module loses its annotations' runtime
meaning (msgspec then refuses every ``Literal``); this module is not compiled, and each of those
modules re-exports its class. A constructor call in code (``SafetyConfig(resume_ramp_s=1.0)``)
checks no bound, only the ``__post_init__`` (as a bare ``ValueError``): the bounds are checked
by :func:`~teleopnet.config.decode`, as for every Struct.
"""

from __future__ import annotations

import math
import sys
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from teleopnet.config import Finite, invalid

__all__ = [
    "DEFAULT_WAVE_LOSS", "KINDS", "PROFILES", "REALTIME_WAVE_LOSS", "WAVE_LOSSES", "BoxSpec",
    "DelayRateConfig", "EnvironmentSpec", "HumanSpec", "Kind", "Profile", "ReceivePolicy",
    "SafetyConfig", "Side", "WaveLoss",
]

#: the largest float: as an upper bound it means "finite" (NaN and ±Inf fail it) and the
#: error line does not print it
_MAX = sys.float_info.max


#: finite floats with a lower bound, by unit
Seconds = Annotated[float, Meta(ge=0.0, le=_MAX, description="s")]
PositiveSeconds = Annotated[float, Meta(gt=0.0, le=_MAX, description="s")]
Stiffness = Annotated[float, Meta(ge=0.0, le=_MAX, description="N·m/rad")]
Damping = Annotated[float, Meta(ge=0.0, le=_MAX, description="N·m·s/rad")]
Hertz = Annotated[float, Meta(ge=0.0, le=_MAX, description="Hz")]
Radians = Annotated[float, Meta(ge=-_MAX, le=_MAX, description="rad")]
TorqueLimit = Annotated[float, Meta(gt=0.0, le=_MAX, description="N·m")]
SpeedLimit = Annotated[float, Meta(gt=0.0, le=_MAX, description="rad/s")]
#: a fraction of something, in [0, 1) (the Ṫ bounds: A4, |Ṫ| < 1)
Fraction = Annotated[float, Meta(ge=0.0, lt=1.0, description="1")]

# --------------------------------------------------------------------------------- [human]

Profile = Literal["none", "step", "hold-release", "sine", "operator"]
PROFILES: tuple[str, ...] = ("none", "step", "hold-release", "sine", "operator")


class HumanSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The scripted hand of ``teleopnet.human`` (the scenario's ``[human]`` table)."""

    profile: Profile = "none"
    stiffness_Nm_rad: Stiffness = 20.0
    damping_Nms_rad: Damping = 2.0
    #: the set-point's offset from the initial position (``step``, ``hold-release``)
    offset_rad: tuple[Radians, ...] = ()
    #: the sine's amplitude (``sine``)
    amplitude_rad: tuple[Radians, ...] = ()
    freq_hz: Hertz = 0.5
    start_s: Seconds = 0.0
    #: the moment the hand lets go (default: never); later than ``start_s``
    release_s: Annotated[float, Meta(description="s")] = math.inf

    def __post_init__(self) -> None:
        if not self.release_s > self.start_s:  # (NaN is never later)
            raise invalid("release_s", f"must be later than start_s = {self.start_s:g} (s)")


# ---------------------------------------------------------------------- [site.delay_rate]


class DelayRateConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Parameters of ``teleopnet.delay_rate.DelayRateEstimator`` (times in seconds of the
    receiver's clock; the scenario's ``[site.delay_rate]``)."""

    #: Sliding-window length of the fit. Longer: less noise, more curvature bias (∝ window²).
    window_s: PositiveSeconds = 0.2
    #: ``|Ṫ̂|`` is clipped to this (A4: ``|Ṫ| < 1``).
    tdot_max: Annotated[float, Meta(gt=0.0, lt=1.0, description="1")] = 0.9
    #: Subtracted from ``1 − Ṫ̂`` before the square root: a conservative bias.
    gamma_margin: Fraction = 0.0
    #: With no packet advancing the newest sender time for this long, γ is ramped down.
    stale_s: PositiveSeconds = 0.05
    #: Length of that ramp from the fitted γ² down to ``gamma_min²`` (0: a step).
    stale_ramp_s: Seconds = 0.05
    #: Lower clip of γ, at most gamma_max.
    gamma_min: Annotated[float, Meta(ge=0.0, le=_MAX, description="1")] = 0.0
    #: Upper clip of γ while the estimate is confident; otherwise γ ≤ min(gamma_max, 1).
    gamma_max: Annotated[float, Meta(gt=0.0, le=_MAX, description="1")] = 1.0
    #: Until a full fit backs the estimate (start, restart, after a long gap) the receiver assumes
    #: the delay may be growing at up to this rate: γ² ≤ 1 − warmup_tdot. A design bound like
    #: A4's; 0 trusts the (still zero or line-fitted) estimate.
    warmup_tdot: Fraction = 0.2
    #: Below this span of accepted points (a fraction of window_s), Ṫ̂ = 0.
    min_span_frac: Annotated[float, Meta(ge=0.0, le=1.0, description="1")] = 0.25
    #: Below this number of accepted points in the window, Ṫ̂ = 0.
    min_points: Annotated[int, Meta(ge=3, description="points")] = 10
    #: The quadratic fit needs the points to span this fraction of the window (else a line).
    quad_span_frac: Annotated[float, Meta(gt=0.0, le=1.0, description="1")] = 0.5
    #: A timestamp this far off the current timeline starts a restart candidate (> largest delay).
    restart_jump_s: PositiveSeconds = 1.0
    #: Packets that must agree with a candidate timeline before the estimator resets to it.
    restart_confirm: Annotated[int, Meta(ge=1, description="packets")] = 3

    def __post_init__(self) -> None:
        if not self.gamma_max >= self.gamma_min:
            raise invalid("gamma_max", f"must be >= gamma_min = {self.gamma_min:g}")


# ----------------------------------------------------------------------------------- [site]

WaveLoss = Literal["zero", "hold", "energy-bounded"]
WAVE_LOSSES: tuple[str, ...] = ("zero", "hold", "energy-bounded")
#: ``wave_loss`` when the scenario does not set it, in the lockstep simulator (``teleop sim``,
#: Table 1, sweeps): ``zero`` holds the newest wave within ``wave_hold_s``, the receiver's
#: sample-and-hold of the tutorial's ``s(t − T(t))``, so a varying delay shows Prop. 8's effect
DEFAULT_WAVE_LOSS: WaveLoss = "zero"
#: ``wave_loss`` of the real-time sites (``teleop-local``/``-remote``, ``teleop demo``) when the
#: scenario does not set it: a real link's jitter and clumped arrivals are a local Ṫ, under which
#: ``zero`` with the constant-delay schemes (Props. 4–7) creates energy; ``energy-bounded`` stays
#: passive under any arrival pattern (``Scenario.with_site_policy(realtime=True)`` applies it;
#: an explicit ``[site] wave_loss`` or ``--wave-loss`` wins everywhere)
REALTIME_WAVE_LOSS: WaveLoss = "energy-bounded"


class ReceivePolicy(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How a site treats the peer's packets (the scenario's ``[site]`` table).

    ``wave_hold_s``: how long after its arrival a wave sample stays valid (s). It covers the
    sender period stretched by a growing delay and the jitter between arrivals; past it the
    sample counts as lost. ``wave_loss``: what a lost wave becomes (``zero``: passive;
    ``hold``: repeat the last one, not passive; ``energy-bounded``: hold or scale it within
    the received energy, passive; default :data:`DEFAULT_WAVE_LOSS`, the real-time sites'
    :data:`REALTIME_WAVE_LOSS`). ``tdpa``: run the time-domain passivity controller
    (``teleopnet.tdpa``; both sites must agree, it adds a payload field).
    """

    wave_loss: WaveLoss = DEFAULT_WAVE_LOSS
    wave_hold_s: PositiveSeconds = 0.004
    delay_rate: DelayRateConfig = msgspec.field(default_factory=DelayRateConfig)
    tdpa: bool = False


# --------------------------------------------------------------------------------- [safety]


class SafetyConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Limits and watchdog of a site (``teleopnet.safety``; the scenario's ``[safety]``).

    ``watchdog_timeout_s = 0`` means "the delay bound plus 100 ms" (filled in by the site
    builder from the scenario). ``torque_limit_Nm`` / ``velocity_limit_rad_s`` empty: the arm's
    URDF limits.
    """

    enabled: bool = True
    watchdog_timeout_s: Seconds = 0.0
    resume_ramp_s: Seconds = 0.5
    torque_limit_Nm: tuple[TorqueLimit, ...] = ()
    velocity_limit_rad_s: tuple[SpeedLimit, ...] = ()
    hold_damping: Damping = 2.0
    hold_stiffness: Stiffness = 5.0
    local_damping: Damping = 0.5


# ---------------------------------------------------------------------------- [environment]

#: ``free``: no contact; ``joint-wall``: a stop on one joint; ``plane``: a Cartesian plane
Kind = Literal["free", "joint-wall", "plane"]
KINDS: tuple[str, ...] = ("free", "joint-wall", "plane")
#: which side of ``position_rad`` the joint-wall stops: ``upper`` (q > position_rad) or ``lower``
Side = Literal["upper", "lower"]

Metre = Annotated[float, Meta(ge=-_MAX, le=_MAX, description="m")]
Edge = Annotated[float, Meta(gt=0.0, le=_MAX, description="m")]
#: a point of the world frame (m)
Point = Annotated[tuple[Metre, Metre, Metre], Meta(description="x, y, z in m")]
#: a box's full edge lengths (m)
Size = Annotated[tuple[Edge, Edge, Edge], Meta(description="x, y, z in m")]
#: a direction of the world frame: any non-zero length (it is normalized)
Direction = Annotated[tuple[Finite, Finite, Finite], Meta(description="x, y, z; any length > 0")]


class BoxSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One rigid box of the scene (``[[environment.boxes]]``): its centre in the world frame and
    its full edge lengths along x, y, z."""

    position_m: Point
    size_m: Size


class EnvironmentSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """What the remote arm touches (``teleopnet.environment``; the scenario's ``[environment]``).

    ``stiffness`` / ``damping`` are the wall's: per radian on the ``joint-wall`` (on ``joint``,
    at ``position_rad``, stopping motion past it on ``side``), per metre on the ``plane``
    (through ``point_m``, ``normal`` pointing to free space). ``boxes``: rigid obstacles, built
    as geometry by the MuJoCo plant only.
    """

    kind: Kind = "free"
    stiffness: Annotated[float, Meta(ge=0.0, le=_MAX, description=(
        "N·m/rad on a joint-wall, N/m on a plane"))] = 2000.0
    damping: Annotated[float, Meta(ge=0.0, le=_MAX, description=(
        "N·m·s/rad on a joint-wall, N·s/m on a plane"))] = 20.0
    #: the joint-wall's joint, counted from 0 (its upper bound is the arm's: ``Environment``)
    joint: Annotated[int, Meta(ge=0, description="joint index, from 0")] = 0
    position_rad: Radians = 0.3
    side: Side = "upper"
    point_m: Point = (0.5, 0.0, 0.0)
    normal: Direction = (-1.0, 0.0, 0.0)
    boxes: tuple[BoxSpec, ...] = ()

    def __post_init__(self) -> None:
        norm = math.sqrt(sum(c * c for c in self.normal))
        if norm == 0.0:  # no direction to normalize
            raise invalid("normal", "must be non-zero (x, y, z; any length > 0)")
        if norm == math.inf:  # its squares overflow: no direction either
            raise invalid("normal", "must have a length below 1e154 (x, y, z; any length > 0)")
