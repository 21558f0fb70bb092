"""The mypyc-compiled tick modules (``teleopnet.native``): they run in the installed tree, they
give the same bits as their Python source, and an edited source runs as edited."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent / "bench"))
import golden_sim

from teleopnet import native
from teleopnet._digest import source_digest
from teleopnet.arm import Arm

#: modules that must run compiled after `pip install -e .` (the tick's hot path)
HOT = ("teleopnet.site", "teleopnet.delay_rate", "teleopnet.lockstep",
       "teleopnet.wire", "netem.channel")

#: run in a subprocess with TELEOPNET_NATIVE=0: the Python reference's fingerprints
REFERENCE = """
import json, sys
sys.path.insert(0, {bench!r})
import golden_sim
import teleopnet.site
from teleopnet import native
from teleopnet.arm import Arm
print(json.dumps({{"compiled": native.COMPILED, "site": teleopnet.site.__file__,
                  "rk4": Arm.load("planar2").native,
                  "cases": {{golden_sim.case_id(c): golden_sim.fingerprint(c)
                            for c in golden_sim.CASES}}}}))
"""


def _python_reference() -> dict[str, Any]:
    code = REFERENCE.format(bench=str(Path(__file__).parent / "bench"))
    env = {**os.environ, "TELEOPNET_NATIVE": "0"}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=240, check=False)
    assert p.returncode == 0, p.stderr[-2000:]
    result: dict[str, Any] = json.loads(p.stdout)
    return result


def _skip_if_edited() -> None:
    """A source edited since the build runs as Python, by design: what compiled code does is
    checked again after the next ``pip install -e .`` (a missing or failed build still fails)."""
    if "changed since it was compiled" in native.DECISION.why:
        pytest.skip(f"{native.DECISION.why}: checked after the next `pip install -e .`")


def test_the_tick_modules_run_compiled() -> None:
    _skip_if_edited()
    assert native.COMPILED, f"the compiled tick modules do not run: {native.DECISION.why}"
    for name in HOT:
        mod = sys.modules.get(name) or __import__(name, fromlist=["_"])
        assert native.is_compiled(mod), f"{name} runs from {mod.__file__}"
    assert not native.is_compiled(sys.modules["teleopnet.native"])


def test_compiled_and_python_give_the_same_bits() -> None:
    """The 19 golden lockstep cases, compiled here and as Python (``TELEOPNET_NATIVE=0``, the
    C++ RK4 step off too) in a subprocess: every metric equal, every trace array the same
    bytes."""
    _skip_if_edited()
    ref = _python_reference()
    assert ref["compiled"] is False and ref["site"].endswith(".py") and ref["rk4"] is False
    assert native.COMPILED
    mismatched = []
    for case in golden_sim.CASES:
        cid = golden_sim.case_id(case)
        got = golden_sim.fingerprint(case)
        if got != ref["cases"][cid]:
            bad = [k for k in got["arrays"] if got["arrays"][k] != ref["cases"][cid]["arrays"][k]]
            mismatched.append(f"{cid}: arrays {bad}, metrics equal: "
                              f"{got['metrics'] == ref['cases'][cid]['metrics']}")
    assert not mismatched, "\n".join(mismatched)


def _tree(tmp_path: Path) -> Path:
    """A copy of the installed packages (sources, extensions, the manifest)."""
    keep = shutil.ignore_patterns("__pycache__", "*.pyc")
    for pkg in ("teleopnet", "netem", "sites"):
        shutil.copytree(native.ROOT / pkg, tmp_path / pkg, ignore=keep)
    return tmp_path


def _probe(root: Path, env: dict[str, str] | None = None) -> tuple[dict[str, Any], str]:
    code = ("import json, teleopnet.native as n, teleopnet.site as s, netem.channel as c\n"
            "print(json.dumps({'compiled': n.COMPILED, 'why': n.DECISION.why, "
            "'site': s.__file__, 'channel': c.__file__}))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                       env={**os.environ, "PYTHONPATH": str(root), **(env or {})}, timeout=60,
                       check=False)
    assert p.returncode == 0, p.stderr[-2000:]
    out: dict[str, Any] = json.loads(p.stdout)
    assert out["site"].startswith(str(root)), "the copy was not the tree imported"
    return out, p.stderr


def test_an_edited_source_runs_as_edited(tmp_path: Path) -> None:
    """An edit after the build runs as edited, the whole group from source, silently."""
    _skip_if_edited()
    root = _tree(tmp_path)
    out, err = _probe(root)
    assert out["compiled"] and out["site"].endswith(".so") and err == ""
    with open(root / "teleopnet" / "delay_rate.py", "a", encoding="utf-8") as f:
        f.write("\n# an edit after the build\n")
    out, err = _probe(root)
    assert not out["compiled"]
    # the whole group runs from source (compiled modules call each other natively)
    assert out["site"].endswith("site.py") and out["channel"].endswith("channel.py")
    assert out["why"] == "teleopnet/delay_rate.py changed since it was compiled" and err == ""


def test_without_a_manifest_no_shim_is_imported(tmp_path: Path) -> None:
    """A partial or an old build: the extensions beside the sources are never used unvalidated."""
    _skip_if_edited()
    root = _tree(tmp_path)
    (root / "teleopnet" / "compiled.json").unlink()
    out, err = _probe(root)
    assert not out["compiled"] and out["site"].endswith("site.py") and err == ""
    out, err = _probe(_tree(tmp_path / "b"), {"TELEOPNET_NATIVE": "0"})
    assert not out["compiled"] and out["why"] == "TELEOPNET_NATIVE=0" and err == ""
    assert out["channel"].endswith("channel.py")


def _manifest(root: Path, sources: dict[str, str]) -> Path:
    m = root / "compiled.json"
    m.write_text(json.dumps({"group": "g", "sources": sources}), encoding="utf-8")
    return m


def test_decide(tmp_path: Path) -> None:
    (tmp_path / "pkg").mkdir()
    src = tmp_path / "pkg" / "mod.py"
    src.write_text("x = 1\n", encoding="utf-8")
    digest = hashlib.sha256(src.read_bytes()).hexdigest()
    m = _manifest(tmp_path, {"pkg/mod.py": digest})
    d = native.decide(m, tmp_path, {})
    assert d.compiled and d.why == "" and d.modules == {"pkg.mod": src}
    assert not native.decide(m, tmp_path, {"TELEOPNET_NATIVE": "0"}).compiled
    assert native.decide(m, tmp_path, {"TELEOPNET_NATIVE": "1"}).compiled
    src.write_text("x = 2\n", encoding="utf-8")
    d = native.decide(m, tmp_path, {})
    assert not d.compiled and d.why == "pkg/mod.py changed since it was compiled"
    src.unlink()
    assert not native.decide(m, tmp_path, {}).compiled
    assert native.decide(tmp_path / "missing.json", tmp_path, {}).why == \
        "not compiled (no build manifest)"
    m.write_text("{not json", encoding="utf-8")
    d = native.decide(m, tmp_path, {})
    assert not d.compiled and d.why.startswith("build manifest unreadable")


def test_the_manifest_lists_what_setup_compiles() -> None:
    """setup.py's COMPILED and the installed manifest agree (a module added to one only would
    silently stay Python, or be checked against nothing)."""
    text = (native.ROOT / "setup.py").read_text(encoding="utf-8")
    block = text.split("COMPILED = (", 1)[1].split(")", 1)[0]
    listed = sorted(line.strip().strip('",') for line in block.splitlines()
                    if line.strip().startswith('"'))
    data = json.loads(native.MANIFEST.read_text(encoding="utf-8"))
    assert sorted(data["sources"]) == listed
    assert all((native.ROOT / rel).is_file() for rel in listed)


def _probe_twins(root: Path) -> tuple[dict[str, Any], str]:
    code = ("import json\nfrom teleopnet import native\nfrom teleopnet.laws import _ports\n"
            "from teleopnet.arm import Arm\n"
            "print(json.dumps({'ports': _ports._C is not None, 'rk4': Arm.load('planar2').native,"
            " 'rk4_again': Arm.load('sample6').native, 'file': _ports.__file__, "
            "'off': native.TWIN_OFF, 'describe': native.describe()}))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root,
                       env={**os.environ, "PYTHONPATH": str(root)}, timeout=60, check=False)
    assert p.returncode == 0, p.stderr[-2000:]
    out: dict[str, Any] = json.loads(p.stdout)
    assert out["file"].startswith(str(root)), "the copy was not the tree imported"
    return out, p.stderr


def _skip_unless_twins_built() -> None:
    from teleopnet.laws import _ports

    Arm.load("planar2")
    off = {k: v for k, v in native.TWIN_OFF.items() if "changed since" in v}
    if _ports._C is None and off:
        pytest.skip(f"{off}: checked after the next `pip install -e .`")


def test_an_edited_reference_turns_its_twin_off(tmp_path: Path) -> None:
    """Editing a twin's Python reference (a port's equations) runs the edit, not the C code
    built beside the old one; an edit outside the reference leaves the twin on; an edited C
    source not rebuilt runs the reference too; the other twin is unaffected; nothing is printed
    (``native.describe`` says it); a rebuild records the reference as it is then."""
    _skip_unless_twins_built()
    root = _tree(tmp_path)
    out, err = _probe_twins(root)
    assert out["ports"] and out["rk4"] and out["rk4_again"] and err == ""
    assert "_rk4: C" in out["describe"] and "_ports_c: C" in out["describe"]
    ports = root / "teleopnet" / "laws" / "_ports.py"
    with open(ports, "a", encoding="utf-8") as f:
        f.write("\n# an edit after the build, outside the reference\n")
    out, err = _probe_twins(root)
    assert out["ports"] and out["rk4"] and err == ""
    text = ports.read_text(encoding="utf-8")
    edited = text.replace("s_plus = (tau_s + b * dq_s) / r2b  # (13)",
                          "s_plus = (tau_s + b * dq_s) / r2b  # (13), as edited")
    assert edited != text
    ports.write_text(edited, encoding="utf-8")
    out, err = _probe_twins(root)
    assert not out["ports"] and out["rk4"] and err == ""
    assert out["off"] == {"teleopnet.laws._ports_c": "LocalPort._solve, RemotePort._solve "
                          "changed since teleopnet.laws._ports_c was built"}
    with open(root / "teleopnet" / "_rk4.cpp", "a", encoding="utf-8") as f:
        f.write("\n// an edit after the build\n")
    out, err = _probe_twins(root)
    assert not out["rk4"] and not out["rk4_again"] and err == ""
    assert out["off"]["teleopnet._rk4"] == "teleopnet/_rk4.cpp changed since teleopnet._rk4 " \
        "was built"
    (root / "teleopnet" / "twins.json").unlink()  # an older build: nothing runs unchecked
    ports.write_text(text, encoding="utf-8")
    out, err = _probe_twins(root)
    assert not out["ports"] and not out["rk4"] and err == ""


def _twins_manifest(root: Path, src: Path, ref: Path, functions: list[str]) -> Path:
    digest = source_digest(ref, tuple(functions))
    m = root / "twins.json"
    m.write_text(json.dumps({"pkg.twin": {
        "source": {"pkg/twin.c": hashlib.sha256(src.read_bytes()).hexdigest()},
        "reference": {"path": "pkg/ref.py", "functions": functions, "sha256": digest}}}),
        encoding="utf-8")
    return m


def test_twin_problem(tmp_path: Path) -> None:
    (tmp_path / "pkg").mkdir()
    ref, src = tmp_path / "pkg" / "ref.py", tmp_path / "pkg" / "twin.c"
    ref.write_text("def f(x):\n    return x + 1\n\n\ndef g():\n    pass\n", encoding="utf-8")
    src.write_text("int x;\n", encoding="utf-8")
    spec = importlib.util.spec_from_file_location("pkg.ref", ref)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    m = _twins_manifest(tmp_path, src, ref, ["f"])
    assert native.twin_problem("pkg.twin", (mod.f,), m, tmp_path) is None
    assert native.twin_problem("pkg.other", (mod.f,), m, tmp_path) == "not recorded as built"
    assert native.twin_problem("pkg.twin", (mod.f,), tmp_path / "none.json", tmp_path) == \
        "not recorded as built"
    ref.write_text(ref.read_text(encoding="utf-8").replace("pass", "return 2"), encoding="utf-8")
    assert native.twin_problem("pkg.twin", (mod.f,), m, tmp_path) is None  # g is not f's
    ref.write_text(ref.read_text(encoding="utf-8").replace("x + 1", "x + 2"), encoding="utf-8")
    assert native.twin_problem("pkg.twin", (mod.f,), m, tmp_path) == \
        "f changed since pkg.twin was built"
    ref.unlink()  # no source to check (a .pyc-only install): the reference runs
    assert native.twin_problem("pkg.twin", (mod.f,), m, tmp_path) == \
        "f changed since pkg.twin was built"
    src.write_text("int y;\n", encoding="utf-8")
    assert native.twin_problem("pkg.twin", (mod.f,), m, tmp_path) == \
        "pkg/twin.c changed since pkg.twin was built"
    m.write_text("[1, 2]", encoding="utf-8")
    assert native.twin_problem("pkg.twin", (mod.f,), m, tmp_path) == "not recorded as built"


def test_the_twins_manifest_lists_what_setup_builds() -> None:
    """setup.py's TWINS and the installed manifest agree, and the manifest recorded each
    reference as its source is now (a skip after an edit: checked after the next build)."""
    _skip_unless_twins_built()
    text = (native.ROOT / "setup.py").read_text(encoding="utf-8")
    block = text.split("TWINS = {", 1)[1].split("}\n", 1)[0]
    data = json.loads(native.TWINS_MANIFEST.read_text(encoding="utf-8"))
    assert set(data) == {"teleopnet._rk4", "teleopnet.laws._ports_c"}
    for name, rec in data.items():
        (rel,) = rec["source"]
        ref = rec["reference"]
        assert f'"{name}": ("{rel}", "{ref["path"]}",' in " ".join(block.split())
        assert ref["sha256"] == source_digest(native.ROOT / ref["path"], tuple(ref["functions"]))
