"""The replay in a real headless Chromium (Debian's chromium, driven by Playwright from PyPI).

Both the exported HTML file and the live viewer's URL are opened; at two animation times the
canvas must differ from the empty background where the arm is (points projected with the page's
own camera from the arm's closed-form geometry), the two frames must differ, and the page's
animation controls must exist and work. Screenshots go to test-artifacts/browser/.

Outside CI these tests skip, with the reason printed, when Chromium or Playwright is missing;
with BOUNDTRACK_REQUIRE_BROWSER=1 (set by .ci/run) they fail instead.
"""

from __future__ import annotations

import base64
import io
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import boundtrack as bt
from boundtrack import viewer

pytestmark = pytest.mark.browser

ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts" / "browser"
L1 = 0.6006122448979592  # [m] link 1 of models/direct_drive_2dof.urdf
TIMES = (0.6, 3.2)  # [s] playback times compared (real time: run times)


def _unavailable(reason: str) -> None:
    if os.environ.get("BOUNDTRACK_REQUIRE_BROWSER") == "1":
        pytest.fail(f"BOUNDTRACK_REQUIRE_BROWSER=1 but {reason}")
    print(f"\nbrowser tests skipped: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
    if not Path(viewer.CHROMIUM).is_file():
        _unavailable(f"{viewer.CHROMIUM} not found (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (pip install -e '.[test]')")
    with sync_playwright() as p:
        b = viewer.launch_chromium(p)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def run4(arm2: bt.Robot, paper_gains: bt.Gains) -> bt.Run:
    """4 s of the paper's liu_zhu run on the 2-DOF arm."""
    ctrl = bt.make_controller("liu_zhu", arm2, paper_gains)
    return bt.simulate(ctrl, bt.paper_trajectory(), 4.0, rate=200)


@pytest.fixture(scope="module")
def scene4(run4: bt.Run) -> viewer.Scene:
    return viewer.build_scene(run4)


PROJECT_JS = """(pts) => {
  const root = viewer.scene_tree.find(["meshcat"]).object;
  root.updateMatrixWorld(true);
  viewer.camera.updateMatrixWorld(true);
  const V = root.position.constructor, c = viewer.renderer.domElement;
  return pts.map((p) => {
    const v = new V(p[0], p[1], p[2]).applyMatrix4(root.matrixWorld).project(viewer.camera);
    return [(v.x + 1) / 2 * c.width, (1 - v.y) / 2 * c.height];
  });
}"""
SHOW_JS = """(visible) => {
  viewer.scene_tree.find(["meshcat"]).object.visible = visible; viewer.set_dirty(); }"""


def _canvas(page: object) -> np.ndarray:
    """The WebGL canvas, rendered now, as an (H, W, 3) array."""
    from PIL import Image

    url = page.evaluate("() => viewer.capture_image()")
    png = base64.b64decode(url.split(",", 1)[1])
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _arm_points(run: bt.Run, t: float) -> np.ndarray:
    """Centres of link 1's and link 2's boxes at time t [s] (closed form, joints about +y)."""
    q1, q2 = (np.interp(t, run.t, run.q[:, j]) for j in range(2))
    down1 = np.array([-np.sin(q1), 0.0, -np.cos(q1)])
    down2 = np.array([-np.sin(q1 + q2), 0.0, -np.cos(q1 + q2)])
    return np.array([0.5 * L1 * down1, L1 * down1 + 0.2 * down2])


def _check_page(page: object, run: bt.Run, name: str) -> None:
    page.wait_for_function(viewer.READY_JS, timeout=30_000)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)

    # the animation controls exist: meshcat's Animations folder
    titles = page.eval_on_selector_all(".dg li.title", "els => els.map(e => e.textContent)")
    names = page.eval_on_selector_all(".dg li.cr .property-name",
                                      "els => els.map(e => e.textContent)")
    assert "Animations" in titles
    assert {"play", "pause", "reset", "time", "timeScale"} <= set(names)
    # real time: the clip lasts as long as the run, played at time scale 1
    assert page.evaluate("() => viewer.animator.duration") == pytest.approx(run.duration, abs=1e-6)
    assert page.evaluate("() => viewer.animator.mixer.timeScale") == 1

    page.evaluate(viewer.SEEK_JS, 0.0)
    page.evaluate(SHOW_JS, False)
    background = _canvas(page)
    page.evaluate(SHOW_JS, True)
    frames = []
    for t in TIMES:
        page.evaluate(viewer.SEEK_JS, t)
        img = _canvas(page)
        page.screenshot(path=str(ARTIFACTS / f"{name}_t{t:g}.png"))
        diff = np.abs(img - background).max(axis=2)
        h, w = diff.shape
        for (x, y), what in zip(page.evaluate(PROJECT_JS, _arm_points(run, t).tolist()),
                                ("link 1", "link 2")):
            assert 2 <= x < w - 2 and 2 <= y < h - 2, f"{what} projects outside the canvas"
            patch = diff[int(y) - 2 : int(y) + 3, int(x) - 2 : int(x) + 3]
            assert patch.min() > 30, f"{name}, t = {t} s: {what} not drawn at ({x:.0f}, {y:.0f})"
        assert (diff > 30).mean() > 0.003, f"{name}, t = {t} s: the canvas is nearly empty"
        frames.append(img)
    changed = (np.abs(frames[0] - frames[1]).max(axis=2) > 30).mean()
    assert changed > 0.003, f"{name}: the frames at {TIMES} s hardly differ ({changed:.2%})"

    # the controls work: play advances the time, pause holds it, the time box scrubs
    def control(label: str) -> object:
        pattern = re.compile(f"^{label}$")
        return page.locator("li.cr").filter(
            has=page.locator(".property-name", has_text=pattern)
        ).first

    control("play").click()
    t0 = page.evaluate("() => viewer.animator.time")
    time.sleep(0.6)
    assert page.evaluate("() => viewer.animator.playing")
    assert page.evaluate("() => viewer.animator.time") > t0
    control("pause").click()
    held = page.evaluate("() => viewer.animator.time")
    time.sleep(0.3)
    assert page.evaluate("() => viewer.animator.time") == held
    box = control("time").locator("input")
    box.fill("2.5")
    box.press("Enter")
    assert page.evaluate("() => viewer.animator.actions.map(a => a.time)") == pytest.approx(
        [2.5] * page.evaluate("() => viewer.animator.actions.length"))


def test_exported_html_renders_in_chromium(
    browser: object, scene4: viewer.Scene, run4: bt.Run, tmp_path: Path
) -> None:
    html = viewer.export_html(scene4, tmp_path / "replay.html")
    page = browser.new_page(viewport={"width": 1000, "height": 640})
    try:
        page.goto(html.as_uri())
        _check_page(page, run4, "export")
    finally:
        page.close()


def test_live_viewer_renders_in_chromium(
    browser: object, scene4: viewer.Scene, run4: bt.Run
) -> None:
    server = viewer.replay(scene4, port=0, block=False, stream=io.StringIO())
    try:
        page = browser.new_page(viewport={"width": 1000, "height": 640})
        try:
            page.goto(server.url)
            _check_page(page, run4, "live")
            assert server.clients == 1
        finally:
            page.close()
    finally:
        server.close()
    assert not server.running


def test_screenshot_helper(browser: object, scene4: viewer.Scene, tmp_path: Path) -> None:
    from PIL import Image

    html = viewer.export_html(scene4, tmp_path / "replay.html")
    png = viewer.screenshot(html, ARTIFACTS / "screenshot_helper.png", at=1.0, size=(640, 400),
                            browser=browser)
    with Image.open(png) as img:
        assert img.size == (640, 400) and img.format == "PNG"


RECT_JS = """(sel) => { const r = document.querySelector(sel).getBoundingClientRect();
  return [r.left, r.top, r.right, r.bottom]; }"""


def test_legend_and_controls_leave_the_paths_clear(
    browser: object, scene4: viewer.Scene, run4: bt.Run, tmp_path: Path
) -> None:
    html = viewer.export_html(scene4, tmp_path / "replay.html")
    page = browser.new_page(viewport={"width": 1000, "height": 640})
    try:
        page.goto(html.as_uri())
        page.wait_for_function(viewer.READY_JS, timeout=30_000)
        canvas = page.evaluate(RECT_JS, "#meshcat-pane canvas")
        legend = page.evaluate(RECT_JS, "#boundtrack-legend")
        controls = page.evaluate(RECT_JS, ".dg.main")
        # the legend is a strip under the canvas, never over it; the canvas fills the rest
        assert legend[1] >= canvas[3] - 0.5 and legend[3] == pytest.approx(640, abs=1)
        assert canvas[1] == pytest.approx(0, abs=0.5) and canvas[2] - canvas[0] == 1000
        # every point of both tool paths (closed form, 0.4 m down link 2) projects inside the
        # canvas and left of the controls panel
        t = np.linspace(0.0, run4.t[-1], 200)
        for q in (run4.q, run4.q_des):
            q1, q2 = (np.interp(t, run4.t, q[:, j]) for j in range(2))
            tip = np.column_stack([-L1 * np.sin(q1) - 0.4 * np.sin(q1 + q2), 0 * t,
                                   -L1 * np.cos(q1) - 0.4 * np.cos(q1 + q2)])
            xy = np.array(page.evaluate(PROJECT_JS, tip.tolist()))
            assert np.all(xy[:, 0] > 0) and np.all(xy[:, 0] < controls[0]), xy[:, 0].max()
            assert np.all(xy[:, 1] > 0) and np.all(xy[:, 1] < canvas[3] - canvas[1])
    finally:
        page.close()


def test_live_page_shows_the_arm_only_once_it_is_whole(
    browser: object, scene4: viewer.Scene
) -> None:
    """The page gets the camera first and hides the arm behind a loading note until the scene's
    last message (its animation) has arrived: messages are held back, then let through."""
    total = len(scene4.messages())
    held: list[bytes] = []
    routes: dict[str, object] = {}

    def intercept(ws: object) -> None:
        routes["page"] = ws
        ws.connect_to_server().on_message(held.append)

    server = viewer.replay(scene4, port=0, block=False, stream=io.StringIO())
    page = browser.new_page(viewport={"width": 1000, "height": 640})
    try:
        page.route_web_socket(re.compile(r"/ws$"), intercept)
        page.goto(server.url)
        deadline = time.monotonic() + 30
        while len(held) < total and time.monotonic() < deadline:
            page.wait_for_timeout(50)
        assert len(held) == total
        first = 12  # the camera, grid, axes, the scene's shift and the first shapes
        for message in held[:first]:
            routes["page"].send(message)
        page.wait_for_function(
            f"() => document.getElementById('boundtrack-loading').textContent.includes("
            f"'{first} of {total}')", timeout=10_000)
        arm = '() => viewer.scene_tree.find(["meshcat", "boundtrack"]).object.visible'
        assert page.evaluate(arm) is False
        cam = scene4.camera  # already where the scene puts it: meshcat's local (x, z, -y)
        np.testing.assert_allclose(page.evaluate("() => viewer.camera.position.toArray()"),
                                   [cam[0], cam[2], -cam[1]], atol=1e-9)
        for message in held[first:]:
            routes["page"].send(message)
        page.wait_for_function(viewer.READY_JS, timeout=10_000)
        assert page.evaluate(arm) is True
        assert page.evaluate("() => window.boundtrack.loaded") is True
    finally:
        page.close()
        server.close()


def test_view_screenshot_takes_a_size(browser: object, run4: bt.Run, tmp_path: Path) -> None:
    import struct
    import subprocess
    import sys

    run_file = run4.save(tmp_path / "run.npz")
    png = tmp_path / "shot.png"
    cmd = [sys.executable, "-m", "boundtrack.cli.main", "view", str(run_file),
           "--screenshot", str(png), "--size", "640x360", "--at", "1"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "wrote" in done.stdout, done.stderr
    head = png.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    assert struct.unpack(">II", head[16:24]) == (640, 360)  # width, height [pixels]
