"""``teleop-local``: the local (human) site. See ``sites.runner`` for the loop and the flags."""

from __future__ import annotations

from collections.abc import Sequence

from sites.runner import run


def main(argv: Sequence[str] | None = None) -> int:
    return run("local", argv)


if __name__ == "__main__":
    raise SystemExit(main())
