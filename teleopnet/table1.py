"""``teleop table1``: the tutorial's Table 1 (§7) reproduced empirically, beside the original.

Every registered law runs in the lockstep simulator on two shipped scenarios: constant delay
(``push-release-wrong-model``: the hand pushes for 2 s, then 6 s of free motion, 0.1 s each
way) and variable delay (``push-release-wrong-model-vtd``: 0.1 s ± 0.05 s at 0.5 Hz with ±1 ms
jitter). Both start the adaptive laws from a model 30 % too heavy; the others ignore that.

Empirical cells (tolerances as the claim tests, ``tests/laws/_claims.py``):

- *stable*: not diverged and velocities → 0: max over the last second of
  max(|q̇_l|, |q̇_r|) < 1e-3 rad/s;
- *tracks*: max over the last second of |q_l − q_r| < 1e-3 rad;
- *E ≥ 0* (wave schemes): the channel energy (25) stays ≥ −1e-6 J.

They are compared with the tutorial's columns: "constant TD" with *stable* under constant delay;
"variable TD" with *E ≥ 0* and *stable* under variable delay for the wave schemes (the channel
passivity the tutorial's ✓ guarantees, and the constant-delay conclusions it says carry over)
and with *stable* under variable delay for the others; "position
tracking" with *tracks* under constant delay; "scattering" with the law's structure. A cell that
differs is marked ``≠`` and explained: a blank in the tutorial is no claim of failure (its
conditions are sufficient, not necessary), and a ✓ is an asymptotic claim that a finite run can
only approach.

Transient figures (per scenario): RMS |q_l − q_r| while the hand pushes; settling time after
the release (from when on speed < 0.01 rad/s and |q_l − q_r| < 0.01 rad to the end); peak
controller torque |τ_i| in A2 terms (for the laws without A2 the true gravity is taken out, so
every law is compared on the same torque); energy absorbed by the controllers and the channel,
``Σ τ_lᵀΔq_l − τ_rᵀΔq_r`` (J, the same A2 terms).

Runs go to ``--jobs`` worker processes (default: 2); ``--out DIR`` writes ``table1.json`` and a
figure ``table1.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.errors import ConfigError

CONSTANT = "push-release-wrong-model"
VARIABLE = "push-release-wrong-model-vtd"
VEL_TOL = 1e-3  # rad/s
POS_TOL = 1e-3  # rad
E_TOL = 1e-6  # J
SETTLE_VEL = 0.01  # rad/s
SETTLE_POS = 0.01  # rad


@dataclass(frozen=True)
class TutorialRow:
    """A row of the tutorial's Table 1 (decoded in READING-NOTES) or, for the two schemes of
    Remarks 9 and 12 that are not rows there, the claims of their remarks."""

    label: str
    constant: bool
    variable: bool
    tracking: bool
    scattering: bool
    in_table: bool = True


TUTORIAL: dict[str, TutorialRow] = {
    "pd+d": TutorialRow("PD+d", True, True, True, False),
    "p+d": TutorialRow("P+d", True, True, True, False),
    "output-sync": TutorialRow("Passive output synch.", True, True, False, False),
    "scattering": TutorialRow("Classical scattering", True, False, False, True),
    "scattering-matched": TutorialRow("Symm. imp. matching", True, False, False, True),
    "scattering-tracking": TutorialRow("Pos. track. controller", True, False, True, True),
    "scattering-symmetric-tracking": TutorialRow("Symm. pos. tracking", True, False, True, True),
    "scattering-vtd": TutorialRow("Classical scatt. var. TD", True, True, False, True),
    "scattering-matched-vtd": TutorialRow("(Prop. 8 with Prop. 5)", True, True, False, True,
                                          in_table=False),
    "scattering-tracking-vtd": TutorialRow("Pos. track. var. TD", True, True, True, True),
    "adaptive": TutorialRow("Asymp. regulation", True, False, True, False),
    "adaptive-scattering": TutorialRow("Scatt. state synch.", True, True, True, True),
    "r-sync": TutorialRow("(Remark 9)", True, False, True, False, in_table=False),
    "adaptive-r-sync": TutorialRow("(Remark 12)", True, False, True, False, in_table=False),
}

COLUMNS = ("constant", "variable", "tracking", "scattering")

#: explanations of the differences measured on the shipped scenarios (law, column) -> why;
#: differences without an entry get the generic explanation of their kind
NOTES: dict[tuple[str, str], str] = {
    ("adaptive", "variable"):
        "Prop. 16 is proved for constant delays only; this mild variation (±0.05 s, |Ṫ| ≤ 0.16) "
        "still converges: the condition is sufficient, not necessary",
    ("r-sync", "variable"):
        "Remark 9 claims constant delays only; with this mild variation the delayed r-coupling "
        "still converges (sufficient, not necessary)",
    ("adaptive-r-sync", "variable"):
        "Remark 12 claims constant delays only; with this mild variation it still converges "
        "(sufficient, not necessary)",
}


def _tutorial(name: str) -> TutorialRow:
    from teleopnet.laws import get_law

    if name in TUTORIAL:
        return TUTORIAL[name]
    info = get_law(name).INFO  # a law registered later: its own Table-1 facts
    return TutorialRow(f"({name})", info.constant_delay, info.variable_delay,
                       info.position_tracking, info.scattering, in_table=False)


# --------------------------------------------------------------------------- one run (worker)
def run_case(controller: str, scenario: str, duration_s: float | None) -> dict[str, Any]:
    """Run one law on one scenario and reduce the trace to the table's figures (in a worker
    process: only the small dict travels back)."""
    from teleopnet import lockstep
    from teleopnet.laws import get_law
    from teleopnet.laws.base import supported
    from teleopnet.scenario import load_scenario

    sc = load_scenario(scenario).with_overrides(duration_s=duration_s)
    res = lockstep.run(sc, controller)
    law = get_law(controller)
    m = res.metrics
    tr = res.trace
    dt = sc.dt_s
    N = len(tr.t)
    err = np.linalg.norm(tr.q_l - tr.q_r, axis=1)
    speed = np.maximum(np.linalg.norm(tr.dq_l, axis=1), np.linalg.norm(tr.dq_r, axis=1))
    h = sc.human
    k_rel = min(N, round(h.release_s / dt)) if h.profile != "none" and np.isfinite(h.release_s) \
        else 0
    rms_push = float(np.sqrt(np.mean(err[:k_rel] ** 2))) if k_rel > 0 else None
    settle: float | None = None
    if res.diverged is None and k_rel < N:
        bad = ~((speed[k_rel:] < SETTLE_VEL) & (err[k_rel:] < SETTLE_POS))
        idx = np.flatnonzero(bad)
        last_bad = int(idx[-1]) + 1 if idx.size else 0
        settle = None if last_bad >= N - k_rel else last_bad * dt
    tau_l, tau_r = tr.tau_l, tr.tau_r
    if not law.GRAVITY_COMPENSATED:  # A2 terms: τ_l = τ_l* + g_l, τ_r = τ_r* − g_r (eq. 1)
        arm_l, arm_r = lockstep.load_arms(sc)
        tau_l = tau_l + np.array([arm_l.gravity(q) for q in tr.q_l])
        tau_r = tau_r - np.array([arm_r.gravity(q) for q in tr.q_r])
    absorbed = float(np.sum(tau_l[:-1] * np.diff(tr.q_l, axis=0))
                     - np.sum(tau_r[:-1] * np.diff(tr.q_r, axis=0))) if N > 1 else 0.0
    peak = float(max(np.abs(tau_l).max(), np.abs(tau_r).max())) if N else None
    keep = ("diverged", "final_velocity_norm", "final_position_error", "rms_position_error",
            "channel_energy_min", "lyapunov_increase_max", "gain_conditions",
            "parameter_error_initial", "parameter_error_final", "sim_s", "wall_s")
    out = {k: m.get(k) for k in keep if k in m}
    # the verdict on the gains rests on the conditions the proofs support (printed ones shown)
    out["gain_conditions_hold"] = all(c.holds for c in supported(res.conditions))
    out["dissipation_excess_max"] = m.get("dissipation_excess_max")
    out.update({
        "controller": controller, "scenario": sc.name, "rms_error_push_rad": rms_push,
        "settling_time_s": settle, "peak_torque_Nm": peak if peak is None or np.isfinite(peak)
        else None, "energy_absorbed_J": absorbed if np.isfinite(absorbed) else None,
    })
    return out


def _stable(m: dict[str, Any]) -> bool:
    v = m.get("final_velocity_norm")
    return m.get("diverged") is None and v is not None and v < VEL_TOL


def _tracks(m: dict[str, Any]) -> bool:
    e = m.get("final_position_error")
    return m.get("diverged") is None and e is not None and e < POS_TOL


def _passive(m: dict[str, Any]) -> bool | None:
    e = m.get("channel_energy_min")
    return None if e is None else bool(e >= -E_TOL)


# --------------------------------------------------------------------------- the table
def build_row(name: str, const: dict[str, Any], var: dict[str, Any]) -> dict[str, Any]:
    from teleopnet.laws import get_law

    law = get_law(name)
    tut = _tutorial(name)
    wave = law.has_channel_energy()
    emp = {
        "stable_constant": _stable(const),
        "stable_variable": _stable(var),
        "tracks_constant": _tracks(const),
        "tracks_variable": _tracks(var),
        "channel_passive_constant": _passive(const),
        "channel_passive_variable": _passive(var),
        "scattering": wave,
    }
    # the wave schemes' "Var." claim: the channel stays passive and the claims of the
    # constant-delay case carry over (Prop. 8, Prop. 9, Remark 14: velocities → 0)
    var_cell = (bool(emp["channel_passive_variable"]) and emp["stable_variable"] if wave
                else emp["stable_variable"])
    compared = {"constant": emp["stable_constant"], "variable": bool(var_cell),
                "tracking": emp["tracks_constant"], "scattering": wave}
    tutorial = {c: getattr(tut, c) for c in COLUMNS}
    diffs = []
    for c in COLUMNS:
        if compared[c] != tutorial[c]:
            diffs.append({"column": c, "tutorial": tutorial[c], "empirical": compared[c],
                          "why": _why(name, c, tutorial[c], const, var, wave)})
    notes: list[str] = []
    return {
        "controller": name, "proposition": law.proposition, "label": tut.label,
        "in_table1": tut.in_table, "tutorial": tutorial, "empirical": emp,
        "compared": compared, "differences": diffs, "notes": notes,
        "constant": const, "variable": var,
    }


def _fmt(x: Any, unit: str = "") -> str:
    if x is None:
        return "—"
    return f"{x:.3g}{unit}"


def _why(name: str, column: str, tutorial: bool, const: dict[str, Any], var: dict[str, Any],
         wave: bool) -> str:
    if (name, column) in NOTES:
        return NOTES[(name, column)]
    if column == "tracking" and not tutorial and wave and name in ("scattering",
                                                                   "scattering-matched"):
        return (f"its arms end within {_fmt(const.get('final_position_error'))} rad: over a "
                "lossless constant-delay channel the remote's PI integrates exactly the velocity "
                "the local sent, so the drift of Remark 1 needs wave loss or a varying delay — "
                f"under variable delay it is {_fmt(var.get('final_position_error'))} rad. The "
                "tutorial's blank is no tracking guarantee, not a claim of drift")
    run = var if column == "variable" else const
    if not tutorial:
        what = {"constant": "it is stable", "variable": ("its channel stays passive" if wave
                                                          else "it is stable"),
                "tracking": (f"its arms end within {_fmt(run.get('final_position_error'))} rad"),
                "scattering": "it uses waves"}[column]
        return (f"no claim in the tutorial, yet in this run {what}: a blank is not a claim of "
                "failure, the conditions are sufficient, not necessary")
    if (name, column) == ("adaptive-scattering", "variable"):
        return (f"Remark 14's claim is not reached: the channel stays passive (E ≥ "
                f"{_fmt(var.get('channel_energy_min'))} J) but the arms keep moving (last-second "
                f"speed {_fmt(var.get('final_velocity_norm'))} rad/s, |q_l − q_r| "
                f"{_fmt(var.get('final_position_error'))} rad). The scattered r = q̇ + λq is λq ≠ "
                "0 at rest, so γ(t) = √(1 − Ṫ) scales the steady wave that carries it: the "
                "received r_s is γ·λq, the rest point moves with γ(t), and a delay whose rate "
                "never settles (this sinusoid) keeps forcing the arms (with γ = 1 the same run "
                "converges to 2e-6 rad/s, but that channel is not passive)")
    if column == "variable" and wave and run.get("channel_energy_min") is not None \
            and run["channel_energy_min"] < -E_TOL:
        return (f"channel energy reached {_fmt(run.get('channel_energy_min'))} J < 0 under "
                "variable delay")
    if run.get("diverged"):
        return f"the run diverged: {run['diverged']}"
    return (f"asymptotic claim not reached in the run: last-second speed "
            f"{_fmt(run.get('final_velocity_norm'))} rad/s, |q_l − q_r| "
            f"{_fmt(run.get('final_position_error'))} rad (tolerances {VEL_TOL:g}, {POS_TOL:g})")


def run_table(jobs: int = 2, duration_s: float | None = None,
              controllers: list[str] | None = None, progress: bool = True) -> dict[str, Any]:
    """Run every (law, scenario) pair and build the table (the ``--json`` object)."""
    from teleopnet.laws import REGISTRY

    names = controllers or list(REGISTRY)
    cases = [(n, s) for n in names for s in (CONSTANT, VARIABLE)]
    t0 = time.perf_counter()
    results: dict[tuple[str, str], dict[str, Any]] = {}
    bar = _progress() if progress else None
    task = bar.add_task("table1", total=len(cases)) if bar is not None else None
    try:
        if bar is not None:
            bar.start()
        if jobs <= 1:
            for n, s in cases:
                results[(n, s)] = run_case(n, s, duration_s)
                if bar is not None and task is not None:
                    bar.update(task, advance=1, description=f"{n} / {s}")
        else:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futs = {pool.submit(run_case, n, s, duration_s): (n, s) for n, s in cases}
                for f in as_completed(futs):
                    results[futs[f]] = f.result()
                    if bar is not None and task is not None:
                        n, s = futs[f]
                        bar.update(task, advance=1, description=f"{n} / {s}")
    finally:
        if bar is not None:
            bar.stop()
    rows = [build_row(n, results[(n, CONSTANT)], results[(n, VARIABLE)]) for n in names]
    return {
        "scenarios": {"constant": CONSTANT, "variable": VARIABLE},
        "tolerances": {"velocity_rad_s": VEL_TOL, "position_rad": POS_TOL,
                       "channel_energy_J": E_TOL, "settle_velocity_rad_s": SETTLE_VEL,
                       "settle_position_rad": SETTLE_POS},
        "rows": rows,
        "differences": sum(len(r["differences"]) for r in rows),
        "wall_s": time.perf_counter() - t0,
        "jobs": jobs,
    }


def _progress() -> Any:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("{task.description:<48}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=Console(stderr=True), transient=True)


def _mark(v: bool | None) -> str:
    return "—" if v is None else ("✓" if v else "·")


def render(table: dict[str, Any]) -> None:
    """Print the table beside the tutorial's, then the differences explained."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title="Table 1: the tutorial's claims (T) beside this run's results (E)",
              caption="✓ yes · no ≠ differs from the tutorial (explained below)")
    for col in ("scheme", "law"):
        t.add_column(col)
    for col in ("const T/E", "var T/E", "track T/E", "scatt T/E"):
        t.add_column(col, justify="center")
    for col in ("RMS push c/v rad", "settle c/v s", "peak τ c/v N·m", "absorbed c/v J"):
        t.add_column(col, justify="right")
    foot: list[str] = []
    for r in table["rows"]:
        cells = []
        for c in COLUMNS:
            tut, emp = r["tutorial"][c], r["compared"][c]
            mark = ""
            if tut != emp:
                foot.append(f"[{len(foot) + 1}] {r['controller']}, {c}: "
                            + next(d["why"] for d in r["differences"] if d["column"] == c))
                mark = f" ≠[{len(foot)}]"
            cells.append(f"{_mark(tut)} {_mark(emp)}{mark}")
        for note in r["notes"]:
            foot.append(f"[{len(foot) + 1}] {r['controller']}: {note}")
        c_, v_ = r["constant"], r["variable"]
        t.add_row(r["label"], r["controller"], *cells,
                  f"{_fmt(c_['rms_error_push_rad'])} / {_fmt(v_['rms_error_push_rad'])}",
                  f"{_fmt(c_['settling_time_s'])} / {_fmt(v_['settling_time_s'])}",
                  f"{_fmt(c_['peak_torque_Nm'])} / {_fmt(v_['peak_torque_Nm'])}",
                  f"{_fmt(c_['energy_absorbed_J'])} / {_fmt(v_['energy_absorbed_J'])}")
    con = Console(width=max(160, Console().width))
    con.print(t)
    sc = table["scenarios"]
    con.print(f"constant delay: {sc['constant']}; variable delay: {sc['variable']}. "
              f"E for 'var' of the wave schemes is channel passivity (E(t) ≥ 0); r-sync and "
              f"adaptive-r-sync are not rows of Table 1 (T = their remarks' claims).")
    for line in foot:
        con.print(line)
    con.print(f"{len(table['rows'])} schemes, {table['differences']} differing cells, "
              f"{table['wall_s']:.1f} s wall with {table['jobs']} worker(s)")


def write_outputs(table: dict[str, Any], out_dir: Path) -> list[Path]:
    """``table1.json`` and ``table1.png`` (the transient figures of every scheme)."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"--out {str(out_dir)!r}: cannot create the directory ({e.strerror}); "
                          "give a writable directory") from None
    js = out_dir / "table1.json"
    js.write_text(json.dumps(table, indent=1) + "\n", encoding="utf-8")
    png = out_dir / "table1.png"
    plot(table, png)
    return [js, png]


def plot(table: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = table["rows"]
    names = [r["controller"] for r in rows]
    x = np.arange(len(rows))
    panels = [("rms_error_push_rad", "RMS |q_l − q_r| during the push (rad)"),
              ("settling_time_s", "settling time after release (s; missing: not settled)"),
              ("peak_torque_Nm", "peak controller torque |τ| (N·m)"),
              ("energy_absorbed_J", "energy absorbed by controllers + channel (J)")]
    fig, axes = plt.subplots(2, 2, figsize=(15, 9), constrained_layout=True)
    for ax, (key, title) in zip(axes.flat, panels, strict=True):
        for off, which, color in ((-0.2, "constant", "tab:blue"), (0.2, "variable", "tab:orange")):
            vals = [r[which][key] for r in rows]
            y = np.array([np.nan if v is None else v for v in vals], dtype=float)
            ax.bar(x + off, y, width=0.4, color=color, label=f"{which} delay")
        ax.set_title(title, fontsize=10)
        ax.set_xticks(x, names, rotation=55, ha="right", fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    axes.flat[0].legend(fontsize=8)
    sc = table["scenarios"]
    fig.suptitle(f"Transient figures per scheme ({sc['constant']} / {sc['variable']})")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def cmd_table1(args: argparse.Namespace) -> int:
    from teleopnet.laws import get_law

    controllers = None
    if args.controller:
        controllers = [get_law(n).name for n in args.controller]
    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not out.is_dir():
        raise ConfigError(f"--out {args.out!r} is a file; give a directory")
    table = run_table(jobs=args.jobs, duration_s=args.duration, controllers=controllers,
                      progress=not args.no_progress)
    if args.json:
        print(json.dumps(table))
    else:
        render(table)
    if out is not None:
        paths = write_outputs(table, out)
        print(f"wrote {', '.join(str(p) for p in paths)}", file=sys.stderr)
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``teleop table1`` on the ``teleop`` command's subparsers."""
    from teleopnet.argtypes import jobs, sim_seconds

    p = subparsers.add_parser(
        "table1", help="run every scheme under constant and variable delay: Table 1 reproduced",
        description="Run every registered law on the constant- and variable-delay shipped "
                    "scenarios and print the empirical Table 1 beside the tutorial's, with every "
                    "differing cell explained, plus transient figures.")
    p.add_argument("--json", action="store_true", help="print the table as one JSON object")
    p.add_argument("--out", metavar="DIR", help="also write DIR/table1.json and DIR/table1.png")
    p.add_argument("--jobs", type=jobs, default=min(2, os.cpu_count() or 1),
                   help="worker processes (default: 2)")
    p.add_argument("--duration", type=sim_seconds, metavar="S",
                   help="simulated seconds per run (default: the scenarios' 8 s)")
    p.add_argument("--controller", action="append", metavar="NAME",
                   help="only this law (repeatable; default: every registered law)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_table1)
    return p


__all__ = ["TUTORIAL", "TutorialRow", "add_parser", "run_case", "run_table"]
