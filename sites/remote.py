"""``teleop-remote``: the remote (environment) site. See ``sites.runner`` for the loop and the
flags. By default its ticks are offset by half a period from the local's (on one host)."""

from __future__ import annotations

from collections.abc import Sequence

from sites.runner import run


def main(argv: Sequence[str] | None = None) -> int:
    return run("remote", argv)


if __name__ == "__main__":
    raise SystemExit(main())
