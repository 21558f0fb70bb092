"""``teleop demo --view``: the station starts beside the three processes (on ``operate`` unless
``--scenario`` says otherwise) and stops with them. The processes are faked here; the real run
is what the browser test drives."""

from __future__ import annotations

from typing import Any, ClassVar

import pytest

import teleopnet.demo as demo
from teleopnet.cli import build_parser


class FakeView:
    made: ClassVar[list[FakeView]] = []

    def __init__(self, session: str, scenario: str, port: int | None,
                 to_stderr: bool = False) -> None:
        self.session, self.scenario, self.port = session, scenario, port
        self.started: str | None = None
        self.stopped = False
        self.popen = None
        FakeView.made.append(self)

    def start(self, endpoint: str) -> None:
        self.started = endpoint
        self.popen = object()  # type: ignore[assignment]

    def stop(self) -> None:
        self.stopped = True


@pytest.fixture
def fake(monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    seen: dict[str, Any] = {}

    def run_demo(o: Any, on_tick: Any = None, on_endpoint: Any = None) -> Any:
        seen["options"] = o
        if on_endpoint:
            on_endpoint("tcp/127.0.0.1:7447")
        if on_tick:
            on_tick(0.0, [])
        return demo.DemoResult({"ok": True}, {"teleop-local": 0}, "tcp/127.0.0.1:7447",
                               demo.Path("."))

    FakeView.made.clear()
    monkeypatch.setattr(demo, "run_demo", run_demo)
    monkeypatch.setattr(demo, "_ViewChild", FakeView)
    return seen


def _run(argv: list[str]) -> int:
    args = build_parser().parse_args(["demo", "--json", *argv])
    return int(args.func(args))


def test_view_starts_the_station_on_operate(fake: dict[str, Any]) -> None:
    assert _run(["--view", "--session", "s1"]) == 0
    assert fake["options"].scenario == "operate"
    assert fake["options"].duration_s is None  # until Ctrl-C
    (v,) = FakeView.made
    assert (v.session, v.scenario, v.port) == ("s1", "operate", None)  # none asked: any free
    assert v.started == "tcp/127.0.0.1:7447" and v.stopped


def test_view_keeps_a_given_scenario_and_no_view_keeps_the_default(fake: dict[str, Any]
                                                                  ) -> None:
    assert _run(["--view", "--scenario", "operate-contact", "--view-port", "0"]) == 0
    assert FakeView.made[-1].scenario == "operate-contact" and FakeView.made[-1].port == 0
    FakeView.made.clear()
    assert _run([]) == 0
    assert fake["options"].scenario == "push-release" and not FakeView.made
