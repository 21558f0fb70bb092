"""Resolving a controller name to a law class: built-in, entry point, or ``module:Class``.

Every ``--controller`` flag (``teleop sim``, ``demo``, ``check``, ``table1``, ``sweep``,
``teleop-local``/``teleop-remote``) and a scenario's ``controller =`` go through
:func:`resolve` (``teleopnet.laws.get_law``). It accepts, in this order:

1. the name of a built-in law (``teleopnet.laws.REGISTRY``);
2. ``module:Class``: a dotted module path importable in this process and a :class:`Law`
   subclass in it (the two site processes resolve it themselves, so it must be importable
   there too: install its package or put its folder on ``PYTHONPATH``);
3. the name of a law a distribution declares in the entry point group ``teleopnet.laws``
   (``name = "package.module:Class"``; the entry point's name must be the class's ``name``).
   Entry points are discovered once, at the first lookup that is not a built-in name (or at
   :func:`available`), and each is imported when first needed. One that fails to load prints
   one warning line naming its distribution and is skipped: the built-in laws never depend on
   a plug-in.

A law from 2. or 3. is remembered under its ``name`` for the rest of the process, so a later
lookup by that name (a run's metrics, ``lockstep.run(sc, law.name)``) finds the same class.
Every bad input is one :class:`ConfigError` line (unknown name, module not importable, class
missing, not a ``Law`` subclass, missing attributes, a name clashing with another law).
"""

from __future__ import annotations

import importlib
import inspect
import sys
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from teleopnet.errors import ConfigError
from teleopnet.laws.base import Gains, Half, Law

#: the entry point group a distribution declares its laws in
GROUP = "teleopnet.laws"

#: what a law class must define (``Law`` only annotates them)
REQUIRED = ("name", "proposition", "summary", "GainsT", "Local", "Remote", "LOCAL_SENDS",
            "REMOTE_SENDS")

HOWTO = "see docs/adding-a-law.md"


@dataclass(frozen=True, slots=True)
class Source:
    """A resolvable law and where it comes from: ``built-in``, ``entry point <dist>`` or
    ``module <module>``."""

    law: type[Law]
    origin: str


_builtin: dict[str, type[Law]] = {}
#: discovered entry points by name (None: not discovered yet)
_eps: dict[str, EntryPoint] | None = None
#: entry-point laws loaded so far, and the names whose loading failed (warned once)
_ep_loaded: dict[str, Source] = {}
_ep_failed: set[str] = set()
#: laws resolved from module:Class in this process, by their name
_modules: dict[str, Source] = {}


def set_builtins(laws: dict[str, type[Law]]) -> None:
    """Called once by ``teleopnet.laws`` with its ``REGISTRY`` (kept by reference: a law added
    to ``REGISTRY`` later is a built-in too)."""
    global _builtin
    _builtin = laws


def reset() -> None:
    """Forget discovered entry points and resolved module laws (tests)."""
    global _eps
    _eps = None
    _ep_loaded.clear()
    _ep_failed.clear()
    _modules.clear()


def _dist_name(ep: EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    name = getattr(dist, "name", None) if dist is not None else None
    return str(name) if name else "?"


def _discover() -> dict[str, EntryPoint]:
    global _eps
    if _eps is None:
        found: dict[str, EntryPoint] = {}
        try:
            eps = list(entry_points(group=GROUP))
        except Exception as e:  # a broken metadata folder must not break the built-in laws
            _warn(f"cannot read the {GROUP!r} entry points ({type(e).__name__}: {e}); "
                  "only built-in laws are available")
            eps = []
        for ep in eps:
            if ep.name in _builtin:
                _warn(f"entry point {ep.name!r} of distribution {_dist_name(ep)!r} has the name "
                      "of a built-in law and is ignored; rename it")
                continue
            if ep.name in found and found[ep.name].value != ep.value:
                _warn(f"entry point {ep.name!r} is declared by distributions "
                      f"{_dist_name(found[ep.name])!r} and {_dist_name(ep)!r}; using the first")
                continue
            found.setdefault(ep.name, ep)
        _eps = found
    return _eps


def _warn(msg: str) -> None:
    print(f"teleopnet: warning: {msg}", file=sys.stderr)


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split()) or type(e).__name__
    return f"{type(e).__name__}: {text}"


def _load_ep(name: str) -> Source | None:
    """The entry-point law ``name`` (loaded once), or None if it failed (warned once)."""
    if name in _ep_loaded:
        return _ep_loaded[name]
    if name in _ep_failed:
        return None
    ep = _discover()[name]
    dist = _dist_name(ep)
    try:
        obj = ep.load()
        law = check_law_class(obj, f"entry point {name!r} ({ep.value})")
        if law.name != name:
            raise ConfigError(f"entry point {name!r} ({ep.value}): the class is named "
                              f"{law.name!r}; the entry point's name must be the law's name")
    except Exception as e:
        _ep_failed.add(name)
        why = str(e) if isinstance(e, ConfigError) else _one_line(e)
        _warn(f"control law {name!r} of distribution {dist!r} failed to load and is skipped: "
              f"{why}")
        return None
    src = Source(law, f"entry point {dist}")
    _ep_loaded[name] = src
    return src


def check_law_class(obj: Any, where: str) -> type[Law]:
    """``obj`` as a complete :class:`Law` subclass, or a one-line ConfigError."""
    if not (inspect.isclass(obj) and issubclass(obj, Law)):
        kind = type(obj).__name__ if not inspect.isclass(obj) else f"class {obj.__name__}"
        raise ConfigError(f"{where} is not a teleopnet.laws.base.Law subclass (it is a {kind}); "
                          f"{HOWTO}")
    missing = [a for a in REQUIRED if not hasattr(obj, a)]
    if missing:
        raise ConfigError(f"{where}: law class {obj.__name__} does not set "
                          f"{', '.join(missing)}; {HOWTO}")
    if not isinstance(obj.name, str) or not obj.name or ":" in obj.name:
        raise ConfigError(f"{where}: name = {obj.name!r} must be a non-empty string without ':'")
    for attr, base in (("GainsT", Gains), ("Local", Half), ("Remote", Half)):
        v = getattr(obj, attr)
        if not (inspect.isclass(v) and issubclass(v, base)):
            raise ConfigError(f"{where}: {attr} must be a subclass of "
                              f"teleopnet.laws.base.{base.__name__}; {HOWTO}")
    try:  # the [gains."<law>"] schema, derived from the fields (once): fails here, not at a run
        obj.GainsT.schema()
    except Exception as e:
        raise ConfigError(f"{where}: its gains {obj.GainsT.__name__} have no table schema "
                          f"({_one_line(e)}): make it a frozen dataclass of float and bool "
                          f"fields with defaults; {HOWTO}") from None
    return obj


def _import(spec: str) -> Source:
    module, _, cls = spec.partition(":")
    if not module or not cls or ":" in cls or not all(p.isidentifier() for p in module.split(".")
                                                     ) or not cls.isidentifier():
        raise ConfigError(f"controller {spec!r}: give a law's name or module:Class (a dotted "
                          "module path and a class name, e.g. my_law.law:SymmetricPd)")
    try:
        mod = importlib.import_module(module)
    except Exception as e:  # not there, or a syntax or run-time error in it: one line
        if (isinstance(e, ModuleNotFoundError) and e.name
                and (module == e.name or module.startswith(e.name + "."))):
            raise ConfigError(f"controller {spec!r}: no module named {e.name!r} in this Python; "
                              "install its package (pip install -e DIR) or put the folder "
                              "holding it on PYTHONPATH") from None
        raise ConfigError(f"controller {spec!r}: importing {module!r} failed: "
                          f"{_one_line(e)}") from None
    if not hasattr(mod, cls):
        laws = sorted(n for n, v in vars(mod).items()
                      if inspect.isclass(v) and issubclass(v, Law) and v is not Law)
        has = f"; it has: {', '.join(laws)}" if laws else "; it defines no Law subclass"
        raise ConfigError(f"controller {spec!r}: module {module!r} has no class {cls!r}{has}")
    law = check_law_class(getattr(mod, cls), f"controller {spec!r}")
    clash = _clash(law)
    if clash:
        raise ConfigError(f"controller {spec!r}: its name {law.name!r} is already the name of "
                          f"the {clash} law; give the class another name")
    src = Source(law, f"module {module}")
    _modules[law.name] = src
    return src


def _clash(law: type[Law]) -> str | None:
    """Where another law with ``law``'s name comes from (None: no clash, or the same class)."""
    if law.name in _builtin:
        return "built-in" if _builtin[law.name] is not law else None
    if law.name in _modules and _modules[law.name].law is not law:
        return _modules[law.name].origin
    if law.name in _discover():
        src = _load_ep(law.name)
        if src is not None and src.law is not law:
            return src.origin
    return None


def resolve_source(spec: str) -> Source:
    """The law ``spec`` names and its origin, or a one-line ConfigError."""
    if spec in _builtin:
        return Source(_builtin[spec], "built-in")
    if ":" in spec:
        return _import(spec)
    if spec in _modules:
        return _modules[spec]
    if spec in _discover():
        src = _load_ep(spec)
        if src is not None:
            return src
        raise ConfigError(f"controller {spec!r}: its distribution failed to load it (see the "
                          "warning above)")
    names = [*_builtin, *(n for n in _discover() if n not in _ep_failed), *_modules]
    hint = (" (for a class in a module write module:Class, e.g. my_law.law:SymmetricPd)"
            if "." in spec else "; or give module:Class")
    raise ConfigError(f"unknown controller {spec!r}; choose one of: {', '.join(names)}{hint}")


def resolve(spec: str) -> type[Law]:
    """The law class ``spec`` names (see the module docstring), or a one-line ConfigError."""
    return resolve_source(spec).law


def available() -> dict[str, Source]:
    """Every law resolvable by name here: built-ins, the entry points that load (each failure
    warned once), and the module laws resolved so far in this process."""
    out = {n: Source(law, "built-in") for n, law in _builtin.items()}
    for name in _discover():
        src = _load_ep(name)
        if src is not None:
            out[name] = src
    for name, src in _modules.items():
        out.setdefault(name, src)
    return out
