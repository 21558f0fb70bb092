"""A ros2_control-like robot for the plant bridge's test, made with zenoh-ros2-sdk (an
independent implementation of rmw_zenoh's protocol, not teleopnet.ros2): the MuJoCo arm of
``teleopnet.plant.mujoco_arm`` stepped at ``--rate-hz`` on an absolute schedule, a
``joint_state_broadcaster`` (``/joint_states``, the joints named in *reverse* URDF order, with
position, velocity and the applied effort) and an effort ``ForwardCommandController``
(``/<controller>/commands``, ``std_msgs/Float64MultiArray``: the newest command is applied and
kept forever, as ros2_control's is). No gravity compensation in the effort interface; before
its first command the robot holds itself (MuJoCo's gravity compensation on, as a robot's brakes
or its hardware's own hold), so that what moves it afterwards is the commands alone.

Run as a script: ``python _robot.py --router-port P --msg-dir D [--rate-hz R] ...``; prints
``READY robot`` once its publisher and subscriber are declared, and at exit one JSON line:
steps, commands received, the largest excursion from the initial position, the final q.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time
from typing import Any

import numpy as np


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--router-port", type=int, required=True)
    p.add_argument("--msg-dir", required=True)
    p.add_argument("--domain-id", type=int, default=0)
    p.add_argument("--scenario", default="push-release")
    p.add_argument("--rate-hz", type=float, default=250.0)
    p.add_argument("--controller", default="effort_controller")
    p.add_argument("--joint-names", help="comma list replacing the URDF's names (bad input)")
    a = p.parse_args()

    from zenoh_ros2_sdk import ROS2Publisher, ROS2Subscriber
    from zenoh_ros2_sdk.message_registry import get_registry
    from zenoh_ros2_sdk.qos import QosProfile, QosReliability
    from zenoh_ros2_sdk.session import ZenohSession

    from teleopnet.lockstep import initial_positions
    from teleopnet.plant.mujoco_arm import MujocoArm
    from teleopnet.rt_site import build_site

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    sc, _, site = build_site("remote", a.scenario, None, None, a.rate_hz)
    _, q0 = initial_positions(sc, site.n)
    sim = MujocoArm(site.arm, sc.dt_s, gravity_compensated=True)  # held until a command
    sim.set_state(q0, np.zeros(site.n))
    joints = list(site.arm.model.names)[1:]
    names = a.joint_names.split(",") if a.joint_names else joints
    rev = list(reversed(range(len(names))))
    get_registry(a.msg_dir)  # the SDK's offline .msg folder
    qos = QosProfile(reliability=QosReliability.BEST_EFFORT, history_depth=1)
    lock = threading.Lock()
    cmd = np.zeros(site.n)
    got = {"commands": 0, "bad_commands": 0}

    def on_command(msg: Any) -> None:  # (Zenoh thread) the newest command, kept forever
        nonlocal cmd
        data = np.asarray(msg.data, dtype=np.float64)
        with lock:
            if data.shape == (site.n,) and np.isfinite(data).all():
                cmd = data
                got["commands"] += 1
            else:
                got["bad_commands"] += 1

    pub = ROS2Publisher("/joint_states", "sensor_msgs/msg/JointState", domain_id=a.domain_id,
                        router_port=a.router_port, qos=qos)
    sub = ROS2Subscriber(f"/{a.controller}/commands", "std_msgs/msg/Float64MultiArray",
                         on_command, domain_id=a.domain_id, router_port=a.router_port, qos=qos)
    types = ZenohSession.get_instance().store.types
    header, stamp_t = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    print("READY robot", flush=True)
    period = sc.dt_s
    t0 = time.monotonic()
    k = 0
    excursion = 0.0
    tau = np.zeros(site.n)
    while not stop.is_set():
        q, dq = sim.q, sim.dq
        sec, nsec = divmod(time.time_ns(), 1_000_000_000)
        pub.publish(header=header(stamp=stamp_t(sec=sec, nanosec=nsec), frame_id=""),
                    name=[names[i] for i in rev], position=q[rev], velocity=dq[rev],
                    effort=tau[rev])
        time.sleep(max(0.0, t0 + (k + 1) * period - time.monotonic()))
        with lock:
            tau = cmd.copy()
            if got["commands"] and sim.gravity_compensated:  # the controller took over
                sim.gravity_compensated = False
                sim.compensate_gravity(False)
        sim.step(tau)
        excursion = max(excursion, float(np.max(np.abs(sim.q - q0))))
        k += 1
    for e in (pub, sub):
        e.close()
    if ZenohSession._instance is not None:
        ZenohSession._instance.close()
    print(json.dumps({"steps": k, **got, "max_excursion_rad": excursion,
                      "final_q": sim.q.tolist()}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
