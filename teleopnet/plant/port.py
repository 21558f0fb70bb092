"""The energy on the site–plant port, and the TDPA on it in effort mode.

The port is where the site's torque meets the plant's motion, across the site–plant link (its
own delay and jitter). Its power, with energy *into the plant* positive, is ``τ·q̇``, gravity
compensation left out: the torque is the one beyond ``g(q)`` (the site's A2 term, or the
plant's own compensation), so the storage of the compensated arm is its kinetic energy alone
and a passive plant can give back at most what it holds.

- *Effort* (the site sends ``τ``, the plant returns ``q, q̇``): :meth:`PlantPort.command`
  measures at the site ``E_port = Σ τ_sent · q̇_returned · Δt``, the returned ``q̇`` that of
  the state the command answers and ``Δt`` the site's time between its ticks (the period while
  every state arrives in order; more when the link drops or reorders states, and the plant
  then holds each command longer). Across a delayed link the
  link and the plant together are not passive: a delayed damper, for one, is measured taking
  energy out every tick while the arm gains it. With ``--plant-tdpa`` the passivity observer and
  controller of :mod:`teleopnet.tdpa` run on this one-port (Hannaford & Ryu's one-port form,
  joint by joint as the project's two-port TDPA: the energy that left through the port at a
  joint may not exceed the energy that entered it there, so ``E_port ≥ 0`` up to the part
  below and the link–plant one-port stays passive); the controller adds to ``τ`` the damping
  ``α q̇`` (``α ≥ 0``) only on the ticks it must, and its work is ``dissipated_J``. Joint by
  joint is conservative: the arm's inertia moves energy between its joints, so the controller
  also damps some plain motion of an arm on time. Observed as one port (the speed ``‖q̇‖`` and
  the effort along it) it stays idle on time, but it then bounds only what the site takes out,
  not what the delayed link pumps into the arm, and a jittery link drives the arm unstable
  through it; the joint-wise form keeps it bounded (``tests/plant/test_port_energy.py``). A
  joint at rest (``|q̇| ≤`` :data:`V_MIN`) is left out of the observer: there ``q̇`` is
  rounding noise of either sign, and with no energy in yet the controller would cancel every
  torque whose noise points the other way, so the arm would never start. What it leaves out is
  at most ``V_MIN·|τ|·Δt`` per joint and tick (``E_port`` counts it, the observer does not):
  1e-6 J per second of rest at 1 N·m. A plant-side controller (the link's other port) would
  make the whole link passive; the plant messages do not carry what it needs yet.
- *Impedance* (the plant closes ``K(q_d − q) + B(q̇_d − q̇) + τ_ff`` at its own rate): the port
  energy is the plant's, :meth:`PlantPort.state` from each fresh state: ``τ_applied`` (the
  state's ``tau``, less the ``g`` the site put in the command it answers when the plant does not
  compensate gravity) times the mean of the state's and the previous state's ``q̇``, times the
  plant time between them. It integrates the states the site receives: exact up to quadrature
  while each arrives, approximate when the link drops or reorders them (a state carries only
  its last period's torque). The spring–damper is closed without the link's delay, so no
  controller is needed (``teleopnet.plant.command``).

Both modes also keep :attr:`PlantPort.E_plant_J`, the plant-measured energy (in effort mode
beside the site's measure: with every state arriving in order the two agree to the quadrature
of their sums). The per-tick work is a few small-vector operations (the 1 kHz path); the
telemetry reads the numbers in :meth:`snapshot`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from teleopnet.tdpa import PassivityController

if TYPE_CHECKING:
    from teleopnet.arm import Vec
    from teleopnet.plant.messages import PlantStateMessage

__all__ = ["PlantPort", "PortSnapshot"]

#: rad/s: a joint slower than this is at rest for the passivity observer (module doc)
V_MIN = 1e-6

#: what :meth:`PlantPort.snapshot` returns: mode, tdpa, status, E_port_J, E_plant_J,
#: dissipated_J, active_ticks, stale_ticks
PortSnapshot = tuple[str, bool, str, float, float, float, int, int]


class PlantPort:
    """The site–plant port of one site (module doc). ``mode``: ``effort`` or ``impedance``;
    ``tdpa``: run the passivity controller (effort mode only)."""

    __slots__ = (
        "E_plant_J",
        "_E_port_J",
        "_dq_prev",
        "_seq_prev",
        "_t_prev",
        "dt_s",
        "g_sent",
        "hold_s",
        "mode",
        "n",
        "pc",
        "stale_ticks",
        "status",
    )

    def __init__(self, n: int, dt_s: float, mode: str, tdpa: bool = False) -> None:
        if tdpa and mode != "effort":
            raise ValueError("the plant port's TDPA runs in effort mode only")
        self.n, self.dt_s, self.mode = n, dt_s, mode
        #: PO + PC on the port; side "local": the power observed is +τ·q̇ (into the plant)
        self.pc = PassivityController("local", n, dt_s) if tdpa else None
        self._E_port_J = 0.0
        self.E_plant_J = 0.0
        #: the g(q) the newest command carries (0 when the plant compensates gravity)
        self.g_sent: Vec = np.zeros(n)
        self._dq_prev: Vec | None = None
        self._seq_prev = -1
        #: the time a command is in effect, s: the site's time between its last two ticks (the
        #: period while every state arrives in order; the plant holds a command until the next)
        self.hold_s = dt_s
        self._t_prev: float | None = None
        self.status = ""
        self.stale_ticks = 0

    @property
    def E_port_J(self) -> float:
        """The port's energy (module doc): effort the site's measure, impedance the plant's."""
        return self._E_port_J if self.mode == "effort" else self.E_plant_J

    @property
    def dissipated_J(self) -> float:
        return self.pc.dissipated_J if self.pc is not None else 0.0

    def command(self, tau_port: Vec, dq: Vec) -> Vec:
        """Effort: the port torque to send for ``tau_port`` (gravity left out) at the returned
        ``q̇``: the PC's output with TDPA, else ``tau_port`` itself; its energy is counted over
        :attr:`hold_s`."""
        pc, dt = self.pc, self.hold_s
        if pc is not None:
            pc.dt_s = dt
            # the observer sees the joints that move (module doc: at rest it would block)
            moving = np.where(np.abs(dq) > V_MIN, dq, 0.0)
            tau_port = pc.step(tau_port, moving, pc.E_in)  # E_out ≤ E_in per joint
        self._E_port_J += dt * float(np.dot(tau_port, dq))
        return tau_port

    def tick(self, t_s: float) -> None:
        """A site tick at ``t_s`` (its clock): :attr:`hold_s` becomes the time since the
        previous one, the time the previous command was in effect."""
        last = self._t_prev
        if last is not None and t_s > last:
            self.hold_s = t_s - last
        self._t_prev = t_s

    def state(self, st: PlantStateMessage) -> None:
        """A fresh state: the plant-measured energy of the step that ended at it (module doc).
        Call it before the tick's command replaces :attr:`g_sent`."""
        self.status = st.status
        dq = np.array(st.dq)
        prev, gap = self._dq_prev, st.seq - self._seq_prev
        if prev is not None and 0 < gap:  # (a restarted plant's seq starts over: skipped)
            tau = np.array(st.tau) - self.g_sent
            self.E_plant_J += gap * st.dt * 0.5 * float(np.dot(tau, prev + dq))
        self._dq_prev, self._seq_prev = dq, st.seq

    def snapshot(self) -> PortSnapshot:
        """The numbers the telemetry publishes (on the loop: a tuple, no formatting)."""
        pc = self.pc
        return (self.mode, pc is not None, self.status, self.E_port_J, self.E_plant_J,
                self.dissipated_J, pc.active_ticks if pc is not None else 0, self.stale_ticks)
