"""The local site's operator link: the set-point subscriber drained by the loop, and the feedback
publisher thread.

Loop side (two calls per tick, both O(1) when nothing arrived):

- :meth:`OperatorLink.poll` before ``site.tick``: drain the ring-buffered subscriber on
  ``setpoint_key`` with ``try_recv`` (never blocks), decode every sample with the
  :class:`~teleopnet.operator.messages.SetpointDecoder` (signed with ``--key-file``; a rejected
  one is counted by reason, the first of each reason reported once on stderr, and never
  applied) and offer the newest accepted one to the hand, stamped with the tick's time;
- :meth:`OperatorLink.after_tick` after it: every ``every`` ticks (twice the feedback rate)
  replace one reference, :attr:`OperatorLink.latest`, with a tuple of the numbers the feedback
  needs (the arrays are the site's and the hand's own, never written in place afterwards).

Thread side: at ``feedback_hz`` (125 by default: ≥ 100 Hz with a margin for a loaded machine),
each time in the loop's idle gap right after a tick (:mod:`teleopnet.loop_gap`), a
background thread takes ``latest``, computes the end-effector position (and, in joint mode, the
least-squares end-effector force ``(Jᵀ)⁺ τ_h``) with its own Pinocchio data, encodes one
:class:`~teleopnet.operator.messages.Feedback` and puts it on ``feedback_key``
(``OPERATOR_QOS``: dropped, never queued). Nothing of this runs on the 1 kHz thread.
"""

from __future__ import annotations

import sys
import threading
from typing import TYPE_CHECKING, Any

import numpy as np
import zenoh

from teleopnet.arm import Arm
from teleopnet.loop_gap import LoopClock, LoopGap
from teleopnet.operator.messages import (
    Feedback,
    OperatorMessageError,
    SetpointDecoder,
    encode_feedback,
)
from teleopnet.transport import (
    OPERATOR_QOS,
    TransportError,
    close_quietly,
    feedback_key,
    setpoint_key,
)
from teleopnet.wire import PROCESS_EPOCH

if TYPE_CHECKING:
    from teleopnet.auth import Authenticator
    from teleopnet.operator.hand import OperatorHand
    from teleopnet.site import Site

__all__ = ["FEEDBACK_HZ", "OperatorLink"]

FEEDBACK_HZ = 125.0
RING = 8  # set-points kept between two ticks: only the newest is used
_ZERO3 = (0.0, 0.0, 0.0)


class OperatorLink:
    """Set-points in, feedback out, for the local site's :class:`OperatorHand` (module doc).
    Build it, :meth:`start` it, call :meth:`poll`/:meth:`after_tick` in the loop, :meth:`close`
    it."""

    def __init__(self, zs: zenoh.Session, session: str, site: Site, hand: OperatorHand, *,
                 auth: Authenticator | None = None, prog: str = "teleop-local",
                 feedback_hz: float = FEEDBACK_HZ, clock: LoopClock | None = None,
                 nonce: bytes | None = None) -> None:
        self.session = session
        self.site = site
        self.hand = hand
        self.auth = auth
        self.prog = prog
        self.setpoint_key = setpoint_key(session)
        self.feedback_key = feedback_key(session)
        # signed set-points must be signed over this run's receiver nonce (``nonce``)
        self.dec = SetpointDecoder(session, hand.n, auth, nonce=nonce)
        self.feedback_hz = feedback_hz
        # the thread's wakes in the loop's idle gap (``teleopnet.loop_gap``; the site's clock)
        self.gap = LoopGap(clock, 1.0 / feedback_hz)
        self.every = max(1, round(1.0 / (site.dt_s * 2.0 * feedback_hz)))
        self.latest: tuple[Any, ...] | None = None
        self.sent = 0
        self.put_errors = 0
        self._k = 0
        arm = site.arm
        # the thread's own Pinocchio data: the loop's Arm is not shared across threads
        self._arm = Arm(arm.name, arm.model, arm.model.frames[arm.ee_frame_id].name)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.sub: Any = None
        self.pub: Any = None
        try:
            self.sub = zs.declare_subscriber(self.setpoint_key, zenoh.handlers.RingChannel(RING))
            self.pub = zs.declare_publisher(self.feedback_key, **OPERATOR_QOS)
        except zenoh.ZError as e:
            self.close()
            raise TransportError(f"cannot declare {self.setpoint_key} / {self.feedback_key}: "
                                 f"{' '.join(str(e).split())}") from None

    # -- loop side --------------------------------------------------------------------------
    def poll(self, t: float) -> None:
        """Drain the set-points that arrived; offer the newest accepted one (at ``t``)."""
        s = self.sub.try_recv()
        if s is None:
            return
        newest = None
        decode = self.dec.decode
        while s is not None:
            try:
                newest = decode(s.payload.to_bytes())
            except OperatorMessageError as e:
                if self.dec.stats.rejected_by_reason[e.reason] == 1:
                    print(f"{self.prog}: rejected a set-point ({e.reason}): {e}", file=sys.stderr)
            s = self.sub.try_recv()
        if newest is not None:
            self.hand.offer(newest, t)

    def after_tick(self, t: float) -> None:
        """Hand the feedback thread a snapshot every ``every`` ticks (a reference swap)."""
        self._k += 1
        if self._k % self.every:
            return
        site, h = self.site, self.hand
        self.latest = (t, site.q, site.dq, site.tau_ext, h.mode, h.applied, h.stale, h.force,
                       h.target)

    # -- thread side ------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="operator-feedback", daemon=True)
        self._thread.start()

    def feedback(self, snap: tuple[Any, ...]) -> Feedback:
        """The feedback message of one snapshot (public for tests)."""
        t, q, dq, tau_h, mode, applied, stale, force, target = snap
        arm = self._arm
        x = arm.ee_position(q)
        if not applied:
            f: Any = _ZERO3
        elif force is not None:  # Cartesian: the hand's own F
            f = force
        else:  # joint mode: the least-squares end-effector force, (Jᵀ)⁺ τ_h
            f = np.linalg.lstsq(arm.ee_jacobian(q).T, tau_h, rcond=None)[0]
        return Feedback(mode, bool(applied), bool(stale), tuple(tau_h.tolist()),
                        tuple(float(v) for v in f), tuple(q.tolist()), tuple(dq.tolist()),
                        tuple(x.tolist()), tuple(target.tolist()) if applied else (),
                        self.sent, float(t), PROCESS_EPOCH)

    def _run(self) -> None:
        last: tuple[Any, ...] | None = None
        while not self.gap.wait(self._stop):
            snap = self.latest
            if snap is None or snap is last:
                continue
            last = snap
            try:
                self.pub.put(encode_feedback(self.feedback(snap), self.session, self.auth))
                self.sent += 1
            except Exception:  # a closing session, a full queue: never kill the thread
                self.put_errors += 1

    # -- end --------------------------------------------------------------------------------
    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        close_quietly(self.sub, self.pub)
        self.sub = self.pub = None

    def summary(self) -> dict[str, Any]:
        st = self.dec.stats
        h = self.hand
        return {"setpoint_key": self.setpoint_key, "feedback_key": self.feedback_key,
                "setpoints_accepted": st.accepted, "setpoints_rejected": st.rejected,
                "setpoints_rejected_by_reason": dict(st.rejected_by_reason),
                "operator_restarts": st.restarts, "holds": h.holds,
                "applied_ticks": h.applied_ticks, "stale_releases": h.stale_releases,
                "feedback_sent": self.sent, "feedback_hz": self.feedback_hz,
                "feedback_wakes": self.gap.summary(),
                "feedback_put_errors": self.put_errors}
