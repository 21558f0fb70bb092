"""netem's spec tables (``netem.spec``): every field declares its unit and bounds, every table
refuses unknown keys, and a model built in code is checked by the same table as one decoded."""

from __future__ import annotations

from typing import Any

import msgspec
import pytest
from msgspec import inspect as mi

from netem.channel import DirectionSpec
from netem.delay import ParetoDelay, StepsDelay, TraceDelay
from netem.loss import GilbertElliottLoss
from netem.spec import DELAY_TABLES, LOSS_TABLES, DirectionTable, TraceSamples
from teleopnet.errors import ConfigError

TABLES = [*DELAY_TABLES.values(), *LOSS_TABLES.values(), DirectionTable, TraceSamples]


def _leaves(info: Any) -> list[Any]:
    """The scalar types a field's type is made of, each with the Metadata around it."""
    out: list[Any] = []

    def walk(t: Any, meta: list[Any]) -> None:
        if isinstance(t, mi.Metadata):
            walk(t.type, [*meta, t])
        elif isinstance(t, mi.UnionType):
            for u in t.types:
                walk(u, meta)
        elif isinstance(t, (mi.VarTupleType, mi.ListType)):
            walk(t.item_type, meta)
        elif isinstance(t, mi.TupleType):
            for u in t.item_types:
                walk(u, meta)
        elif not isinstance(t, (mi.NoneType, mi.StructType)):
            out.append((t, meta))

    walk(info, [])
    return out


@pytest.mark.parametrize("cls", TABLES, ids=lambda c: c.__name__)
def test_every_number_has_a_unit_and_both_bounds(cls: type[msgspec.Struct]) -> None:
    info = mi.type_info(cls)
    assert isinstance(info, mi.StructType)
    assert info.forbid_unknown_fields, "a typo in a key must not pass silently"
    for f in info.fields:
        for t, meta in _leaves(f.type):
            if isinstance(t, mi.FloatType):
                units = [m.extra_json_schema.get("description") for m in meta
                         if m.extra_json_schema]
                assert any(units), f"{cls.__name__}.{f.encode_name}: no unit (description)"
                assert t.ge is not None or t.gt is not None, f"{f.encode_name}: no lower bound"
                assert t.le is not None or t.lt is not None, f"{f.encode_name}: no upper bound"


def test_direction_table_defaults_are_the_direction_defaults() -> None:
    assert DirectionSpec.from_spec({}, "x") == DirectionSpec()


@pytest.mark.parametrize(("build", "message"), [
    (lambda: TraceDelay((0.0, 0.1), (0.1, 0.3)),
     r"^TraceDelay\.delays_s\[1\] = 0\.3: \|d'\| = 2 since the previous sample violates A4"),
    (lambda: TraceDelay((0.0, 0.0), (0.1, 0.1)), r"^TraceDelay\.times_s\[1\] = 0\.0: must be >"),
    (lambda: TraceDelay((0.0,), (0.1, 0.2)), r"^TraceDelay\.delays_s = \[0\.1, 0\.2\]: must have "
                                             r"as many entries as times_s \(1\)$"),
    (lambda: ParetoDelay(0.1, 2.0, 0.01, cap_s=0.05),
     r"^ParetoDelay\.cap_s = 0\.05: must be > 0\.1"),
    (lambda: StepsDelay(((0.5, 0.1),)),
     r"^StepsDelay\.steps\[0\] = \[0\.5, 0\.1\]: the first step"),
    (lambda: GilbertElliottLoss(0.1, 0.0, where="w"), r"^w\.p_bg = 0\.0: must be in \(0, 1\]"),
    (lambda: GilbertElliottLoss.from_rate(0.9, 1.0, where="axes"),
     r"^axes\.rate = 0\.9: with mean_burst = 1 it needs p_gb = 9 > 1"),
])
def test_a_model_built_in_code_is_checked_by_its_table(build: Any, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        build()
