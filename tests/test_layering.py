"""The layering of the source, read with ``ast`` (nothing is imported):

- ``teleopnet`` is the library: it imports neither ``sites`` (the site processes) nor
  ``netem.proxy`` (the proxy process); of ``netem`` it imports only the impairment models listed in
  :data:`NETEM_MODELS` (library code still living in ``netem/``, see there);
- ``sites`` and ``netem`` never import each other (their shared plumbing is
  ``teleopnet.process``);
- no module imports a ``_private`` name of another module of the project;
- no import inside a function dodges a cycle: a function-level import of a module that (through
  module-level imports) imports this one is reported. Function-level imports that remain keep a
  command's start cheap (``teleop --help`` does not load Pinocchio, MuJoCo or Dask).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("teleopnet", "sites", "netem")

#: netem's impairment models (and the spec checks and trace files they are built from), which the
#: lockstep simulator, the scenario loader and the sweep run in-process. Nothing else of ``netem``
#: (the proxy process) is imported by the library.
NETEM_MODELS = frozenset({
    "netem", "netem.channel", "netem.delay", "netem.delay_traces", "netem.loss", "netem.spec",
})


def _modules(root: Path) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = f.relative_to(root).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = f
    return out


def _imports(name: str, path: Path) -> list[tuple[int, str, list[str]]]:
    """(line, imported module, names) of every import statement, at any depth."""
    is_pkg = path.name == "__init__.py"
    out: list[tuple[int, str, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:  # relative: resolve against this module's package
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([mod] if mod else []))
            out.append((node.lineno, mod, [a.name for a in node.names]))
    return out


def _imports_split(name: str, path: Path) -> tuple[list[str], list[tuple[int, str]]]:
    """(modules imported at module level, (line, module) imported inside a function)."""
    is_pkg = path.name == "__init__.py"
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    inner: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inner |= {id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
    top: list[str] = []
    lazy: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        mods: list[str] = []
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        if isinstance(node, ast.Import):
            mods = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module != "__future__":
            mod = node.module or ""
            if node.level:
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([mod] if mod else []))
            mods = [mod] + [f"{mod}.{a.name}" for a in node.names]
        if not mods:
            continue
        if id(node) in inner:
            lazy += [(node.lineno, m) for m in mods]
        else:
            top += mods
    return top, lazy


def cycle_dodges(root: Path) -> list[str]:
    """Function-level imports of a module that imports the importer back at module level
    (``TYPE_CHECKING`` blocks count as module level: a conservative reading)."""
    modules = _modules(root)
    graph: dict[str, set[str]] = {}
    lazy: dict[str, list[tuple[int, str]]] = {}
    for name, path in modules.items():
        top, inner = _imports_split(name, path)
        parents = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 1)}
        graph[name] = {m for m in top if m in modules and m != name} | (parents & set(modules))
        lazy[name] = [(line, m) for line, m in inner if m in modules and m != name]

    def reach(start: str) -> set[str]:
        seen: set[str] = set()
        todo = [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    return [f"{modules[a].relative_to(root)}:{line}: imports {b} inside a function, and {b} "
            f"imports {a}: a cycle dodged" for a, items in lazy.items() for line, b in items
            if a in reach(b)]


def test_no_function_level_import_dodges_a_cycle() -> None:
    assert cycle_dodges(ROOT) == []


def test_a_dodged_cycle_is_found(tmp_path: Path) -> None:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "teleopnet" / "a.py").write_text("import teleopnet.b\n")
    (tmp_path / "teleopnet" / "b.py").write_text("def f():\n    from teleopnet import a\n")
    found = cycle_dodges(tmp_path)
    assert len(found) == 1 and "teleopnet/b.py:2" in found[0], found


def _is_private(n: str) -> bool:
    return n.startswith("_") and not n.startswith("__")


def violations(root: Path) -> list[str]:
    """One line per import that breaks the layering, ``path:line: what``."""
    modules = _modules(root)
    bad: list[str] = []
    for name, path in modules.items():
        top = name.split(".")[0]
        where = f"{path.relative_to(root)}"
        for line, mod, names in _imports(name, path):
            target = mod.split(".")[0]
            if target not in PACKAGES:
                continue
            if top == "teleopnet" and target == "sites":
                bad.append(f"{where}:{line}: the library imports the site process {mod}")
            if top == "teleopnet" and target == "netem" and mod not in NETEM_MODELS:
                bad.append(f"{where}:{line}: the library imports the proxy process {mod}")
            if {top, target} == {"sites", "netem"}:
                bad.append(f"{where}:{line}: {top} imports {mod} (processes never import "
                           "each other: use teleopnet.process)")
            if mod != name:
                # `from pkg import _mod` names a private submodule, as bad as a private name
                for n in names:
                    if _is_private(n):
                        bad.append(f"{where}:{line}: imports the private name {n} of {mod}")
    return bad


def test_the_source_is_layered() -> None:
    assert violations(ROOT) == []


def test_every_package_is_read() -> None:
    mods = _modules(ROOT)
    for m in ("teleopnet.process", "teleopnet.demo", "sites.runner", "netem.proxy",
              "teleopnet.station.cli"):
        assert m in mods


@pytest.mark.parametrize(("path", "text", "what"), [
    ("teleopnet/x.py", "def f():\n    from sites.runner import run\n", "site process"),
    ("teleopnet/x.py", "from netem.proxy import build_parser\n", "proxy process"),
    ("teleopnet/x.py", "import netem.proxy\n", "proxy process"),
    ("netem/x.py", "from sites.runner import StopFlag\n", "processes never import"),
    ("sites/x.py", "from netem import proxy\n", "processes never import"),
    ("teleopnet/x.py", "from teleopnet.demo import _connectable\n", "private name _connectable"),
    ("teleopnet/sub/x.py", "from ..demo import _connectable\n", "private name _connectable"),
    ("netem/channel.py", "from netem.spec import _PLAIN_KEY\n", "private name _PLAIN_KEY"),
])
def test_a_break_is_found(tmp_path: Path, path: str, text: str, what: str) -> None:
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    f = tmp_path / path
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(text)
    found = violations(tmp_path)
    assert len(found) == 1 and what in found[0], found
