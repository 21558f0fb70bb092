"""Which compiled parts run: the mypyc-compiled tick modules and the C/C++ twins (the RK4 step,
the scattering ports).

``pip install -e .`` compiles the modules of the 1 kHz tick listed in ``setup.py``'s ``COMPILED``
(the Ṫ estimator, the site, the channel, the simulator loop, …) with mypyc, from their
unchanged source, into one shared library (``teleopnet/compiled__mypyc.*.so``, one shim ``.so``
per module beside its ``.py``), and writes ``teleopnet/compiled.json``: the sha256 of every
source it compiled. The source stays the readable reference; the compiled code does the same
operations in the same order (C doubles are IEEE doubles, built with ``-ffp-contract=off``), so
results are the same bits (``tests/test_compiled.py`` runs the golden lockstep cases both ways).

At the first import of ``teleopnet``, ``netem`` or ``sites`` this module decides, for the whole
group at once (compiled modules call each other natively, so a mix would run stale code):

- the compiled modules run when the manifest exists, every listed source still has the hash it
  was compiled from, and ``TELEOPNET_NATIVE`` is not ``0``;
- otherwise every module of the three packages is imported from its ``.py`` (a finder placed
  first on ``sys.meta_path``; it also keeps a shim of an earlier or a partial build, or of a
  module no longer compiled, from being imported). An edited source therefore runs as edited,
  silently: no line on stderr, no failing test (``teleop bench sim`` says what runs,
  :func:`describe`); ``pip install -e .`` compiles it again. ``TELEOPNET_NATIVE=0``
  also turns off the C/C++ twins (:func:`extension`: the RK4 step of ``teleopnet.arm``, the
  ports of ``teleopnet.laws._ports``): the whole Python reference runs.

The twins follow the same rule, each on its own (:func:`extension`): the build records in
``teleopnet/twins.json`` the sha256 of a twin's C/C++ source and of its Python reference's source
(the reference functions' text, ``teleopnet._digest``; ``setup.py`` ``TWINS``), and the twin runs
only while both still hold; otherwise its reference runs, silently. No digest is kept by hand:
a rebuild records the reference as it is then, and a twin not made to do the same as an edited
reference is caught by the bits tests (``tests/test_native_rk4.py``, ``test_native_ports.py``).

The classes marked ``@mypyc_attr(native_class=False)`` in the compiled modules (the configs and
specs, ``Trace``, ``SimResult``) stay plain Python classes with compiled methods: mypyc's native
classes check argument types in their constructor (a TypeError instead of the one-line
``ConfigError``), have no ``__dict__`` and do not pickle as they were. ``WireError`` is a plain
class of ``teleopnet.errors`` (not compiled; the operator messages' error subclasses it).

Nothing here is on the tick: it runs once per process, before any compiled module is imported.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import inspect
import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from teleopnet._digest import source_digest

#: the installed tree's root (the directory holding ``teleopnet/``, ``netem/``, ``sites/``)
ROOT = Path(__file__).resolve().parent.parent
MANIFEST = ROOT / "teleopnet" / "compiled.json"


@dataclass(frozen=True)
class Decision:
    """What :func:`decide` found: ``compiled`` (the group runs compiled), ``modules`` (the
    names the build compiled), ``why`` (a reason when not compiled; empty when it is)."""

    compiled: bool
    modules: dict[str, Path]
    why: str


def _module_name(rel: str) -> str:
    return rel.removesuffix(".py").replace("/", ".")


def decide(manifest: Path = MANIFEST, root: Path = ROOT,
           env: dict[str, str] | None = None) -> Decision:
    """Decide from the manifest, the sources' hashes and the environment (pure: no import)."""
    env = dict(os.environ) if env is None else env
    try:
        data = json.loads(manifest.read_text(encoding="utf-8"))
        sources: dict[str, str] = dict(data["sources"])
    except FileNotFoundError:
        return Decision(False, {}, "not compiled (no build manifest)")
    except (OSError, ValueError, KeyError, TypeError) as e:
        return Decision(False, {}, f"build manifest unreadable ({e})")
    modules = {_module_name(rel): root / rel for rel in sources}
    if env.get("TELEOPNET_NATIVE", "1") == "0":
        return Decision(False, modules, "TELEOPNET_NATIVE=0")
    changed = _first_changed(sources, root)
    if changed is not None:
        return Decision(False, modules, f"{changed} changed since it was compiled")
    return Decision(True, modules, "")


def _first_changed(sources: dict[str, str], root: Path) -> str | None:
    """The first of ``sources`` (path relative to ``root`` → sha256) whose file no longer has
    that hash (a deleted file counts as changed), or None."""
    for rel, digest in sources.items():
        try:
            now = hashlib.sha256((root / rel).read_bytes()).hexdigest()
        except OSError:
            now = ""
        if now != digest:
            return rel
    return None


class _SourceFinder(importlib.abc.MetaPathFinder):
    """Imports every module of our packages from its ``.py``, whatever compiled file sits
    beside it (a shim left by an earlier or a partial build included), except the ones the
    manifest validated (``keep``)."""

    PACKAGES = ("teleopnet", "netem", "sites")

    def __init__(self, keep: frozenset[str]) -> None:
        self.keep = keep

    def find_spec(self, fullname: str, path: object = None,
                  target: object = None) -> importlib.machinery.ModuleSpec | None:
        top, _, rest = fullname.partition(".")
        if not rest or top not in self.PACKAGES or fullname in self.keep:
            return None
        src = ROOT.joinpath(*fullname.split(".")).with_suffix(".py")
        if not src.is_file():
            return None  # an extension without a source (teleopnet._rk4, the mypyc library)
        return importlib.util.spec_from_file_location(fullname, src)


def _install() -> Decision:
    d = decide()
    early = sorted(m for m in d.modules if m in sys.modules)
    if early:  # cannot happen through the packages' __init__; say it rather than mix silently
        print(f"teleopnet: {', '.join(early)} imported before teleopnet.native", file=sys.stderr)
    sys.meta_path.insert(0, _SourceFinder(frozenset(d.modules) if d.compiled else frozenset()))
    return d


#: the decision of this process
DECISION = _install()
#: True when the mypyc-compiled modules run
COMPILED = DECISION.compiled


#: written by the build: per C/C++ twin, the sha256 of the source it was built from and of its
#: Python reference's source (``setup.py`` ``TWINS``, ``teleopnet._digest``)
TWINS_MANIFEST = ROOT / "teleopnet" / "twins.json"


#: :func:`twin_problem`'s reason for a twin the build did not record (an old or a partial build)
NOT_RECORDED = "not recorded as built"


def twin_problem(name: str, reference: tuple[Callable[..., Any], ...],
                 manifest: Path = TWINS_MANIFEST, root: Path = ROOT) -> str | None:
    """Why the built twin ``name`` must not run (pure: no import), or None: :data:`NOT_RECORDED`,
    its C/C++ source changed since the build, or its Python reference (``reference``, the
    functions) is not the source it was built beside: an edited reference runs as edited."""
    try:
        rec = dict(json.loads(manifest.read_text(encoding="utf-8"))[name])
        sources = {str(rel): str(digest) for rel, digest in dict(rec["source"]).items()}
        built_ref = str(dict(rec["reference"])["sha256"])
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return NOT_RECORDED
    changed = _first_changed(sources, root)
    if changed is not None:
        return f"{changed} changed since {name} was built"
    try:
        path = Path(inspect.getsourcefile(reference[0]) or "")
    except TypeError:
        path = Path()
    if source_digest(path, tuple(f.__qualname__ for f in reference)) != built_ref:
        names = ", ".join(f.__qualname__ for f in reference)
        return f"{names} changed since {name} was built"
    return None


#: per twin of this process: why it does not run (a missing entry: it runs); what
#: ``teleop bench sim`` and :func:`describe` report, never printed on start
TWIN_OFF: dict[str, str] = {}
_problems: dict[str, str | None] = {}  # per process: the sources do not change under it


def extension(name: str, *reference: Callable[..., Any]) -> Any | None:
    """The optional C/C++ twin ``name`` of the Python functions ``reference`` (the same
    operations, the same bits; built by ``pip install -e .``), or None, and then the reference
    runs, silently (:data:`TWIN_OFF` says why): when the twin was not built (no compiler at
    install time) or cannot load, when ``TELEOPNET_NATIVE=0``, when its source or its
    reference's source changed since the build (:func:`twin_problem`, read once per process)."""
    if os.environ.get("TELEOPNET_NATIVE", "1") == "0":
        TWIN_OFF[name] = "TELEOPNET_NATIVE=0"
        return None
    if name not in _problems:
        _problems[name] = twin_problem(name, reference)
    problem = _problems[name]
    if problem is not None:
        TWIN_OFF[name] = problem
        return None
    try:
        module = importlib.import_module(name)
    except ImportError as e:
        TWIN_OFF[name] = f"cannot load ({e})"
        return None
    TWIN_OFF.pop(name, None)
    return module


def describe() -> str:
    """One line: what of the compiled parts this process runs, and why not the rest."""
    parts = ["mypyc modules: " + ("compiled" if COMPILED else f"Python ({DECISION.why})")]
    for name in ("teleopnet._rk4", "teleopnet.laws._ports_c"):
        if name in _problems:
            why = TWIN_OFF.get(name)
            parts.append(f"{name.rsplit('.', 1)[-1]}: " + ("C" if why is None else
                                                           f"Python ({why})"))
    return "; ".join(parts)


def is_compiled(module: object) -> bool:
    """True if ``module`` (a module object) was loaded from a compiled extension."""
    f = getattr(module, "__file__", "") or ""
    return f.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES))
