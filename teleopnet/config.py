"""The configuration layer: every table the project reads, decoded into its typed schema by msgspec.

Each table (a scenario's ``[safety]``, a ``delay = {model = ...}`` spec, a law's gains, ...) is
declared once as a ``msgspec.Struct`` next to the code that uses it, with its units and bounds in
the annotations (``Annotated[float, Meta(ge=0, description="s")]``). :func:`decode` converts
the TOML table (or a flag's table) into that Struct in one pass and, when msgspec refuses it,
raises the project's one-line :class:`~teleopnet.errors.ConfigError`::

    <where>.<key> = <value>: <what is allowed> [(<unit>)]

naming the field by its whole path (``channel.local_to_remote.delay.delay_s``), the value as the
user wrote it, the whole allowed range read back from the schema (both bounds, not just the one
that failed) and the unit from the field's description.

Checks that span fields (a model's ``lo_s <= hi_s``) live in the Struct's ``__post_init__`` and
raise :func:`invalid`, which :func:`decode` places under the same path.

Why msgspec (and not pydantic v2): it is already installed through viser, it validates in C in
the same pass that builds the object, the message schemas (``teleopnet.schemas``) use it, and
its Structs are plain frozen classes the laws read at no cost.
"""

from __future__ import annotations

import math
import re
import sys
from typing import Annotated, Any, TypeVar

import msgspec
from msgspec import Meta
from msgspec import inspect as mi

from teleopnet.errors import ConfigError

__all__ = ["Finite", "decode", "explain", "field_name", "fmt_value", "invalid"]

T = TypeVar("T")

_PLAIN_KEY = re.compile(r"[A-Za-z0-9_\-]+(\[\d+\])*")
_AT = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.S)
_PATH_PART = re.compile(r"\.([^.\[]+)|\[(\d+)\]")
#: the post-init marker: ``invalid`` writes ``<key>\x1f<message>``
_SEP = "\x1f"


def fmt_value(value: Any) -> str:
    """A value as the user wrote it (TOML-ish), on one short line."""
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, str):
        text = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    elif isinstance(value, float):
        text = repr(value)
    else:
        try:
            text = repr(value)
        except Exception:  # a hostile __repr__ must not turn into another error type
            text = f"<{type(value).__name__}>"
    text = text.replace("\n", "\\n").replace("\r", "\\r")
    return text if len(text) <= 80 else text[:77] + "..."


def field_name(where: str, key: Any) -> str:
    """``<where>.<key>``, the key quoted when it is not a plain name."""
    key_text = key if isinstance(key, str) and _PLAIN_KEY.fullmatch(key) else fmt_value(key)
    return f"{where}.{key_text}" if where else str(key_text)


def invalid(key: str, message: str) -> ValueError:
    """The error a Struct's ``__post_init__`` raises for a check across fields: ``decode``
    reports it as ``<path>.<key> = <value>: <message>``."""
    return ValueError(f"{key}{_SEP}{message}")


def decode(cls: type[T], table: Any, where: str) -> T:
    """``table`` (a TOML table, a dict) as a ``cls``, or the one-line ``ConfigError``.

    ``strict``: a string is not a number, nor a bool an int; an int is a float."""
    try:
        return msgspec.convert(table, cls, strict=True)
    except msgspec.ValidationError as e:
        raise ConfigError(explain(str(e), cls, table, where)) from None


def explain(text: str, cls: Any, table: Any, where: str) -> str:
    """msgspec's validation message made the project's one line (see the module's docstring)."""
    m = _AT.match(text)
    msg, path_text = (m.group("msg"), m.group("path") or "") if m else (text, "")
    parts: list[str | int] = [
        p if p else int(i) for p, i in _PATH_PART.findall(path_text)
    ]
    name = _join(where, parts)
    value, found = _lookup(table, parts)
    info = _info_at(mi.type_info(cls), table, parts)
    if _SEP in msg:  # from ``invalid``, in a __post_init__
        key, why = msg.split(_SEP, 1)
        # the key may name an item below the field (``steps[2]``)
        v, ok = _lookup(value, [p if p else int(i) for p, i in _PATH_PART.findall("." + key)])
        return f"{field_name(name, key)} = {fmt_value(v)}: {why}" if ok else \
            f"{field_name(name, key)}: {why}"
    if msg.startswith("Object contains unknown field `"):
        key = msg[len("Object contains unknown field `"):-1]
        v, _ = _lookup(value, [key])
        allowed = ", ".join(sorted(_field_names(_struct_of(info, value))))
        return f"{field_name(name, key)} = {fmt_value(v)}: unknown key; allowed: {allowed}"
    if msg.startswith("Object missing required field `"):
        key = msg[len("Object missing required field `"):-1]
        unit = _unit(_field_info(_struct_of(info, value), key))
        tag = _tag_values(info, key)
        if tag:
            return f"{field_name(name, key)}: missing; set it to one of: {', '.join(tag)}"
        return f"{field_name(name, key)}: missing; it is required" + (f" ({unit})" if unit else "")
    if msg.startswith("Invalid value ") and parts and isinstance(parts[-1], str):
        # a tagged union's tag (``model``, ``kind``): the tag values are the allowed names
        parent = _info_at(mi.type_info(cls), table, parts[:-1])
        allowed = ", ".join(_tag_values(parent, parts[-1]))
        return f"{name} = {fmt_value(value)}: unknown {parts[-1]}; allowed: {allowed}"
    shown = f"{name} = {fmt_value(value)}" if found else name
    if msg.startswith("Expected `object`"):
        return f"{shown}: must be a table of keys, got {type(value).__name__}"
    return f"{shown}: {_allowed(info, msg, value)}"


def _join(where: str, parts: list[str | int]) -> str:
    out = where
    for p in parts:
        out = f"{out}[{p}]" if isinstance(p, int) else field_name(out, p)
    return out


def _lookup(table: Any, parts: list[str | int]) -> tuple[Any, bool]:
    v = table
    for p in parts:
        try:
            v = v[p]
        except (KeyError, IndexError, TypeError):
            return None, False
    return v, True


def _strip(info: Any) -> Any:
    while isinstance(info, mi.Metadata):
        info = info.type
    return info


def _unit(info: Any) -> str:
    while isinstance(info, mi.Metadata):
        extra = info.extra_json_schema or {}
        if "description" in extra:
            return str(extra["description"])
        info = info.type
    return ""


def _struct_of(info: Any, value: Any) -> Any:
    """The StructType ``value`` decodes to (a tagged union is resolved by its tag)."""
    info = _strip(info)
    if isinstance(info, mi.UnionType):
        structs = [_strip(t) for t in info.types if isinstance(_strip(t), mi.StructType)]
        for s in structs:
            if s.tag_field and isinstance(value, dict) and value.get(s.tag_field) == s.tag:
                return s
        return structs[0] if len(structs) == 1 else None
    return info if isinstance(info, mi.StructType) else None


def _field_info(info: Any, key: str) -> Any:
    s = _strip(info)
    if isinstance(s, mi.StructType):
        for f in s.fields:
            if f.encode_name == key:
                return f.type
    return None


def _field_names(info: Any) -> list[str]:
    s = _strip(info)
    if isinstance(s, mi.StructType):
        names = [f.encode_name for f in s.fields]
        return names + ([s.tag_field] if s.tag_field else [])
    return []


def _tag_values(info: Any, key: str) -> list[str]:
    s = _strip(info)
    types = s.types if isinstance(s, mi.UnionType) else (s,)
    return [str(_strip(t).tag) for t in types
            if isinstance(_strip(t), mi.StructType) and _strip(t).tag_field == key]


def _info_at(info: Any, table: Any, parts: list[str | int]) -> Any:
    """The type info of the value at ``parts`` (a struct's field, a list's item)."""
    value = table
    for p in parts:
        s = _strip(info)
        if isinstance(p, int):
            if isinstance(s, mi.TupleType):  # a fixed-length tuple: a type per position
                info = s.item_types[p] if p < len(s.item_types) else None
            else:
                info = getattr(s, "item_type", None)
        else:
            st = _struct_of(info, value)
            info = _field_info(st, p) if st is not None else None
            if info is None and st is not None and st.tag_field == p:
                return None
        value, _ = _lookup(value, [p])
        if info is None:
            return None
    return info


_NAMES = {
    "float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
    "array": "a list", "object": "a table", "null": "absent",
}


def _allowed(info: Any, msg: str, value: Any) -> str:
    """What the field allows, in words, with both bounds and its unit."""
    unit = _unit(info)
    s = _strip(info)
    if isinstance(s, mi.UnionType):  # an optional field (``x: float | None = None``): its type
        some = [t for t in s.types if not isinstance(_strip(t), mi.NoneType)]
        if len(some) == 1:
            info, s = some[0], _strip(some[0])
            unit = unit or _unit(info)
    got = f", got {type(value).__name__}" if "got `" in msg else ""
    text = ""
    if isinstance(s, mi.LiteralType):
        text = "must be one of: " + ", ".join(str(v) for v in s.values)
    elif isinstance(s, mi.EnumType):
        text = "must be one of: " + ", ".join(str(v.value) for v in s.cls)
    elif isinstance(s, (mi.FloatType, mi.IntType)):
        what = "a number" if isinstance(s, mi.FloatType) else "an integer"
        bounds = _bounds(s)
        huge = isinstance(value, int) and not isinstance(value, bool) and "out of range" in msg
        if not got and (huge or (isinstance(value, float) and not math.isfinite(value))):
            text = "must be a finite number" + (f" {bounds}" if bounds else "")
        elif got or not bounds:
            text = f"must be {what}{got}" + (f" {bounds}" if bounds and not got else "")
        else:
            text = f"must be {bounds}"
    elif isinstance(s, (mi.ListType, mi.VarTupleType, mi.TupleType, mi.SetType)):
        lo: int | None
        hi: int | None
        if isinstance(s, mi.TupleType):  # a fixed-length tuple: ``tuple[float, float]``
            lo = hi = len(s.item_types)
        else:
            lo = getattr(s, "min_length", None)
            hi = getattr(s, "max_length", None)
        if "length" in msg and (lo is not None or hi is not None):
            if lo == hi:
                text = f"must have {_entries(lo)}"
            elif hi is None:
                text = f"must have at least {_entries(lo)}"
            elif lo is None:
                text = f"must have at most {_entries(hi)}"
            else:
                text = f"must have {lo} to {_entries(hi)}"
        else:
            text = f"must be a list{got}"
    elif isinstance(s, mi.StrType):
        if "length" in msg:
            text = f"must be a string of at most {s.max_length} characters"
        else:
            text = f"must be a string{got}"
    elif isinstance(s, mi.BoolType):
        text = f"must be true or false{got}"
    else:
        m = re.match(r"Expected `(\w+)`", msg)
        text = f"must be {_NAMES.get(m.group(1), m.group(1))}{got}" if m else msg
    return text + (f" ({unit})" if unit else "")


def _entries(n: Any) -> str:
    return f"{n} entry" if n == 1 else f"{n} entries"


#: the bound of :data:`Finite`: no real bound, only "not NaN nor ±Inf"
_FLOAT_MAX = sys.float_info.max

#: a finite float, no other bound (msgspec lets NaN and ±Inf through an unbounded float)
Finite = Annotated[float, Meta(ge=-_FLOAT_MAX, le=_FLOAT_MAX)]


def _bounds(s: Any) -> str:
    ge = None if s.ge == -_FLOAT_MAX else s.ge
    le = None if s.le == _FLOAT_MAX else s.le
    lo = ("[", ge) if ge is not None else ("(", s.gt) if s.gt is not None else None
    hi = ("]", le) if le is not None else (")", s.lt) if s.lt is not None else None
    if lo and hi:
        return f"in {lo[0]}{_num(lo[1])}, {_num(hi[1])}{hi[0]}"
    if lo:
        return (">= " if lo[0] == "[" else "> ") + _num(lo[1])
    if hi:
        return ("<= " if hi[0] == "]" else "< ") + _num(hi[1])
    return ""


def _num(x: float) -> str:
    """A bound as written: an int exactly (``2**63 - 1``, not ``9.22337e+18``), a float short."""
    return str(x) if isinstance(x, int) else f"{x:g}"
