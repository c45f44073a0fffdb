"""Headless Chromium for checking and measuring viewer pages (tests, bench/, docs/).

Needs Selenium (the ``test`` extra) and a Chromium with its driver (Debian:
``apt-get install chromium chromium-driver``). The browser starts with no
network: DNS resolves nothing, and the DevTools protocol puts the page
offline, so a page that tried to fetch anything would fail visibly.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

#: Where Debian's chromium and chromium-driver packages put the browser and its driver.
CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"

#: Flags that work headless in a container with no GPU and no network (WebGL by SwiftShader).
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--hide-scrollbars",
    "--force-device-scale-factor=1",
)


def available() -> str | None:
    """Why the browser cannot start (missing selenium, chromium or driver), or None."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install -e '.[test]')"
    for path in (CHROMIUM, CHROMEDRIVER):
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            return f"{path} is missing (apt-get install chromium chromium-driver)"
    return None


#: Milliseconds each pointer move of :meth:`Browser.click` and :meth:`Browser.drag` takes
#: (Selenium's default is 250): the same pointer events, in the same steps, sooner.
POINTER_MOVE_MS = 10


class Browser:
    """One headless Chromium session (a fresh, empty profile), driven by Selenium."""

    def __init__(self, width: int = 1200, height: int = 800) -> None:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        self.profile = tempfile.mkdtemp(prefix="meshseg-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in (*FLAGS, f"--user-data-dir={self.profile}", f"--window-size={width},{height}"):
            options.add_argument(flag)
        options.set_capability("goog:loggingPrefs", {"browser": "ALL", "performance": "ALL"})
        self.driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
        self.driver.execute_cdp_cmd("Network.enable", {})
        self.driver.execute_cdp_cmd(
            "Network.emulateNetworkConditions",
            {"offline": True, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1},
        )
        # Chromium opens on its new-tab page, whose chrome:// requests would go on into the
        # log of the first page opened: start blank, and drop what was logged so far
        self.driver.get("about:blank")
        self.logs()

    def open(self, path: str | os.PathLike[str], query: str = "", timeout: float = 60.0) -> float:
        """Load a page from ``file://`` and wait until the viewer is ready; returns seconds.

        Raises RuntimeError with the page's status line when it does not get ready.
        """
        self.logs()  # drop what earlier pages logged
        url = Path(path).resolve().as_uri() + (f"?{query}" if query else "")
        start = time.perf_counter()
        self.driver.get(url)
        while time.perf_counter() - start < timeout:
            if self.driver.execute_script("return document.body.dataset.ready === '1'"):
                return time.perf_counter() - start
            status = self.driver.execute_script(
                "const s = document.getElementById('status'); "
                "return s && s.className === 'error' ? s.textContent : null"
            )
            if status:
                raise RuntimeError(f"{path}: {status}")
            time.sleep(0.02)
        raise RuntimeError(f"{path}: the viewer was not ready after {timeout} s")

    def js(self, script: str, *args: Any) -> Any:
        """Run ``script`` in the page (``return`` a value)."""
        return self.driver.execute_script(script, *args)

    def logs(self) -> dict[str, list[dict[str, Any]]]:
        """Console messages and network requests since the last call."""
        console = self.driver.get_log("browser")
        requests = []
        for entry in self.driver.get_log("performance"):
            message = json.loads(entry["message"])["message"]
            if message.get("method") == "Network.requestWillBeSent":
                requests.append(message["params"]["request"])
        return {"console": console, "requests": requests}

    def click(self, x: float, y: float) -> None:
        """A real mouse click at viewport pixel (x, y)."""
        from selenium.webdriver.common.actions.action_builder import ActionBuilder

        builder = ActionBuilder(self.driver, duration=POINTER_MOVE_MS)
        builder.pointer_action.move_to_location(round(x), round(y))
        builder.pointer_action.click()
        builder.perform()

    def drag(self, x: float, y: float, dx: float, dy: float) -> None:
        """Press at (x, y), move by (dx, dy) in steps, release: an orbit with OrbitControls."""
        from selenium.webdriver.common.actions.action_builder import ActionBuilder

        builder = ActionBuilder(self.driver, duration=POINTER_MOVE_MS)
        pointer = builder.pointer_action
        pointer.move_to_location(int(x), int(y))
        pointer.pointer_down()
        for step in range(1, 6):
            pointer.move_to_location(int(x + dx * step / 5), int(y + dy * step / 5))
        pointer.pointer_up()
        builder.perform()

    def canvas_png(self) -> bytes:
        """A screenshot of the viewer's canvas: the window's, cropped to the canvas.

        Not Chromium's screenshot of the element, which resamples the canvas at
        some window sizes (blending its flat colors at the edges of faces).
        """
        from PIL import Image

        rect = self.js(
            "const r = document.querySelector('#canvas-box canvas').getBoundingClientRect();"
            "return [r.left, r.top, r.right, r.bottom]"
        )
        window = Image.open(io.BytesIO(self.page_png()))
        out = io.BytesIO()
        window.crop(tuple(round(v) for v in rect)).save(out, format="PNG")
        return out.getvalue()

    def page_png(self) -> bytes:
        """A screenshot of the whole window."""
        return self.driver.get_screenshot_as_png()

    def close(self) -> None:
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self.profile, ignore_errors=True)
