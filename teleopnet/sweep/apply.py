"""What a sweep axis means, and a point applied to a scenario and a law's gains.

Gains (the law's ``Gains`` fields, ``[gains."<law>"]`` of the scenario):

- any field by its name (``B_l``, ``K_d``, ``b`` ...);
- ``X`` for a pair ``X_l``/``X_r`` (or ``Xl``/``Xr``) when the law has no field ``X`` itself:
  ``B`` sets ``B_l = B_r``, ``K`` sets ``K_l = K_r``, ``K_d`` sets ``K_dl = K_dr``.

Channel (both directions alike):

- ``delay_s``: a constant delay (the scenario's delay model is replaced, jitter included);
- ``delay_mean_s``, ``delay_amplitude_s``, ``delay_freq_hz``: a sinusoid delay. The parameters
  not swept are the scenario's sinusoid's (each direction keeps its phase and jitter); from any
  other model the mean is its mean, amplitude 0, 0.5 Hz, phase 0, no jitter;
- ``loss_rate`` (fraction of packets) and ``loss_burst`` (mean burst, packets): Gilbert–Elliott
  loss in its rate / mean-burst form; the one not swept is the scenario's (none: rate 0,
  burst 1; Bernoulli p: rate p, burst 1).

Sites, hand, arm, run: ``wave_loss`` (``zero``, ``hold``, ``energy-bounded``, or ``X+tdpa``: with
the time-domain passivity controller), ``tdpa`` (``true``/``false``), ``human_stiffness``
(N·m/rad) and ``human_damping`` (N·m·s/rad) of the hand's spring-damper, ``arm`` (both sides:
``planar2``, ``sample6``, a .urdf path, or ``NAME*S``: that arm's masses and inertias × S),
``seed`` (the channel seed; by default each point's
seed is derived from the point, see :mod:`teleopnet.sweep.plan`), ``controller``.

A value out of range (a negative gain, an amplitude that breaks A4) is not an error of the axis:
the point's row records the one-line error (:func:`apply_point` raises it in the worker).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from msgspec.structs import asdict

from netem.channel import DirectionSpec
from netem.delay import ConstantDelay, SinusoidDelay
from netem.loss import BernoulliLoss, GilbertElliottLoss, LossModel, NoLoss
from teleopnet.config import decode
from teleopnet.errors import ConfigError
from teleopnet.laws import REGISTRY, get_law
from teleopnet.laws.base import Law
from teleopnet.scenario import Scenario
from teleopnet.site import WAVE_LOSSES
from teleopnet.sweep.axes import Axis, Point

__all__ = ["OTHER_AXES", "apply_point", "check_axes", "gain_targets", "gains_help"]

SINUSOID = ("delay_mean_s", "delay_amplitude_s", "delay_freq_hz")
LOSS = ("loss_rate", "loss_burst")
#: the axes that are not gains: name → what it sets (the help text and the errors list them)
OTHER_AXES: dict[str, str] = {
    "delay_s": "constant delay each way (s)",
    "delay_mean_s": "sinusoid delay: mean (s)",
    "delay_amplitude_s": "sinusoid delay: amplitude (s)",
    "delay_freq_hz": "sinusoid delay: frequency (Hz)",
    "loss_rate": "Gilbert–Elliott loss: rate (fraction of packets)",
    "loss_burst": "Gilbert–Elliott loss: mean burst (packets)",
    "wave_loss": f"lost waves: {', '.join(WAVE_LOSSES)}, or X+tdpa",
    "tdpa": "time-domain passivity controller: true or false",
    "human_stiffness": "the hand's stiffness (N·m/rad)",
    "human_damping": "the hand's damping (N·m·s/rad)",
    "arm": "both arms: planar2, sample6 or a .urdf path; NAME*S: its inertia × S",
    "seed": "channel seed (default: derived from the point)",
    "controller": "control law (see teleop controllers)",
}
NUMERIC = {"delay_s", *SINUSOID, *LOSS, "human_stiffness", "human_damping", "seed"}
WORDS = {"wave_loss", "tdpa", "arm", "controller"}
_BOOL = {"true": True, "on": True, "1": True, "1.0": True,
         "false": False, "off": False, "0": False, "0.0": False}


def _gain_fields(law: type[Law]) -> dict[str, Any]:
    return {f.name: f for f in fields(law.GainsT)}


def gain_targets(law: type[Law], name: str) -> tuple[str, ...] | None:
    """The gain fields an axis ``name`` sets for ``law`` (None: not a gain of this law)."""
    fs = _gain_fields(law)
    if name in fs:
        return (name,)
    for left, right in ((f"{name}_l", f"{name}_r"), (f"{name}l", f"{name}r")):
        if left in fs and right in fs:
            return (left, right)
    return None


def gains_help(law: type[Law]) -> str:
    """``B_l, B_r, K_l, K_r (B = B_l = B_r, K = K_l = K_r)``: the law's gains for an error."""
    fs = sorted(_gain_fields(law))
    pairs = []
    for f in fs:
        base = f[:-2] if f.endswith("_l") else f[:-1] if f.endswith("l") else ""
        t = gain_targets(law, base) if base else None
        if t is not None and len(t) == 2 and t[0] == f:
            pairs.append(f"{base} = {t[0]} = {t[1]}")
    return ", ".join(fs) + (f" ({'; '.join(pairs)})" if pairs else "")


def check_axes(axes: list[Axis], controllers: list[str]) -> None:
    """Every axis names a gain of every controller or one of :data:`OTHER_AXES`, with values of
    the right kind; else one ConfigError naming the law's gains."""
    names = {a.name for a in axes}
    if "delay_s" in names and names & set(SINUSOID):
        raise ConfigError("axes delay_s (a constant delay) and delay_mean_s / delay_amplitude_s"
                          " / delay_freq_hz (a sinusoid) exclude each other; sweep one model")
    laws = [get_law(c) for c in controllers]
    for a in axes:
        if a.name == "controller":
            for v in a.values:
                if not isinstance(v, str) or v not in REGISTRY:
                    get_law(str(v))  # the one-line error listing the laws
            continue
        if a.name in OTHER_AXES:
            _check_kind(a)
            continue
        for law in laws:
            t = gain_targets(law, a.name)
            if t is None:
                raise ConfigError(
                    f"unknown sweep axis {a.name!r} for {law.name}: its gains are "
                    f"{gains_help(law)}; other axes: {', '.join(OTHER_AXES)}")
            f = _gain_fields(law)[t[0]]
            if isinstance(f.default, bool):
                for v in a.values:
                    if str(v).lower() not in _BOOL:
                        raise ConfigError(f"axis {a.name} = {v!r}: {law.name}'s {t[0]} is true"
                                          " or false")
            elif not a.numeric:
                raise ConfigError(f"axis {a.name}: {law.name}'s {t[0]} is a number; got "
                                  f"{', '.join(map(str, a.values))}")


def _check_kind(a: Axis) -> None:
    if a.name in NUMERIC and not a.numeric:
        raise ConfigError(f"axis {a.name} ({OTHER_AXES[a.name]}) takes numbers; got "
                          f"{', '.join(map(str, a.values))}")
    if a.name in WORDS and a.is_range:
        raise ConfigError(f"axis {a.name} ({OTHER_AXES[a.name]}) takes listed values "
                          f"({a.name}=a,b,...), not a range")
    if a.name == "wave_loss":
        for v in a.values:
            _wave_loss(str(v))
    if a.name == "tdpa":
        for v in a.values:
            _bool(v, "tdpa")
    if a.name == "seed":
        for v in a.values:
            if not float(v).is_integer() or v < 0:
                raise ConfigError(f"axis seed = {v!r}: a seed is an integer >= 0")


def _wave_loss(v: str) -> tuple[str, bool]:
    mode, plus, extra = v.partition("+")
    if mode not in WAVE_LOSSES or (plus and extra != "tdpa"):
        raise ConfigError(f"axis wave_loss = {v!r}: choose one of {', '.join(WAVE_LOSSES)}, "
                          "optionally with +tdpa (e.g. hold+tdpa)")
    return mode, bool(plus)


def _bool(v: Any, name: str) -> bool:
    key = str(v).lower()
    if key not in _BOOL:
        raise ConfigError(f"axis {name} = {v!r}: must be true or false")
    return _BOOL[key]


def law_of(sc: Scenario, point: Point) -> str:
    """The controller a point runs: its ``controller`` axis, else the scenario's."""
    return str(point.get("controller", sc.controller))


def apply_point(sc: Scenario, point: Point) -> tuple[Scenario, str]:
    """``(scenario, controller)`` for a point; ConfigError (one line) for a value out of
    range."""
    law = get_law(law_of(sc, point))
    gains = dict(sc.gains.get(law.name, {}))
    l2r, r2l = sc.local_to_remote, sc.remote_to_local
    policy, human = sc.policy, sc.human
    over: dict[str, Any] = {}
    for name, v in point.items():
        if name == "controller":
            continue
        if name == "delay_s":
            d = ConstantDelay(float(v), where="axis delay_s")
            l2r, r2l = replace(l2r, delay=d), replace(r2l, delay=d)
        elif name in ("wave_loss", "tdpa"):
            if name == "wave_loss":
                mode, tdpa = _wave_loss(str(v))
                policy = _with(policy, "site", wave_loss=mode, tdpa=tdpa or policy.tdpa)
            else:
                policy = _with(policy, "site", tdpa=_bool(v, "tdpa"))
        elif name == "human_stiffness":
            human = _with(human, "human", stiffness_Nm_rad=float(v))
        elif name == "human_damping":
            human = _with(human, "human", damping_Nms_rad=float(v))
        elif name == "arm":
            over["arm_local"] = over["arm_remote"] = str(v)
        elif name == "seed":
            over["seed"] = int(v)
        elif name in SINUSOID or name in LOSS:
            continue  # below, together
        else:
            targets = gain_targets(law, name)
            if targets is None:
                raise ConfigError(f"unknown sweep axis {name!r} for {law.name}: its gains are "
                                  f"{gains_help(law)}")
            boolean = isinstance(_gain_fields(law)[targets[0]].default, bool)
            for t in targets:
                gains[t] = _bool(v, name) if boolean else float(v)
    sin = {k: float(point[k]) for k in SINUSOID if k in point}
    if sin:
        l2r, r2l = _sinusoid(l2r, sin), _sinusoid(r2l, sin)
    loss = {k: float(point[k]) for k in LOSS if k in point}
    if loss:
        l2r, r2l = _loss(l2r, loss), _loss(r2l, loss)
    law.GainsT.from_mapping(gains, where=f"gains.{law.name}")  # a bad value: its one line here
    out = replace(sc, gains={**sc.gains, law.name: gains}, local_to_remote=l2r,
                  remote_to_local=r2l, policy=policy, human=human)
    return out.with_overrides(**over), law.name


def _sinusoid(spec: DirectionSpec, sin: dict[str, float]) -> DirectionSpec:
    d = spec.delay
    if isinstance(d, SinusoidDelay):
        base = {"mean": d.mean, "amplitude_s": d.amplitude_s, "freq_hz": d.freq_hz,
                "phase_rad": d.phase_rad, "jitter_s": d.jitter_s}
    else:
        base = {"mean": d.mean_s(), "amplitude_s": 0.0, "freq_hz": 0.5, "phase_rad": 0.0,
                "jitter_s": 0.0}
    for axis, key in zip(SINUSOID, ("mean", "amplitude_s", "freq_hz"), strict=True):
        if axis in sin:
            base[key] = sin[axis]
    return replace(spec, delay=SinusoidDelay(**base, where="axes delay_*"))


def _loss(spec: DirectionSpec, loss: dict[str, float]) -> DirectionSpec:
    rate, burst = _rate_burst(spec.loss)
    rate = loss.get("loss_rate", rate)
    burst = loss.get("loss_burst", burst)
    return replace(spec, loss=GilbertElliottLoss.from_rate(rate, burst, where="axes loss_*"))


def _rate_burst(m: LossModel) -> tuple[float, float]:
    if isinstance(m, NoLoss):
        return 0.0, 1.0
    if isinstance(m, BernoulliLoss):
        return m.p, 1.0
    return m.mean_loss_rate(), max(1.0, m.mean_burst_length())


def _with(table: Any, where: str, **changes: Any) -> Any:
    """A config Struct (``ReceivePolicy``, ``HumanSpec``) with ``changes``, checked against its
    schema again (a bad axis value is its one line, as in the scenario file)."""
    return decode(type(table), {**asdict(table), **changes}, where)
