"""The plant bridge's core (teleopnet.ros2.plant_bridge) without processes: JointStates mapped
by name onto the URDF's joints into plant states the site's decoder accepts, bad ones counted
(and a one-line error when the first shows the robot's joints are not the URDF's), effort
commands forwarded at once, impedance closed at each JointState, the hold when the commands
stop, the exit torque, the CLI's one-line errors."""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("xxhash")

from teleopnet.arm import Arm
from teleopnet.errors import ConfigError
from teleopnet.plant.messages import PlantDecoder, PlantStateMessage, encode_command
from teleopnet.process import StopFlag
from teleopnet.ros2 import messages, plant_bridge
from teleopnet.ros2.messages import Ros2InputError
from teleopnet.ros2.plant_bridge import JointMap, PlantBridgeCore

S, SIDE, DT = "s1", "remote", 0.004
ARM = Arm.load("planar2")
MS = 1_000_000


def _core(**kw: Any) -> PlantBridgeCore:
    return PlantBridgeCore(ARM, S, SIDE, 123, DT, hold_s=0.05, hold_damping=2.0, **kw)


def _js(names: list[str], q: list[float], dq: list[float], eff: list[float] = (),  # type: ignore[assignment]
        stamp_ns: int = 5 * 10**9) -> bytes:
    return messages.joint_state(stamp_ns, names, q, dq, eff)


def _cmd(seq: int, tau: list[float], imp: Any = None) -> bytes:
    return encode_command(S, SIDE, 77, seq, seq * DT, seq, tau, imp)


def test_joint_states_by_name_become_states_the_site_accepts() -> None:
    core = _core()
    site = PlantDecoder(PlantStateMessage, S, SIDE, 2, dt_s=DT)
    for k in range(3):
        state, _ = core.on_joint_state(_js(["joint2", "joint1"], [0.2, 0.1], [-2.0, -1.0],
                                           [20.0, 10.0], stamp_ns=5 * 10**9 + k * 4 * MS),
                                       k * 4 * MS)
        m = site.decode(state)
    assert (m.seq, m.q, m.dq, m.tau, m.status) == (2, [0.1, 0.2], [-1.0, -2.0], [10.0, 20.0],
                                                    "waiting")
    assert m.t == pytest.approx(0.008) and m.dt == DT and m.gcomp is False
    assert site.stats.rejected == 0


def test_bad_joint_states_are_refused_by_reason() -> None:
    core = _core()
    cases = {"missing_joint": _js(["joint1"], [0.0], [0.0]),
             "unknown_joint": _js(["joint1", "joint2", "elbow"], [0.0] * 3, [0.0] * 3),
             "dimension": _js(["joint1", "joint2"], [0.0, 0.0], [0.0]),
             "non_finite": _js(["joint1", "joint2"], [np.nan, 0.0], [0.0, 0.0]),
             "non_finite velocity": _js(["joint1", "joint2"], [0.0, 0.0], [0.0, np.inf]),
             "non_finite effort": _js(["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0],
                                      [np.nan, 0.0]),
             "cdr": _js(["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0])[:-9]}
    for reason, cdr in cases.items():
        with pytest.raises(Ros2InputError) as e:
            core.on_joint_state(cdr, 0)
        assert e.value.reason == reason.split()[0], (reason, e.value)
    assert core.seq == -1 and core.accepted == 0  # nothing was published


def test_the_state_time_is_the_stamps_to_the_nanosecond() -> None:
    core = _core()
    site = PlantDecoder(PlantStateMessage, S, SIDE, 2, dt_s=DT)
    for k, stamp in enumerate((5 * 10**9, 5 * 10**9 + 4 * MS + 7)):
        state, _ = core.on_joint_state(_js(["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0],
                                           stamp_ns=stamp), k * 4 * MS)
        m = site.decode(state)
    assert m.t == pytest.approx(0.004000007, abs=1e-13)


def test_effort_forwarded_in_controller_order_then_hold_when_commands_stop() -> None:
    core = _core(command_joints="joint2,joint1")
    js = _js(["joint1", "joint2"], [0.3, 0.4], [1.0, -1.0])
    _, tau = core.on_joint_state(js, 0)
    hold = ARM.gravity([0.3, 0.4]) - 2.0 * np.array([1.0, -1.0])
    assert tau is not None and np.allclose(tau, hold[::-1])  # waiting: the hold
    sent = core.on_command(_cmd(0, [1.5, -0.5]), 1 * MS)
    assert sent is not None and list(sent) == [-0.5, 1.5]  # at once, in the controller's order
    assert core.on_command(_cmd(0, [9.0, 9.0]), 2 * MS) is None  # a replay: refused
    _, tau = core.on_joint_state(js, 40 * MS)
    assert tau is None and core.status == "running"  # the controller keeps the effort
    _, tau = core.on_joint_state(js, 52 * MS)  # > 50 ms without a command: the hold
    assert core.status == "hold" and core.holds == 1
    assert tau is not None and np.allclose(tau, hold[::-1])
    assert core.exit_torque() is not None and np.allclose(core.tau, ARM.gravity([0.3, 0.4]))


def test_impedance_closed_at_each_joint_state_and_gcomp_leaves_g_out() -> None:
    core = _core(gcomp=True)
    core.on_joint_state(_js(["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0]), 0)
    imp = ([0.5, 0.5], [0.0, 0.0], [10.0, 10.0], [1.0, 1.0])
    sent = core.on_command(_cmd(0, [0.1, 0.2], imp), MS)
    assert sent is not None and np.allclose(sent, [5.1, 5.2])
    _, tau = core.on_joint_state(_js(["joint1", "joint2"], [0.4, 0.5], [1.0, 0.0]), 2 * MS)
    assert tau is not None and np.allclose(tau, [0.1 + 1.0 - 1.0, 0.2])
    _, tau = core.on_joint_state(_js(["joint1", "joint2"], [0.4, 0.5], [1.0, 0.0]), 60 * MS)
    assert tau is not None and np.allclose(tau, [-2.0, 0.0])  # the hold, no g (gcomp)


def test_signed_states_wait_for_the_site_nonce(tmp_path: Any) -> None:
    from teleopnet.auth import Authenticator, new_nonce

    key = tmp_path / "k"
    key.write_text("8d6f0c5b1e2a4f7a9c3b5d7e9f1a2b3c4d5e6f708192a3b4c5d6e7f8091a2b3c\n")
    key.chmod(0o600)
    auth = Authenticator.from_file(str(key))
    core = _core(auth=auth)
    js = _js(["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0])
    assert core.on_joint_state(js, 0)[0] is None and core.unsent == 1
    site_nonce = new_nonce()
    core.site_nonce = site_nonce
    state, _ = core.on_joint_state(js, MS)
    site = PlantDecoder(PlantStateMessage, S, SIDE, 2, auth=auth, dt_s=DT, nonce=site_nonce)
    assert site.decode(state).seq == 1 and site.peer_nonce == core.nonce
    signed = encode_command(S, SIDE, 77, 0, 0.0, 1, [1.0, 2.0], None, auth, nonce=core.nonce)
    assert core.on_command(signed, 2 * MS) is not None
    stale = encode_command(S, SIDE, 77, 1, 0.0, 1, [1.0, 2.0], None, auth, nonce=site_nonce)
    assert core.on_command(stale, 3 * MS) is None
    assert core.dec.stats.as_dict()["rejected_by_reason"] == {"stale_nonce": 1}


class _FakeSub:
    """A subscription whose samples are CDR bytes already checked."""

    def __init__(self, samples: list[bytes]) -> None:
        self.samples = deque(samples)

    def drain(self) -> Any:
        while self.samples:
            yield self.samples.popleft()

    def check(self, sample: bytes) -> bytes:
        return sample


def _run_loop(core: PlantBridgeCore, samples: list[bytes]) -> list[bytes]:
    out: list[bytes] = []
    wake = threading.Event()
    wake.set()
    stop = StopFlag()
    sub = _FakeSub(samples)

    def put_state(b: bytes) -> None:
        out.append(b)
        if not sub.samples:
            stop.set = True

    plant_bridge._loop(core, sub, deque(), wake, put_state, lambda tau: None, None, stop,
                       None)
    return out


def test_first_joint_state_with_foreign_joints_is_a_one_line_error() -> None:
    with pytest.raises(ConfigError) as e:
        _run_loop(_core(), [_js(["shoulder", "elbow"], [0.0, 0.0], [0.0, 0.0])])
    assert "\n" not in str(e.value) and "'shoulder'" in str(e.value)
    assert "joint1, joint2" in str(e.value)


def test_after_the_first_a_bad_joint_state_is_counted_not_fatal() -> None:
    good = _js(["joint1", "joint2"], [0.0, 0.0], [0.0, 0.0])
    core = _core()
    out = _run_loop(core, [good, _js(["joint1"], [0.0], [0.0]), good])
    assert len(out) == 2 and core.rejected == {"missing_joint": 1}


def test_cli_one_line_errors(capsys: pytest.CaptureFixture[str]) -> None:
    from teleopnet.ros2.bridge import main

    for argv, what in ((["plant", "--controller", "9lives", "--router", "none"],
                        "'9lives/commands'"),
                       (["plant", "--command-joints", "joint1", "--router", "none"],
                        "--command-joints"),
                       (["plant", "--hold-timeout-s", "-1"], "--hold-timeout-s")):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse's one line
            code = int(e.code or 0)
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and what in err and err.startswith("teleop-ros2 plant: "), \
            err


def test_joint_map_caches_the_order() -> None:
    m = JointMap(("a", "b", "c"))
    assert m.index(["c", "a", "b"]) == [1, 2, 0]
    assert m.index(["c", "a", "b"]) is m.index(["c", "a", "b"])
