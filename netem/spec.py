"""The spec tables' checks: one-line errors naming the field, its value and the allowed range.

The delay, loss and channel specs (``netem.delay``, ``netem.loss``, ``netem.channel``) are tables
read from a scenario's TOML or a ``--delay``/``--loss`` flag. Every check here raises
:class:`~teleopnet.errors.ConfigError` with one line, ``<where>.<key> = <value>: <what is
allowed>``, where ``where`` is the caller's path to the table (for instance
``channel.local_to_remote.delay``).
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Iterable, Mapping
from typing import Any, NoReturn

from teleopnet.errors import ConfigError

__all__ = [
    "MAX_DELAY_S",
    "MISSING",
    "as_float",
    "as_table",
    "check_keys",
    "check_range",
    "check_seconds",
    "fail",
    "fail_missing",
    "field_name",
    "fmt_value",
    "model_name",
    "number",
    "string",
]

#: the default of a required key (``number``, ``string``): absent means an error
MISSING: Any = object()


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


_PLAIN_KEY = re.compile(r"[A-Za-z0-9_\-]+(\[\d+\])*")


def field_name(where: str, key: Any) -> str:
    """``<where>.<key>``, the key quoted when it is not a plain name."""
    key_text = key if isinstance(key, str) and _PLAIN_KEY.fullmatch(key) else fmt_value(key)
    return f"{where}.{key_text}" if where else str(key_text)


def fail(where: str, key: Any, value: Any, message: str) -> NoReturn:
    """Raise the project's one-line error: ``<where>.<key> = <value>: <message>``."""
    raise ConfigError(f"{field_name(where, key)} = {fmt_value(value)}: {message}")


def fail_missing(where: str, key: str, message: str) -> NoReturn:
    """Raise the one-line error of a required key that is absent (``<where>.<key>: missing``)."""
    raise ConfigError(f"{field_name(where, key)}: missing; {message}")


def as_table(spec: Any, where: str) -> Mapping[str, Any]:
    """``spec`` itself if it is a table (a mapping of keys), else the one-line error."""
    if not isinstance(spec, Mapping):
        raise ConfigError(
            f"{where or 'spec'} = {fmt_value(spec)}: must be a table (dict) of keys, "
            f"got {type(spec).__name__}"
        )
    return spec


def check_keys(spec: Mapping[Any, Any], where: str, allowed: Iterable[str], what: str) -> None:
    """Reject the first key of ``spec`` not in ``allowed`` (a typo must not pass silently)."""
    allowed_set = set(allowed)
    for key in spec:
        if key not in allowed_set:
            fail(where, key, spec[key], f"unknown key for {what}; allowed: "
                 + ", ".join(sorted(allowed_set)))


def as_float(value: Any, where: str, key: str) -> float:
    """``value`` as a finite float (ints accepted, bools and strings rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        fail(where, key, value, f"must be a number, got {type(value).__name__}")
    try:
        x = float(value)
    except OverflowError:
        fail(where, key, value, "must be a finite number")
    if not math.isfinite(x):
        fail(where, key, value, "must be a finite number")
    return x


def number(
    spec: Mapping[str, Any],
    where: str,
    key: str,
    default: Any = MISSING,
    *,
    needs: str = "",
) -> float:
    """``spec[key]`` as a finite float (ints accepted, bools and strings rejected)."""
    if key not in spec:
        if default is MISSING:
            fail_missing(where, key, needs or f"{key} is required")
        return float(default)
    return as_float(spec[key], where, key)


#: largest delay, jitter, spread or ramp a model accepts (an hour: anything longer is a typo, and
#: the models' statistics stay in floating-point range)
MAX_DELAY_S = 3600.0


def check_seconds(x: float, where: str, key: str, *, ge: float | None = None,
                  gt: float | None = None) -> float:
    """A duration: the lower bound given, and at most :data:`MAX_DELAY_S`."""
    check_range(x, where, key, ge=ge, gt=gt)
    return check_range(x, where, key, le=MAX_DELAY_S, hint="delays are at most an hour")


def check_range(
    x: float,
    where: str,
    key: str,
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    hint: str = "",
) -> float:
    """Check ``x`` against the given bounds; the message states the whole allowed range."""
    ok = (
        (ge is None or x >= ge)
        and (gt is None or x > gt)
        and (le is None or x <= le)
        and (lt is None or x < lt)
    )
    if ok:
        return x
    if (ge is not None or gt is not None) and (le is not None or lt is not None):
        left = f"[{ge:g}" if ge is not None else f"({gt:g}"
        right = f"{le:g}]" if le is not None else f"{lt:g})"
        text = f"must be in {left}, {right}"
    elif ge is not None:
        text = f"must be >= {ge:g}"
    elif gt is not None:
        text = f"must be > {gt:g}"
    elif le is not None:
        text = f"must be <= {le:g}"
    else:
        text = f"must be < {lt:g}"
    fail(where, key, x, text + (f" ({hint})" if hint else ""))


def string(spec: Mapping[str, Any], where: str, key: str, default: Any = MISSING,
           *, needs: str = "") -> str:
    """``spec[key]`` as a string (``default`` when absent, or the missing-key error)."""
    if key not in spec:
        if default is MISSING:
            fail_missing(where, key, needs or f"{key} is required")
        return str(default)
    value = spec[key]
    if not isinstance(value, str):
        fail(where, key, value, f"must be a string, got {type(value).__name__}")
    return value


def model_name(spec: Mapping[str, Any], where: str, allowed: Iterable[str]) -> str:
    """``spec["model"]``, which must be one of ``allowed``."""
    names = ", ".join(allowed)
    name = string(spec, where, "model", needs=f"set model to one of: {names}")
    if name not in set(allowed):
        fail(where, "model", name, f"unknown model; allowed: {names}")
    return name
