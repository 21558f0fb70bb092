"""The scattering ports' C twin (teleopnet/laws/_ports_c.c) against their Python reference
(``LocalPort._solve``, ``RemotePort._solve``): the same bits, every mode, every arm size; an input
the C code does not take runs the reference; ``TELEOPNET_NATIVE=0`` turns it off."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from teleopnet.laws import _ports
from teleopnet.laws._ports import LocalPort, RemotePort

pytestmark = pytest.mark.skipif(_ports._C is None, reason="teleopnet.laws._ports_c not built")

#: (port class, K, K_d): every branch of both terminations
MODES = [
    (LocalPort, 0.0, None),  # velocity-driven (Prop. 4, 6)
    (LocalPort, 7.5, 1.3),  # PI coupling (16)
    (LocalPort, 0.0, 1.3),  # D coupling (23)
    (RemotePort, 7.5, 1.3),
    (RemotePort, 0.0, 1.3),
]


def _pair(cls: type, n: int, b: float, K: float, K_d: float | None,
          q_tilde: np.ndarray) -> tuple[LocalPort | RemotePort, LocalPort | RemotePort]:
    a, p = cls(n, b, K, K_d, 1e-3), cls(n, b, K, K_d, 1e-3)
    a.q_tilde[:] = q_tilde
    p.q_tilde[:] = q_tilde
    return a, p


def _reference_step(p: LocalPort | RemotePort, dq: np.ndarray,
                    s: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    tau_s, s_out, dq_s = p._solve(dq, s)
    p.tau_s, p.dq_s = tau_s, dq_s
    return tau_s, s_out, float(dq_s.dot(tau_s))


@pytest.mark.parametrize(("cls", "K", "K_d"), MODES)
@pytest.mark.parametrize("n", [1, 2, 6])
def test_c_port_gives_the_reference_bits(cls: type, K: float, K_d: float | None, n: int) -> None:
    rng = np.random.default_rng([n, int(K), K_d is None, cls is LocalPort])
    for _ in range(40):
        b = float(rng.uniform(0.05, 8.0))
        a, p = _pair(cls, n, b, K * float(rng.uniform(0.1, 3.0)), K_d, rng.normal(size=n))
        for _ in range(25):  # the integrator q̃ carries over from step to step
            dq = rng.normal(size=n) * 10.0 ** rng.uniform(-4, 2)
            s = rng.normal(size=n) * 10.0 ** rng.uniform(-4, 2)
            got, want = a.step(dq, s), _reference_step(p, dq, s)
            assert got[0].tobytes() == want[0].tobytes()  # τ_s
            assert got[1].tobytes() == want[1].tobytes()  # the wave sent
            assert got[2] == want[2]  # the port power
            assert a.dq_s.tobytes() == p.dq_s.tobytes()
            assert a.q_tilde.tobytes() == p.q_tilde.tobytes()


@pytest.mark.parametrize(("cls", "K", "K_d"), MODES)
def test_non_finite_inputs_agree(cls: type, K: float, K_d: float | None) -> None:
    a, p = _pair(cls, 3, 1.0, K, K_d, np.zeros(3))
    dq, s = np.array([np.inf, np.nan, 1.0]), np.array([-np.inf, 0.5, np.nan])
    got = a.step(dq, s)
    with np.errstate(invalid="ignore"):  # NumPy warns, the C code does not
        want = _reference_step(p, dq, s)
    for x, y in zip(got[:2], want[:2], strict=True):
        assert np.array_equal(x, y, equal_nan=True)
    assert np.array_equal(a.q_tilde, p.q_tilde, equal_nan=True)


def test_the_velocity_driven_local_returns_dq_itself() -> None:
    dq = np.array([0.1, -0.2])
    port = LocalPort(2, 1.0, 0.0, None, 1e-3)
    port.step(dq, np.zeros(2))
    assert port.dq_s is dq  # as the reference: q̇_ls = q̇_l


def test_the_outputs_are_new_arrays_each_step() -> None:
    port = RemotePort(2, 1.0, 0.0, 1.0, 1e-3)
    dq, s = np.array([0.1, -0.2]), np.array([0.3, 0.4])
    t1, s1, _ = port.step(dq, s)
    t2, s2, _ = port.step(dq, s)
    assert t1 is not t2 and s1 is not s2  # a sent wave sits in the channel: never overwritten
    assert np.shares_memory(t1, t2) is False


@pytest.mark.parametrize("what", ["strided", "float32", "int", "read-only q_tilde",
                                  "wrong length"])
def test_inputs_it_does_not_take_run_the_reference(what: str) -> None:
    rng = np.random.default_rng(3)
    a, p = _pair(LocalPort, 2, 1.5, 4.0, 0.7, rng.normal(size=2))
    dq, s = rng.normal(size=2), rng.normal(size=2)
    if what == "strided":
        dq = np.repeat(dq, 2)[::2]
    elif what == "float32":
        s = s.astype(np.float32)
    elif what == "int":
        dq = np.array([1, -2])
    elif what == "read-only q_tilde":
        a.q_tilde.flags.writeable = False
        with pytest.raises(ValueError, match="read-only"):  # as the reference's += would
            a.step(dq, s)
        return
    elif what == "wrong length":
        with pytest.raises(ValueError):  # NumPy's broadcasting error, as the reference's
            a.step(np.zeros(3), s)
        return
    with pytest.raises(TypeError):
        _ports._C.local(dq, s, a.q_tilde, a.b, a.r2b, a.K, a.K_d, a.dt_s)
    got, want = a.step(dq, s), _reference_step(p, dq, s)
    assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
    assert a.q_tilde.tobytes() == p.q_tilde.tobytes()


def test_a_refused_call_leaves_the_integrator_untouched() -> None:
    port = RemotePort(2, 1.0, 5.0, 1.0, 1e-3)
    port.q_tilde[:] = (0.25, -0.5)
    with pytest.raises(TypeError):
        _ports._C.remote(np.zeros(2), np.zeros(2), port.q_tilde, port.b, port.r2b, "5",
                         port.K_d, port.dt_s)
    assert port.q_tilde.tolist() == [0.25, -0.5]


def test_env_zero_runs_the_reference() -> None:
    env = {**os.environ, "TELEOPNET_NATIVE": "0"}
    out = subprocess.run([sys.executable, "-c", "from teleopnet.laws import _ports; "
                          "print(_ports._C is None)"], env=env, capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "True"


def test_a_port_pickles_and_its_copy_runs_the_twin() -> None:
    import pickle

    port = RemotePort(2, 1.0, 5.0, 1.0, 1e-3)
    port.q_tilde[:] = (0.25, -0.5)
    copy = pickle.loads(pickle.dumps(port))
    dq, s = np.array([0.1, -0.2]), np.array([0.3, 0.4])
    assert copy._twin is _ports._C.remote
    assert [x.tobytes() for x in copy.step(dq, s)[:2]] == \
        [x.tobytes() for x in port.step(dq, s)[:2]]


@pytest.mark.parametrize("cls", [LocalPort, RemotePort])
def test_step_runs_the_twin_for_a_float64_vector(cls: type, monkeypatch: pytest.MonkeyPatch
                                                  ) -> None:
    def reference(*_: object) -> None:
        raise AssertionError("the Python reference ran")

    monkeypatch.setattr(cls, "_solve", reference)
    port = cls(2, 1.0, 5.0, 1.0, 1e-3)
    port.step(np.array([0.1, -0.2]), np.array([0.3, 0.4]))  # the C twin: _solve not called
    with pytest.raises(AssertionError, match="reference ran"):
        port.step(np.array([0.1, -0.2], dtype=np.float32), np.array([0.3, 0.4]))
