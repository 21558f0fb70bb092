"""The live station builds its panels (status, operate, plots, each saying it waits for data)
before the slow parts, drawing the scene and opening the Zenoh session (issue 22): a page opened
meanwhile shows them from its first frame, not the 3-D view alone. The URL is printed once, when
the page is ready. The browser test (tests/integration/test_station_browser.py) looks at it."""

from __future__ import annotations

import argparse
from typing import Any

import pytest

from teleopnet import transport
from teleopnet.process import free_tcp_port
from teleopnet.station import live, scene
from teleopnet.station.plots import WAITING_NOTE


def _args(**kw: Any) -> argparse.Namespace:
    a = {"session": "panels-first", "setpoint_hz": 50.0, "hz": 50.0, "scenario": "operate",
         "arm": None, "key_file": None, "listen": [],
         "connect": [f"tcp/127.0.0.1:{free_tcp_port()}"],  # nobody there: no data ever
         "zenoh_config": None, "host": "127.0.0.1", "port": 0, "watch_only": False,
         "layout": "side", "lost_after": 1.5, "duration": 0.01}
    a.update(kw)
    return argparse.Namespace(**a)


@pytest.mark.parametrize("watch_only", [False, True])
def test_panels_come_before_the_scene_and_the_session(monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str],
                                                      watch_only: bool) -> None:
    from viser._gui_api import GuiApi  # where the panels are added

    events: list[str] = []
    notes: list[str] = []
    orig_folder, orig_md, orig_html = GuiApi.add_folder, GuiApi.add_markdown, GuiApi.add_html

    def add_folder(self: Any, label: str, *a: Any, **kw: Any) -> Any:
        events.append(f"folder {label}")
        return orig_folder(self, label, *a, **kw)

    def add_markdown(self: Any, content: str, *a: Any, **kw: Any) -> Any:
        notes.append(content)
        return orig_md(self, content, *a, **kw)

    def add_html(self: Any, content: str, *a: Any, **kw: Any) -> Any:
        notes.append(content)
        return orig_html(self, content, *a, **kw)

    monkeypatch.setattr(GuiApi, "add_folder", add_folder)
    monkeypatch.setattr(GuiApi, "add_markdown", add_markdown)
    monkeypatch.setattr(GuiApi, "add_html", add_html)
    orig_scene, orig_open = scene.Scene.__init__, transport.open_session

    def scene_init(self: Any, *a: Any, **kw: Any) -> None:
        events.append("scene")
        orig_scene(self, *a, **kw)

    def open_session(*a: Any, **kw: Any) -> Any:
        events.append("zenoh")
        return orig_open(*a, **kw)

    monkeypatch.setattr(scene.Scene, "__init__", scene_init)
    monkeypatch.setattr(transport, "open_session", open_session)
    monkeypatch.setattr(live._Stop, "install", lambda self: None)  # keep pytest's handlers
    assert live.run_live(_args(watch_only=watch_only)) == 0
    panels = ["folder Status", *([] if watch_only else ["folder Operate"]), "folder Plots"]
    assert events[:len(panels)] == panels, events
    assert events.index("scene") < events.index("zenoh")
    waiting = [n for n in notes if WAITING_NOTE in n]
    assert len(waiting) == 2, notes  # the status and the plots say so until data comes
    out = capsys.readouterr().out
    assert out.count("http://") == 1, out  # the URL once (no viser banner)
    assert out.splitlines()[-1].startswith("READY view panels-first http://127.0.0.1:")
