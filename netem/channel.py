"""One direction of an impaired channel: loss, delay, duplication, FIFO or arrival order.

:class:`Direction` is pure logic (no threads, no clocks): the lockstep simulator calls it with
simulated time and the real proxy with its monotonic clock. For a packet sent at ``t_send_s``
that reached the impairment point at ``t_arrive_s`` it draws, from one PCG64 generator seeded
per direction and always in this order:

1. loss (``loss.lost``), and if the packet survives
2. its delay ``d = delay.sample(t_send_s)``: due at ``t_arrive_s + d``,
3. duplication (one uniform draw, only when ``duplicate_p > 0``), and for a duplicate
4. the copy's own delay, drawn like the original's.

``order = "fifo"`` never reorders: a packet is released at ``max(its due time, the previous
release)``. ``order = "arrival"`` releases each packet at its own due time, so large jitter
reorders packets. The same spec and seed give the same release times.

Spec of one direction (a table)::

    delay = {model = "uniform", delay_s = 0.05, jitter_s = 0.01}   # default: constant 0
    loss = {model = "bernoulli", p = 0.01}                          # default: none
    duplicate_p = 0.0
    order = "fifo"                                                  # or "arrival"

The table's schema (keys, bounds, defaults) is :class:`netem.spec.DirectionTable`.
"""

from __future__ import annotations

import heapq
import math
from array import array
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar

import numpy as np
from mypy_extensions import mypyc_attr
from numpy.typing import NDArray

from netem.delay import ConstantDelay, DelayModel, delay_model_from_table
from netem.loss import LossModel, NoLoss, loss_model_from_table
from netem.spec import DirectionTable
from teleopnet.config import decode
from teleopnet.errors import ConfigError

__all__ = ["ORDERS", "Direction", "DirectionSpec", "DirectionStats", "GroundTruth"]

T = TypeVar("T")
Order = Literal["fifo", "arrival"]
ORDERS: tuple[str, ...] = ("fifo", "arrival")


@mypyc_attr(native_class=False)  # a plain Python class (see native.py)
@dataclass(frozen=True)
class DirectionSpec:
    """What one direction does to its packets. See the module doc for the spec table."""

    delay: DelayModel = field(default_factory=lambda: ConstantDelay(0.0))
    loss: LossModel = field(default_factory=NoLoss)
    duplicate_p: float = 0.0
    order: Order = "fifo"

    def __post_init__(self) -> None:
        if not isinstance(self.delay, DelayModel):
            raise ConfigError(f"DirectionSpec.delay = {self.delay!r}: must be a DelayModel")
        if not isinstance(self.loss, LossModel):
            raise ConfigError(f"DirectionSpec.loss = {self.loss!r}: must be a LossModel")
        # duplicate_p and order against the table's bounds (delay and loss are models here)
        decode(DirectionTable, {"duplicate_p": self.duplicate_p, "order": self.order},
               "DirectionSpec")

    @staticmethod
    def from_spec(
        spec: Mapping[str, Any], where: str, base_dir: Path | None = None
    ) -> DirectionSpec:
        """Parse ``{"delay": {...}, "loss": {...}, "duplicate_p": 0.0, "order": "fifo"}``.

        A missing ``delay`` is constant 0, a missing ``loss`` is none. ``where`` prefixes every
        error (``channel.local_to_remote``); ``base_dir`` is where relative trace files are.
        """
        t = decode(DirectionTable, spec, where)
        return DirectionSpec(delay_model_from_table(t.delay, f"{where}.delay", base_dir),
                             loss_model_from_table(t.loss, f"{where}.loss"),
                             t.duplicate_p, t.order)


@mypyc_attr(native_class=False)  # a plain Python class (see native.py)
@dataclass(frozen=True)
class GroundTruth:
    """Per submitted packet (index = submission order), as numpy arrays of one length."""

    index: NDArray[np.int64]
    t_send: NDArray[np.float64]
    t_arrive: NDArray[np.float64]
    #: the drawn delay of the (first) copy; nan if dropped
    delay: NDArray[np.float64]
    #: release time of the (first) copy; nan if dropped. ``release - t_send`` is the one-way
    #: delay the packet saw (in FIFO it includes waiting for earlier packets)
    release: NDArray[np.float64]
    #: release time of the duplicate; nan if not duplicated
    release_dup: NDArray[np.float64]
    dropped: NDArray[np.bool_]
    duplicated: NDArray[np.bool_]


class DirectionStats:
    """Counters and the per-packet ground truth of one :class:`Direction`."""

    __slots__ = (
        "_delay", "_dropped", "_dup", "_release", "_release_dup", "_t_arrive", "_t_send",
        "delivered", "dropped", "duplicated", "record", "sent",
    )

    def __init__(self, record: bool = True) -> None:
        self.record = record
        self.sent = 0
        self.dropped = 0
        self.duplicated = 0
        self.delivered = 0  # items popped by pop_due (duplicates count twice)
        self._t_send = array("d")
        self._t_arrive = array("d")
        self._delay = array("d")
        self._release = array("d")
        self._release_dup = array("d")
        self._dropped = array("b")
        self._dup = array("b")

    @property
    def pending(self) -> int:
        """Copies scheduled but not yet popped."""
        return self.sent - self.dropped + self.duplicated - self.delivered

    def ground_truth(self) -> GroundTruth:
        """Copies of the recorded arrays (empty when recording is off)."""
        n = len(self._t_send)
        return GroundTruth(
            index=np.arange(n, dtype=np.int64),
            t_send=np.array(self._t_send, dtype=np.float64),
            t_arrive=np.array(self._t_arrive, dtype=np.float64),
            delay=np.array(self._delay, dtype=np.float64),
            release=np.array(self._release, dtype=np.float64),
            release_dup=np.array(self._release_dup, dtype=np.float64),
            dropped=np.array(self._dropped, dtype=np.bool_),
            duplicated=np.array(self._dup, dtype=np.bool_),
        )

    def __repr__(self) -> str:
        return (f"DirectionStats(sent={self.sent}, dropped={self.dropped}, "
                f"duplicated={self.duplicated}, delivered={self.delivered})")


_NAN = math.nan


class Direction(Generic[T]):
    """Impairs one direction. Pure logic: no threads, no clocks. Deterministic for a seed.

    Not thread-safe: a caller that submits and pops from different threads holds a lock.
    ``record_ground_truth=False`` keeps only the counters (for long runs of the real proxy).
    """

    def __init__(self, spec: DirectionSpec, seed: int, *, record_ground_truth: bool = True
                 ) -> None:
        self.spec = spec
        self.seed = seed
        self._rng = np.random.Generator(np.random.PCG64(seed))
        self._delay = spec.delay
        self._loss = spec.loss.clone()  # a stateful model (Gilbert–Elliott) is ours alone
        self._dup_p = spec.duplicate_p
        self._fifo = spec.order == "fifo"
        self._heap: list[tuple[float, int, T]] = []
        self._counter = 0
        self._last_release = -math.inf
        self.stats = DirectionStats(record_ground_truth)

    def submit(self, item: T, t_send_s: float, t_arrive_s: float | None = None) -> list[float]:
        """Decide the fate of one packet sent at ``t_send_s`` (sender clock) that reached the
        impairment point at ``t_arrive_s`` (default ``t_send_s``). Returns its release times:
        ``[]`` if lost, two if duplicated. Call in send order."""
        st = self.stats
        st.sent += 1
        t_arr = t_send_s if t_arrive_s is None else t_arrive_s
        rng = self._rng
        if self._loss.lost(rng):
            st.dropped += 1
            if st.record:
                st._t_send.append(t_send_s)
                st._t_arrive.append(t_arr)
                st._delay.append(_NAN)
                st._release.append(_NAN)
                st._release_dup.append(_NAN)
                st._dropped.append(1)
                st._dup.append(0)
            return []
        d = self._delay.sample(t_send_s, rng)
        release = t_arr + d
        if self._fifo and release < self._last_release:
            release = self._last_release
        self._last_release = max(self._last_release, release)
        heap = self._heap
        heapq.heappush(heap, (release, self._counter, item))
        self._counter += 1
        out = [release]
        release_dup = _NAN
        duplicated = self._dup_p > 0.0 and rng.random() < self._dup_p
        if duplicated:
            st.duplicated += 1
            release_dup = t_arr + self._delay.sample(t_send_s, rng)
            if self._fifo and release_dup < self._last_release:
                release_dup = self._last_release
            self._last_release = max(self._last_release, release_dup)
            heapq.heappush(heap, (release_dup, self._counter, item))
            self._counter += 1
            out.append(release_dup)
        if st.record:
            st._t_send.append(t_send_s)
            st._t_arrive.append(t_arr)
            st._delay.append(d)
            st._release.append(release)
            st._release_dup.append(release_dup)
            st._dropped.append(0)
            st._dup.append(1 if duplicated else 0)
        return out

    def pop_due(self, t_now_s: float) -> list[T]:
        """All items whose release time is <= ``t_now_s``, in release order (ties in submit
        order)."""
        heap = self._heap
        if not heap or heap[0][0] > t_now_s:
            return []
        out: list[T] = []
        pop = heapq.heappop
        while heap and heap[0][0] <= t_now_s:
            out.append(pop(heap)[2])
        self.stats.delivered += len(out)
        return out

    def next_due_s(self) -> float | None:
        """The earliest pending release time, or None when nothing is pending."""
        return self._heap[0][0] if self._heap else None

    def __len__(self) -> int:
        """Copies scheduled and not yet popped."""
        return len(self._heap)
