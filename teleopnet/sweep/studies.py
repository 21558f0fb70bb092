"""The shipped studies: each is one ``teleop sweep --study NAME --out DIR``.

Grid sizes are chosen so that each runs in a few minutes on two cores (docs/sweeps.md gives the
measured wall times). A study's duration lets the free motion after the release hold 8 periods
of the slowest oscillation it is about (the outcome's run-length rule,
:mod:`teleopnet.sweep.outcome`): 20 s for delays up to 0.5 s on planar2, 48 s for the heavy
arms' ≈ 5.7-s mode. A study fixes the scenario, controllers, axes, duration and seed;
``--jobs`` / ``--dask`` / ``--out`` / ``--format`` stay the user's.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["STUDIES", "Study"]


@dataclass(frozen=True)
class Study:
    name: str
    title: str
    what: str
    scenario: str
    controllers: tuple[str, ...]
    grids: tuple[str, ...]
    duration_s: float
    metrics: tuple[str, ...] = ()


STUDIES: dict[str, Study] = {s.name: s for s in (
    Study(
        "pd-boundary", "P+d and PD+d on planar2",
        "measured stability boundary in (B = B_l = B_r, constant delay T each way) against "
        "the printed and the proof-supported condition of Props. 10 and 12",
        "push-release", ("p+d", "pd+d"),
        ("B=0.1:10:15:log", "delay_s=0.02:0.5:13"), 20.0),
    Study(
        "vtd-energy", "Scattering: constant-delay vs γ-scaled waves",
        "minimum channel energy over the delay sinusoid's amplitude × frequency (mean 0.1 s): "
        "where the constant-delay scheme starts creating energy, and that the γ scheme does not",
        "push-release-vtd", ("scattering", "scattering-vtd"),
        ("delay_amplitude_s=0:0.09:10", "delay_freq_hz=0.1:1.5:8"), 6.0,
        ("channel_energy_min",)),
    Study(
        "loss", "Lost waves: zero, hold, energy-bounded, hold + TDPA",
        "minimum channel energy and RMS tracking error over the loss rate × mean burst "
        "(Gilbert–Elliott, both ways) for each handling of a lost wave, on lossy's variable "
        "delay with the tracking scattering scheme for variable delays",
        "lossy", ("scattering-tracking-vtd",),
        ("loss_rate=0:0.15:4", "loss_burst=1:16:5:log",
         "wave_loss=zero,hold,energy-bounded,hold+tdpa"), 6.0,
        ("channel_energy_min", "rms_position_error")),
    Study(
        "inertia", "P+d and PD+d on light and heavy arms",
        "measured stability boundary in (B = B_l = B_r, constant delay T each way) on planar2, "
        "planar2 with its inertia × 10 and × 50, and sample6, against the printed and the "
        "proof-supported condition of Props. 10 and 12 and the 1-DOF difference mode's "
        "boundary; 48-s runs, so that the free motion holds 8 periods of a heavy arm's slowest "
        "oscillation (≈ 5.6 s)",
        "push-release", ("p+d", "pd+d"),
        ("arm=planar2,planar2*10,planar2*50,sample6", "B=0.3:3.3:9:log",
         "delay_s=0.05:0.3:6"), 48.0),
)}
