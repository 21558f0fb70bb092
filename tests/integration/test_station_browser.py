"""``teleop view`` in a real browser: Debian's headless Chromium (``/usr/bin/chromium``, installed
by ``.ci/run``) driven by Playwright for Python through ``executable_path`` (no browser
download), WebGL on SwiftShader.

Live, on a running session (teleop-remote, teleop-netem and teleop-local on ``operate``, the
hand being the operator): the page connects (viser's own "Connected"), a screenshot of the 3-D
view is not blank and shows both arms (pixels of the local's blue and the remote's orange), and
moving the ``q1`` slider in the page (keyboard on the slider's thumb, as a person does) moves the
local arm and then the remote, read back from the sites' own telemetry over Zenoh. Before any
data: the panels are there, saying they wait for data, and the URL was printed once. Replay of a
``teleop sim --record`` file: dragging the time slider changes the pose drawn.

With ``TELEOP_SCREENSHOT_DIR`` set, the live screenshot is also written there as
``station.png`` (``docs/station.png``, shown in the README and in docs/operator.md).
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from teleopnet import transport
from teleopnet.process import free_tcp_port

from .conftest import Procs, unique_session

CHROMIUM = "/usr/bin/chromium"
pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(not Path(CHROMIUM).exists(),
                       reason="needs Debian's chromium at /usr/bin/chromium "
                              "(apt-get install chromium; .ci/run does)"),
]
UI_TIMEOUT_MS = 300_000  # SwiftShader on a loaded 2-core runner: minutes at load 25; no figure
ARGS = ["--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
        "--disable-background-networking", "--disable-dev-shm-usage", "--mute-audio",
        "--no-first-run", "--disable-extensions"]


@pytest.fixture
def browser() -> Iterator[Any]:
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


def colour_counts(png: bytes) -> dict[str, int]:
    """Pixels of the local arm's blue, the remote's orange, and the image's spread."""
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    blue = (b > r + 60) & (b > g + 25)
    orange = (r > b + 90) & (r > g + 30) & (g > b + 20)
    return {"blue": int(blue.sum()), "orange": int(orange.sum()),
            "std": int(a.reshape(-1, 3).std(axis=0).max()), "pixels": int(r.size)}


class Telemetry:
    """The newest telemetry of each site, over Zenoh (the test's own peer)."""

    def __init__(self, zs: Any, session: str) -> None:
        self.latest: dict[str, dict[str, Any]] = {}
        self.cv = threading.Condition()
        self.sub = zs.declare_subscriber(f"teleop/{session}/*/telemetry", self._on)

    def _on(self, sample: Any) -> None:
        side = str(sample.key_expr).split("/")[2]
        m = json.loads(sample.payload.to_bytes())
        with self.cv:
            self.latest[side] = m
            self.cv.notify_all()

    def wait(self, pred: Callable[[dict[str, dict[str, Any]]], bool], timeout_s: float = 30.0,
             what: str = "") -> dict[str, dict[str, Any]]:
        end = time.monotonic() + timeout_s
        with self.cv:
            while not pred(self.latest):
                left = end - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"telemetry never showed {what}: "
                                         f"{ {k: v.get('q') for k, v in self.latest.items()} }")
                self.cv.wait(left)
            return dict(self.latest)


def start_session(procs: Procs, session: str, scenario: str = "operate") -> str:
    """remote (listening), proxy, local, as ``teleop demo`` starts them; the endpoint."""
    ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    px = f"tcp/127.0.0.1:{free_tcp_port()}"
    common = ["--scenario", scenario, "--session", session]
    procs.start("teleop-remote", "sites.remote", [*common, "--listen", ep])
    procs.start("teleop-netem", "netem.proxy", [*common, "--connect", ep, "--listen", px])
    procs.start("teleop-local", "sites.local", [*common, "--connect", ep, "--connect", px,
                                                "--wait-peer", "15"])
    return ep


def view_url(p: Any) -> str:
    line = next(x for x in p.lines if x.startswith("READY view"))
    return line.split()[-1]


def open_page(browser: Any, url: str) -> Any:
    page = browser.new_page(viewport={"width": 960, "height": 640})
    page.set_default_timeout(UI_TIMEOUT_MS)
    page.goto(url)
    page.get_by_text("Connected", exact=True).wait_for(timeout=UI_TIMEOUT_MS)
    # viser's "software WebGL" notice (SwiftShader) covers a corner of the view: hide it
    page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
    return page


def canvas_png(page: Any) -> bytes:
    """The 3-D view: the largest canvas (uPlot draws on canvases too)."""
    # measured in one pass in the page: the plots' canvases are rebuilt as data arrives, and a
    # locator's bounding_box() per canvas can chase a detached one until it times out
    best = page.evaluate("""() => {
        let best = null, area = 0;
        for (const c of document.querySelectorAll("canvas")) {
            const r = c.getBoundingClientRect();
            if (r.width * r.height > area) {
                area = r.width * r.height;
                best = {x: r.x, y: r.y, width: r.width, height: r.height};
            }
        }
        return best;
    }""")
    assert best is not None, "no canvas on the page"
    return screenshot(page, clip=best)  # (an element shot waits for a still canvas)


#: one screenshot try: a compositor frame from SwiftShader takes seconds on a loaded runner
SHOT_TRY_MS = 60_000


def screenshot(page: Any, **kw: Any) -> bytes:
    """``page.screenshot`` in tries of ``SHOT_TRY_MS``, each logged: a try that times out (a
    loaded runner once gave no frame to one try for 300 s while the page kept running) is
    retried, up to the page's whole UI budget, CSS animations and the caret held still."""
    from playwright.sync_api import TimeoutError as PlaywrightTimeout

    end = time.monotonic() + UI_TIMEOUT_MS / 1000
    while True:
        try:
            return bytes(page.screenshot(timeout=SHOT_TRY_MS, animations="disabled",
                                         caret="hide", **kw))
        except PlaywrightTimeout as e:
            step(f"screenshot try timed out ({str(e).splitlines()[-1].strip()}); again")
            if time.monotonic() > end:
                raise


def step(what: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {what}", file=sys.stderr, flush=True)


@pytest.mark.timeout(1500)
def test_live_station_in_a_browser(procs: Procs, browser: Any, tmp_path: Path) -> None:
    session = unique_session("view")
    ep = start_session(procs, session)
    view = procs.start("teleop-view", "teleopnet.station.cli",
                       ["--session", session, "--connect", ep, "--port", "0",
                        "--scenario", "operate", "--hz", "30"], wait=False)
    view.wait_ready(120.0)  # imports and the scene take long on a loaded runner
    zs = transport.open_session(transport.zenoh_config(connect=[ep]))
    try:
        tel = Telemetry(zs, session)
        first = tel.wait(lambda m: {"local", "remote"} <= m.keys()
                         and all(m[s]["state"] == "running" for s in ("local", "remote")),
                         what="both sites running")
        q0 = np.array(first["local"]["q"])
        step("sites running; opening the page")
        page = open_page(browser, view_url(view))
        step("connected")
        # the status panel is fed by the station's update thread from the live telemetry
        page.get_by_text("PASSIVE", exact=False).first.wait_for(timeout=UI_TIMEOUT_MS)
        step("status shows the session")
        page.wait_for_timeout(1500)  # a few frames for SwiftShader
        png = canvas_png(page)
        step("screenshot taken")
        c = colour_counts(png)
        assert c["std"] > 10, f"the 3-D view is blank: {c}"
        assert c["blue"] > 300 and c["orange"] > 300, f"two arms not both drawn: {c}"
        out = os.environ.get("TELEOP_SCREENSHOT_DIR")
        if out:
            screenshot(page, path=str(Path(out) / "station.png"))
        # move q1 with the keyboard on the slider's thumb: +0.40 rad in steps of 0.01
        thumb = page.get_by_role("slider").first
        thumb.focus()
        start = float(thumb.get_attribute("aria-valuenow") or "nan")
        for _ in range(40):
            page.keyboard.press("ArrowRight")
        assert float(thumb.get_attribute("aria-valuenow") or "nan") == pytest.approx(
            start + 0.40, abs=0.011)
        target = start + 0.40
        step("slider moved")
        got = tel.wait(lambda m: abs(m["local"]["q"][0] - target) < 0.05, what="local q1 moved")
        assert abs(got["local"]["q"][0] - q0[0]) > 0.2
        # the remote follows after the delay (pd+d: it tracks the local)
        tel.wait(lambda m: abs(m["remote"]["q"][0] - target) < 0.08, what="remote q1 followed")
        # the page shows the local arm where the site says it is (the canvas changed)
        assert colour_counts(canvas_png(page))["blue"] > 300
        page.get_by_role("button", name="Let go").click()
        page.close()
    finally:
        transport.close_quietly(zs)
    codes = procs.stop()
    assert codes["teleop-view"] == 0, view.stderr_tail()


@pytest.mark.timeout(1500)
def test_panels_wait_for_data_from_the_first_frame(procs: Procs, browser: Any,
                                                   tmp_path: Path) -> None:
    """Before any data (a session nobody runs): the page shows the status, the operate panel
    (handle and sliders) and the plots, the status and the plots saying they wait for data, the
    plot titles on one line each; the station printed its URL once."""
    session = unique_session("wait")
    dead = f"tcp/127.0.0.1:{free_tcp_port()}"  # nobody listens: no data ever arrives
    view = procs.start("teleop-view", "teleopnet.station.cli",
                       ["--session", session, "--connect", dead, "--port", "0",
                        "--scenario", "operate", "--hz", "30"], wait=False)
    view.wait_ready(120.0)
    urls = [x for x in view.lines if "http://" in x]
    assert len(urls) == 1 and urls[0].startswith("READY view"), view.lines
    page = open_page(browser, view_url(view))
    for folder in ("Status", "Operate", "Plots"):
        page.get_by_text(folder, exact=True).first.wait_for(timeout=UI_TIMEOUT_MS)
    page.get_by_role("button", name="Let go").wait_for(timeout=UI_TIMEOUT_MS)
    assert page.get_by_role("slider").count() >= 2  # one per joint of the operate arm
    notes = page.get_by_text("waiting for data", exact=False)
    notes.nth(1).wait_for(timeout=UI_TIMEOUT_MS)
    assert notes.count() == 2  # the status and the plots
    page.wait_for_timeout(1500)  # a few frames for SwiftShader
    titles = page.locator(".u-title")
    assert titles.count() >= 5
    for i in range(titles.count()):
        box = titles.nth(i).bounding_box()
        assert box is not None and box["height"] < 30, (titles.nth(i).inner_text(), box)
    shot = tmp_path / "station-waiting.png"
    screenshot(page, path=str(shot))
    out = os.environ.get("TELEOP_SCREENSHOT_DIR")
    if out:
        screenshot(page, path=str(Path(out) / "station-waiting.png"))
    page.close()
    assert procs.stop()["teleop-view"] == 0, view.stderr_tail()
    assert sum("http://" in x for x in view.lines) == 1, view.lines  # nor at the end


@pytest.mark.timeout(1500)
def test_replay_time_slider_changes_the_pose(procs: Procs, browser: Any, tmp_path: Path) -> None:
    rec = tmp_path / "sim.mcap"
    subprocess.run([sys.executable, "-m", "teleopnet.cli", "sim", "--scenario", "contact",
                    "--record", str(rec)], check=True, capture_output=True, timeout=120)
    view = procs.start("teleop-view", "teleopnet.station.cli",
                       [str(rec), "--port", "0", "--paused"], wait=False)
    view.wait_ready(120.0)
    page = open_page(browser, view_url(view))
    page.get_by_text("Play", exact=True).wait_for(timeout=UI_TIMEOUT_MS)
    page.wait_for_timeout(1500)
    before = np.asarray(_png_array(canvas_png(page)))
    thumb = page.get_by_role("slider").nth(1)  # speed, then time
    box = thumb.bounding_box()
    track = page.get_by_role("slider").nth(1).locator("xpath=ancestor::*[contains(@class,"
                                                      "'mantine-Slider-root')]").first
    tb = track.bounding_box()
    assert box is not None and tb is not None
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(tb["x"] + tb["width"] * 0.6, box["y"] + box["height"] / 2, steps=8)
    page.mouse.up()
    t_shown = float(thumb.get_attribute("aria-valuenow") or "nan")
    assert t_shown > 1.0, f"the time slider did not move: {t_shown}"
    page.wait_for_timeout(1500)
    after = np.asarray(_png_array(canvas_png(page)))
    changed = float((np.abs(after.astype(int) - before.astype(int)).max(axis=2) > 40).mean())
    assert changed > 0.001, f"the pose drawn did not change ({changed:.4%} of pixels)"
    page.close()
    assert procs.stop()["teleop-view"] == 0


def _png_array(png: bytes) -> Any:
    from PIL import Image

    return Image.open(io.BytesIO(png)).convert("RGB")

