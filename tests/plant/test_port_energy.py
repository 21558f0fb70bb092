"""Passivity on the site–plant port: with 5–20 ms of jitter on the site–plant link, effort mode
without TDPA creates energy, with TDPA it creates none, and impedance mode creates none.

In process: both sites of ``push-release`` (pd+d) tick in lockstep with a constant delay, as in
test_free_motion; the remote's arm is a MuJoCo plant (``PlantCore``) reached through
``--plant external``'s pieces (``external_site``, ``plant_tick``, ``PlantClock``'s decoder,
``PlantPort``), every command and state encoded and decoded on the way. Between the remote site
and its plant, each message is delayed by a draw of netem's ``uniform`` model, 12.5 ± 7.5 ms
(5–20 ms each way), at the tick's 1 ms resolution. Reordered messages are refused by the
receivers as older than the newest (``late``), as over Zenoh; the site ticks when a newer state
arrives (the plant keeps time).

The bound. The port's energy is ``E_port = Σ τ_k·q̇_k·Δt`` (into the plant, gravity left out),
``q̇_k`` the velocity of the state the command answers. The compensated arm stores only its
kinetic energy and starts at rest, so for a passive link and plant ``E_port(t) ≥ −KE(0) = 0``
up to the quadrature of the sum: over the period a command is held the true work is
``∫τ_k·q̇ dt`` and the sum takes ``q̇`` at the period's start, an error per tick of at most
``Δt Σ_j |τ_kj|·|q̇_(k+1)j − q̇_kj|``. :func:`rounding_bound` adds it up over the run
(:data:`BOUND_J`, the run's ε): energy is *created* when ``min E_port < −ε``. With the link
on time (age 0, the control case) the run stays above −ε; with jitter and no TDPA it goes
far below; with TDPA the observer's ``E_in − E_out ≥ 0`` per joint holds exactly on the
joints that move, so ``min E_port`` is above minus what it leaves out at rest,
``V_MIN Σ_k Δt_k Σ_j |τ_kj|`` at most (``teleopnet.plant.port``), plus float rounding. In
impedance mode the port's energy is the plant's (``τ_applied·q̇``, the state's ``tau``), with
the same ε; what makes that mode passive is the spring–damper the plant closes without the
link's delay, so there the arm also stays as bounded as on time.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest

from netem.delay import delay_model_from_spec
from teleopnet.envelope import PROCESS_EPOCH
from teleopnet.errors import ConfigError
from teleopnet.plant.core import PlantCore
from teleopnet.plant.external import ExternalArm, external_site, plant_tick
from teleopnet.plant.mujoco_arm import MujocoArm
from teleopnet.plant.port import V_MIN
from teleopnet.rt_site import build_site

TICKS = 4000
SITE_DELAY = 20  # ticks each way between the two sites (test_free_motion's)
JITTER = {"model": "uniform", "delay_s": 0.0125, "jitter_s": 0.0075}  # 5–20 ms each way
ROUNDING_J = 1e-12
KE_FACTOR = 2.0  # a passive run's largest kinetic energy, at most this × the on-time run's


@dataclass
class PortRun:
    """One run's port figures, per remote tick."""

    E_port: np.ndarray  # J, the port's energy (PlantPort.E_port_J)
    E_plant: np.ndarray  # J, the plant-measured energy
    bound: float  # J, the run's quadrature bound ε (module doc)
    rest_bound: float  # J, what the TDPA's observer leaves out at rest, at most (module doc)
    dissipated: float  # J, the TDPA's work
    ke_max: float  # J, the largest kinetic energy of the plant's arm
    stale: int  # remote ticks run on the watchdog

    @property
    def created(self) -> bool:
        return bool(self.E_port.min() < -self.bound)


class FakeLink:
    """PlantClock's view of a PlantLink: the state samples that arrived."""

    def __init__(self) -> None:
        import threading

        self.samples: deque[bytes] = deque()
        self.arrived = threading.Event()


def _flags(mode: str, tdpa: bool) -> SimpleNamespace:
    return SimpleNamespace(plant_mode=mode, plant_stiffness=20.0, plant_damping=2.0,
                           plant_timeout_s=None, plant_tdpa=tdpa)


def rounding_bound(tau: np.ndarray, dq: np.ndarray, hold: np.ndarray) -> float:
    """ε = Σ_k Δt_k Σ_j |τ_kj|·|q̇_(k+1)j − q̇_kj| (module doc)."""
    return float(np.sum(hold[:-1, None] * np.abs(tau[:-1]) * np.abs(np.diff(dq, axis=0))))


def run(mode: str = "effort", tdpa: bool = False, jitter: bool = True,
        seed: int = 7) -> PortRun:
    """``push-release`` with the remote's arm a MuJoCo plant behind a jittery link."""
    _, _, local = build_site("local", "push-release", None, None, None)
    _, _, remote = build_site("remote", "push-release", None, None, None)
    clock = external_site(remote, "s", "remote", None, _flags(mode, tdpa))
    arm = remote.arm
    assert isinstance(arm, ExternalArm) and arm.port is not None
    port = arm.port
    sim = MujocoArm(arm, remote.dt_s)
    sim.set_state(remote.q, remote.dq)
    plant = PlantCore(sim, "s", "remote", PROCESS_EPOCH + 1)
    link = FakeLink()
    clock.link = link  # type: ignore[assignment]
    clock.seen = True
    commands: list[bytes] = []
    arm.put = commands.append
    tick = plant_tick(remote, clock, arm, remote.tick)
    model = delay_model_from_spec(JITTER, "test") if jitter else None
    rng = np.random.default_rng(seed)
    to_plant: list[tuple[int, bytes]] = []  # (arrival tick, bytes)
    to_site: list[tuple[int, bytes]] = [(0, plant.state())]
    to_remote: deque[list] = deque([[]] * SITE_DELAY)
    to_local: deque[list] = deque([[]] * SITE_DELAY)
    pending: list = []  # the local's packets that reached the remote site
    dt = remote.dt_s
    taus, dqs, holds, E_port, E_plant = [], [], [], [], []
    ke_max = 0.0

    def late(k: int) -> int:  # the tick a message sent at tick k arrives at
        return k + (round(model.sample(k * dt, rng) / dt) if model is not None else 0)

    for k in range(TICKS):
        t = k * dt
        to_remote.append([local.tick(t, to_local.popleft())])
        pending.extend(to_remote.popleft())
        for item in [m for m in to_site if m[0] <= k]:  # states that arrived by now
            to_site.remove(item)
            link.samples.append(item[1])
        clock.state = clock._take()
        if clock.state is not None:  # the plant keeps time: a tick per newer state
            to_local.append([tick(t, pending, None)])
            pending = []
            taus.append(remote.tau.copy())
            dqs.append(np.array(clock.state.dq))
            holds.append(port.hold_s)
            E_port.append(port.E_port_J)
            E_plant.append(port.E_plant_J)
        else:
            to_local.append([])
        for c in commands:
            to_plant.append((late(k), c))
        commands.clear()
        arrived = [m for m in to_plant if m[0] <= k]
        for m in arrived:
            to_plant.remove(m)
        to_site.append((late(k) + 1, plant.tick([m[1] for m in arrived])))
        ke_max = max(ke_max, arm.kinetic_energy(sim.q, sim.dq))
    assert plant.dec.stats.rejected_by_reason.keys() <= {"late"}
    tau_port = np.array(taus)
    return PortRun(np.array(E_port), np.array(E_plant),
                   rounding_bound(tau_port, np.array(dqs), np.array(holds)),
                   V_MIN * float(np.sum(np.array(holds)[:, None] * np.abs(tau_port))),
                   port.dissipated_J, ke_max,
                   port.stale_ticks)


@pytest.fixture(scope="module")
def runs() -> dict[str, PortRun]:
    return {"on time": run(jitter=False), "effort": run(), "effort+tdpa": run(tdpa=True),
            "impedance": run("impedance")}


def test_on_time_the_port_creates_no_energy(runs: dict[str, PortRun]) -> None:
    r = runs["on time"]
    assert not r.created, (r.E_port.min(), r.bound)


def test_jitter_in_effort_mode_creates_energy(runs: dict[str, PortRun]) -> None:
    r = runs["effort"]
    assert r.created, (r.E_port.min(), r.bound)


def test_the_tdpa_keeps_the_jittery_port_passive(runs: dict[str, PortRun]) -> None:
    r = runs["effort+tdpa"]
    assert r.E_port.min() >= -r.rest_bound - ROUNDING_J, (r.E_port.min(), r.rest_bound)
    assert not r.created
    assert r.dissipated > 0.0  # it had to act (the run without it creates energy)
    # and the arm still follows the push, bounded (without it: over 100× the on-time energy)
    assert 0.1 * runs["on time"].ke_max < r.ke_max < KE_FACTOR * runs["on time"].ke_max
    assert runs["effort"].ke_max > 10 * KE_FACTOR * runs["on time"].ke_max


def test_impedance_mode_creates_no_energy(runs: dict[str, PortRun]) -> None:
    """The plant closes its spring–damper without the link's delay: the port's energy (the
    plant's) stays above −ε and the arm stays as bounded as on time."""
    r = runs["impedance"]
    assert not r.created, (r.E_port.min(), r.bound)
    assert r.ke_max < KE_FACTOR * runs["on time"].ke_max


def test_tdpa_needs_effort_mode() -> None:
    _, _, remote = build_site("remote", "push-release", None, None, None)
    with pytest.raises(ConfigError, match="--plant-mode effort"):
        external_site(remote, "s", "remote", None, _flags("impedance", True))
