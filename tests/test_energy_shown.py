"""The four places that show the energy terms (the dashboard, the station, ``teleop report`` and
``teleop sim``) show one quantity, ``V₁+V₂+E−κ`` (``teleopnet.energy.SHOWN_SUM``), under its own
name and never as a bare ``V``: A1's κ is not known to the code and V₃'s coupling terms are not
in the telemetry or the recordings, so it is not the paper's V (see ``teleopnet.energy``).

One run is driven here as ``lockstep.run`` drives it (the same channel, the same order), with each
site's recorder tap on: the sum each place shows is compared with one computed here from the
sites' raw state (kinetic energies, the hand's and the wall's works, the port energies)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from netem.channel import Direction
from teleopnet import lockstep
from teleopnet import report as report_mod
from teleopnet.dash import Dashboard, render
from teleopnet.energy import SHOWN_NOTE, SHOWN_SUM, SHOWN_SUM_KEY, SHOWN_V2, EnergyMonitor
from teleopnet.laws import get_law
from teleopnet.recording.writer import McapRecorder
from teleopnet.scenario import load_scenario
from teleopnet.station.plots import PLOTS, status_html
from teleopnet.station.replay import load_replay
from teleopnet.telemetry import LoopTap

#: mid-push (the hand lets go at 2 s): V₃'s springs are stretched, so a place that added them,
#: or dropped E(t) or V₂, would differ; 1001 ticks: the replay's 50 Hz frame grid ends on the last
PUSH_S = 1.001
SETTLED_S = 3.0  # after the release: the sum has settled below 0 (minus the hand's work)
#: a bare "V" shown as a value: "V 1.2 J", "V = ", "V:" (V₁, V₂, V₃, V(t) − V(0) are not)
BARE_V = re.compile(r"(?<![\w₁₂₃(])V(?![\w₁₂₃(+−])\s*[=:]?\s*-?\d")


def _drive(law_name: str, out: Path) -> dict[str, Any]:
    """Run push-release as ``lockstep.run`` does, recording both sites; the raw final state."""
    sc = load_scenario("push-release").with_overrides(duration_s=PUSH_S)
    law = get_law(law_name)
    gains = lockstep.make_gains(law, sc)
    arm_l, arm_r = lockstep.load_arms(sc)
    sc = sc.for_dof(arm_l.nq)
    local, remote = lockstep.build_sites(sc, law, gains, arm_l, arm_r)
    seeds = np.random.SeedSequence(sc.seed).generate_state(2)
    l2r: Direction[Any] = Direction(sc.local_to_remote, seed=int(seeds[0]),
                                    record_ground_truth=False)
    r2l: Direction[Any] = Direction(sc.remote_to_local, seed=int(seeds[1]),
                                    record_ground_truth=False)
    N = round(sc.duration_s / sc.dt_s)
    mon = EnergyMonitor(law, gains, local, remote, N)
    clock = SimpleNamespace(t0_ns=10**12, wake_ns=0, deadline_ns=0)
    taps = []
    for site in (local, remote):
        tap = LoopTap(site, clock, None, recorder=McapRecorder(out / f"{site.side}.mcap"))  # type: ignore[arg-type]
        tap.start({"side": site.side, "session": "shown", "controller": law.name,
                   "scenario": sc.name, "rate_hz": sc.rate_hz, "dt_s": sc.dt_s, "n": site.n,
                   "arm": sc.arm_local, "has_channel_energy": law.has_channel_energy(),
                   "beta_r": law.beta_r(gains)})
        taps.append(tap)
    for k in range(N):
        t = k * sc.dt_s
        to_remote = l2r.pop_due(t + lockstep.RELEASE_EPS_S)
        to_local = r2l.pop_due(t + lockstep.RELEASE_EPS_S)
        dq_l0, dq_r0 = local.dq, remote.dq
        pkt_l, pkt_r = local.tick(t, to_local), remote.tick(t, to_remote)
        l2r.submit(pkt_l, t)
        r2l.submit(pkt_r, t)
        mon.after_tick(k, dq_l0, dq_r0, pkt_l, pkt_r)
        for tap in taps:
            tap.after_tick(t)
    for tap in taps:
        tap.finish({"side": tap.side})
    beta = law.beta_r(gains)
    ke = {s.side: s.arm.kinetic_energy(s.q, s.dq) for s in (local, remote)}
    E = local.E_port_J - remote.E_port_J if law.has_channel_energy() else 0.0
    want = ke["local"] + beta * ke["remote"] + local.E_ext_J + beta * remote.E_ext_J + E
    tel = {s.side: {"kinetic_J": ke[s.side], "E_ext_J": s.E_ext_J, "E_port_J": s.E_port_J,
                    "beta_r": beta, "has_channel_energy": law.has_channel_energy()}
           for s in (local, remote)}
    left_out = (law.v3(gains, mon.coupling_state(N - 1)) or 0.0) - (E if law.has_channel_energy()
                                                                      else 0.0)
    return {"want": want, "tel": tel, "mon": mon, "left_out": left_out}


def _telemetry(side: str, energy: dict[str, Any]) -> dict[str, Any]:
    """A site's telemetry message as ``teleopnet.telemetry`` builds it (its energy block)."""
    return {"kind": "site", "side": side, "pid": 1, "t_s": PUSH_S, "q": [0.0, 0.0],
            "state": "running", "loop": {}, "channel": {}, "energy": energy,
            "gain_conditions": {}, "alerts": []}


def _screen(d: Dashboard) -> str:
    from rich.console import Console

    con = Console(width=80, height=24, record=True, color_system=None, force_terminal=False)
    con.print(render(d, 0.0, 80, 24))
    return con.export_text()


@pytest.mark.parametrize("law_name", ["p+d", "scattering"])
def test_every_place_shows_the_same_labelled_sum(
        law_name: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    run = _drive(law_name, tmp_path)
    want = run["want"]
    assert abs(run["left_out"]) > 1e-3  # V₃'s coupling terms: would show if a place added them
    shown: dict[str, float] = {}
    # the simulator's end figure (what `teleop sim` prints and --json writes as energy_final)
    sc = load_scenario("push-release").with_overrides(duration_s=PUSH_S)
    shown["sim"] = lockstep.run(sc, law_name).energy_final[SHOWN_SUM_KEY]
    shown["monitor"] = run["mon"].shown_now()[SHOWN_SUM_KEY]
    # the dashboard and the station's status, from the sites' telemetry
    d = Dashboard("shown")
    for side in ("local", "remote"):
        d.on_telemetry(side, _telemetry(side, run["tel"][side]), 0.0)
    e = d.energy(0.0)
    assert e is not None
    shown["dash"] = e[SHOWN_SUM_KEY]
    screen = _screen(d)
    assert f"{SHOWN_SUM} {want:.3g} J" in screen and f"{SHOWN_V2} " in screen
    status = status_html(d, 0.0)
    assert f"{SHOWN_SUM} {want:.3g} J" in status and SHOWN_NOTE.split(":")[0] in status.replace(
        "&#x27;", "'")
    # the report and the station's replay, from the sites' recordings
    runs = report_mod.load_runs(sorted(tmp_path.glob("*.mcap")))
    shown["report"] = report_mod.compute_metrics(runs[0])["energy_final"][SHOWN_SUM_KEY]
    series = load_replay(sorted(tmp_path.glob("*.mcap"))).series[SHOWN_SUM_KEY]
    shown["replay"] = float(series[np.isfinite(series)][-1])
    for place, v in shown.items():
        assert v == pytest.approx(want, abs=1e-6), place
    # every label: the sum's name, never a bare V
    seen: list[str] = []
    monkeypatch.setattr(report_mod, "_legend",
                        lambda ax, fs: seen.extend([ax.get_title(),
                                                    *ax.get_legend_handles_labels()[1]]))
    report_mod.write_report(runs, tmp_path / "rep")
    energy_labels = [x for x in seen if "energy" in x or "V" in x]
    assert SHOWN_SUM in energy_labels and any(SHOWN_NOTE in x for x in energy_labels)
    assert "V" not in energy_labels
    titles = [t for t, ss in PLOTS.items() if any(key == SHOWN_SUM_KEY for *_, key in ss)]
    assert len(titles) == 1 and SHOWN_SUM in titles[0]
    for text in (screen, status, *titles, *energy_labels):
        assert not BARE_V.search(text), text


def test_teleop_sim_prints_and_writes_the_labelled_sum(capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    from teleopnet.cli import main

    args = ["sim", "--controller", "p+d", "--scenario", "push-release", "--duration",
            str(SETTLED_S)]
    assert main([*args, "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    ef = m["energy_final"]
    assert set(ef) == {"V1", "V2_without_kappa", "E", SHOWN_SUM_KEY}
    assert ef[SHOWN_SUM_KEY] == pytest.approx(ef["V1"] + ef["V2_without_kappa"], abs=1e-12)
    assert ef[SHOWN_SUM_KEY] < -0.5 and ef["E"] is None
    res = lockstep.run(load_scenario("push-release").with_overrides(duration_s=SETTLED_S),
                       "p+d")
    assert res.energy_final == ef  # the JSON writes the run's own figure
    assert main(args) == 0
    table = capsys.readouterr().out
    row = next(line for line in table.splitlines() if SHOWN_SUM in line)
    assert f"{ef[SHOWN_SUM_KEY]:.4g} J" in row and "κ" in row
    assert not BARE_V.search(table)
