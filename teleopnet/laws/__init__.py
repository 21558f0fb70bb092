"""The registry of control laws: one module per law, registered by its tutorial name."""

from __future__ import annotations

from teleopnet.errors import ConfigError
from teleopnet.laws.adaptive import Adaptive
from teleopnet.laws.adaptive_r_sync import AdaptiveRSync
from teleopnet.laws.adaptive_scattering import AdaptiveScattering
from teleopnet.laws.base import Law
from teleopnet.laws.output_sync import OutputSync
from teleopnet.laws.p_d import Pd
from teleopnet.laws.pd_d import PDd
from teleopnet.laws.r_sync import RSync
from teleopnet.laws.scattering import Scattering
from teleopnet.laws.scattering_matched import ScatteringMatched
from teleopnet.laws.scattering_matched_vtd import ScatteringMatchedVtd
from teleopnet.laws.scattering_symmetric_tracking import ScatteringSymmetricTracking
from teleopnet.laws.scattering_tracking import ScatteringTracking
from teleopnet.laws.scattering_tracking_vtd import ScatteringTrackingVtd
from teleopnet.laws.scattering_vtd import ScatteringVtd

REGISTRY: dict[str, type[Law]] = {
    law.name: law
    for law in (
        Scattering,
        ScatteringMatched,
        ScatteringTracking,
        ScatteringSymmetricTracking,
        ScatteringVtd,
        ScatteringMatchedVtd,
        ScatteringTrackingVtd,
        PDd,
        Pd,
        OutputSync,
        RSync,
        Adaptive,
        AdaptiveRSync,
        AdaptiveScattering,
    )
}


def get_law(name: str) -> type[Law]:
    """The law registered under ``name``, or a one-line error listing the names."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise ConfigError(
            f"unknown controller {name!r}; choose one of: {', '.join(REGISTRY)}"
        ) from None


__all__ = ["REGISTRY", "Law", "get_law"]
