"""``teleop check``: a law's sufficient gain condition for a scenario's gains and delay bound.

For each law: its proposition's condition(s) (``Law.conditions``), whether each holds for the
gains and the delay bound, by what margin (``lhs − rhs``), and the smallest equal damping
``B_l = B_r`` that would satisfy it (where a damping enters the condition). For Props. 9, 10 and
12 (and Cor. 11) two are shown: the one the tutorial prints (basis ``printed``) and the one its
proof supports (basis ``proof``, ``4 B_l B_r > (T̄_l + T̄_r)² K_l K_r`` and Prop. 10's K_d form);
a condition printed and supported alike has basis ``both``. The verdict — ``holds`` and the exit
status — rests on the supported ones only (``laws.base.supported``).

The delay bound is the scenario's ``T̄`` per direction, plus one control period (a sampled loop
adds up to one, see ``lockstep``), plus the age a held sample gains through a loss burst of the
direction's loss model at the 99.9 % quantile of the burst length (``lockstep.delay_bounds``);
a scenario without loss says the bound assumes no loss. Laws whose proposition holds for any
positive gains say so.

Exit status: 0 when every supported condition holds, 1 when one does not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from teleopnet.errors import ConfigError
from teleopnet.laws.base import Condition, DelayBounds, Law, supported


def parse_gain(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` (a number, or true/false) → (name, value); one-line errors."""
    name, sep, value = text.partition("=")
    name, value = name.strip(), value.strip()
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"{text!r}: write --gain NAME=VALUE, e.g. --gain B_l=3")
    if value.lower() in ("true", "false"):
        return name, value.lower() == "true"
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: {value!r} is not a number (or true/false)") from None


def check_law(law: type[Law], gains: Any, bounds: DelayBounds) -> dict[str, Any]:
    conds = law.conditions(gains, bounds)
    return {
        "controller": law.name,
        "proposition": law.proposition,
        "gains": gains.as_dict(),
        "conditions": [_cond(c) for c in conds],
        "holds": all(c.holds for c in supported(conds)),
    }


def _cond(c: Condition) -> dict[str, Any]:
    return {"name": c.name, "text": c.text, "holds": c.holds, "lhs": c.lhs, "rhs": c.rhs,
            "margin": c.margin, "min_damping": c.min_damping, "gain": c.gain, "basis": c.basis}


def bounds_json(b: DelayBounds) -> dict[str, Any]:
    """The delay bounds as ``teleop check --json`` reports them."""
    return {"T_l": b.T_l, "T_r": b.T_r, "variable": b.variable, "loss_hold_l": b.hold_l,
            "loss_hold_r": b.hold_r, "loss_quantile": b.loss_quantile}


def bounds_text(b: dict[str, Any]) -> str:
    """One line: the bounds and what they include (the loss hold, or that they assume none)."""
    kind = "variable" if b["variable"] else "constant"
    if b.get("loss_quantile") is None:
        loss = "no loss in the scenario: the bound assumes none"
    else:
        loss = (f"incl. the hold through a loss burst at the {b['loss_quantile'] * 100:g} % "
                f"quantile: {b['loss_hold_l'] * 1e3:.4g} ms / {b['loss_hold_r'] * 1e3:.4g} ms")
    return (f"delay bounds T̄_l = {b['T_l']:.4g} s, T̄_r = {b['T_r']:.4g} s ({kind}; one 1 kHz "
            f"period included; {loss})")


def warnings(law: type[Law], conditions: list[Condition]) -> list[str]:
    """The simulator's warnings: a supported condition that fails (the verdict), and a printed
    one that fails where the supported one holds (it would not change the verdict)."""
    out = []
    for c in conditions:
        if c.holds:
            continue
        fix = (f"; the smallest equal damping B_l = B_r that satisfies it is "
               f"{c.min_damping:.3g}" if c.min_damping is not None else "")
        if c.basis == "printed":
            out.append(f"note: {law.name}: the tutorial's printed condition {c.text} does not "
                       f"hold (margin {c.margin:.3g}); the verdict rests on the proof's")
        else:
            out.append(f"warning: {law.name} gain condition {c.text} does not hold for this "
                       f"scenario's delay bound (margin {c.margin:.3g}){fix}")
    return out


def run_check(controllers: list[str], scenario: str,
              overrides: list[tuple[str, Any]]) -> dict[str, Any]:
    from teleopnet import lockstep
    from teleopnet.laws import get_law
    from teleopnet.scenario import load_scenario

    sc = load_scenario(scenario)
    bounds = lockstep.delay_bounds(sc)
    laws = []
    for name in controllers:
        law = get_law(name)
        if overrides:
            table = dict(sc.gains)
            table[law.name] = {**table.get(law.name, {}), **dict(overrides)}
            gains = law.GainsT.from_mapping(table[law.name], where=f"--gain for {law.name}")
        else:
            gains = lockstep.make_gains(law, sc)
        laws.append(check_law(law, gains, bounds))
    return {
        "scenario": sc.name,
        "delay_bounds": bounds_json(bounds),
        "laws": laws,
        "holds": all(x["holds"] for x in laws),
    }


def format_report(rep: dict[str, Any]) -> str:
    lines = [f"scenario {rep['scenario']}: {bounds_text(rep['delay_bounds'])}"]
    for law in rep["laws"]:
        lines.append(f"{law['controller']} ({law['proposition']})")
        if not law["conditions"]:
            lines.append("  any positive gains: holds (no condition in the proposition)")
        for c in law["conditions"]:
            verdict = "holds" if c["holds"] else "VIOLATED"
            if c.get("basis") == "printed" and not c["holds"]:
                verdict = "not met (printed only: no verdict rests on it)"
            if not c["gain"]:  # an assumption on the channel: no margin to speak of
                why = ("" if c["holds"] else ": the scenario's delay varies; use a law for "
                       "variable delays (e.g. pd+d, scattering-tracking-vtd)")
                lines.append(f"  {c['text']}: {verdict}{why}")
                continue
            fix = ""
            if c["min_damping"] is not None:
                fix = f"; smallest B_l = B_r satisfying it: {c['min_damping']:.4g} N·m·s/rad"
            lines.append(f"  {c['text']}: {verdict} (margin {c['margin']:.4g}: "
                         f"{c['lhs']:.4g} vs {c['rhs']:.4g}){fix}")
    return "\n".join(lines)


def cmd_check(args: argparse.Namespace) -> int:
    from teleopnet.laws.registry import available
    from teleopnet.scenario import load_scenario

    if args.all and args.controller:
        raise ConfigError("give --controller NAME or --all, not both")
    if args.all and args.gain:
        raise ConfigError("--gain applies to one law: use it with --controller NAME, not --all")
    if args.all:
        names = list(available())  # built-in and entry-point laws
    elif args.controller:
        names = [args.controller]
    else:
        names = [load_scenario(args.scenario).controller]
    rep = run_check(names, args.scenario, args.gain or [])
    if args.json:
        print(json.dumps(rep))
    else:
        print(format_report(rep))
    if not rep["holds"]:
        if not args.json:
            print("teleop check: a sufficient condition its proof supports does not hold (it "
                  "is not a necessary one: the run may still be stable; see the margins above)",
                  file=sys.stderr)
        return 1
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``teleop check`` on the ``teleop`` command's subparsers."""
    p = subparsers.add_parser(
        "check", help="check a law's sufficient gain condition for a scenario's delay bound",
        description="Print each proposition's sufficient gain condition, whether it holds for "
                    "the scenario's gains and delay bound, the margin and the smallest damping "
                    "that satisfies it. Exit status 1 when a condition does not hold.")
    p.add_argument("--controller", help="control law (default: the scenario's)")
    p.add_argument("--all", action="store_true", help="check every registered law")
    p.add_argument("--scenario", default="push-release",
                   help="shipped scenario name or .toml path (default: push-release)")
    p.add_argument("--gain", action="append", type=parse_gain, metavar="NAME=VALUE",
                   help="override one gain of --controller (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_check)
    return p
