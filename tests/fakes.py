"""Test doubles shared by several test files."""

from __future__ import annotations


class FakeNs:
    """A monotonic clock for RtClock that advances by what is slept: ticks without waiting."""

    def __init__(self) -> None:
        self.ns = 10**12

    def __call__(self) -> int:
        return self.ns

    def sleep(self, s: float) -> None:
        self.ns += round(s * 1e9)
