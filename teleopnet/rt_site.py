"""One side's :class:`~teleopnet.site.Site` as a real-time site process runs it (``teleop-local``,
``teleop-remote``; also the tests and benchmarks that need the same object)."""

from __future__ import annotations

from typing import Any

__all__ = ["build_site"]


def build_site(side: str, scenario: str, controller: str | None, arm_spec: str | None,
               rate_hz: float | None, *, tdpa: bool = False, wave_loss: str | None = None
               ) -> tuple[Any, Any, Any]:
    """(scenario, law, Site) of one side, as ``lockstep.build_sites`` builds them. The safety
    layer is always on here (``SafetyConfig()`` defaults when the scenario has no [safety]:
    watchdog = the delay bound + 100 ms), and a scenario without ``[site] wave_loss`` runs
    ``energy-bounded`` (``site.REALTIME_WAVE_LOSS``; the simulator's default is ``zero``)."""
    from dataclasses import replace

    from teleopnet import lockstep
    from teleopnet.arm import Arm
    from teleopnet.laws import get_law
    from teleopnet.safety import SafetyConfig
    from teleopnet.scenario import load_scenario

    sc = load_scenario(scenario)
    if sc.safety is None:
        sc = replace(sc, safety=SafetyConfig())
    sc = sc.with_site_policy(tdpa=tdpa, wave_loss=wave_loss, realtime=True)
    if arm_spec:
        sc = sc.with_overrides(**{f"arm_{side}": arm_spec})
    if rate_hz is not None:
        sc = sc.with_overrides(rate_hz=rate_hz)
    law = get_law(controller or sc.controller)
    gains = lockstep.make_gains(law, sc)
    arm = Arm.load(sc.arm_local if side == "local" else sc.arm_remote)
    sc = sc.for_dof(arm.nq)
    site = lockstep.build_site(sc, law, gains, side, arm)
    return sc, law, site
