"""Each law's gains table: its schema derived from the ``Gains`` dataclass (bounds, units,
defaults), and a law whose gains have no schema refused when it is resolved, in one line."""

from __future__ import annotations

import math
from dataclasses import dataclass

import msgspec
import pytest

from teleopnet.errors import ConfigError
from teleopnet.laws import REGISTRY
from teleopnet.laws.base import Gains, gain_units
from teleopnet.laws.pd_d import PDd
from teleopnet.laws.registry import check_law_class


@pytest.mark.parametrize("name", list(REGISTRY))
def test_an_empty_table_is_the_defaults_and_every_float_is_bounded(name: str) -> None:
    g = REGISTRY[name].GainsT
    assert g.from_mapping({}) == g()
    units = gain_units(g)
    for f in msgspec.inspect.type_info(g.schema()).fields:  # type: ignore[attr-defined]
        t = f.type
        if isinstance(t, msgspec.inspect.Metadata):
            assert (t.extra_json_schema or {}).get("description") == units.get(f.name)
            t = t.type
        if isinstance(t, msgspec.inspect.FloatType):
            assert (t.ge == 0.0) if f.name in g.NONNEGATIVE else (t.gt == 0.0), f.name
            with pytest.raises(ConfigError, match=rf"^w\.{f.name} = nan: must be a finite ") as ei:
                g.from_mapping({f.name: math.nan}, "w")
            unit = f" ({units[f.name]})" if f.name in units else ""
            assert str(ei.value).endswith(("> 0" if t.gt == 0.0 else ">= 0") + unit)
        else:
            assert isinstance(t, msgspec.inspect.BoolType), f.name


def test_units_come_from_the_field_comments() -> None:
    assert gain_units(REGISTRY["pd+d"].GainsT) == {
        "K_l": "N·m/rad", "K_r": "N·m/rad", "K_d": "N·m·s/rad", "B_l": "N·m·s/rad",
        "B_r": "N·m·s/rad"}  # (use_gamma: no unit)
    assert gain_units(REGISTRY["r-sync"].GainsT)["lam"] == "1/s"


def test_values_become_the_dataclass_the_laws_read() -> None:
    g = REGISTRY["pd+d"].GainsT.from_mapping({"B_l": 3, "use_gamma": False}, "w")
    assert type(g) is REGISTRY["pd+d"].GainsT and g.B_l == 3.0  # type: ignore[attr-defined]
    assert isinstance(g.B_l, float) and g.use_gamma is False  # type: ignore[attr-defined]


def test_a_law_whose_gains_have_no_schema_is_refused_in_one_line() -> None:
    @dataclass(frozen=True, slots=True)
    class OddGains(Gains):
        k: Undefined = 1.0  # type: ignore[name-defined]  # noqa: F821 - the point of the test

    class OddLaw(PDd):
        name = "odd"
        GainsT = OddGains  # type: ignore[assignment]

    with pytest.raises(ConfigError, match=r"^module m: its gains OddGains have no table schema "
                                          r"\(NameError: .*Undefined.*\): make it a frozen "):
        check_law_class(OddLaw, "module m")
    assert check_law_class(PDd, "module m") is PDd
