"""What the maps write: axis and metric labels with their units, and a sweep's fixed parameters.

A gain's unit comes from its law's ``Gains`` class: the ``#:`` comment of each field ends with
its unit (``K_l: float = 10.0  #: local stiffness, N·m/rad``), so a law outside the package gets
units on its axes the same way. The fixed parameters are what a map's title must state for a
reader to reproduce it: the law's gains that are not swept, the arm, the delay when it is not an
axis, the scenario and the run length.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import fields

from teleopnet.laws import base, get_law
from teleopnet.laws.base import Law
from teleopnet.scenario import Scenario
from teleopnet.sweep.apply import gain_targets

__all__ = ["axis_label", "fixed_gains", "gain_units", "metric_label", "run_text"]

AXIS_LABELS = {
    "delay_s": "T, constant delay each way (s)",
    "delay_mean_s": "mean delay (s)",
    "delay_amplitude_s": "delay amplitude A (s)",
    "delay_freq_hz": "delay frequency f (Hz)",
    "loss_rate": "loss rate (fraction of packets)",
    "loss_burst": "mean loss burst (packets)",
    "human_stiffness": "hand stiffness (N·m/rad)",
    "human_damping": "hand damping (N·m·s/rad)",
    "seed": "channel seed",
}
METRIC_LABELS = {
    "channel_energy_min": "min E(t), channel energy (25) (J)",
    "channel_energy_beyond_flight_min": "min E(t) − energy in flight (J)",
    "rms_position_error": "RMS |q_l − q_r| over the run (rad)",
    "final_position_error": "|q_l − q_r| over the last second (rad)",
    "final_velocity_norm": "peak joint speed over the last second (rad/s)",
    "max_abs_torque": "peak |τ| (N·m)",
    "lyapunov_increase_max": "max V(t) − V(0) (J)",
    "lyapunov_rise_max": "max V(t) − V(s), s < t (J)",
    "dissipation_excess_max": "dissipation excess (J)",
    "tdot_rms_error": "RMS error of the Ṫ estimate (1)",
    "speed_peak_last_s": "peak joint speed, last second (rad/s)",
    "growth.speed_rate_per_s": "speed envelope growth rate (1/s)",
    "growth.error_rate_per_s": "error envelope growth rate (1/s)",
}
_UNITS: dict[type, dict[str, str]] = {}


def gain_units(law: type[Law]) -> dict[str, str]:
    """Field → unit, read from the ``#:`` comments of ``law.GainsT`` (see module); a field
    whose comment names no unit is left out."""
    if law.GainsT not in _UNITS:
        _UNITS[law.GainsT] = base.gain_units(law.GainsT)
    return _UNITS[law.GainsT]


def _laws(controllers: Iterable[str]) -> list[type[Law]]:
    out = []
    for c in controllers:
        try:
            out.append(get_law(c))
        except Exception:  # a law that no longer loads: its axis keeps its bare name
            continue
    return out


def axis_label(name: str, controllers: Iterable[str]) -> str:
    """``B = B_l = B_r (N·m·s/rad)``, ``T, constant delay each way (s)`` ...: the axis with
    its unit (a gain's from its law, see :func:`gain_units`); the bare name if none is known."""
    if name in AXIS_LABELS:
        return AXIS_LABELS[name]
    for law in _laws(controllers):
        t = gain_targets(law, name)
        if t is None:
            continue
        unit = gain_units(law).get(t[0])
        what = name if len(t) == 1 else f"{name} = {' = '.join(t)}"
        return f"{what} ({unit})" if unit else f"{what} (gain, no unit stated)"
    return name


def metric_label(name: str) -> str:
    return METRIC_LABELS.get(name, name)


def _num(v: float) -> str:
    return f"{v:.4g}"


def fixed_gains(sc: Scenario, controller: str, swept: Iterable[str]) -> str:
    """``K = 10 N·m/rad, K_d = 1 N·m·s/rad``: the law's gains a point does not set (the
    scenario's, else the law's defaults); pairs X_l = X_r written once as X."""
    try:
        law = get_law(controller)
        g = law.GainsT.from_mapping(sc.gains.get(law.name, {}), where=f"gains.{law.name}")
    except Exception:
        return ""
    units = gain_units(law)
    taken = {t for s in swept for t in (gain_targets(law, s) or ())}
    vals = {f.name: getattr(g, f.name) for f in fields(g)
            if f.name not in taken and isinstance(getattr(g, f.name), (int, float))
            and not isinstance(getattr(g, f.name), bool)}
    parts: list[str] = []
    done: set[str] = set()
    for name, v in vals.items():
        if name in done:
            continue
        pair = next(((b, t) for b in (name[:-2], name[:-1]) if b
                     and (t := gain_targets(law, b)) is not None and len(t) == 2
                     and t[0] == name and t[1] in vals), None)
        if pair and math.isclose(vals[pair[1][1]], v):
            done.update(pair[1])
            label = pair[0]
        else:
            done.add(name)
            label = name
        unit = units.get(name)
        nb = "\u00a0"  # no-break: a wrapped title keeps "K = 10 N·m/rad" on one line
        parts.append(f"{label}{nb}={nb}{_num(float(v))}" + (f"{nb}{unit}" if unit else ""))
    return ", ".join(parts)


def run_text(sc: Scenario, swept: Iterable[str]) -> str:
    """The scenario, run length, release time, and the arm and delay when they are not axes."""
    names = set(swept)
    parts = [f"{sc.name}", f"{sc.duration_s:g}-s runs"]
    h = sc.human
    if h.profile not in ("none", "operator") and math.isfinite(h.release_s):
        parts.append(f"hand released at {h.release_s:g} s")
    if "arm" not in names:
        arm = sc.arm_local if sc.arm_local == sc.arm_remote else (
            f"{sc.arm_local} / {sc.arm_remote}")
        parts.append(f"arm {arm}")
    if not names & {"delay_s", "delay_mean_s", "delay_amplitude_s", "delay_freq_hz"}:
        parts.append(f"delay {_delay_text(sc)}")
    if "delay_s" in names:  # what the conditions' T̄ adds to the axis (lockstep.delay_bounds)
        parts.append(f"T̄ = T + {1000 * sc.dt_s:g} ms (one control period)")
    # no-break spaces inside each part: a wrapped title breaks between parts only
    return ", ".join(p.replace(" ", "\u00a0") for p in parts)


def _delay_text(sc: Scenario) -> str:
    d = sc.local_to_remote.delay
    kind = type(d).__name__.removesuffix("Delay").lower() or "delay"
    try:
        mean = float(d.mean_s())
    except Exception:
        return kind
    return f"{kind}, mean {mean:g} s" if kind != "constant" else f"{mean:g} s each way"
