"""Build glue for the optional C++ RK4 step ``teleopnet._rk4`` (everything else is in
pyproject.toml).

The extension compiles against the Pinocchio headers and libraries that the ``pin`` wheel ships
under ``site-packages/cmeel.prefix`` and the Eigen headers of ``cmeel-eigen`` (both are in
[build-system] requires). It is optional: without a compiler, Python headers or those packages the
build only warns and ``teleopnet.arm`` uses its Python RK4. ``pip install -e .`` builds it in place
(``teleopnet/_rk4.*.so``); re-run it after editing ``teleopnet/_rk4.cpp``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from setuptools import Extension, setup


def _cmeel_dir(relative: str) -> str | None:
    """The first ``<sys.path entry>/cmeel.prefix/<relative>`` that exists."""
    for entry in sys.path:
        candidate = Path(entry or ".") / "cmeel.prefix" / relative
        if candidate.is_dir():
            return str(candidate)
    return None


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


setup(ext_modules=_extensions())
