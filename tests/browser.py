"""Browser helpers shared by the viewer and demo tests (pytest flavour of :mod:`armservo.browser`).

Chromium is ``/usr/bin/chromium`` (``ARMSERVO_CHROMIUM`` overrides); tests that need it skip
with the reason when it is missing.
"""

from __future__ import annotations

import base64
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from armservo.browser import (  # noqa: F401  (re-exported for the test modules)
    CHROMIUM,
    CHROMIUM_FLAGS,
    DevToolsBrowser,
    changed_fraction,
    foreground,
    read_png,
    scene_stats,
)
from armservo.browser import cli_screenshot as _cli_screenshot

#: Keep a copy of the screenshots here when the folder exists (for a human to look at).
SHOT_DIR = Path("/tmp/viewer_test_shots")


def need_chromium() -> None:
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)")


def keep(path: Path) -> None:
    if SHOT_DIR.is_dir():
        shutil.copy(path, SHOT_DIR / path.name)


def check_scene_pixels(img: np.ndarray, name: str) -> dict[str, float]:
    """Assert that a screenshot shows the arm (white/grey meshes) and the satellite (gold bus,
    blue panels) rather than a blank or uniform scene."""
    stats = scene_stats(img)
    assert stats["foreground"] > 0.05, f"{name}: scene looks blank {stats}"
    assert stats["robot"] > 0.01, f"{name}: no arm (white meshes) visible {stats}"
    assert stats["gold"] > 0.001, f"{name}: no satellite bus visible {stats}"
    assert stats["colours"] >= 12, f"{name}: too few colours, a uniform scene? {stats}"
    return stats


def cli_screenshot(url: str, out: Path, budget_ms: int, user_dir: Path) -> Path:
    """Plain `chromium --headless --screenshot` after `budget_ms` of virtual time."""
    try:
        return _cli_screenshot(url, out, budget_ms, user_dir)
    except RuntimeError as exc:
        pytest.fail(str(exc))


def decode_commands(html: str) -> list[dict]:
    """The meshcat commands embedded in a static HTML file (base64 msgpack blobs)."""
    umsgpack = pytest.importorskip("umsgpack")
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
