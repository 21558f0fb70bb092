"""``teleop report RUN.mcap [...] --out DIR``: figures and metrics from recordings.

Input: the ``.mcap`` files written with ``--record`` (``teleop demo --record DIR`` writes
``local.mcap``, ``remote.mcap`` and ``proxy.mcap``; a site or the proxy run by hand writes one;
``teleop sim --record`` writes both sides into one file). Files are grouped into runs by their
directory and session; several runs are compared in the same figures (one line style per run).
A file cut by a crash is read up to its last complete chunk.

Output (``--out DIR``), PNG figures rendered headless (matplotlib Agg):

- ``positions.png``: joint positions, local vs remote;
- ``error.png``: the position error ``|q_l − q_r|`` (both sites' clocks lined up on their
  recorded origins);
- ``torques.png``: the law's torques τ_l, τ_r;
- ``delay.png``: per direction, the receiving site's delay (age of the newest packet) and Ṫ
  estimate, against the proxy's ground truth (drawn delay per packet; its Ṫ at the receiver);
- ``energy.png``: V₁ (3), V₂ − κ (5 without A1's κ), the channel energy E(t) (25) and their sum
  ``V₁+V₂+E−κ`` (:func:`energy_terms`; κ and V₃'s coupling terms left out, so not the paper's
  V ≥ 0: see ``teleopnet.energy``);

and ``metrics.json``: per run the metric names of ``teleop sim --json`` (those a recording
determines; the others are null) plus per-site tick counts and loop statistics from the
recorded exit summaries; ``energy_final`` holds the same four terms at the last common tick
(the sum null when a side recorded no V₂ share: ``teleop sim --record`` does not). Its
``packets`` count as ``teleop demo``'s channel table does
(:func:`packet_counts`: ``sent`` by the sender, ``delivered`` accepted by the receiver) and add
the proxy's own ``proxy_received`` / ``proxy_released``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.energy import SHOWN_NOTE, SHOWN_SUM, SHOWN_SUM_KEY, SHOWN_V2, shown_terms
from teleopnet.errors import ConfigError
from teleopnet.metrics import align_on_local, finite_or_none, tracking_metrics
from teleopnet.recording.reader import Recording, read_recording

__all__ = ["Run", "add_parser", "cmd_report", "compute_metrics", "energy_terms", "load_runs",
           "packet_counts", "write_report"]

WARMUP_S = 1.0
MAX_PLOT_POINTS = 4000
FIGURES = ("positions", "error", "torques", "delay", "energy")


@dataclass
class SideData:
    """One site's per-tick arrays (``t`` on the run's common axis, s)."""

    t: np.ndarray
    t_site: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    tdot: np.ndarray
    delay: np.ndarray  # clock-corrected age of the newest peer packet (NaN before the first)
    kinetic: np.ndarray
    E_ext: np.ndarray
    E_port: np.ndarray
    state: np.ndarray
    meta: dict[str, Any]
    summary: dict[str, Any] | None
    messages: int
    complete: bool


@dataclass
class Run:
    name: str
    files: list[Path] = field(default_factory=list)
    sides: dict[str, SideData] = field(default_factory=dict)
    proxy: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # direction → arrays
    proxy_summary: dict[str, Any] | None = None
    t0_unix_s: float = 0.0
    corrupt: list[tuple[Path, int, int, str]] = field(default_factory=list)  # file, at, size, why


def _arr(msgs: list[dict[str, Any]], key: str, n: int | None = None) -> np.ndarray:
    if n is None:
        return np.array([np.nan if m.get(key) is None else m[key] for m in msgs], dtype=float)
    out = np.full((len(msgs), n), np.nan)
    for i, m in enumerate(msgs):
        v = m.get(key)
        if v is not None:
            out[i] = [np.nan if x is None else x for x in v]
    return out


def _side(rec: Recording, side: str, t0_unix_ns: int | None) -> SideData | None:
    msgs = rec.topic(f"/{side}/tick")
    if not msgs:
        return None
    run = rec.run
    n = int(run.get("n") or len(msgs[0].get("q") or []))
    t_site = _arr(msgs, "t_s")
    t0 = int((run.get("t0_unix_ns") if t0_unix_ns is None else t0_unix_ns) or 0)
    return SideData(
        t=t_site + t0 / 1e9, t_site=t_site, q=_arr(msgs, "q", n), dq=_arr(msgs, "dq", n),
        tau=_arr(msgs, "tau", n), tdot=_arr(msgs, "tdot"), delay=_arr(msgs, "delay_raw_s"),
        kinetic=_arr(msgs, "kinetic_J"), E_ext=_arr(msgs, "E_ext_J"),
        E_port=_arr(msgs, "E_port_J"), state=_arr(msgs, "state"), meta=dict(run),
        summary=rec.summary, messages=len(msgs), complete=rec.complete)


def load_runs(paths: Sequence[str | Path], progress: Any = None) -> list[Run]:
    """Read the recordings and group them into runs (directory + session)."""
    runs: dict[tuple[str, str], Run] = {}
    for p in paths:
        rec = read_recording(p)
        if progress is not None:
            progress()
        if rec.corrupt_at is not None and not rec.messages:
            raise ConfigError(f"{str(p)!r} is corrupt at byte {rec.corrupt_at} of {rec.size} "
                              f"({rec.truncated_error}), before any recorded message: nothing "
                              "to report (was it copied or written incompletely?)")
        meta = rec.run
        if not meta:
            raise ConfigError(f"{str(p)!r}: no 'run' metadata; is it a teleopnet recording "
                              "(--record)?")
        key = (str(Path(p).resolve().parent), str(meta.get("session", "")))
        run = runs.get(key)
        if run is None:
            run = runs[key] = Run(name=f"{Path(p).resolve().parent.name}/"
                                       f"{meta.get('session', '')}")
        run.files.append(Path(p))
        if rec.corrupt_at is not None:
            run.corrupt.append((Path(p), rec.corrupt_at, rec.size, rec.truncated_error or ""))
        side = meta.get("side")
        if side == "proxy":
            run.proxy_summary = rec.summary
            off = float(meta.get("unix_minus_mono_ns", 0)) / 1e9
            for direction in ("local_to_remote", "remote_to_local"):
                pk = [m for m in rec.topic("/proxy/packet") if m.get("direction") == direction]
                run.proxy[direction] = {
                    "arrival": _arr(pk, "arrival_s") + off, "delay": _arr(pk, "delay_s"),
                    "t_send": _arr(pk, "t_send_s"), "seq": _arr(pk, "seq")}
            continue
        for s in ("local", "remote"):
            if f"/{s}/tick" in rec.messages:
                if s in run.sides:
                    raise ConfigError(f"{str(p)!r}: run {run.name} already has a {s} recording "
                                      f"({run.files[0]}); put each run's files in their own "
                                      "directory")
                sd = _side(rec, s, 0 if side == "sim" else None)
                if sd is not None:
                    run.sides[s] = sd
    out = list(runs.values())
    for r in out:
        if not r.sides:
            raise ConfigError(f"run {r.name}: no site recording (local.mcap or remote.mcap) "
                              "among the files given")
        r.t0_unix_s = min(sd.t[0] for sd in r.sides.values())
        # clock-corrected delay: delay_raw + (t0_self − t0_peer)
        if "local" in r.sides and "remote" in r.sides:
            lo, re = r.sides["local"], r.sides["remote"]
            off = (lo.t[0] - lo.t_site[0]) - (re.t[0] - re.t_site[0])
            lo.delay = lo.delay + off
            re.delay = re.delay - off
        else:
            for sd in r.sides.values():
                sd.delay = np.full_like(sd.delay, np.nan)
    return out


def _aligned(run: Run) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
    """Remote arrays interpolated on the local ticks where both ran."""
    if "local" not in run.sides or "remote" not in run.sides:
        return None
    lo, re = run.sides["local"], run.sides["remote"]
    al = align_on_local(lo.t, re.t, q_r=re.q, dq_r=re.dq, ke_r=re.kinetic, E_ext_r=re.E_ext,
                        E_port_r=re.E_port)
    if al is None:
        return None
    m, ts, r = al
    return ts, {"m": m, **r}


def energy_terms(meta: dict[str, Any], ke_l: np.ndarray, ke_r: np.ndarray, E_ext_l: np.ndarray,
                 E_ext_r: np.ndarray, E_port_l: np.ndarray, E_port_r: np.ndarray
                 ) -> dict[str, Any]:
    """:func:`teleopnet.energy.shown_terms` from a run's arrays on one time axis (the local's
    ticks, or the replay's frame grid), the same sum as the dashboard's: V₁ = ke_l + β_r ke_r,
    V₂ − κ = E_h + β_r E_e (a gap counts 0; all NaN when a side recorded no share at all, as
    ``teleop sim --record``), E(t) = E_port_l − E_port_r (None without channel energy). Each
    term is the site's own integral from its loop's start, as the telemetry carries it."""
    beta = float(meta.get("beta_r") or 1.0)

    def works(e: np.ndarray) -> np.ndarray:
        return np.nan_to_num(e) if np.isfinite(e).any() else e

    E = E_port_l - E_port_r if meta.get("has_channel_energy") else None
    return shown_terms(ke_l + beta * ke_r, works(E_ext_l) + beta * works(E_ext_r), E)


def _run_energy(run: Run) -> tuple[np.ndarray, dict[str, Any]] | None:
    """(local tick times, :func:`energy_terms`) where both sides ran."""
    al = _aligned(run)
    if al is None:
        return None
    ts, a = al
    loc, mk = run.sides["local"], a["m"]
    return ts, energy_terms(loc.meta, loc.kinetic[mk], a["ke_r"], loc.E_ext[mk], a["E_ext_r"],
                            loc.E_port[mk], a["E_port_r"])


def _tdot_truth(run: Run, direction: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(receive time, Ṫ) of a direction from the proxy's drawn delays: T as a function of the
    receiver's time r = arrival + delay (what arrives at r was sent T(r) earlier), resampled on
    a 10 ms grid, averaged over 100 ms (the jitter of single packets averages out) and
    differentiated across ±50 ms."""
    pk = run.proxy.get(direction)
    if pk is None:
        return None
    ok = np.isfinite(pk["delay"])
    if ok.sum() < 20:
        return None
    r = pk["arrival"][ok] + pk["delay"][ok]
    T = pk["delay"][ok]
    order = np.argsort(r)
    r, T = r[order], T[order]
    grid = np.arange(r[0], r[-1], 0.01)
    if grid.size < 30:
        return None
    Tg = np.convolve(np.interp(grid, r, T), np.ones(10) / 10, mode="same")
    td = np.full(grid.size, np.nan)
    td[5:-5] = (Tg[10:] - Tg[:-10]) / 0.1
    keep = slice(10, grid.size - 10)  # the moving average's edges are biased
    return grid[keep], td[keep]


def compute_metrics(run: Run) -> dict[str, Any]:
    """The ``teleop sim --json`` metric names this run determines, plus per-site figures."""
    lo, re = run.sides.get("local"), run.sides.get("remote")
    any_side = lo or re
    assert any_side is not None
    meta = any_side.meta
    m: dict[str, Any] = {
        "controller": meta.get("controller"), "scenario": meta.get("scenario"),
        "proposition": None, "seed": None,
        "arms": {s: run.sides[s].meta.get("arm") for s in run.sides},
        "diverged": None, "final_velocity_norm": None, "final_position_error": None,
        "rms_position_error": None, "max_abs_torque": None, "channel_energy_min": None,
        "channel_energy_beyond_flight_min": None, "lyapunov_increase_max": None,
        "lyapunov_rise_max": None, "dissipation_excess_max": None, "dissipation_rates": None,
        "gain_conditions": {},
        "tdot_rms_error": None, "packets": {}, "sim_s": None, "wall_s": None,
        "realtime_factor": None,
    }
    with_law = meta.get("controller")
    if with_law:
        try:
            from teleopnet.laws import get_law

            m["proposition"] = get_law(str(with_law)).proposition
        except Exception:
            pass
    taus = [np.nanmax(np.abs(sd.tau)) for sd in run.sides.values() if sd.tau.size]
    m["max_abs_torque"] = finite_or_none(max(taus)) if taus else None
    m["sim_s"] = max(sd.t_site[-1] - sd.t_site[0] + float(sd.meta.get("dt_s") or 0.0)
                     for sd in run.sides.values())
    sites: dict[str, Any] = {}
    for s, sd in run.sides.items():
        summ = sd.summary or {}
        sites[s] = {"messages": sd.messages, "complete": sd.complete,
                    **{k: summ.get(k) for k in ("ticks", "late_ticks", "skipped_ticks",
                                                 "period_jitter_p99_us", "cpu_percent",
                                                 "received", "rejected", "fault")},
                    "recorder": summ.get("recorder")}
        if summ.get("fault"):
            m["diverged"] = summ["fault"]
    m["sites"] = sites
    al = _aligned(run)
    if al is not None and lo is not None:
        ts, r = al
        mk = r["m"]
        E = None
        if lo.meta.get("has_channel_energy"):
            E = (lo.E_port[mk] - lo.E_port[mk][0]) - (r["E_port_r"] - r["E_port_r"][0])
        m.update(tracking_metrics(ts, lo.q[mk], r["q_r"], dq_l=lo.dq[mk], dq_r=r["dq_r"], E=E))
    errs = []
    for direction, dst in (("remote_to_local", lo), ("local_to_remote", re)):
        truth = _tdot_truth(run, direction)
        if truth is None or dst is None:
            continue
        rt, td = truth
        got = np.isfinite(dst.delay)
        if not got.any():
            continue
        t_first = dst.t[np.argmax(got)]
        sel = np.nonzero(dst.t >= t_first + WARMUP_S)[0][::10]
        sel = sel[(dst.t[sel] >= rt[0]) & (dst.t[sel] <= rt[-1])]
        if sel.size:
            errs.append(dst.tdot[sel] - np.interp(dst.t[sel], rt, td))
    if errs:
        e = np.concatenate(errs)
        m["tdot_rms_error"] = finite_or_none(np.sqrt(np.nanmean(e**2)))
    m["packets"] = packet_counts(run)
    m["energy_final"] = _energy_final(run)
    return m


def _energy_final(run: Run) -> dict[str, float | None]:
    """:func:`energy_terms` at the last common tick (``teleop sim``'s ``energy_final``)."""
    re_ = _run_energy(run)
    if re_ is None:
        return {}
    return {k: None if v is None else finite_or_none(v[-1]) for k, v in re_[1].items()}


def packet_counts(run: Run) -> dict[str, dict[str, Any]]:
    """Per direction, the packets as ``teleop demo``'s channel table counts them (the same
    numbers for the same run): ``sent`` by the sender and ``delivered`` (accepted) by the
    receiver, from the sites' recorded exit summaries; ``dropped`` and ``duplicated`` by the
    proxy's impairment. The proxy's own counts are ``proxy_received`` (what reached it: not
    what the sender sent before the proxy was up) and ``proxy_released``."""
    dirs = (run.proxy_summary or {}).get("directions") or {}
    out: dict[str, dict[str, Any]] = {}
    for name, src, dst in (("local_to_remote", "local", "remote"),
                           ("remote_to_local", "remote", "local")):
        pd = dirs.get(name) or {}
        ssum = (run.sides[src].summary or {}) if src in run.sides else {}
        dsum = (run.sides[dst].summary or {}) if dst in run.sides else {}
        if not pd and ssum.get("sent") is None and dsum.get("received") is None:
            continue  # (a teleop sim recording: its packets are in the sim's own metrics)
        out[name] = {"sent": ssum.get("sent"), "delivered": dsum.get("received"),
                     "dropped": pd.get("dropped"), "duplicated": pd.get("duplicated"),
                     "proxy_received": pd.get("sent"), "proxy_released": pd.get("delivered")}
    return out


# -- figures --------------------------------------------------------------------------------

def _legend(ax: Any, fontsize: int) -> None:
    if ax.get_legend_handles_labels()[1]:
        ax.legend(loc="best", fontsize=fontsize)


def _thin(*arrays: np.ndarray) -> list[np.ndarray]:
    n = arrays[0].shape[0]
    step = max(1, n // MAX_PLOT_POINTS)
    return [a[::step] for a in arrays]


_STYLES = ["-", "--", ":", "-."]


@dataclass
class _Figures:
    """What every figure of one report shares: the runs, the output folder, the line style
    per run, the legend labels (prefixed by the run's name when several are compared) and the
    saving of each figure (``written``: name → path)."""

    runs: list[Run]
    out: Path
    plt: Any
    progress: Any = None
    written: dict[str, Path] = field(default_factory=dict)

    def style(self, ri: int) -> str:
        return _STYLES[ri % len(_STYLES)]

    def label(self, run: Run, what: str) -> str:
        return f"{run.name}: {what}" if len(self.runs) > 1 else what

    def save(self, fig: Any, name: str) -> None:
        fig.tight_layout()
        p = self.out / f"{name}.png"
        fig.savefig(p, dpi=90)
        self.plt.close(fig)
        self.written[name] = p
        if self.progress is not None:
            self.progress()


def _fig_positions(f: _Figures) -> None:
    n = max(sd.q.shape[1] for r in f.runs for sd in r.sides.values())
    fig, axes = f.plt.subplots(n, 1, figsize=(8, 1.8 + 1.6 * n), sharex=True, squeeze=False)
    for ri, r in enumerate(f.runs):
        for s, sd in r.sides.items():
            t, q = _thin(sd.t - r.t0_unix_s, sd.q)
            for j in range(sd.q.shape[1]):
                axes[j, 0].plot(t, q[:, j], f.style(ri), lw=1,
                                color="C0" if s == "local" else "C1",
                                label=f.label(r, f"q_{s[0]}") if j == 0 else None)
    for j in range(n):
        axes[j, 0].set_ylabel(f"q[{j}] (rad)")
    _legend(axes[0, 0], 8)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].set_title("joint positions: local vs remote")
    f.save(fig, "positions")


def _fig_error(f: _Figures) -> None:
    fig, ax = f.plt.subplots(figsize=(8, 3))
    for ri, r in enumerate(f.runs):
        al = _aligned(r)
        if al is None:
            continue
        ts, a = al
        err = np.linalg.norm(r.sides["local"].q[a["m"]] - a["q_r"], axis=1)
        t, e = _thin(ts - r.t0_unix_s, err)
        ax.plot(t, e, f.style(ri), lw=1, label=f.label(r, "|q_l − q_r|"))
    ax.set_ylabel("rad")
    ax.set_xlabel("time (s)")
    ax.set_title("position error")
    _legend(ax, 8)
    f.save(fig, "error")


def _fig_torques(f: _Figures) -> None:
    fig, axes = f.plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for ri, r in enumerate(f.runs):
        for k, s in enumerate(("local", "remote")):
            ts_ = r.sides.get(s)
            if ts_ is None:
                continue
            t, tau = _thin(ts_.t - r.t0_unix_s, ts_.tau)
            for j in range(tau.shape[1]):
                axes[k].plot(t, tau[:, j], f.style(ri), lw=1,
                             label=f.label(r, f"τ_{s[0]}[{j}]"))
    for k, s in enumerate(("local", "remote")):
        axes[k].set_ylabel(f"τ_{s[0]} (N·m)")
        _legend(axes[k], 7)
    axes[1].set_xlabel("time (s)")
    axes[0].set_title("torques of the law")
    f.save(fig, "torques")


def _fig_delay(f: _Figures) -> None:
    """Per direction: the receiver's age of the newest packet and the proxy's drawn delay
    (top), the receiver's Ṫ estimate and the ground truth (bottom)."""
    fig, axes = f.plt.subplots(2, 2, figsize=(10, 5.5), sharex=True)
    for ri, r in enumerate(f.runs):
        ls = f.style(ri)
        for c, (direction, dst) in enumerate((("remote_to_local", "local"),
                                              ("local_to_remote", "remote"))):
            rx = r.sides.get(dst)
            if rx is not None:
                t, d, td = _thin(rx.t - r.t0_unix_s, rx.delay, rx.tdot)
                axes[0, c].plot(t, d * 1e3, ls, lw=0.8,
                                label=f.label(r, f"{dst}: age of newest packet"))
                axes[1, c].plot(t, td, ls, lw=0.8, label=f.label(r, f"{dst}: Ṫ estimate"))
            pk = r.proxy.get(direction)
            if pk is not None and pk["arrival"].size:
                t, d = _thin(pk["arrival"] - r.t0_unix_s, pk["delay"])
                axes[0, c].plot(t, d * 1e3, ls, lw=0.8, color="k",
                                label=f.label(r, "proxy: drawn delay"))
            truth = _tdot_truth(r, direction)
            if truth is not None:
                axes[1, c].plot(truth[0] - r.t0_unix_s, truth[1], ls, lw=0.8, color="k",
                                label=f.label(r, "ground truth"))
            axes[0, c].set_title(direction.replace("_", " "))
    for c in range(2):
        axes[0, c].set_ylabel("delay (ms)")
        axes[1, c].set_ylabel("Ṫ")
        axes[1, c].set_xlabel("time (s)")
        for k in range(2):
            _legend(axes[k, c], 7)
    f.save(fig, "delay")


def _fig_energy(f: _Figures) -> None:
    fig, ax = f.plt.subplots(figsize=(8, 3.5))
    for ri, r in enumerate(f.runs):
        re_ = _run_energy(r)
        if re_ is None:
            continue
        ts, en = re_
        t, v1, v2, tot = _thin(ts - r.t0_unix_s, en["V1"], en["V2_without_kappa"],
                               en[SHOWN_SUM_KEY])
        ls = f.style(ri)
        ax.plot(t, v1, ls, lw=1, color="C0", label=f.label(r, "V₁ kinetic"))
        ax.plot(t, v2, ls, lw=1, color="C1", label=f.label(r, f"{SHOWN_V2} = E_h + β E_e"))
        if en["E"] is not None:
            ax.plot(t, _thin(en["E"])[0], ls, lw=1, color="C2",
                    label=f.label(r, "E(t) channel"))
        ax.plot(t, tot, ls, lw=1.2, color="k", label=f.label(r, SHOWN_SUM))
    ax.set_ylabel("J")
    ax.set_xlabel("time (s)")
    ax.set_title(f"energy terms (3), (5), (25); {SHOWN_NOTE}", fontsize=9)
    _legend(ax, 7)
    f.save(fig, "energy")


def write_report(runs: list[Run], out: Path, progress: Any = None) -> dict[str, Path]:
    """Write the figures and metrics.json into ``out``; returns name → path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from teleopnet.argtypes import make_output_dir

    make_output_dir(str(out), "--out")
    figs = _Figures(runs, out, plt, progress)
    for draw in (_fig_positions, _fig_error, _fig_torques, _fig_delay, _fig_energy):
        draw(figs)
    metrics = {r.name: compute_metrics(r) for r in runs}
    mpath = out / "metrics.json"
    doc: Any = next(iter(metrics.values())) if len(metrics) == 1 else {"runs": metrics}
    mpath.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    figs.written["metrics"] = mpath
    return figs.written


# -- command line ---------------------------------------------------------------------------

def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``teleop report``."""
    p = subparsers.add_parser(
        "report", help="figures (PNG) and metrics.json from --record recordings",
        description="Read recordings (.mcap: a run's local/remote/proxy files, or several runs "
                    "to compare) and write positions, error, torques, delay and energy figures "
                    "and metrics.json into --out.")
    p.add_argument("recordings", nargs="+", metavar="RUN.mcap")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.set_defaults(func=cmd_report)
    return p


def cmd_report(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import Progress

    paths = [Path(p) for p in args.recordings]
    for p in paths:
        if p.suffix != ".mcap":
            raise ConfigError(f"{str(p)!r}: expected an .mcap recording (written with --record)")
    from teleopnet.argtypes import check_output_dir

    out = check_output_dir(args.out, "--out")  # made once the recordings have been read
    console = Console(stderr=True)
    with Progress(console=console, transient=True, disable=not console.is_terminal) as prog:
        task = prog.add_task("report", total=len(paths) + len(FIGURES))
        runs = load_runs(paths, progress=lambda: prog.advance(task))
        written = write_report(runs, out, progress=lambda: prog.advance(task))
    for r in runs:
        for f, at, size, why in r.corrupt:
            print(f"teleop report: warning: {str(f)!r} is corrupt at byte {at} of {size} "
                  f"({why}): read up to there", file=sys.stderr)
        for sd in r.sides.values():
            if not sd.complete and not r.corrupt:
                print(f"teleop report: note: {r.name}: a recording was cut short (crash?); "
                      "read up to its last complete chunk", file=sys.stderr)
                break
    for name, p in written.items():
        print(f"{name}: {p}")
    return 0
