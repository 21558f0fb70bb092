"""A control law outside teleopnet (docs/adding-a-law.md): ``--controller module:Class``, the
``teleopnet.laws`` entry point group, ``teleop controllers`` and the one-line errors.

The example package ``examples/my_law`` is put on ``sys.path`` (or ``PYTHONPATH`` for child
processes); the entry point is a temporary ``*.dist-info`` folder on a temporary ``sys.path``
entry, which is how ``importlib.metadata`` finds an installed distribution.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from teleopnet import cli, lockstep
from teleopnet.errors import ConfigError
from teleopnet.laws import REGISTRY, get_law, registry
from teleopnet.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "my_law"
SPEC = "my_law.law:SymmetricPd"
NAME = "symmetric-p-d"


@pytest.fixture(autouse=True)
def fresh_registry() -> Iterator[None]:
    """Every test starts with no discovered entry points and no module laws, and forgets the
    modules it imported (another test's sys.path may not have them)."""
    before = set(sys.modules)
    registry.reset()
    yield
    registry.reset()
    for m in set(sys.modules) - before:
        if m.split(".")[0] in ("my_law", "own_law_bad", "own_law_broken"):
            del sys.modules[m]


@pytest.fixture
def example_on_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLE))


def _dist_info(root: Path, dist: str, entry_points: str) -> None:
    d = root / f"{dist.replace('-', '_')}-0.1.dist-info"
    d.mkdir(parents=True)
    (d / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n",
                                encoding="utf-8")
    (d / "entry_points.txt").write_text(textwrap.dedent(entry_points), encoding="utf-8")


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    rc = cli.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


# (a) lockstep through module:Class -------------------------------------------------------------

def test_example_runs_in_lockstep_and_converges(example_on_path: None) -> None:
    sc = load_scenario("push-release")
    res = lockstep.run(sc, SPEC)
    m = res.metrics
    assert m["controller"] == NAME and not res.diverged
    assert m["gain_conditions"] == {"Prop.12": True}
    assert m["final_velocity_norm"] < 1e-3 and m["final_position_error"] < 1e-3  # Prop. 12
    assert m["lyapunov_increase_max"] <= 1e-9  # V never rises in free motion
    # equal gains: the same law as the built-in p+d with K_l = K_r, B_l = B_r (its defaults)
    ref = lockstep.run(sc, "p+d")
    np.testing.assert_allclose(res.trace.q_l, ref.trace.q_l, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.trace.q_r, ref.trace.q_r, rtol=0, atol=1e-12)
    # remembered under its name for the rest of the process
    assert get_law(NAME) is get_law(SPEC)
    assert registry.resolve_source(NAME).origin == "module my_law.law"


def test_sim_and_check_accept_module_class(example_on_path: None,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _cli(capsys, "sim", "--controller", SPEC, "--duration", "1", "--json")
    assert rc == 0, err
    assert json.loads(out)["controller"] == NAME
    rc, out, err = _cli(capsys, "check", "--controller", SPEC, "--json")
    assert rc == 0, err
    assert json.loads(out)["laws"][0]["controller"] == NAME
    rc, out, err = _cli(capsys, "controllers", SPEC)
    assert rc == 0, err
    line = next(ln for ln in out.splitlines() if ln.split()[0] == NAME)
    assert "module my_law.law" in line


# (b) entry point discovery ----------------------------------------------------------------------

def test_entry_point_is_discovered_listed_and_resolved(
        example_on_path: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    _dist_info(tmp_path, "my-law-ep", f"[teleopnet.laws]\n{NAME} = {SPEC}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    rc, out, err = _cli(capsys, "controllers")
    assert rc == 0 and err == ""
    lines = {ln.split()[0]: ln for ln in out.splitlines()}
    assert list(lines)[: len(REGISTRY)] == list(REGISTRY)
    assert all("built-in" in lines[n] for n in REGISTRY)
    assert "entry point my-law-ep" in lines[NAME]
    src = registry.resolve_source(NAME)
    assert src.origin == "entry point my-law-ep" and src.law.__module__ == "my_law.law"
    # the same class through module:Class: no clash with its own entry point
    assert get_law(SPEC) is src.law


def test_broken_entry_point_warns_once_and_spares_the_builtins(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    _dist_info(tmp_path, "broken-dist", """\
        [teleopnet.laws]
        broken-law = no_such_module_for_teleopnet:Nope
        p+d = no_such_module_for_teleopnet:Other
        """)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert get_law("p+d") is REGISTRY["p+d"]  # a built-in name never looks at plug-ins
    assert capsys.readouterr().err == ""
    for _ in range(2):
        rc, out, err = _cli(capsys, "controllers")
        assert rc == 0
        assert [ln.split()[0] for ln in out.splitlines()] == list(REGISTRY)
        if _ == 0:
            warned = err.splitlines()
            assert len(warned) == 2, err  # one line each: the failing law, the clashing name
            assert all("'broken-dist'" in w for w in warned)
            assert any("broken-law" in w and "failed to load" in w for w in warned)
            assert any("'p+d'" in w and "built-in" in w for w in warned)
        else:
            assert err == ""  # once per process
    with pytest.raises(ConfigError, match="failed to load"):
        get_law("broken-law")


# (c) through teleop demo: two site processes resolve module:Class themselves ---------------------

@pytest.mark.integration
def test_demo_runs_an_outside_law_on_both_sites(tmp_path: Path) -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(EXAMPLE), env.get("PYTHONPATH")) if p)
    env["TELEOPNET_NATIVE"] = env.get("TELEOPNET_NATIVE", "0")
    out = subprocess.run(
        [sys.executable, "-m", "teleopnet.cli", "demo", "--controller", SPEC, "--duration", "3",
         "--no-dash", "--json", "--session", f"it-ownlaw-{os.getpid()}-{time.monotonic_ns()}",
         "--log-dir", str(tmp_path / "logs")],
        capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["controller"] == NAME
    assert s["exit_codes"] == {"teleop-local": 0, "teleop-netem": 0, "teleop-remote": 0}
    assert s["sites"]["local"]["coupled"] and s["sites"]["remote"]["coupled"]
    assert s["sites"]["local"]["received"] > 0 and s["sites"]["remote"]["received"] > 0
    for side in ("local", "remote"):  # each site process resolved module:Class itself
        with np.load(tmp_path / "logs" / f"{side}.npz") as f:
            assert json.loads(str(f["meta"]))["controller"] == NAME


# (d) one-line errors ---------------------------------------------------------------------------

BAD = '''
from my_law.law import SymmetricPd
from teleopnet.laws.base import Law


class NotALaw:
    pass


def a_function() -> None:
    pass


class Clash(SymmetricPd):
    name = "pd+d"


class Incomplete(Law):
    name = "incomplete"
'''


@pytest.mark.parametrize(("spec", "words"), [
    ("no-such-law", ["unknown controller 'no-such-law'", "p+d", "module:Class"]),
    ("my_law.law.SymmetricPd", ["unknown controller", "write module:Class"]),
    ("no_such_pkg_xyz.law:X", ["no module named 'no_such_pkg_xyz'", "PYTHONPATH"]),
    ("my_law.nope:X", ["no module named 'my_law.nope'", "PYTHONPATH"]),
    ("own_law_bad:Missing", ["has no class 'Missing'", "it has: Clash, Incomplete"]),
    ("own_law_bad:NotALaw", ["not a teleopnet.laws.base.Law subclass", "class NotALaw"]),
    ("own_law_bad:a_function", ["not a teleopnet.laws.base.Law subclass", "function"]),
    ("own_law_bad:Clash", ["name 'pd+d'", "built-in", "another name"]),
    ("own_law_bad:Incomplete", ["does not set proposition, summary, GainsT"]),
    ("own_law_bad:", ["give a law's name or module:Class"]),
    ("own_law_broken:X", ["importing 'own_law_broken' failed", "ZeroDivisionError"]),
])
def test_bad_controller_is_one_line(spec: str, words: list[str], example_on_path: None,
                                    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                    capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "own_law_bad.py").write_text(BAD, encoding="utf-8")
    (tmp_path / "own_law_broken.py").write_text("x = 1 / 0\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    for argv in (["sim", "--controller", spec, "--duration", "1"], ["controllers", spec],
                 ["check", "--controller", spec]):
        rc, out, err = _cli(capsys, *argv)
        assert rc == 2 and out == ""
        assert len(err.strip().splitlines()) == 1, err
        assert err.startswith("teleop: error: controller") or "unknown controller" in err
        for w in words:
            assert w in err, (w, err)


def test_site_process_reports_a_bad_controller_in_one_line() -> None:
    out = subprocess.run([sys.executable, "-m", "sites.local", "--controller", "nope_xyz:Law",
                          "--direct", "--duration", "1", "--session", "own-law-bad"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        "teleop-local: error: controller 'nope_xyz:Law': no module named 'nope_xyz' in this "
        "Python; install its package (pip install -e DIR) or put the folder holding it on "
        "PYTHONPATH"]
