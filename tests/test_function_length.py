"""No function over 80 lines in the library or the processes (issue: a contributor reads them);
measured with ``ast`` from the ``def`` line to the last line of the body, docstring included."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MAX_LINES = 80


def long_functions(root: Path) -> list[str]:
    out = []
    for pkg in ("teleopnet", "sites", "netem"):
        for f in sorted((root / pkg).rglob("*.py")):
            tree = ast.parse(f.read_text(encoding="utf-8"), str(f))
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = (node.end_lineno or node.lineno) - node.lineno + 1
                    if n > MAX_LINES:
                        out.append(f"{f.relative_to(root)}:{node.lineno} {node.name} {n} lines")
    return out


def test_no_function_over_80_lines() -> None:
    assert long_functions(ROOT) == []


def test_the_check_sees_a_long_function(tmp_path: Path) -> None:
    (tmp_path / "teleopnet").mkdir()
    (tmp_path / "sites").mkdir()
    (tmp_path / "netem").mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_LINES))
    (tmp_path / "teleopnet" / "m.py").write_text(f"def f():\n{body}\n", encoding="utf-8")
    assert long_functions(tmp_path) == [f"teleopnet/m.py:1 f {MAX_LINES + 1} lines"]
