"""Time-domain passivity approach (TDPA): a passivity observer and controller at each site.

After Hannaford & Ryu (2002) and its two-port, delayed form (Ryu, Artigas & Preusche 2010, the
"time-domain passivity network"). The two-port observed is everything between the two arms: both
controller halves and the network. With the sign convention of eq. (1) (the local torque is
subtracted from the local arm, the remote torque added to the remote arm) the power flowing *into*
the two-port is, per joint ``j``::

    P_l,j = τ_l,j q̇_l,j        (local port)
    P_r,j = −τ_r,j q̇_r,j       (remote port)

Passivity observer (PO), per site and joint: the energy that entered at this port,
``E_in = Σ max(P, 0) dt``, and the energy that left, ``E_out = Σ max(−P, 0) dt``. Each site sends
its ``E_in`` vector in every packet (payload field :data:`FIELD`, a law's payload plus one vector);
the peer's newest value ``E_in^peer(t − T)`` is the energy that had entered at the other port a
delay ago — a lower bound of what has entered by now.

Passivity controller (PC): before a torque is applied, if this tick's output would make
``E_out > E_in^peer``, a damping ``α q̇`` is added (in the direction that absorbs power) with
``α = W / (q̇² dt)``, ``W`` the excess, so that the output energy equals the bound exactly. Then
``E_out,l ≤ E_in,r`` and ``E_out,r ≤ E_in,l`` at all times, so the observed energy of the whole
two-port ``E_obs = Σ(E_in − E_out)`` over both sides never goes negative: the channel creates
no energy whatever the delay, its variation, loss or the law's gains. The PC adds only the
damping needed (zero while the law is passive by itself); its work is ``dissipated_J``.

Selectable on any scheme: ``[site] tdpa = true`` in a scenario or ``--tdpa`` on both sites.
"""

from __future__ import annotations

import numpy as np

from teleopnet.packet import Vec

__all__ = ["FIELD", "PassivityController"]

#: payload field carrying a site's ``E_in`` vector (J per joint)
FIELD = "tdpa_E"


class PassivityController:
    """PO + PC of one site (explicit state; ``step`` is the whole per-tick work). Per joint in
    plain floats: a handful of operations per joint and no temporary arrays on the 1 kHz path."""

    __slots__ = ("_ein", "_eout", "active_ticks", "dissipated_J", "dt_s", "n", "sign")

    def __init__(self, side: str, n: int, dt_s: float) -> None:
        self.n = n
        self.dt_s = dt_s
        self.sign = 1.0 if side == "local" else -1.0  # power into the two-port = sign·τ·q̇
        self._ein = [0.0] * n
        self._eout = [0.0] * n
        self.dissipated_J = 0.0
        self.active_ticks = 0

    @property
    def E_in(self) -> Vec:
        """Energy that entered the two-port at this port, per joint (J)."""
        return np.array(self._ein)

    @property
    def E_out(self) -> Vec:
        """Energy that left the two-port at this port, per joint (J)."""
        return np.array(self._eout)

    def reset(self) -> None:
        """A new peer (it restarted): both observers start over."""
        self._ein = [0.0] * self.n
        self._eout = [0.0] * self.n

    def step(self, tau: Vec, dq: Vec, E_in_peer: Vec) -> Vec:
        """The torque to apply instead of ``tau`` (the same array when the PC is idle)."""
        dt, sg = self.dt_s, self.sign
        t, v, peer = tau.tolist(), dq.tolist(), E_in_peer.tolist()
        ein, eout = self._ein, self._eout
        changed = False
        for j in range(self.n):
            P = sg * t[j] * v[j]  # power into the two-port at this joint
            if P < 0.0:
                out = -P * dt  # what this tick would release
                excess = eout[j] + out - peer[j]
                d2 = v[j] * v[j] * dt
                if excess > 0.0 and d2 > 0.0:
                    red = excess if excess < out else out
                    t[j] += sg * (red / d2) * v[j]  # α q̇ with α = W/(q̇² dt) ≥ 0: a damping
                    P = sg * t[j] * v[j]
                    self.dissipated_J += red
                    changed = True
            if P >= 0.0:
                ein[j] += P * dt
            else:
                eout[j] -= P * dt
        if not changed:
            return tau
        self.active_ticks += 1
        return np.array(t)

    def observed_J(self) -> float:
        """This port's share of the observed energy: ``Σ(E_in − E_out)``."""
        return float(sum(self._ein, 0.0) - sum(self._eout, 0.0))  # (a float start: mypyc)
