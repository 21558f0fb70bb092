"""The sweep's files in ``--out``: manifest, row journal, and the table built from it.

- ``sweep.json``: the manifest (:mod:`teleopnet.sweep.plan`); a rerun with other arguments into
  the same directory is refused (one line) instead of mixing two sweeps;
- ``rows.jsonl``: the journal, one JSON row per finished point, appended and flushed as each
  batch finishes (a crash or a kill loses at most the rows being written: a torn last line is
  cut off when the journal is opened again). A rerun skips the points whose key is in it;
- ``table.parquet`` (default, pyarrow) or ``table.csv``: the whole table, rebuilt from the
  journal when the sweep ends (or is interrupted): one row per point, sorted by point, a row
  appearing twice kept once. Column order: the lead columns, the axes, then the rest sorted.

Same arguments → the same table, except the wall-time columns :data:`NONDETERMINISTIC`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

from teleopnet.errors import ConfigError

__all__ = ["JOURNAL", "MANIFEST", "NONDETERMINISTIC", "Journal", "build_table", "check_manifest",
           "read_journal", "read_table", "write_table"]

MANIFEST = "sweep.json"
JOURNAL = "rows.jsonl"
#: columns that measure this machine, not the run: left out when tables are compared
NONDETERMINISTIC = ("wall_s", "realtime_factor", "run_wall_s")
LEAD = ("point", "key")
AFTER_AXES = ("seed", "outcome", "stable", "passive", "error", "printed.holds", "printed.margin",
              "supported.holds", "supported.margin", "printed.text", "supported.text")


def check_manifest(out: Path, manifest: dict[str, Any]) -> bool:
    """Write the manifest into a new ``out``; for an existing one check it is this sweep.
    Returns True when resuming."""
    path = out / MANIFEST
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise ConfigError(f"{path}: unreadable sweep manifest ({e}); use another --out"
                              ) from None
        if old != manifest:
            diff = sorted(k for k in set(old) | set(manifest) if old.get(k) != manifest.get(k))
            raise ConfigError(f"--out {str(out)!r} holds another sweep (it differs in "
                              f"{', '.join(diff)}); use another --out or remove that directory")
        return True
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as e:
        raise ConfigError(f"cannot write to --out {str(out)!r}: {e.strerror or e}") from None
    return False


class Journal:
    """Append-only rows of finished points (see the module doc)."""

    def __init__(self, out: Path) -> None:
        self.path = out / JOURNAL
        self.rows = read_journal(out, repair=True)
        self.keys = {r["key"] for r in self.rows}
        self._f: IO[str] = self.path.open("a", encoding="utf-8")

    def append(self, rows: list[dict[str, Any]]) -> None:
        text = "".join(json.dumps(r, allow_nan=False) + "\n" for r in rows)
        self._f.write(text)
        self._f.flush()  # in the kernel: a kill of this process loses nothing written
        for r in rows:
            self.rows.append(r)
            self.keys.add(r["key"])

    def close(self) -> None:
        self._f.close()


def read_journal(out: Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """The journal's rows; a torn last line (a kill while writing) is skipped, and cut off
    with ``repair`` so that the next append starts on a fresh line."""
    path = out / JOURNAL
    if not path.exists():
        return []
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if repair and end < len(data):
        with path.open("r+b") as f:
            f.truncate(end)
    rows = []
    for line in data[:end].decode("utf-8", errors="replace").splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            continue  # a line torn by a crash of the file system: that point runs again
    return rows


def build_table(rows: list[dict[str, Any]], axes: list[str]) -> tuple[list[str],
                                                                    list[dict[str, Any]]]:
    """(columns, rows): deduplicated by key, sorted by point, in the documented column order."""
    seen: dict[str, dict[str, Any]] = {}
    for r in rows:
        seen.setdefault(r["key"], r)
    out = sorted(seen.values(), key=lambda r: int(r["point"]))
    names: set[str] = set().union(*(r.keys() for r in out)) if out else set()
    first = [c for c in (*LEAD, *axes, *AFTER_AXES) if c in names or c in AFTER_AXES]
    first = list(dict.fromkeys(first))
    rest = sorted(names - set(first) - set(NONDETERMINISTIC))
    last = [c for c in NONDETERMINISTIC if c in names]
    return first + rest + last, out


def write_table(rows: list[dict[str, Any]], axes: list[str], path: Path) -> int:
    """Write the table (``.parquet`` or ``.csv`` by the suffix); returns its row count."""
    try:
        import pyarrow as pa
    except ImportError:
        raise ConfigError("teleop sweep writes its table with pyarrow: pip install "
                          "'teleopnet[sweep]' (the rows are kept in rows.jsonl)") from None

    columns, out = build_table(rows, axes)
    arrays = {c: _array(pa, [r.get(c) for r in out]) for c in columns}
    table = pa.table(arrays)
    tmp = path.with_name(path.name + ".tmp")
    if path.suffix == ".csv":
        import pyarrow.csv as pacsv

        pacsv.write_csv(table, tmp)
    else:
        import pyarrow.parquet as pq

        pq.write_table(table, tmp)
    os.replace(tmp, path)
    return len(out)


def _array(pa: Any, values: list[Any]) -> Any:
    """A column: ints widened to float where the column has floats; mixed kinds as text."""
    kinds = {type(v) for v in values if v is not None}
    if kinds == {int, float} or kinds == {float}:
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    if len(kinds) > 1:
        return pa.array([None if v is None else str(v) for v in values], pa.string())
    return pa.array(values)


def read_table(path: Path) -> list[dict[str, Any]]:
    """A written table back as rows (for the maps of an existing sweep and for tests)."""
    if path.suffix == ".csv":
        import pyarrow.csv as pacsv

        return list(pacsv.read_csv(path).to_pylist())
    import pyarrow.parquet as pq

    return list(pq.read_table(path).to_pylist())
