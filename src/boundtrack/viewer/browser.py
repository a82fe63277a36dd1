"""Screenshots of a replay page with a headless Chromium (Playwright, from the viewer extra)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from .._io import atomic_path
from ..errors import InputError, MissingDependencyError, ViewerError
from ..sim.run import Run
from .scene import Scene, as_scene, export_html

#: Debian's Chromium (or $BOUNDTRACK_CHROMIUM), and the flags it needs headless: as root, WebGL
#: through SwiftShader, no calls to the network.
CHROMIUM = os.environ.get("BOUNDTRACK_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = (
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
)

#: JavaScript run in the page: pause the animation, go to a playback time [s], render.
SEEK_JS = """(t) => new Promise((resolve) => {
  const a = viewer.animator;
  a.pause();
  a.seek(t);
  a.display_progress(Math.max(0, Math.min(a.duration, t)));
  viewer.set_dirty();
  requestAnimationFrame(() => requestAnimationFrame(() => resolve(a.duration)));
})"""
#: JavaScript run in the page before a screenshot: collapse meshcat's control panel (open on the
#: served page, where it is used), which would otherwise cover the right quarter of the view.
CLOSE_PANEL_JS = "() => { viewer.gui.close(); }"
#: JavaScript condition true once the page holds the scene and its animation (and the loading
#: note is gone).
READY_JS = (
    "() => window.viewer && viewer.animator && viewer.animator.actions.length > 0"
    ' && !document.getElementById("boundtrack-loading")'
)


#: Smallest and largest width or height of a screenshot [pixels].
MIN_SIZE, MAX_SIZE = 16, 8192


def check_size(size: Any) -> tuple[int, int]:
    """``size`` as (width, height), whole numbers of pixels in MIN_SIZE..MAX_SIZE; InputError
    naming it otherwise."""
    try:
        width, height = size
        ok = all(float(v).is_integer() and MIN_SIZE <= v <= MAX_SIZE for v in (width, height))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise InputError(
            f"screenshot size must be (width, height) in whole pixels, each {MIN_SIZE}.."
            f"{MAX_SIZE}, got {size!r}"
        )
    return int(width), int(height)


def check_at(at: float | None, duration: float) -> None:
    """InputError unless ``at`` (None: the middle) is a playback time [s] within the replay's
    ``duration`` [s] (the run's length divided by the replay's speed)."""
    if at is None:
        return
    if not 0.0 <= at <= duration * (1.0 + 1e-9):
        raise InputError(
            f"screenshot time at = {at:g} s (--at) is outside the replay, which plays "
            f"{duration:g} s; give a playback time from 0 to {duration:g} s"
        )


def launch_chromium(playwright: Any, executable: str = CHROMIUM) -> Any:
    """A headless Chromium driven by Playwright: Debian's binary, never a download."""
    if not Path(executable).is_file():
        raise ViewerError(
            f"{executable} not found; install Debian's chromium (apt-get install chromium) or pass "
            "the browser's path"
        )
    return playwright.chromium.launch(
        executable_path=executable, headless=True, args=list(CHROMIUM_ARGS)
    )


def screenshot(
    target: Run | Scene | str | os.PathLike[str],
    png: str | os.PathLike[str],
    *,
    at: float | None = None,
    size: tuple[int, int] = (1000, 640),
    executable: str = CHROMIUM,
    browser: Any = None,
    timeout: float = 60.0,
    **options: Any,
) -> Path:
    """Save a PNG of the replay page at playback time ``at`` [s] (default: the middle; a time
    outside the replay is refused).

    ``target`` is a run (or its .npz, or a Scene), an exported .html file, or an
    ``http://127.0.0.1`` URL of a live viewer. ``browser`` is a Playwright browser to use (else a
    headless Chromium is started from ``executable`` and closed). ``size`` is the page's (and the
    PNG's) width and height [pixels]. Needs Playwright (``pip install "boundtrack[viewer]"``);
    never downloads a browser. The PNG is written atomically.
    """
    size = check_size(size)
    text = str(target) if isinstance(target, (str, os.PathLike)) else ""
    out = Path(png)
    tmp_html: Path | None = None
    if text.startswith(("http://", "https://")):
        url = text
    elif text.lower().endswith((".html", ".htm")):
        url = Path(text).resolve().as_uri()
    else:
        scene = as_scene(target, options)  # type: ignore[arg-type]
        check_at(at, scene.duration)  # before a browser starts
        tmp_html = out.with_name(f".{out.stem}.replay.html")
        export_html(scene, tmp_html)
        url = tmp_html.resolve().as_uri()
    try:
        if browser is not None:
            _shoot(browser, url, out, at, size, timeout)
            return out
        try:
            from playwright.sync_api import sync_playwright
        except ImportError:
            raise MissingDependencyError("playwright", "viewer") from None
        with sync_playwright() as p:
            own = launch_chromium(p, executable)
            try:
                _shoot(own, url, out, at, size, timeout)
            finally:
                own.close()
    finally:
        if tmp_html is not None and tmp_html.exists():
            tmp_html.unlink()
    return out


def _shoot(
    browser: Any, url: str, out: Path, at: float | None, size: tuple[int, int], timeout: float
) -> None:
    page = browser.new_page(viewport={"width": int(size[0]), "height": int(size[1])})
    try:
        page.goto(url, timeout=timeout * 1000)
        page.wait_for_function(READY_JS, timeout=timeout * 1000)
        duration = float(page.evaluate("() => viewer.animator.duration"))
        check_at(at, duration)
        page.evaluate(CLOSE_PANEL_JS)
        page.evaluate(SEEK_JS, 0.5 * duration if at is None else float(at))
        with atomic_path(out) as tmp:
            page.screenshot(path=str(tmp), type="png")
    finally:
        page.close()
