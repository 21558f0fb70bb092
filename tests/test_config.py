"""teleopnet.config: msgspec's refusals become the project's one-line errors (path, value, the
whole bound, the unit), and nothing but a ConfigError ever leaves ``decode``."""

from __future__ import annotations

from typing import Annotated, Any, Literal

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from msgspec import Meta

from teleopnet.config import Finite, decode, invalid
from teleopnet.errors import ConfigError

Seconds = Annotated[float, Meta(ge=0, le=3600, description="s")]


class Constant(msgspec.Struct, forbid_unknown_fields=True, frozen=True, tag_field="model",
               tag="constant"):
    delay_s: Seconds


class Uniform(msgspec.Struct, forbid_unknown_fields=True, frozen=True, tag_field="model",
              tag="uniform"):
    lo_s: Seconds
    hi_s: Seconds

    def __post_init__(self) -> None:
        if self.lo_s > self.hi_s:
            raise invalid("lo_s", f"must be <= hi_s = {self.hi_s:g}")


class Box(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    size_m: Annotated[tuple[Annotated[float, Meta(gt=0)], ...],
                      Meta(min_length=3, max_length=3, description="m")]


class Table(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    kind: Literal["free", "wall"] = "free"
    stiffness_N_m: Annotated[float, Meta(ge=0, description="N/m")] = 1.0
    offset_m: Finite = 0.0
    count: Annotated[int, Meta(ge=1)] = 2
    enabled: bool = True
    boxes: tuple[Box, ...] = ()
    delay: Constant | Uniform = Constant(0.0)


@pytest.mark.parametrize(("table", "message"), [
    ({"kind": "x"}, 'env.kind = "x": must be one of: free, wall'),
    ({"stiffness_N_m": -1}, "env.stiffness_N_m = -1: must be >= 0 (N/m)"),
    ({"stiffness_N_m": "1"}, 'env.stiffness_N_m = "1": must be a number, got str (N/m)'),
    ({"offset_m": float("nan")}, "env.offset_m = nan: must be a finite number"),
    ({"count": 1.5}, "env.count = 1.5: must be an integer, got float"),
    ({"count": True}, "env.count = true: must be an integer, got bool"),
    ({"enabled": 1}, "env.enabled = 1: must be true or false, got int"),
    ({"boxes": [{"size_m": [1, 2]}]}, "env.boxes[0].size_m = [1, 2]: must have 3 entries (m)"),
    ({"boxes": [{"size_m": [1, 2, -3]}]}, "env.boxes[0].size_m[2] = -3: must be > 0"),
    ({"boxes": [{"size_m": [1, 2, 3], "z": 1}]},
     "env.boxes[0].z = 1: unknown key; allowed: size_m"),
    ({"delay": {"model": "constant", "delay_s": -1}},
     "env.delay.delay_s = -1: must be in [0, 3600] (s)"),
    ({"delay": {"model": "uniform", "lo_s": 2, "hi_s": 1}},
     "env.delay.lo_s = 2: must be <= hi_s = 1"),
    ({"delay": {"model": "zz"}}, 'env.delay.model = "zz": unknown model; allowed: constant, '
                                 "uniform"),
    ({"delay": {"delay_s": 1}}, "env.delay.model: missing; set it to one of: constant, uniform"),
    ({"delay": {"model": "uniform", "lo_s": 1}}, "env.delay.hi_s: missing; it is required (s)"),
    ({"zz": 3}, "env.zz = 3: unknown key; allowed: boxes, count, delay, enabled, kind, "
                "offset_m, stiffness_N_m"),
    ({"delay": 3}, "env.delay = 3: must be a table of keys, got int"),
    ("x", 'env = "x": must be a table of keys, got str'),
])
def test_refusal_is_one_line_with_path_value_bound_unit(table: Any, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        decode(Table, table, "env")
    assert str(e.value) == message


def test_accepted_table_is_typed() -> None:
    t = decode(Table, {"stiffness_N_m": 2, "boxes": [{"size_m": [1, 2, 3]}],
                       "delay": {"model": "uniform", "lo_s": 0.1, "hi_s": 0.2}}, "env")
    assert t.stiffness_N_m == 2.0 and isinstance(t.stiffness_N_m, float)
    assert t.boxes == (Box(size_m=(1.0, 2.0, 3.0)),)
    assert t.delay == Uniform(lo_s=0.1, hi_s=0.2)


_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.sampled_from(["kind", "stiffness_N_m", "offset_m", "count", "enabled", "boxes",
                         "delay", "model", "delay_s", "lo_s", "hi_s", "size_m", "x"]),
        inner, max_size=5),
    max_leaves=12)


@settings(max_examples=300, deadline=None)
@given(_values)
def test_any_table_decodes_or_fails_on_one_line(table: Any) -> None:
    try:
        decode(Table, table, "env")
    except ConfigError as e:
        text = str(e)
        assert text.startswith("env") and "\n" not in text and len(text) < 400
