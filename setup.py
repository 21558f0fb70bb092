"""Build glue for the optional compiled parts (everything else is in pyproject.toml).

1. The C++ RK4 step ``teleopnet._rk4`` (below).
2. The scattering ports' algebra in C, ``teleopnet.laws._ports_c`` (against NumPy's C API only).
3. The per-tick modules (``COMPILED``) compiled by mypyc from their unchanged Python source:
   ``teleopnet.native`` decides at import whether they run compiled (see its docstring).

The extension compiles against the Pinocchio headers and libraries that the ``pin`` wheel ships
under ``site-packages/cmeel.prefix`` and the Eigen headers of ``cmeel-eigen`` (both are in
[build-system] requires). It is optional: without a compiler, Python headers or those packages the
build only warns and ``teleopnet.arm`` uses its Python RK4. ``pip install -e .`` builds it in place
(``teleopnet/_rk4.*.so``); re-run it after editing ``teleopnet/_rk4.cpp`` (until then the Python
RK4 runs: ``TWINS``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import sys
from pathlib import Path
from typing import Any

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

#: The modules of the 1 kHz tick that mypyc compiles (their source stays the reference and is
#: what runs when ``TELEOPNET_NATIVE=0`` or when a source no longer matches the build).
COMPILED = (
    "teleopnet/delay_rate.py",
    "teleopnet/site.py",
    "teleopnet/energy.py",
    "teleopnet/lockstep.py",
    "teleopnet/packet.py",
    "teleopnet/human.py",
    "teleopnet/environment.py",
    "teleopnet/safety.py",
    "teleopnet/tdpa.py",
    "teleopnet/waves.py",
    "netem/channel.py",
    "teleopnet/wire.py",
    "teleopnet/envelope.py",
    "teleopnet/rt_clock.py",
)
#: The C/C++ twins of a Python reference: the source each is built from, and the reference (its
#: file and functions). The build records in :data:`TWINS_MANIFEST_NAME` the sha256 of the twin's
#: source and of its reference's source as they were; ``teleopnet.native.extension`` runs a twin
#: only while both still hold (an edited reference runs as edited until the next build).
TWINS = {
    "teleopnet._rk4": ("teleopnet/_rk4.cpp", "teleopnet/arm.py",
                       ("Arm._rk4", "Arm.add_gravity")),
    "teleopnet.laws._ports_c": ("teleopnet/laws/_ports_c.c", "teleopnet/laws/_ports.py",
                                ("LocalPort._solve", "RemotePort._solve")),
}
TWINS_MANIFEST_NAME = "twins.json"
#: one shared library for all of them (calls between them stay native)
GROUP = "teleopnet.compiled"
#: written beside it after a complete build: the sha256 of each compiled source (what
#: ``teleopnet.native.MANIFEST`` reads)
MANIFEST_NAME = "compiled.json"


def _sha256(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _source_digest(path: str, qualnames: tuple[str, ...]) -> str | None:
    """``teleopnet._digest.source_digest``, loaded by path (the package cannot be imported
    here: its dependencies are not in the build environment)."""
    spec = importlib.util.spec_from_file_location("_teleopnet_digest", "teleopnet/_digest.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.source_digest(Path(path), qualnames)  # type: ignore[no-any-return]


def _twin_record(name: str) -> dict[str, Any]:
    """What the manifest keeps of a built twin: its source's sha256 and its reference's."""
    source, ref_path, functions = TWINS[name]
    return {"source": {source: _sha256(source)},
            "reference": {"path": ref_path, "functions": list(functions),
                          "sha256": _source_digest(ref_path, functions)}}


def _cmeel_dir(relative: str) -> str | None:
    """The first ``<sys.path entry>/cmeel.prefix/<relative>`` that exists."""
    for entry in sys.path:
        candidate = Path(entry or ".") / "cmeel.prefix" / relative
        if candidate.is_dir():
            return str(candidate)
    return None


def _ports_extension() -> list[Extension]:
    try:
        import numpy
    except ImportError:
        print("teleopnet: numpy missing at build time, the ports stay Python", file=sys.stderr)
        return []
    return [
        Extension(
            "teleopnet.laws._ports_c",
            sources=["teleopnet/laws/_ports_c.c"],
            include_dirs=[numpy.get_include()],
            # -ffp-contract=off: no fused multiply-add, the same roundings as NumPy's
            extra_compile_args=["-O2", "-ffp-contract=off", "-g0"],
            optional=True,
        )
    ]


def _extensions() -> list[Extension]:
    try:
        import pybind11
    except ImportError:
        print("teleopnet: pybind11 missing, building without the C++ RK4 step", file=sys.stderr)
        return []
    pin_include, pin_lib = _cmeel_dir("include/pinocchio"), _cmeel_dir("lib")
    eigen = _cmeel_dir("include/eigen3")
    if pin_include is None or pin_lib is None or eigen is None:
        print("teleopnet: Pinocchio or Eigen headers not found, building without the C++ RK4 "
              "step", file=sys.stderr)
        return []
    include = str(Path(pin_include).parent)
    return [
        Extension(
            "teleopnet._rk4",
            sources=["teleopnet/_rk4.cpp"],
            include_dirs=[pybind11.get_include(), include, eigen],
            library_dirs=[pin_lib],
            # No rpath: `import pinocchio` (teleopnet.arm does it first) has already loaded these
            # libraries, and the loader reuses them by soname.
            libraries=["pinocchio_default", "boost_serialization"],
            define_macros=[
                ("PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION", None),
                # pinocchio_headers' INTERFACE_COMPILE_DEFINITIONS (lib/cmake/pinocchio)
                ("BOOST_MPL_LIMIT_LIST_SIZE", "30"),
                ("BOOST_MPL_LIMIT_VECTOR_SIZE", "30"),
                ("BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", None),
                ("BOOST_FUSION_INVOKE_MAX_ARITY", "12"),
            ],
            # -ffp-contract=off: no fused multiply-add, the same roundings as NumPy's; -g0: the
            # debug info would make the build twice as long and the library 26 MB
            extra_compile_args=["-std=c++17", "-O2", "-ffp-contract=off", "-fvisibility=hidden",
                                "-g0", "-w"],
            language="c++",
            optional=True,
        )
    ]


def _mypyc_extensions() -> list[Any]:
    try:
        from mypyc.build import mypycify
    except ImportError:
        print("teleopnet: mypy (mypyc) missing, the tick's modules stay Python", file=sys.stderr)
        return []
    try:
        exts = mypycify(["--ignore-missing-imports", *COMPILED], opt_level="3",
                        debug_level="0", group_name=GROUP)
    except BaseException as e:  # mypycify exits on a type error: never fail the install
        print(f"teleopnet: mypyc failed ({e}), the tick's modules stay Python", file=sys.stderr)
        return []
    for ext in exts:
        ext.optional = True
        ext.extra_compile_args = [*ext.extra_compile_args, "-ffp-contract=off"]
    return exts


class BuildExt(build_ext):  # type: ignore[misc]
    """Adds the mypyc extensions when the extensions are built (not for metadata) and writes
    the manifest once every one of them was built; builds them in parallel."""

    def finalize_options(self) -> None:
        self._mypyc = _mypyc_extensions()
        self.distribution.ext_modules = [*(self.distribution.ext_modules or []), *self._mypyc]
        super().finalize_options()
        if self.parallel is None:
            self.parallel = os.cpu_count() or 1

    def build_extension(self, ext: Any) -> None:
        super().build_extension(ext)  # raises if it failed (an optional one is then skipped)
        self._built.add(ext.name)

    def _up_to_date(self) -> bool:
        """An in-place build (``pip install -e .`` again, e.g. the quickstart's second line
        after its first) whose every extension is in the tree already, built from the sources
        as they are now (the manifests' sha256): nothing to compile. Every build input besides
        the sources is pinned in [build-system] (NumPy's C API is stable across 2.x)."""
        if not self.inplace or not self.extensions:
            return False
        root = Path(self.get_ext_fullpath(GROUP + "__mypyc")).parent
        try:
            compiled = json.loads((root / MANIFEST_NAME).read_text())["sources"]
            twins = json.loads((root / TWINS_MANIFEST_NAME).read_text())
        except (OSError, ValueError, KeyError, TypeError):
            return False
        mypyc_names = {e.name for e in self._mypyc}
        for ext in self.extensions:
            if not Path(self.get_ext_fullpath(ext.name)).is_file():
                return False
            if ext.name in TWINS and twins.get(ext.name) != _twin_record(ext.name):
                return False
            if ext.name not in TWINS and ext.name not in mypyc_names:
                return False  # an extension this check does not know
        return bool(self._mypyc) and compiled == {path: _sha256(path) for path in COMPILED}

    def run(self) -> None:
        self._built: set[str] = set()
        mypyc = self._mypyc
        if self._up_to_date():
            print("teleopnet: the compiled parts are up to date with their sources, not "
                  "rebuilt", file=sys.stderr)
            return
        super().run()
        manifest = Path(self.get_ext_fullpath(GROUP + "__mypyc")).parent / MANIFEST_NAME
        built = bool(mypyc) and all(e.name in self._built for e in mypyc)
        if built:
            sources = {path: _sha256(path) for path in COMPILED}
            manifest.write_text(json.dumps({"group": GROUP, "sources": sources}, indent=1))
        elif manifest.exists():
            manifest.unlink()  # a partial build: the sources run
        twins = {name: _twin_record(name) for name in sorted(self._built) if name in TWINS}
        twins_manifest = manifest.parent / TWINS_MANIFEST_NAME
        if twins:
            twins_manifest.write_text(json.dumps(twins, indent=1))
        elif twins_manifest.exists():
            twins_manifest.unlink()


setup(ext_modules=[*_extensions(), *_ports_extension()], cmdclass={"build_ext": BuildExt})
