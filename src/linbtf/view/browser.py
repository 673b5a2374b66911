"""Driving the viewer in headless Chromium (tests, benchmarks, screenshots).

Chromium is the system's (Debian's ``chromium`` package, or ``$LINBTF_CHROMIUM``),
driven by Playwright over its DevTools pipe; Playwright's own browser downloads are
never used. WebGL2 runs in software (SwiftShader through ANGLE) unless ``gpu=True``.
"""

from __future__ import annotations

import base64
import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import FormatError, MissingDependencyError, ViewerError

__all__ = ["find_chromium", "CHROMIUM_ARGS", "launch", "ViewerPage", "open_viewer"]

#: Software WebGL, and nothing that would reach the network from a closed machine.
CHROMIUM_ARGS = (
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-quic",
    "--no-sandbox",
)
GPU_ARGS = (
    "--use-gl=angle",
    "--use-angle=vulkan",
    "--enable-features=Vulkan",
    "--ignore-gpu-blocklist",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--no-sandbox",
)


def find_chromium() -> str:
    """Path of the Chromium to drive: ``$LINBTF_CHROMIUM``, else ``chromium`` on the PATH."""
    path = os.environ.get("LINBTF_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if not path:
        raise MissingDependencyError(
            "no Chromium found: install Debian's package (apt-get install chromium) or set LINBTF_CHROMIUM to its path"
        )
    return path


@contextlib.contextmanager
def launch(*, gpu: bool = False) -> Iterator[object]:
    """A headless Chromium (a Playwright ``Browser``) with a fresh profile."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise MissingDependencyError("driving the viewer needs Playwright: pip install 'linbtf[view]'") from None
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=find_chromium(), headless=True, args=list(GPU_ARGS if gpu else CHROMIUM_ARGS)
        )
        try:
            yield browser
        finally:
            browser.close()


class ViewerPage:
    """One open viewer page: set the state, read back the pixels.

    Parameters
    ----------
    page : playwright Page
        Already at the viewer's URL.
    """

    def __init__(self, page, *, timeout_ms: float = 60_000):
        self.page = page
        self.timeout_ms = timeout_ms
        self.console: list[str] = []
        page.on("console", lambda msg: self.console.append(msg.text))
        page.on("pageerror", lambda exc: self.console.append(f"pageerror: {exc}"))

    def wait_ready(self) -> None:
        """Until ``document.body.dataset.ready == "1"``; a page error is raised as ViewerError."""
        from playwright.sync_api import TimeoutError as PlaywrightTimeout

        try:
            self.page.wait_for_function(
                "() => document.body && (document.body.dataset.ready === '1' || document.body.dataset.error)",
                timeout=self.timeout_ms,
            )
        except PlaywrightTimeout:
            raise ViewerError(
                f"the viewer did not finish a frame in {self.timeout_ms / 1000:g} s; console: {self.console}"
            ) from None
        error = self.page.evaluate("() => document.body.dataset.error || null")
        if error:
            raise ViewerError(f"the viewer reports: {error}")

    def set(self, **state) -> dict:
        """``window.linbtfViewer.set(state)``; the state after the frame."""
        return self.page.evaluate("(s) => window.linbtfViewer.set(s)", state)

    def pixels(self) -> np.ndarray:
        """``window.linbtfViewer.pixels()`` as an (h, w, 4) uint8 array."""
        got = self.page.evaluate("""() => {
            const p = window.linbtfViewer.pixels();
            let s = '';
            for (let i = 0; i < p.data.length; i += 0x8000) s += String.fromCharCode(...p.data.subarray(i, i + 0x8000));
            return {w: p.width, h: p.height, b64: btoa(s)};
        }""")
        raw = np.frombuffer(base64.b64decode(got["b64"]), dtype=np.uint8)
        return raw.reshape(got["h"], got["w"], 4)

    def screenshot(self, *, path=None, clip=None) -> np.ndarray:
        """The page as the screen shows it, (h, w, 4) uint8 (also written to ``path``)."""
        import io

        from PIL import Image

        png = self.page.screenshot(path=path, clip=clip, full_page=clip is None)
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"))

    def evaluate(self, script: str, arg=None):
        return self.page.evaluate(script, arg)


@contextlib.contextmanager
def open_viewer(browser, folder_or_url, *, hash: str = "", viewport=(1400, 900)) -> Iterator[ViewerPage]:
    """Open a viewer (folder, index.html or URL) in ``browser``; yields a ready :class:`ViewerPage`."""
    target = str(folder_or_url)
    if "://" not in target:
        path = Path(target)
        if path.is_dir():
            path = path / "index.html"
        if not path.is_file():
            raise FormatError(f"{path}: no viewer there (write one with `linbtf view MODEL --out DIR`)")
        target = path.resolve().as_uri()
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]}, device_scale_factor=1)
    view = ViewerPage(page)
    try:
        page.goto(target + hash)
        view.wait_ready()
        yield view
    finally:
        page.close()
