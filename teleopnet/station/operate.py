"""Operating the local arm from the page: a drag handle and one slider per joint.

The person's input becomes operator set-points (:mod:`teleopnet.operator.messages`, key
``teleop/<session>/operator/setpoint``), which the local site turns into τ_h by its virtual
coupling:

- **the handle** (viser transform controls on the local end effector): grabbing it engages
  *Cartesian* mode, every move sets the target ``x*`` to the handle's position (the local arm's
  world frame), releasing it lets go;
- **the sliders** (one per joint, rad): moving one engages *joint* mode with ``q*`` = the sliders'
  values; the hand then holds that posture until **Let go** is pressed or the handle is grabbed
  (a browser slider has no release event, and a posture you set should stay set);
- closing the page (the viser client disconnects) lets go; so does a lost connection: the page's
  websocket drops (a disconnect), and if the station process itself is lost the set-points stop
  and the local site's stale bound (~200 ms) lets go.

While engaged, :class:`SetpointPublisher` publishes the newest target at ``rate_hz`` (30–100,
default 50) from its own thread, also when the hand holds still (the site's stale rule needs a
heartbeat); after a let-go it publishes ``engaged = false`` a few times (best effort QoS: one
may be lost) and then stays quiet. Nothing here blocks a viser callback: a callback only stores
the newest target under a lock.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from teleopnet.errors import ConfigError

__all__ = ["LETGO_REPEATS", "OperateControls", "SetpointPublisher"]

LETGO_REPEATS = 5  # engaged=false messages after a let-go (one lost sample must not matter)
MIN_RATE_HZ, MAX_RATE_HZ = 30.0, 100.0


def check_rate(hz: float) -> float:
    if not (math.isfinite(hz) and MIN_RATE_HZ <= hz <= MAX_RATE_HZ):
        raise ConfigError(f"--setpoint-hz {hz:g}: give a rate between {MIN_RATE_HZ:g} and "
                          f"{MAX_RATE_HZ:g} Hz (the local site smooths set-points at that rate)")
    return hz


class SetpointPublisher:
    """The set-point stream of one operator (this station): thread-safe ``engage`` / ``move`` /
    ``release`` from any thread, publication from its own thread at ``rate_hz``.

    ``put`` is the sink of encoded messages (a Zenoh publisher's ``put``); ``encode`` turns a
    ``Setpoint`` into bytes (``encode_setpoint`` bound to the session and key)."""

    def __init__(self, put: Callable[[bytes], Any], encode: Callable[[Any], bytes], n: int,
                 rate_hz: float = 50.0, clock: Callable[[], float] = time.monotonic) -> None:
        from teleopnet.operator.messages import Setpoint

        self._Setpoint = Setpoint
        self._put = put
        self._encode = encode
        self.n = n
        self.period_s = 1.0 / check_rate(rate_hz)
        self._clock = clock
        self.epoch = time.time_ns()
        self.seq = 0
        self.mode = "joint"
        self.target: tuple[float, ...] = ()
        self.engaged = False
        self.owner: int | None = None  # the viser client holding the hand
        self._letgo_left = 0
        self.published = 0
        self.last_sent: Any = None
        self.sent_log: list[tuple[int, float, bool]] | None = None  # (seq, t, engaged) if kept
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._run, name="setpoints", daemon=True)

    # -- the input side (viser callbacks) ---------------------------------------------------
    def engage(self, mode: str, target: Sequence[float], owner: int | None = None) -> None:
        self._set(mode, target, True, owner)

    def move(self, mode: str, target: Sequence[float], owner: int | None = None) -> None:
        """A new target; engages (a move is the person acting)."""
        self._set(mode, target, True, owner)

    def _set(self, mode: str, target: Sequence[float], engaged: bool, owner: int | None) -> None:
        t = tuple(float(x) for x in target)
        want = 3 if mode == "cartesian" else self.n
        if mode not in ("joint", "cartesian") or len(t) != want or not all(map(math.isfinite,
                                                                              t)):
            return  # never publish a malformed set-point
        with self._lock:
            first = not self.engaged
            self.mode, self.target, self.engaged, self.owner = mode, t, engaged, owner
            self._letgo_left = 0
        if first:
            self._wake.set()  # publish the grab at once, not at the next period

    def release(self, owner: int | None = None) -> bool:
        """Let go (``owner`` given: only if that client holds the hand). True if it did."""
        with self._lock:
            if not self.engaged or (owner is not None and self.owner is not None
                                    and owner != self.owner):
                return False
            self.engaged = False
            self.owner = None
            self._letgo_left = LETGO_REPEATS
        self._wake.set()
        return True

    def state(self) -> tuple[str, tuple[float, ...], bool]:
        with self._lock:
            return self.mode, self.target, self.engaged

    # -- the publishing thread --------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Let go, send the let-go messages, stop the thread."""
        self.release()
        deadline = time.monotonic() + 1.0
        while self._letgo_left > 0 and time.monotonic() < deadline and self._thread.is_alive():
            time.sleep(self.period_s / 2)
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def publish_once(self) -> bool:
        """Publish the current set-point if one is due (engaged, or let-go repeats left)."""
        with self._lock:
            if not self.engaged and self._letgo_left <= 0:
                return False
            if not self.engaged:
                self._letgo_left -= 1
            if not self.target:
                return False
            sp = self._Setpoint(mode=self.mode, target=self.target, engaged=self.engaged,
                                seq=self.seq, t_s=self._clock(), epoch=self.epoch)
            self.seq += 1
        try:
            self._put(self._encode(sp))
        except Exception:  # a closed session at exit: the site's stale rule lets go
            return False
        self.published += 1
        self.last_sent = sp
        if self.sent_log is not None:
            self.sent_log.append((sp.seq, sp.t_s, sp.engaged))
        return True

    def _run(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            self.publish_once()
            nxt += self.period_s
            now = time.monotonic()
            if nxt < now:
                nxt = now
            if self._wake.wait(nxt - now):
                self._wake.clear()
                nxt = time.monotonic()


class OperateControls:
    """The drag handle and the joint sliders on a viser server, wired to a publisher.

    ``ee_of(q)`` gives the local end effector for joint positions ``q`` (the arm's world frame);
    :meth:`follow` (called by the station's update thread) keeps the handle on the end effector
    and the sliders on the arm's joints while the hand is not on them."""

    def __init__(self, server: Any, pub: SetpointPublisher,
                 ranges: Sequence[tuple[float, float]], *,
                 handle_scale: float | None = 0.25) -> None:
        self.server = server
        self.pub = pub
        self.dragging_client: int | None = None
        gui = server.gui
        self.folder = gui.add_folder("Operate", order=1)
        with self.folder:
            self.mode_text = gui.add_markdown("**hand**: not on the arm")
            self.letgo = gui.add_button("Let go", hint="release the hand: τ_h = 0")
            self.sliders = [
                gui.add_slider(f"q{j + 1} (rad)", min=round(lo, 3), max=round(hi, 3),
                               step=0.01, initial_value=0.0)
                for j, (lo, hi) in enumerate(ranges)]
        self.handle: Any = None
        if handle_scale is not None:
            self.add_handle(handle_scale)

        # async callbacks run on viser's event loop, in order (threadpool ones may not: an
        # "update" after the "end" would grab the arm again); they only store, never block
        async def on_slider(ev: Any) -> None:
            self._on_slider(ev)

        for s in self.sliders:
            s.on_update(on_slider)
        self.letgo.on_click(lambda ev: self._let_go(None))
        server.on_client_disconnect(self._on_disconnect)

    def add_handle(self, scale: float) -> None:
        """The drag handle on the local end effector (the station adds it once the scene is
        drawn: the sliders and the rest of the panel come first)."""
        self.handle = self.server.scene.add_transform_controls(
            "/local/handle", scale=scale, disable_rotations=True, depth_test=False,
            line_width=3.0)

        async def on_handle(ev: Any) -> None:
            self._on_handle(ev)

        self.handle.on_update(on_handle)

    # callbacks: store the newest target, never block
    def _on_handle(self, ev: Any) -> None:
        cid = ev.client_id
        pos = tuple(float(x) for x in ev.target.position)
        if ev.phase == "end":
            self.dragging_client = None
            self.pub.release(cid)
            return
        self.dragging_client = cid
        self.pub.move("cartesian", pos, cid)

    def _on_slider(self, ev: Any) -> None:
        if ev.client is None:  # set by the server (follow), not by a person
            return
        self.pub.move("joint", [float(s.value) for s in self.sliders], ev.client_id)

    def _let_go(self, cid: int | None) -> None:
        self.dragging_client = None
        self.pub.release(cid)

    def _on_disconnect(self, client: Any) -> None:
        cid = getattr(client, "client_id", None)
        if self.pub.release(cid):
            self.dragging_client = None

    # the station's update thread
    def follow(self, q: Sequence[float] | None, ee: np.ndarray | None) -> None:
        mode, _, engaged = self.pub.state()
        if engaged:
            self.mode_text.content = ("**hand**: on the arm, " + (
                "dragging the handle (Cartesian)" if mode == "cartesian"
                else "holding the sliders' posture (joint)"))
        else:
            self.mode_text.content = "**hand**: not on the arm (drag the handle or a slider)"
        if (ee is not None and self.handle is not None and self.dragging_client is None
                and not (engaged and mode == "cartesian")):
            self.handle.position = tuple(float(x) for x in ee)
        if q is not None and not (engaged and mode == "joint"):
            for s, v in zip(self.sliders, q, strict=False):
                v = min(max(float(v), s.min), s.max)
                if abs(s.value - v) > 0.005:
                    s.value = round(v, 2)
