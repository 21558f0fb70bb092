"""Shared fixtures: lockstep runs are cached per session (several tests score the same run)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from functools import lru_cache
from typing import Any

import pytest

from teleopnet import lockstep, transport
from teleopnet.scenario import load_scenario


@lru_cache(maxsize=128)
def _run(controller: str, scenario: str, arm: str | None, duration: float | None) -> Any:
    sc = load_scenario(scenario)
    if arm:
        sc = sc.with_overrides(arm_local=arm, arm_remote=arm)
    sc = sc.with_overrides(duration_s=duration)
    return lockstep.run(sc, controller)


@pytest.fixture(scope="session")
def sim() -> Callable[..., Any]:
    """``sim(controller, scenario, arm=None, duration=None) -> SimResult`` (cached)."""

    def run(controller: str, scenario: str = "push-release", arm: str | None = None,
            duration: float | None = None) -> Any:
        return _run(controller, scenario, arm, duration)

    return run


@pytest.fixture
def zsession() -> Iterator[Any]:
    """A Zenoh peer session listening on a free loopback port, closed after the test."""
    zs = transport.open_session(transport.zenoh_config(listen=["tcp/127.0.0.1:0"]))
    try:
        yield zs
    finally:
        transport.close_quietly(zs)
