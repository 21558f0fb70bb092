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

__all__ = ["command_torque", "hold_torque"]


def command_torque(cmd: PlantCommandMessage, q: Vec, dq: Vec) -> Vec:
    """The joint torque of ``cmd`` at the plant's state ``(q, q̇)`` (module doc)."""
    tau = np.array(cmd.tau, dtype=np.float64)
    if cmd.mode == "impedance":
        tau += np.array(cmd.K) * (np.array(cmd.q_d) - q)
        tau += np.array(cmd.B) * (np.array(cmd.dq_d) - dq)
    return tau


def hold_torque(dq: Vec, damping: float) -> Vec:
    """The hold's damping ``−B_hold q̇`` (gravity is compensated beside it, module doc)."""
    return -damping * dq
