"""A live app and a headless Chromium on it, once per module (see test_live_app.py).

The browser test runs wherever Chromium (``chromium`` on the PATH) and Playwright for
Python are; without them it skips and says how to get them — or fails, when
``SAFETOUCH_REQUIRE_BROWSER=1`` (as ``.ci/run`` sets it).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

BROWSER_ARGS = [
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
]
HOW_TO = (
    "the live-app browser test needs Chromium and Playwright for Python: "
    "`sudo apt-get install chromium` (the executable `chromium` on the PATH) and "
    "`pip install playwright` enable it; SAFETOUCH_REQUIRE_BROWSER=1 makes a missing "
    "browser a failure"
)
#: The page draws at most this many frames a second (s⁻¹). Headless Chromium draws the
#: WebGL view in software (SwiftShader); at the display's 60/s that takes a core of a
#: 2-core machine from the simulation, and the browser answers screenshots late.
BROWSER_FPS = 10
#: Throttles the page's drawing to :data:`BROWSER_FPS` and keeps the WebGL drawing buffer
#: after each frame, so the tests read pixels from the canvas (gl.readPixels) instead of
#: waiting for a screenshot; notes when the page handled the last mouse-up.
THROTTLE_JS = f"""
(() => {{
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (kind, attrs) {{
    if (kind === "webgl2" || kind === "webgl")
      attrs = Object.assign({{}}, attrs, {{ preserveDrawingBuffer: true }});
    return getContext.call(this, kind, attrs);
  }};
  // when the page handled the last mouse-up (ms since the epoch; see test_live_app)
  window.addEventListener("pointerup", () => {{
    window.__safetouchUp = performance.timeOrigin + performance.now();
  }}, true);
  const raf = window.requestAnimationFrame.bind(window);
  let last = 0;
  window.requestAnimationFrame = (cb) => raf(function tick(ts) {{
    if (ts - last >= 1000 / {BROWSER_FPS} - 1) {{ last = ts; cb(ts); }} else {{ raf(tick); }}
  }});
}})();
"""


#: The nice value the tests' Chromium runs at: here SwiftShader draws the page's WebGL on
#: the CPU — the work a user's GPU does — and at the app's priority it takes the cores the
#: app's simulation and event loop need on a 2-core machine (idle, a mouse-up took up to
#: 233 ms to reach the simulation, every slow one behind a thread waiting for a core).
#: At nice 10 the app's threads run first, as they would beside a GPU-drawn page; the
#: browser still gets the core the app leaves (the scene updates per second are checked).
BROWSER_NICE = 10


def unprivileged(path: str, folder: Path) -> str:
    """A wrapper in ``folder`` that starts ``path`` at nice :data:`BROWSER_NICE` and — when
    this process runs as root, as in CI's container — without ``CAP_SYS_NICE``
    (``setpriv``): as root, Chromium raises its GPU process's threads to nice -8, where
    SwiftShader draws, and they then win a 2-core machine's cores against the app's
    threads 6 : 1 (the CPU weight of nice -8 over nice 0) — the simulation's pace and the
    clicks waited on them."""
    setpriv = shutil.which("setpriv")
    drop = ""
    if os.geteuid() == 0 and setpriv is not None:
        drop = f"{setpriv} --bounding-set -sys_nice -- "
    wrapper = folder / "chromium"
    wrapper.write_text(f'#!/bin/sh\nexec nice -n {BROWSER_NICE} {drop}{path} "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def launch(pw: Any, path: str, folder: Path) -> Any:
    """A headless Chromium (:data:`BROWSER_ARGS`, :func:`unprivileged`) of Playwright
    ``pw`` with a context whose pages run :data:`THROTTLE_JS`: the browser and context."""
    b = pw.chromium.launch(
        executable_path=unprivileged(path, folder), args=BROWSER_ARGS, headless=True
    )
    context = b.new_context()
    context.add_init_script(THROTTLE_JS)
    return b, context


def chromium_path() -> str | None:
    """The Chromium executable; skips without it or Playwright (:data:`HOW_TO`), fails
    instead when ``SAFETOUCH_REQUIRE_BROWSER=1``."""
    required = os.environ.get("SAFETOUCH_REQUIRE_BROWSER") == "1"
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        path = None
    if path is None:
        if required:
            pytest.fail("SAFETOUCH_REQUIRE_BROWSER=1 but " + HOW_TO, pytrace=False)
        pytest.skip(HOW_TO)
    return path


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    """A headless Chromium's browser context whose pages draw :data:`BROWSER_FPS`
    frames a second (``.new_page()`` as on a browser)."""
    path = chromium_path()
    assert path is not None
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b, context = launch(pw, path, tmp_path_factory.mktemp("chromium"))
        try:
            yield context
        finally:
            b.close()
