"""``teleop view RUN/*.mcap``: replay a recorded run in the station's scene.

Input: the files ``--record`` writes (``teleop demo --record DIR``: ``local.mcap``,
``remote.mcap``, ``proxy.mcap``; a site or the proxy run by hand; ``teleop sim --record``, both
sides in one file), read by ``teleop report``'s loader (:func:`teleopnet.report.load_runs`: one
clock for the files of one run, a crash-cut file up to its last complete chunk). One run at a
time: files of several runs are refused with a one-line error.

The run is resampled on a frame grid (50 Hz) once, at start: each side's pose, τ_h / τ_e (the
force arrows: ``−J⁺ᵀ τ`` at the end effector) and the plot series (tracking error, delays each
way with the proxy's drawn delays, Ṫ estimates, E(t) and ``V₁+V₂+E−κ``, as ``teleop report``
computes them: :func:`teleopnet.report.energy_terms`).
Controls: **Play / Pause**, a **speed** slider (0.1–4×) and a **time** slider (s since the run's
start): dragging it seeks; while playing it follows the playback.
"""

from __future__ import annotations

import argparse
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from teleopnet.energy import SHOWN_SUM_KEY
from teleopnet.errors import ConfigError

__all__ = ["ReplayData", "ReplayPlayer", "load_replay", "run_replay"]

FRAME_HZ = 50.0
MAX_PLOT_POINTS = 2000


@dataclass
class ReplayData:
    """A run on a common frame grid ``t`` (s since the run's start)."""

    name: str
    t: np.ndarray
    q: dict[str, np.ndarray] = field(default_factory=dict)  # side → (frames, n)
    tau_ext: dict[str, np.ndarray] = field(default_factory=dict)
    arms: dict[str, str] = field(default_factory=dict)
    scenario: str | None = None
    series: dict[str, np.ndarray] = field(default_factory=dict)  # plot key → (frames,)

    @property
    def duration_s(self) -> float:
        return float(self.t[-1]) if self.t.size else 0.0

    def frame(self, t_s: float) -> int:
        """The frame index shown at ``t_s`` (clamped to the run)."""
        i = int(np.searchsorted(self.t, t_s, side="right")) - 1
        return min(max(i, 0), self.t.size - 1)


def _interp_rows(grid: np.ndarray, t: np.ndarray, y: np.ndarray) -> np.ndarray:
    if y.ndim == 1:
        return np.interp(grid, t, y, left=np.nan, right=np.nan)
    return np.column_stack([np.interp(grid, t, y[:, j]) for j in range(y.shape[1])])


def _tau_ext(path: Path, side: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(site clock, τ_ext) of ``side`` from the tick channel (``teleop report`` skips it)."""
    from teleopnet.recording.reader import read_recording

    rec = read_recording(path, topics={f"/{side}/tick"})
    msgs = rec.topic(f"/{side}/tick")
    if not msgs:
        return None
    t = np.array([m.get("t_s") if m.get("t_s") is not None else np.nan for m in msgs], float)
    rows = [[np.nan if x is None else x for x in (m.get("tau_ext") or [])] for m in msgs]
    n = max((len(r) for r in rows), default=0)
    if n == 0:
        return None
    tau = np.array([r if len(r) == n else [np.nan] * n for r in rows], dtype=float)
    return t, np.nan_to_num(tau)


def load_replay(paths: Sequence[str | Path]) -> ReplayData:
    """Read one run's recordings (see the module docstring)."""
    from teleopnet.report import load_runs

    if not paths:
        raise ConfigError("give the recordings to replay (e.g. runs/a/*.mcap)")
    runs = load_runs(paths)
    if len(runs) > 1:
        raise ConfigError(f"these files hold {len(runs)} runs ({', '.join(r.name for r in runs)})"
                          "; replay one run's files at a time (e.g. runs/a/*.mcap)")
    run = runs[0]
    t0 = run.t0_unix_s
    t_end = max(sd.t[-1] for sd in run.sides.values())
    grid = np.arange(0.0, max(t_end - t0, 1.0 / FRAME_HZ) + 1e-9, 1.0 / FRAME_HZ)
    data = ReplayData(name=run.name, t=grid)
    for side, sd in run.sides.items():
        ok = np.isfinite(sd.t)
        ts = sd.t[ok] - t0
        data.q[side] = _interp_rows(grid, ts, sd.q[ok])
        data.arms[side] = str(sd.meta.get("arm") or "planar2")
        data.scenario = data.scenario or sd.meta.get("scenario")
        n = sd.q.shape[1]
        data.tau_ext[side] = np.zeros((grid.size, n))
        for f in run.files:
            te = _tau_ext(f, side)
            if te is not None and te[1].shape[1] == n:
                off = sd.t[0] - sd.t_site[0] - t0  # site clock → run axis
                data.tau_ext[side] = _interp_rows(grid, te[0] + off, te[1])
                break
    _series(run, data, grid, t0)
    if "local" in data.arms and "remote" not in data.arms:
        data.arms["remote"] = data.arms["local"]
    if "remote" in data.arms and "local" not in data.arms:
        data.arms["local"] = data.arms["remote"]
    return data


def _series(run: Any, data: ReplayData, grid: np.ndarray, t0: float) -> None:
    """The plot series on the grid, as ``teleop report`` computes them."""
    nan = np.full(grid.size, np.nan)
    lo, re = run.sides.get("local"), run.sides.get("remote")

    def on_grid(sd: Any, y: np.ndarray) -> np.ndarray:
        ok = np.isfinite(sd.t) & np.isfinite(y)
        if ok.sum() < 2:
            return nan.copy()
        return np.interp(grid, sd.t[ok] - t0, y[ok], left=np.nan, right=np.nan)

    s = data.series
    if lo is not None and re is not None:
        ql, qr = data.q["local"], data.q["remote"]
        s["error"] = np.linalg.norm(ql - qr, axis=1)
        from teleopnet.report import energy_terms

        e = energy_terms(lo.meta, on_grid(lo, lo.kinetic), on_grid(re, re.kinetic),
                         on_grid(lo, lo.E_ext), on_grid(re, re.E_ext),
                         on_grid(lo, lo.E_port), on_grid(re, re.E_port))
        s["E"] = nan.copy() if e["E"] is None else e["E"]
        s[SHOWN_SUM_KEY] = e[SHOWN_SUM_KEY]
    for side, key, tkey in (("local", "delay_rl", "tdot_l"), ("remote", "delay_lr", "tdot_r")):
        sd = run.sides.get(side)
        s[key] = 1e3 * on_grid(sd, sd.delay) if sd is not None else nan.copy()
        s[tkey] = on_grid(sd, sd.tdot) if sd is not None else nan.copy()
    for direction, key in (("remote_to_local", "delay_rl_proxy"),
                           ("local_to_remote", "delay_lr_proxy")):
        pk = run.proxy.get(direction)
        if pk is None:
            s[key] = nan.copy()
            continue
        ok = np.isfinite(pk["delay"]) & np.isfinite(pk["arrival"])
        if ok.sum() < 2:
            s[key] = nan.copy()
            continue
        r = pk["arrival"][ok] + pk["delay"][ok] - t0  # when it reached the receiver
        order = np.argsort(r)
        s[key] = 1e3 * np.interp(grid, r[order], pk["delay"][ok][order], left=np.nan,
                                 right=np.nan)


class ReplayPlayer:
    """The replay's GUI and playback thread over a :class:`~.scene.Scene`."""

    def __init__(self, server: Any, scene: Any, data: ReplayData, *, speed: float = 1.0,
                 autoplay: bool = True) -> None:
        from teleopnet.station.plots import Plots

        self.server, self.scene, self.data = server, scene, data
        self.t_s = 0.0
        self.playing = autoplay
        self.shown = -1
        gui = server.gui
        with gui.add_folder("Replay", order=0):
            gui.add_markdown(f"**{data.name}** · {data.duration_s:.1f} s"
                             + (f" · scenario {data.scenario}" if data.scenario else ""))
            self.play = gui.add_button("Pause" if autoplay else "Play")
            self.speed = gui.add_slider("speed (×)", min=0.1, max=4.0, step=0.1,
                                        initial_value=float(speed))
            self.time = gui.add_slider("time (s)", min=0.0,
                                       max=max(round(data.duration_s, 2), 0.01), step=0.01,
                                       initial_value=0.0)
        self.play.on_click(self._toggle)
        self.time.on_update(self._seek)
        self.plots = Plots(server, window=None)
        step = max(1, data.t.size // MAX_PLOT_POINTS)
        for i in range(0, data.t.size, step):
            self.plots.append(float(data.t[i]), {k: float(v[i]) for k, v in data.series.items()})
        self.plots.flush()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay", daemon=True)
        self.show(0.0)

    def _toggle(self, ev: Any) -> None:
        self.playing = not self.playing
        self.play.label = "Pause" if self.playing else "Play"

    def _seek(self, ev: Any) -> None:
        if ev.client is None:  # the playback moved it
            return
        self.t_s = float(self.time.value)
        self.show(self.t_s)

    def show(self, t_s: float) -> None:
        d = self.data
        i = d.frame(t_s)
        if i == self.shown:
            return
        self.shown = i
        sc = self.scene
        if "local" in d.q:
            sc.show_local(d.q["local"][i])
        if "remote" in d.q:
            sc.show_remote(d.q["remote"][i])
        if "local" in d.tau_ext:
            tau_h = d.tau_ext["local"][i]
            F = np.linalg.lstsq(sc.local.arm.ee_jacobian(sc.local.q).T, tau_h, rcond=None)[0]
            sc.show_felt_force(F if np.abs(tau_h).max() > 0 else None)
        if "remote" in d.tau_ext:
            sc.show_contact_force(d.tau_ext["remote"][i])

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        period = 1.0 / FRAME_HZ
        last = time.monotonic()
        while not self._stop.wait(period):
            now = time.monotonic()
            if self.playing:
                self.t_s += (now - last) * float(self.speed.value)
                if self.t_s > self.data.duration_s:
                    self.t_s = 0.0  # loop
                self.show(self.t_s)
                self.time.value = round(self.t_s, 2)
            last = now


def run_replay(args: argparse.Namespace) -> int:
    from teleopnet.scenario import load_scenario
    from teleopnet.station.live import open_server, stop_server, url_of
    from teleopnet.station.scene import Scene, SceneOptions

    data = load_replay(args.recordings)
    env = None
    if data.scenario:
        try:
            env = load_scenario(args.scenario or data.scenario).environment
        except ConfigError:  # a scenario file not on this host: draw the arms only
            env = None
    arm_l = args.arm or data.arms.get("local", "planar2")
    arm_r = args.arm or data.arms.get("remote", "planar2")
    stop = threading.Event()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, lambda *_: stop.set())
    server = open_server(args.host, args.port)
    player: ReplayPlayer | None = None
    try:
        server.gui.configure_theme(control_width="large", dark_mode=False,
                                   show_share_button=False)
        server.gui.main_panel.dock_right()  # beside the 3-D view, not over it
        scene = Scene(server, arm_l, arm_r, env, SceneOptions(layout=args.layout))
        player = ReplayPlayer(server, scene, data, speed=args.speed,
                              autoplay=not args.paused)
        player.start()
        url = url_of(server, args.host)
        print(f"teleop view: replaying {data.name} ({data.duration_s:.1f} s); open in a "
              "browser:", flush=True)
        print(f"READY view replay {url}", flush=True)  # the one line with the URL
        stop.wait(args.duration)
    finally:
        if player is not None:
            player.stop()
        stop_server(server)
    return 0
