"""Screenshot of the live demo for the README: ``python demos/screenshot.py [--out docs/demo.png]``.

Runs ``armservo demo`` (in real time, in a background thread) and headless Chromium on its
viewer (:mod:`armservo.browser`, Chromium at ``/usr/bin/chromium``): the demo waits until the
browser has loaded the scene, then runs until simulated time ``--at``, when the viewport is
saved as a PNG. Exit status 0 on success, 1 if Chromium is missing or the page did not load.
"""

from __future__ import annotations

import argparse
import io
import sys
import threading
import time
from pathlib import Path

from armservo.browser import CHROMIUM, DevToolsBrowser, chromium_available, read_png, scene_stats
from armservo.demo import DemoConfig, DemoResult, run_demo

ROOT = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "demo.png", help="PNG to write")
    p.add_argument("--at", type=float, default=16.0, help="simulated time of the screenshot [s]")
    p.add_argument("--robot", default="panda")
    p.add_argument("--axis", default="z")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=640)
    args = p.parse_args(argv)
    if not chromium_available():
        print(f"screenshot.py: {CHROMIUM} is missing (apt-get install chromium)", file=sys.stderr)
        return 1

    url: list[str] = []
    url_ready, loaded, due, stop = (threading.Event() for _ in range(4))
    result: list[DemoResult] = []
    errors: list[BaseException] = []

    def on_viewer(viewer) -> None:  # the demo thread waits here until the page has the scene
        url.append(viewer.url)
        url_ready.set()
        loaded.wait(180)

    def on_tick(i, out, q) -> None:
        if out.t >= args.at:
            due.set()

    def demo() -> None:
        cfg = DemoConfig(robot=args.robot, axis=args.axis, realtime=True,
                         duration=args.at + 60.0, progress=False)
        try:
            result.append(run_demo(cfg, stream=io.StringIO(), stop=stop, on_viewer=on_viewer,
                                   on_tick=on_tick))
        except BaseException as exc:
            errors.append(exc)
        finally:
            url_ready.set()
            due.set()

    thread = threading.Thread(target=demo, name="demo", daemon=True)
    thread.start()
    try:
        url_ready.wait(120)
        if not url:
            raise RuntimeError(f"the demo did not start: {errors}")
        with DevToolsBrowser(args.width, args.height) as browser:
            n = browser.load_scene(url[0], min_meshes=20)
            loaded.set()
            t0 = time.time()
            due.wait(args.at + 120)
            time.sleep(0.5)  # the browser draws the latest frame
            args.out.parent.mkdir(parents=True, exist_ok=True)
            browser.screenshot(args.out)
            wall = time.time() - t0
    except (RuntimeError, TimeoutError) as exc:
        print(f"screenshot.py: {exc}", file=sys.stderr)
        return 1
    finally:
        loaded.set()
        stop.set()
        thread.join(30)
    if errors:
        print(f"screenshot.py: the demo failed: {errors[0]!r}", file=sys.stderr)
        return 1
    stats = scene_stats(read_png(args.out))
    size_kb = args.out.stat().st_size / 1e3
    print(f"{args.out}: {args.width}x{args.height}, {size_kb:.0f} kB, {n} meshes, at t={args.at:g} s "
          f"({wall:.1f} s wall after load); foreground {stats['foreground']:.2f}, arm {stats['robot']:.3f}, "
          f"satellite {stats['gold']:.3f}, {stats['colours']:.0f} colours")
    if result:
        print(result[0].timing.summary(True, 1 / 30))
    # (an empty or failed render is all background: the demo's scene fills about a fifth)
    return 0 if stats["foreground"] > 0.05 else 1


if __name__ == "__main__":
    sys.exit(main())
