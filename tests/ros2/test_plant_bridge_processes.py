"""The plant boundary over ROS 2, with real processes over real Zenoh on loopback: a ros2_control-
like robot made with zenoh-ros2-sdk (``_robot.py``: the MuJoCo arm stepped at its rate,
``/joint_states`` with the joints named in reverse order, an effort ForwardCommandController on
``/effort_controller/commands``) behind a Zenoh router, the plant bridge (``teleop-ros2
plant``), and ``teleop-remote --plant external`` with ``teleop-local``, unsigned and signed with
one key. The remote runs on the robot's states (its summary's plant counts) in impedance mode
(the bridge closes the spring-damper), the robot moves under the remote's commands, and when the
robot is killed (SIGKILL) the remote enters the safe hold on its plant watchdog."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("xxhash")
pytest.importorskip("zenoh_ros2_sdk")
pytest.importorskip("mujoco")

from integration._faults import Hub, key_file, summary_of
from integration.conftest import kill_leftovers

from teleopnet import transport
from teleopnet.process import Proc, free_tcp_port, stop_all
from teleopnet.ros2 import messages

pytestmark = pytest.mark.integration

RATE_HZ = "250"  # the robot's, the bridge's and both sites' (a plant runs at its site's rate)
PLANT_TIMEOUT_S = 0.1
RUN_S = 4.0  # push 2 s, release, settle
HERE = Path(__file__).resolve().parent
#: the remote's plant mode: impedance, the passive one (docs/plant.md). The bridge closes the
#: spring-damper on each joint state, so the arm stays damped however late the site's commands
#: come on a busy machine; effort without TDPA puts the law's own damping a round trip late and
#: was seen to oscillate under load (E_port -70 J over the run)
IMPEDANCE = ("--plant-mode", "impedance", "--plant-stiffness", "20", "--plant-damping", "2")


@pytest.mark.parametrize("signed", [False, True], ids=["unsigned", "signed"])
def test_remote_site_runs_on_a_ros2_robot_and_holds_when_it_dies(tmp_path: Path,
                                                                  signed: bool) -> None:
    session = f"it-ros2-plant-{os.getpid()}-{int(signed)}"
    router_port = free_tcp_port()
    router = transport.open_session(transport.zenoh_config(
        [f"tcp/127.0.0.1:{router_port}"], mode="router"))
    ros = f"tcp/127.0.0.1:{router_port}"
    hub = Hub(session)
    hub.watch_telemetry()
    key = key_file(tmp_path)
    msg_dir = messages.write_msg_files(tmp_path / "msg")
    procs: list[Proc] = []

    def start(name: str, argv: list[str]) -> Proc:
        p = Proc(name, [sys.executable, *argv], tmp_path / f"{name}.stderr")
        procs.append(p)
        return p

    site = ["--session", session, "--connect", hub.endpoint, "--rate-hz", RATE_HZ,
            "--scenario", "push-release", *(["--key-file", key] if signed else [])]
    try:
        robot = start("robot", [str(HERE / "_robot.py"), "--router-port", str(router_port),
                                "--msg-dir", str(msg_dir), "--rate-hz", RATE_HZ])
        bridge = start("bridge", ["-m", "teleopnet.ros2.bridge", "plant", *site,
                                  "--router", ros, "--side", "remote"])
        remote = start("remote", ["-m", "sites.remote", *site, "--direct", "--plant",
                                  "external", "--plant-timeout-s", str(PLANT_TIMEOUT_S),
                                  *IMPEDANCE])
        start("local", ["-m", "sites.local", *site, "--direct", "--wait-peer", "20"])
        for p in procs:
            p.wait_ready()
        tel = hub.wait_running("remote", RUN_S)
        assert tel and tel[-1]["state"] == "running", \
            f"the remote never ran on the ROS 2 robot: {remote.stderr_tail()}"
        errors = [m["error_norm"] for m in tel if m["state"] == "running"]
        print(f"remote error_norm: max {max(errors):.3f}, last {errors[-1]:.4f}")
        assert max(errors) > 0.1  # the push moved the arms apart
        assert errors[-1] < 0.2 * max(errors)  # the remote (the robot) tracks the local again
        q = np.array([m["q"] for m in tel])  # the remote's q: the robot's, through the bridge
        moved = float(np.max(np.linalg.norm(q - q[0], axis=1)))
        print(f"the robot moved up to {moved:.3f} rad from its first state")
        assert moved > 0.05
        walls = [m["wall_unix_s"] for m in tel]
        pace = max(b - a for a, b in zip(walls[-40:], walls[-39:], strict=False))
        killed = time.time()
        os.kill(robot.popen.pid, signal.SIGKILL)
        held = hub.wait_state("remote", "safe-hold", killed, timeout_s=10.0)
        assert held is not None, "the remote did not hold after the robot was killed"
        wall, reason = held
        print(f"safe hold {wall - killed:.3f} s after the kill: {reason}")
        assert "plant" in reason, reason
        assert wall - killed <= PLANT_TIMEOUT_S + 3 * pace + 0.1
    finally:
        codes = stop_all(list(reversed(procs)))
        left = kill_leftovers([p.popen.pid for p in procs])
        hub.close()
        transport.close_quietly(router)
    assert not left, f"process groups left running after stop: {left}"
    assert codes["bridge"] == 0 and codes["remote"] == 0, codes
    rem, br = summary_of(remote), summary_of(bridge)
    print("remote plant:", rem["plant"])
    print("bridge:", {k: br[k] for k in ("joint_states_accepted", "joint_states_rejected",
                                         "states_published", "states_unsent",
                                         "commands_accepted", "commands_rejected",
                                         "efforts_published", "holds", "cpu_percent")})
    n_run = RUN_S * float(RATE_HZ)
    assert rem["plant"]["states_accepted"] > 0.8 * n_run  # the site ticked on the robot
    assert rem["plant"]["states_rejected"] == 0
    assert rem["plant"]["mode"] == "impedance"
    assert rem["plant"]["stale_ticks"] > 0  # and on its watchdog once the robot was gone
    assert rem["safety"]["state"] == "safe-hold"
    assert rem["authenticated"] is signed and br["authenticated"] is signed
    assert br["joint_states_rejected"] == 0
    assert br["commands_rejected"] == 0
    assert br["commands_accepted"] > 0.8 * n_run  # the site's commands reached the robot
    assert br["efforts_published"] >= br["commands_accepted"]
    assert br["states_published"] >= rem["plant"]["states_accepted"]
