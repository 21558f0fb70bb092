"""Which ``wave_loss`` runs when nobody chooses (issue 13): the real-time sites
(``teleop-local``/``-remote``, hence ``teleop demo``) run ``energy-bounded`` — a real link's jitter
and clumped arrivals are a local Ṫ under which ``zero`` with the constant-delay schemes creates
energy (``tests/test_flapping_energy.py``) — and the lockstep simulator (``teleop sim``, Table 1,
sweeps, the golden figures) keeps ``zero``, the tutorial's sampled ``s(t − T(t))``. An explicit
``[site] wave_loss`` or ``--wave-loss`` wins in both."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid

import pytest

from teleopnet import lockstep
from teleopnet.laws import get_law
from teleopnet.rt_site import build_site
from teleopnet.scenario import load_scenario, parse_scenario
from teleopnet.site import DEFAULT_WAVE_LOSS, REALTIME_WAVE_LOSS, ReceivePolicy

WAVE_SCENARIO = 'name = "w"\ncontroller = "scattering"\n'


def test_the_two_defaults() -> None:
    assert REALTIME_WAVE_LOSS == "energy-bounded"
    assert DEFAULT_WAVE_LOSS == "zero" and ReceivePolicy().wave_loss == "zero"


@pytest.mark.parametrize("scenario", ["push-release", "push-release-vtd", "lossy"])
def test_the_real_time_sites_default_to_energy_bounded(scenario: str) -> None:
    for side in ("local", "remote"):
        sc, _, site = build_site(side, scenario, "scattering", None, None)
        assert site.policy.wave_loss == "energy-bounded", (scenario, side)
        assert sc.wave_loss_source == "real-time default"


@pytest.mark.parametrize("scenario", ["push-release", "push-release-vtd", "lossy"])
def test_the_simulator_keeps_zero(scenario: str) -> None:
    """``teleop sim`` (``cmd_sim``: ``with_site_policy`` without ``realtime``) and the lockstep
    builders that Table 1, the sweeps and the golden tests use."""
    sc = load_scenario(scenario)
    assert sc.wave_loss_source == "default" and sc.policy.wave_loss == "zero"
    sc = sc.with_site_policy(tdpa=False, wave_loss=None)
    law = get_law("scattering")
    arm_l, arm_r = lockstep.load_arms(sc)
    local, remote = lockstep.build_sites(sc.for_dof(arm_l.nq), law,
                                         lockstep.make_gains(law, sc), arm_l, arm_r)
    assert local.policy.wave_loss == remote.policy.wave_loss == "zero"


@pytest.mark.parametrize("explicit", ["zero", "hold", "energy-bounded"])
def test_an_explicit_scenario_value_wins_in_the_real_time_sites(explicit: str, tmp_path: object
                                                                ) -> None:
    from pathlib import Path

    p = Path(str(tmp_path)) / "w.toml"
    p.write_text(WAVE_SCENARIO + f'[site]\nwave_loss = "{explicit}"\n', encoding="utf-8")
    sc, _, site = build_site("local", str(p), None, None, None)
    assert site.policy.wave_loss == explicit and sc.wave_loss_source == "scenario"
    sim = parse_scenario(p.read_text(encoding="utf-8")).with_site_policy()
    assert sim.policy.wave_loss == explicit


@pytest.mark.parametrize("flag", ["zero", "hold", "energy-bounded"])
def test_the_flag_wins_everywhere(flag: str) -> None:
    sc, _, site = build_site("remote", "push-release", "scattering", None, None, wave_loss=flag)
    assert site.policy.wave_loss == flag and sc.wave_loss_source == "flag"
    sim = load_scenario("push-release").with_site_policy(wave_loss=flag)
    assert sim.policy.wave_loss == flag and sim.wave_loss_source == "flag"
    sc2 = parse_scenario(WAVE_SCENARIO + '[site]\nwave_loss = "hold"\n')
    assert sc2.with_site_policy(wave_loss=flag, realtime=True).policy.wave_loss == flag


def test_tdpa_alone_keeps_the_default_of_each_kind() -> None:
    sc = load_scenario("push-release")
    assert sc.with_site_policy(tdpa=True).policy.wave_loss == "zero"
    rt = sc.with_site_policy(tdpa=True, realtime=True)
    assert rt.policy.wave_loss == "energy-bounded" and rt.policy.tdpa


@pytest.mark.integration
def test_a_site_says_which_wave_loss_it_runs() -> None:
    """The banner (stderr, only when the real-time default applies to a wave law) and the exit
    summary's ``wave_loss`` / ``wave_loss_source``."""
    session = f"wl-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    out = subprocess.run(
        [sys.executable, "-m", "sites.local", "--session", session, "--controller", "scattering",
         "--duration", "0.3", "--telemetry-hz", "0"],
        capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.splitlines()[-1])
    assert summary["wave_loss"] == "energy-bounded"
    assert summary["wave_loss_source"] == "real-time default"
    banner = [ln for ln in out.stderr.splitlines() if "wave_loss energy-bounded" in ln]
    assert len(banner) == 1 and "real-time sites' default" in banner[0], out.stderr
