"""What a plant applies: the torque of the newest command, or its safe hold.

- *impedance* (the site sends ``q_d, q̇_d, K, B, τ_ff``): the plant closes the joint
  spring–damper ``τ = K(q_d − q) + B(q̇_d − q̇) + τ_ff`` at its own rate, on its own fresh state.
  With ``K, B ≥ 0`` the spring–damper is passive with respect to the reference (storage
  ``½ (q_d − q)ᵀ K (q_d − q)``), so what the site–plant link delays is the reference and the
  feed-forward, not the stiffness itself;
- *effort* (``τ`` only): the plant applies ``τ`` as sent, held until a newer command; the link's
  delay then sits inside the site's loop (the project's TDPA, ``teleopnet.tdpa``, is the answer
  there);
- *hold*: when commands stop for the hold timeout (or before the first one) the plant damps the
  arm to rest, ``τ = −B_hold q̇``, with its gravity compensated by the plant itself (a robot
  that drops when its network goes is not in a safe state). Passive: it only dissipates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from teleopnet.arm import Vec
    from teleopnet.plant.messages import PlantCommandMessage

__all__ = ["command_torque", "command_torque_floats", "hold_torque_floats"]


def command_torque_floats(cmd: PlantCommandMessage, q: list[float], dq: list[float]
                          ) -> list[float]:
    """The joint torque of ``cmd`` at the plant's state ``(q, q̇)`` (module doc), on plain
    lists: the plant's per-tick path (a handful of joints, no array temporaries)."""
    if cmd.mode == "impedance":
        return [t + k * (qd - x) + b * (vd - v) for t, k, qd, x, b, vd, v in
                zip(cmd.tau, cmd.K, cmd.q_d, q, cmd.B, cmd.dq_d, dq, strict=True)]
    return list(cmd.tau)


def command_torque(cmd: PlantCommandMessage, q: Vec, dq: Vec) -> Vec:
    """:func:`command_torque_floats` on arrays (the ROS 2 plant bridge's form)."""
    return np.array(command_torque_floats(cmd, q.tolist(), dq.tolist()), dtype=np.float64)


def hold_torque_floats(dq: list[float], damping: float) -> list[float]:
    """The hold's damping ``−B_hold q̇`` (gravity is compensated beside it, module doc)."""
    d = -damping
    return [d * v for v in dq]
