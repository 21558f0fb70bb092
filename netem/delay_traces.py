"""Delay traces: the ``t_s,delay_s`` CSV files a ``trace`` delay model replays.

A trace is one header line ``t_s,delay_s`` then one row per sample (seconds; ``#`` comments and
blank lines skipped). The rows must respect A4 (``|Δdelay_s / Δt_s| < 1``, the tutorial's bound on
Ṫ) and :data:`~netem.spec.MAX_DELAY_S`. A spec names a file by its path (relative paths are taken
from the scenario file's directory) or a shipped one as ``builtin:<name>.csv``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import NoReturn

from netem.spec import MAX_DELAY_S
from teleopnet.config import field_name, fmt_value
from teleopnet.errors import ConfigError

__all__ = ["EXAMPLE_TRACE", "TRACES_DIR", "load_trace", "resolve_trace_path"]

#: Traces shipped with the package; a spec may name one as ``file = "builtin:<name>"``.
TRACES_DIR = Path(__file__).resolve().parent / "traces"
#: The example trace (``t_s,delay_s``, 0 to 20 s every 0.5 s, delay 59 to 100 ms).
EXAMPLE_TRACE = TRACES_DIR / "example-delay.csv"

_BUILTIN_PREFIX = "builtin:"

_HEADER = ("t_s", "delay_s")


def _bad_file(where: str, file: str, message: str) -> NoReturn:
    """The one-line error of a trace file: ``<where>.file = "<file>": <message>``."""
    raise ConfigError(f"{field_name(where, 'file')} = {fmt_value(file)}: {message}")


def resolve_trace_path(file: str, base_dir: Path | None, where: str) -> Path:
    """The file a spec's ``file`` names: ``builtin:<name>.csv`` in :data:`TRACES_DIR`, else a
    path (relative ones taken from ``base_dir``, the scenario file's directory)."""
    if file.startswith(_BUILTIN_PREFIX):
        name = file[len(_BUILTIN_PREFIX):]
        if not re.fullmatch(r"[A-Za-z0-9_.\-]+\.csv", name) or name.startswith("."):
            _bad_file(where, file, "builtin traces are named builtin:<name>.csv")
        return TRACES_DIR / name
    if file == "" or "\x00" in file:
        _bad_file(where, file, "must be the path of a CSV file (t_s,delay_s)")
    path = Path(file)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    return path


def load_trace(path: Path, where: str = "trace", shown_as: str | None = None
               ) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Read a ``t_s,delay_s`` CSV: one header line, then one ``t_s,delay_s`` row per line;
    blank lines and lines starting with ``#`` are skipped. Every problem raises
    :class:`ConfigError` naming the file and the line. Returns ``(times_s, delays_s)``."""
    shown = shown_as if shown_as is not None else str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        _bad_file(where, shown, f"no such file ({path}); relative paths are taken from "
             "the scenario file's directory")
    except (OSError, ValueError) as exc:  # a directory, no permission, bad bytes ...
        reason = (str(exc).splitlines() or [""])[0][:120]
        _bad_file(where, shown, f"cannot read {path}: {type(exc).__name__} {reason}".rstrip())

    def bad(lineno: int, message: str) -> NoReturn:
        _bad_file(where, shown, f"{path}:{lineno}: {message}")

    times: list[float] = []
    delays: list[float] = []
    header_seen = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        cells = [c.strip() for c in line.split(",")]
        if not header_seen:
            if tuple(cells) != _HEADER:
                bad(lineno, f"the header must be 't_s,delay_s', got {fmt_value(line)}")
            header_seen = True
            continue
        if len(cells) != 2:
            bad(lineno, f"expected 2 columns t_s,delay_s, got {len(cells)}: {fmt_value(line)}")
        try:
            t, d = float(cells[0]), float(cells[1])
        except ValueError:
            bad(lineno, f"not a number: {fmt_value(line)}")
        if not (math.isfinite(t) and math.isfinite(d)):
            bad(lineno, f"values must be finite: {fmt_value(line)}")
        if d < 0.0:
            bad(lineno, f"delay_s = {d:g} must be >= 0")
        if d > MAX_DELAY_S:
            bad(lineno, f"delay_s = {d:g} must be <= {MAX_DELAY_S:g} (an hour)")
        if times:
            if not t > times[-1]:
                bad(lineno, f"t_s = {t:g} must be greater than the previous t_s = {times[-1]:g}")
            rate = (d - delays[-1]) / (t - times[-1])
            if not abs(rate) < 1.0:
                bad(lineno, f"the delay changes at |d'| = {abs(rate):.3g} since the previous row, "
                    "which violates A4 (|d'| < 1); smooth the trace or use jitter_s")
        times.append(t)
        delays.append(d)
    if not header_seen:
        bad(1, "empty file: expected the header 't_s,delay_s' and at least one row")
    if not times:
        bad(len(text.splitlines()) or 1, "no data rows after the header")
    return tuple(times), tuple(delays)
