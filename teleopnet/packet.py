"""The packet a law half sends to its peer, in memory (the wire format lives in ``wire``).

Every packet carries the sender's clock ``f(t) = t`` (Remark 4), a sequence number, and the
scheme's payload: a few named float vectors of the arm's DOF (``s_plus``, ``s_minus``, ``q``,
``dq``, ``r`` ...). A law declares which names each half sends (``Law.LOCAL_SENDS`` and
``Law.REMOTE_SENDS``), and which of them are scattering waves (``Law.WAVE_FIELDS``): waves get the
loss policy, positions and velocities are simply held.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

Vec = NDArray[np.float64]


class Packet(NamedTuple):
    """One sample sent by a site: ``seq`` counts from 0, ``t_send_s`` is the sender's clock.

    A named tuple (immutable, and cheap to build a thousand times a second)."""

    seq: int
    t_send_s: float
    payload: dict[str, Vec]
