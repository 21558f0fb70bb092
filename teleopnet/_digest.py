"""The sha256 of the source of named functions in a Python file, read with ``ast`` (stdlib only,
no import of the file): what ties a C/C++ twin to the Python reference it does the same as.

The build (``setup.py``, which loads this file by path: the package cannot be imported there)
records the digest of each twin's reference functions as they were when the twin was built;
``teleopnet.native.extension`` computes it again at import and runs the twin only while the two
agree. An edited reference therefore runs as edited until the next ``pip install -e .``, and a
rebuild over a reference whose twin was not made to do the same is caught by the bits tests
(``tests/test_native_rk4.py``, ``tests/test_native_ports.py``), not by a constant kept by hand.
"""

from __future__ import annotations

import ast
import hashlib
from pathlib import Path


def _find(tree: ast.Module, qualname: str) -> ast.AST | None:
    node: ast.AST | None = tree
    for part in qualname.split("."):
        body = getattr(node, "body", [])
        node = next((n for n in body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                         ast.ClassDef)) and n.name == part), None)
        if node is None:
            return None
    return node


def source_digest(path: Path, qualnames: tuple[str, ...]) -> str | None:
    """The sha256 of the source segments of ``qualnames`` (``Class.method`` or ``function``) in
    the file ``path``, in order (decorators included), or None when the file cannot be read or
    parsed or a name is not found in it."""
    try:
        text = path.read_text(encoding="utf-8")
        tree = ast.parse(text)
    except (OSError, UnicodeDecodeError, SyntaxError, ValueError):
        return None
    lines = text.splitlines(keepends=True)
    h = hashlib.sha256()
    for name in qualnames:
        node = _find(tree, name)
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            return None
        first = min([node.lineno, *(d.lineno for d in node.decorator_list)])
        end = node.end_lineno or node.lineno
        h.update(f"{name}\n".encode())
        h.update("".join(lines[first - 1:end]).encode("utf-8"))
    return h.hexdigest()
