"""An example operator: moves the local arm's end effector around a circle and prints the force
the hand feels. What a haptic device's driver starts from: read the device instead of the
circle, render ``fb.force`` instead of printing it.

    python -m teleopnet.operator.circle --session demo --connect tcp/127.0.0.1:7447

It waits for the first feedback (the arm's end-effector position ``x``), then publishes a
Cartesian set-point at 50 Hz on a circle in the world x–z plane that starts at ``x``, and lets
go (``engaged = false``) at the end or on Ctrl-C.
"""

from __future__ import annotations

import math
import sys
import time

import zenoh

from teleopnet import transport
from teleopnet.argtypes import OneLineParser, positive_float
from teleopnet.auth import NO_NONCE, Authenticator
from teleopnet.errors import TeleopError
from teleopnet.operator.messages import (
    Feedback,
    OperatorMessageError,
    Setpoint,
    decode_feedback,
    encode_setpoint,
)

RATE_HZ = 50.0
FEEDBACK_WAIT_S = 30.0


def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m teleopnet.operator.circle",
                      description="Drive the local arm's end effector around a circle.")
    p.add_argument("--session", default="demo")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--duration", type=positive_float, default=10.0, metavar="S")
    p.add_argument("--radius-m", type=positive_float, default=0.05)
    p.add_argument("--period-s", type=positive_float, default=4.0)
    p.add_argument("--key-file", help="sign the set-points (the sites' --key-file)")
    a = p.parse_args(argv)
    try:
        transport.check_session_name(a.session)
        auth = Authenticator.from_file(a.key_file) if a.key_file else None
        zs = transport.open_session(transport.zenoh_config(connect=a.connect))
    except TeleopError as e:
        print(f"{p.prog}: error: {e}", file=sys.stderr)
        return 2
    latest: list[Feedback] = []  # the newest feedback, written by Zenoh's thread

    rejected: set[str] = set()

    def on_feedback(s: zenoh.Sample) -> None:
        try:
            latest[:] = [decode_feedback(s.payload.to_bytes(), a.session, auth)]
        except OperatorMessageError as e:
            if e.reason not in rejected:  # once per reason
                rejected.add(e.reason)
                print(f"{p.prog}: feedback rejected ({e.reason}): {e}", file=sys.stderr)

    # signed set-points go over the local site's receiver nonce (its liveliness token)
    watch = transport.NonceWatch(zs, a.session) if auth is not None else None
    sub = zs.declare_subscriber(transport.feedback_key(a.session), on_feedback)
    pub = zs.declare_publisher(transport.setpoint_key(a.session), **transport.OPERATOR_QOS)
    epoch, seq = time.time_ns(), 0

    def send(target: tuple[float, ...], engaged: bool) -> None:
        nonlocal seq
        sp = Setpoint("cartesian", target, engaged, seq, time.monotonic(), epoch)
        pub.put(encode_setpoint(sp, a.session, auth,
                                NO_NONCE if watch is None else watch.nonce))
        seq += 1

    try:
        t_give_up = time.monotonic() + FEEDBACK_WAIT_S
        while not latest:  # the local site publishes feedback as soon as it runs
            if time.monotonic() > t_give_up:
                print(f"{p.prog}: error: no feedback on {transport.feedback_key(a.session)} "
                      f"after {FEEDBACK_WAIT_S:g} s: is teleop-local running a scenario with "
                      "[human] profile = \"operator\", with this --session and --connect?",
                      file=sys.stderr)
                return 1
            time.sleep(0.05)
        x0 = latest[0].x
        center = (x0[0] - a.radius_m, x0[1], x0[2])
        t0 = time.monotonic()
        k = 0
        while (t := time.monotonic() - t0) < a.duration:
            phi = 2 * math.pi * t / a.period_s
            send((center[0] + a.radius_m * math.cos(phi), center[1],
                  center[2] + a.radius_m * math.sin(phi)), True)
            if k % 10 == 0:  # render the felt force (a device would apply it)
                fb = latest[0]
                f = math.hypot(*fb.force)
                print(f"t={t:5.2f} s  x=({fb.x[0]:+.3f}, {fb.x[2]:+.3f}) m  "
                      f"force=({fb.force[0]:+.2f}, {fb.force[2]:+.2f}) N  |F|={f:.2f} N",
                      flush=True)
            k += 1
            time.sleep(max(0.0, t0 + k / RATE_HZ - time.monotonic()))
    except KeyboardInterrupt:
        pass
    finally:
        for _ in range(3):
            send((), False)  # let go
        if watch is not None:
            watch.close()
        transport.close_quietly(sub, pub, zs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
