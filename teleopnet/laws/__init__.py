"""The registry of control laws: one module per law, registered by its tutorial name.

``REGISTRY`` holds the built-in laws. :func:`get_law` also resolves ``module:Class`` and the laws
other distributions declare in the ``teleopnet.laws`` entry point group (``registry``;
docs/adding-a-law.md)."""

from __future__ import annotations

from teleopnet.laws import registry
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


registry.set_builtins(REGISTRY)


def get_law(name: str) -> type[Law]:
    """The law ``name`` names: a built-in law, ``module:Class``, or an entry point of the
    ``teleopnet.laws`` group; a one-line ConfigError listing the names otherwise."""
    return registry.resolve(name)


__all__ = ["REGISTRY", "Law", "get_law"]
