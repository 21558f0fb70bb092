"""One plant tick, without the transport: what ``teleop-plant`` (``sites/plant.py``) runs each
period, and what the tests drive in-process.

:meth:`PlantCore.tick` takes the command samples that arrived since the last tick and returns
the bytes of the next state:

1. each command is validated (``teleopnet.plant.messages.PlantDecoder``; a refused one is
   counted by reason, the first of each reason is kept in :attr:`first_refusal`), the newest
   kept;
2. the torque (``teleopnet.plant.command``): the newest command's, or the hold before the first
   command and when none arrived for ``hold_ticks`` ticks (MuJoCo then compensates gravity);
3. MuJoCo steps one period with it held;
4. the new state is encoded (signed with a key).

Freshness across restarts (signed mode): the plant draws its receiver nonce per run
(:attr:`nonce`, carried in each state) and refuses a command signed over another
(``stale_nonce``: a recorded command stream replayed into a freshly started plant); it signs
its states over :attr:`site_nonce`, the site's receiver nonce, which the loop keeps at the
site's token (``teleopnet.transport.NonceWatch``). :meth:`ready` says whether a state sent now
can be accepted: without a key always, with one once the site's nonce is known.

A command answers a state (``ref``): the *command age* is the plant's seq at the step minus
``ref`` — 0 when the command for the state this tick steps from arrived within the period;
counted per tick in :attr:`ages` (the bench's p50/p99).
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any

import numpy as np

from teleopnet.auth import NO_NONCE, new_nonce
from teleopnet.plant.command import command_torque_floats, hold_torque_floats
from teleopnet.plant.messages import (
    PlantCommandMessage,
    PlantDecoder,
    PlantMessageError,
    StateWriter,
)

if TYPE_CHECKING:
    from teleopnet.auth import Authenticator
    from teleopnet.plant.mujoco_arm import MujocoArm

__all__ = ["AGE_BINS", "PlantCore"]

#: command ages counted one by one up to this many ticks (older: the last bin)
AGE_BINS = 64


class PlantCore:
    """The plant of ``side``'s arm simulated by ``sim`` (module doc)."""

    def __init__(self, sim: MujocoArm, session: str, side: str, epoch: int, *,
                 auth: Authenticator | None = None, hold_ticks: int = 50,
                 hold_damping: float = 2.0, nonce: bytes | None = None) -> None:
        self.sim = sim
        self.session, self.side, self.epoch, self.auth = session, side, epoch, auth
        self.hold_ticks = hold_ticks
        self.hold_damping = hold_damping
        #: this run's receiver nonce (module doc); the commands must be signed over it
        self.nonce = nonce if nonce is not None else new_nonce()
        #: the site's receiver nonce, which the states are signed over (kept by the loop)
        self.site_nonce = NO_NONCE
        self.dec = PlantDecoder(PlantCommandMessage, session, side, sim.n, auth=auth,
                                nonce=self.nonce if auth is not None else None)
        self.ages = array("q", bytes(8 * AGE_BINS))
        self.first_refusal: dict[str, str] = {}
        self.seq = 0  # the seq of the newest state
        self.status = "waiting"
        self.holds = 0
        #: the torque applied over the last step (plain floats: what the state carries)
        self.tau: list[float] = [0.0] * sim.n
        self._writer = StateWriter(session, side, epoch, sim.dt_s)
        self.newest: PlantCommandMessage | None = None
        self._newest_k = 0  # the tick the newest command arrived at
        self._k = 0
        self._hold(True)

    def _hold(self, on: bool) -> None:
        """Enter (``on``) or leave the hold: MuJoCo compensates gravity while it holds."""
        if on and self.status == "running":
            self.holds += 1
        sim = self.sim
        sim.compensate_gravity(on or sim.gravity_compensated)

    def ready(self) -> bool:
        """A state sent now can be accepted: unsigned, or the site's nonce is known."""
        return self.auth is None or self.site_nonce != NO_NONCE

    def state(self) -> bytes:
        """The bytes of the newest state."""
        sim = self.sim
        data = sim.data  # MuJoCo's arrays, read without a copy
        return self._writer.encode(self.seq, data.time, data.qpos, data.qvel, self.tau,
                                   sim.external_torque(), sim.gravity_compensated, self.status,
                                   self.auth, plant_nonce=self.nonce, nonce=self.site_nonce)

    def _receive(self, samples: Iterable[bytes]) -> None:
        dec = self.dec
        for data in samples:
            try:
                cmd = dec.decode(data)
            except PlantMessageError as e:
                self.first_refusal.setdefault(e.reason, str(e))
                continue
            newest = self.newest
            if newest is None or dec.new_epoch or cmd.seq > newest.seq:
                self.newest, self._newest_k = cmd, self._k

    def tick(self, samples: Iterable[bytes]) -> bytes:
        """One period (module doc); the bytes of the new state."""
        self._receive(samples)
        sim, newest = self.sim, self.newest
        data = sim.data
        if newest is not None and self._k - self._newest_k <= self.hold_ticks:
            if self.status != "running":
                self._hold(False)
                self.status = "running"
            age = self.seq - newest.ref
            if age >= 0:
                self.ages[min(age, AGE_BINS - 1)] += 1
            self.tau = command_torque_floats(newest, data.qpos.tolist(), data.qvel.tolist())
        else:
            if self.status == "running":
                self._hold(True)
                self.status = "hold"
            self.tau = hold_torque_floats(data.qvel.tolist(), self.hold_damping)
        sim.step(self.tau)
        self.seq += 1
        self._k += 1
        return self.state()

    def age_summary(self) -> dict[str, Any]:
        """Commands applied and their age in plant ticks (p50, p99, max)."""
        counts = np.frombuffer(self.ages, dtype=np.int64)
        total = int(counts.sum())
        if total == 0:
            return {"commands_applied": 0, "age_p50_ticks": None, "age_p99_ticks": None,
                    "age_max_ticks": None}
        cum = np.cumsum(counts)

        def pct(x: float) -> int:
            return int(np.searchsorted(cum, max(1, int(np.ceil(x * total)))))

        return {"commands_applied": total, "age_p50_ticks": pct(0.5),
                "age_p99_ticks": pct(0.99), "age_max_ticks": int(np.nonzero(counts)[0][-1])}
