"""Headless Chromium for screenshots of the meshcat viewer (tests, the README screenshot).

Two ways in:

* :func:`cli_screenshot`: the plain ``chromium --headless --screenshot`` command line after a
  budget of *virtual* time. Right for a saved HTML replay (its ``data:`` fetches hold virtual
  time until the scene is parsed).
* :class:`DevToolsBrowser`: Chromium driven over the DevTools protocol (tornado's websocket
  client, already a meshcat dependency). Right for the live viewer: its scene arrives over a
  websocket, which virtual time does not wait for, so a command-line screenshot of a live page
  shows a half-loaded scene. :meth:`DevToolsBrowser.load_scene` waits until the three.js scene
  holds enough meshes.

:func:`scene_stats` measures a screenshot (foreground share, white arm meshes, gold satellite
bus, colour count) so callers can tell a drawn scene from a blank one.

Evaluation and documentation tooling: the controller never imports it.
"""

from __future__ import annotations

import asyncio
import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Chromium binary (override with the ``ARMSERVO_CHROMIUM`` environment variable).
CHROMIUM = Path(os.environ.get("ARMSERVO_CHROMIUM", "/usr/bin/chromium"))
#: Software WebGL (SwiftShader): works without a GPU or a display.
CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
    "--no-first-run", "--disable-background-networking", "--disable-component-update",
    "--disable-sync", "--disable-breakpad", "--window-size=800,600",
]

IntImage = NDArray[np.int64]


def chromium_available() -> bool:
    """True if :data:`CHROMIUM` exists."""
    return CHROMIUM.exists()


def read_png(path: str | Path) -> IntImage:
    """(h, w, 3) RGB image as ints in [0, 255]."""
    import matplotlib.image as mpimg

    img = mpimg.imread(str(path))
    if img.dtype != np.uint8:
        img = (img * 255).round().astype(np.uint8)
    return np.asarray(img[..., :3], dtype=np.int64)


def foreground(img: IntImage) -> NDArray[np.bool_]:
    """Mask of pixels that are not meshcat's background (a vertical gradient: one colour per
    row, the row's most common colour). The "Open Controls" bar (top rows) is excluded."""
    mask = np.zeros(img.shape[:2], dtype=bool)
    for y in range(25, img.shape[0]):
        row = img[y]
        q = row // 8
        keys, counts = np.unique(q[:, 0] * 1024 + q[:, 1] * 32 + q[:, 2], return_counts=True)
        k = keys[np.argmax(counts)]
        bg = np.array([k // 1024, (k // 32) % 32, k % 32]) * 8 + 4
        mask[y] = np.abs(row - bg).sum(axis=1) > 40
    return mask


def scene_stats(img: IntImage) -> dict[str, float]:
    """Shares of the image that are foreground, white/grey (arm meshes) and gold (satellite
    bus), and the number of distinct coarse colours in the foreground."""
    fg = foreground(img)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    whiteish = fg & (img.min(axis=2) > 150) & (img.max(axis=2) - img.min(axis=2) < 40)
    gold = fg & (r > 120) & (r - b > 60) & (g - b > 30)
    colours = len(np.unique((img[fg] // 32) @ [64, 8, 1]))
    return {"foreground": float(fg.mean()), "robot": float(whiteish.mean()),
            "gold": float(gold.mean()), "colours": float(colours)}


def changed_fraction(a: IntImage, b: IntImage, threshold: int = 30) -> float:
    """Share of pixels whose RGB differs by more than ``threshold`` (summed over channels)."""
    return float((np.abs(a - b).sum(axis=2) > threshold).mean())


def cli_screenshot(url: str, out: Path, budget_ms: int, user_dir: Path, timeout: float = 180.0) -> Path:
    """Plain ``chromium --headless --screenshot`` of ``url`` after ``budget_ms`` of virtual time.

    Raises:
        RuntimeError: Chromium wrote no screenshot.
    """
    shutil.rmtree(user_dir, ignore_errors=True)
    subprocess.run([str(CHROMIUM), *CHROMIUM_FLAGS, f"--user-data-dir={user_dir}",
                    f"--screenshot={out}", f"--virtual-time-budget={budget_ms}", url],
                   capture_output=True, timeout=timeout, check=False)
    shutil.rmtree(user_dir, ignore_errors=True)
    if not out.exists():
        raise RuntimeError(f"chromium wrote no screenshot of {url}")
    return out


class DevToolsBrowser:
    """Headless Chromium driven over the DevTools protocol (enough to load, wait, screenshot).

    Args:
        width, height: viewport size [px].

    Use as a context manager or call :meth:`close`.
    """

    COUNT_MESHES = ("(() => { if (typeof viewer === 'undefined') return -1; let n = 0;"
                    " viewer.scene.traverse(o => { if (o.isMesh) n++; }); return n; })()")

    def __init__(self, width: int = 800, height: int = 600) -> None:
        from tornado.websocket import websocket_connect

        self.dir = Path(tempfile.mkdtemp(prefix="armservo_chromium_"))
        self.proc = subprocess.Popen(
            [str(CHROMIUM), *CHROMIUM_FLAGS, "--remote-debugging-port=0",
             f"--window-size={width},{height}", f"--user-data-dir={self.dir}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.loop = asyncio.new_event_loop()
        self.ws: Any = None
        self.next_id = 0
        try:
            port_file = self.dir / "DevToolsActivePort"
            deadline = time.time() + 30
            while not (port_file.exists() and len(port_file.read_text().split()) >= 2):
                if time.time() > deadline or self.proc.poll() is not None:
                    raise RuntimeError("chromium did not open its DevTools port")
                time.sleep(0.05)
            port = port_file.read_text().split()[0]
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                pages = json.load(r)
            ws_url = next(p for p in pages if p["type"] == "page")["webSocketDebuggerUrl"]

            async def connect() -> Any:
                return await websocket_connect(ws_url, max_message_size=1 << 28)

            self.ws = self.loop.run_until_complete(asyncio.wait_for(connect(), 10))
            self.call("Emulation.setDeviceMetricsOverride", width=width, height=height,
                      deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.close()
            raise

    def call(self, method: str, timeout: float = 30.0, **params: Any) -> dict[str, Any]:
        """Send one DevTools command and return its result."""

        async def go() -> dict[str, Any]:
            self.next_id += 1
            my = self.next_id
            await self.ws.write_message(json.dumps({"id": my, "method": method, "params": params}))
            while True:
                msg = await self.ws.read_message()
                if msg is None:
                    raise RuntimeError("DevTools connection closed")
                data = json.loads(msg)
                if data.get("id") == my:
                    if "error" in data:
                        raise RuntimeError(f"{method}: {data['error']}")
                    result: dict[str, Any] = data.get("result", {})
                    return result

        return self.loop.run_until_complete(asyncio.wait_for(go(), timeout))

    def evaluate(self, expression: str) -> Any:
        """Value of a JavaScript expression in the page."""
        return self.call("Runtime.evaluate", expression=expression,
                         returnByValue=True).get("result", {}).get("value")

    def load_scene(self, url: str, min_meshes: int, timeout: float = 90.0,
                   settle: float = 1.5) -> int:
        """Open ``url`` and wait until the meshcat scene holds >= ``min_meshes`` meshes, with the
        count unchanged for ``settle`` seconds. Returns the mesh count.

        Raises:
            TimeoutError: not loaded within ``timeout`` seconds.
        """
        self.call("Page.navigate", url=url)
        t0 = time.time()
        last, since = None, time.time()
        while time.time() - t0 < timeout:
            n = self.evaluate(self.COUNT_MESHES)
            if n != last:
                last, since = n, time.time()
            elif n is not None and n >= min_meshes and time.time() - since > settle:
                return int(n)
            time.sleep(0.1)
        raise TimeoutError(f"scene not loaded after {timeout} s ({last} meshes)")

    def screenshot(self, path: str | Path) -> Path:
        """Write a PNG of the viewport to ``path``."""
        out = Path(path)
        data = self.call("Page.captureScreenshot", format="png")["data"]
        out.write_bytes(base64.b64decode(data))
        return out

    def close(self) -> None:
        """Close the connection, stop Chromium, remove its profile (idempotent)."""
        if self.ws is not None:
            self.ws.close()
            self.ws = None
        if not self.loop.is_closed():
            self.loop.close()
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self) -> DevToolsBrowser:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


__all__ = ["CHROMIUM", "CHROMIUM_FLAGS", "DevToolsBrowser", "changed_fraction", "chromium_available",
           "cli_screenshot", "foreground", "read_png", "scene_stats"]
