"""MeshcatViewer: scene building, cheap updates, rate limiting, HTML replay, real-browser rendering.

The browser tests drive headless Chromium (``/usr/bin/chromium``; skipped when missing):
the saved HTML through the plain ``--screenshot`` command line (its ``data:`` fetches hold
Chromium's virtual time until the scene is parsed), the live viewer through the DevTools
protocol over tornado's websocket client (already a meshcat dependency): the live scene arrives
over a websocket, which virtual time does not wait for, so a command-line screenshot of the live
page shows a half-loaded scene.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

pytest.importorskip("meshcat")
umsgpack = pytest.importorskip("umsgpack")

from browser import (  # noqa: E402  (tests/browser.py: shared with test_demo)
    DevToolsBrowser,
    check_scene_pixels,
    cli_screenshot,
    decode_commands,
    keep,
    need_chromium,
    read_png,
)

from armservo.scenario import Scenario, make_scenario  # noqa: E402
from armservo.target import Box, RigidTarget, square_markers  # noqa: E402
from armservo.viewer import MeshcatViewer, marker_colors  # noqa: E402


# ---------------------------------------------------------------------------------- helpers
def satellite() -> RigidTarget:
    """A satellite mock-up: gold bus, two blue solar panels, the paper's 4 markers in front."""
    m = square_markers(0.1) + np.array([0.0, 0.0, 0.1])
    boxes = (
        Box((0.2, 0.2, 0.2), pin.SE3.Identity(), (0.80, 0.65, 0.25)),
        Box((0.3, 0.14, 0.01), pin.SE3(np.eye(3), np.array([0.27, 0.0, 0.0])), (0.1, 0.2, 0.6)),
        Box((0.3, 0.14, 0.01), pin.SE3(np.eye(3), np.array([-0.27, 0.0, 0.0])), (0.1, 0.2, 0.6)),
    )
    return RigidTarget(m, np.tile([0.0, 0.0, 1.0], (4, 1)), boxes=boxes, name="satellite")


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return make_scenario("panda", rate=0.5)


@pytest.fixture(scope="module")
def sat_scenario() -> Scenario:
    return make_scenario("panda", rate=0.5, target=satellite())


def frames(s: Scenario, n: int, traces_every: int = 5):
    """(t, q, observed, features, traces) for n frames of the camera moving from the start to
    the desired posture, rendered by the world (truth), with each marker's orbit projected as its
    trace."""
    world = s.world()
    orbits = [np.vstack([c, c[:1]]) for c in _orbits(s)]
    for i in range(n):
        t = i / 30.0
        a = min(1.0, i / max(n - 1, 1))
        q = (1 - a) * s.q_start + a * s.q_desired
        obs = world.observe(t, q)
        feat = world.true_pixels(t, q) + 2.0
        traces = None
        if i % traces_every == 0:
            T = s.arm.camera_pose(q)
            traces = [s.camera.project((c - T.translation) @ T.rotation) for c in orbits]
        yield t, q, obs, feat, traces


def _orbits(s: Scenario, n: int = 64) -> list[np.ndarray]:
    a, c = s.target.axis, s.target.center
    out = []
    for p in s.target.markers_world(0.0):
        r = p - c
        along = r @ a
        radial = r - along * a
        e1 = radial / np.linalg.norm(radial)
        e2 = np.cross(a, e1)
        th = np.linspace(0, 2 * np.pi, n, endpoint=False)
        out.append(c + along * a + np.linalg.norm(radial) * (np.outer(np.cos(th), e1)
                                                             + np.outer(np.sin(th), e2)))
    return out


# ---------------------------------------------------------------------------------- unit tests
@pytest.fixture(scope="module")
def viewer(scenario: Scenario):
    v = MeshcatViewer(scenario.arm, scenario.camera, scenario.target,
                      desired_px=scenario.desired_pixels)
    yield v
    v.close()


def test_pixels_map_to_the_panel_through_the_intrinsics(viewer: MeshcatViewer) -> None:
    cam, d = viewer.camera, viewer.panel_depth
    P = viewer.pixels_to_panel([[cam.cx, cam.cy], [0.0, 0.0], [np.nan, np.nan]])
    np.testing.assert_allclose(P[0], [0.0, 0.0, d])
    np.testing.assert_allclose(P[1], [-d * cam.cx / cam.fx, -d * cam.cy / cam.fy, d])
    assert np.all(np.isnan(P[2, :2]))
    # Projecting a panel point gives its pixel back.
    np.testing.assert_allclose(cam.project(P[:2]), [[cam.cx, cam.cy], [0.0, 0.0]], atol=1e-9)


def test_orbits_are_circles_about_the_spin_axis(viewer: MeshcatViewer) -> None:
    tgt = viewer.target
    for i, circle in enumerate(viewer.orbits(32)):
        r = circle - tgt.center
        along = r @ tgt.axis
        radial = np.linalg.norm(r - np.outer(along, tgt.axis), axis=1)
        p0 = tgt.markers_world(0.0)[i] - tgt.center
        np.testing.assert_allclose(along, p0 @ tgt.axis, atol=1e-12)
        np.testing.assert_allclose(radial, np.linalg.norm(p0 - (p0 @ tgt.axis) * tgt.axis))
        # The marker's true motion stays on its circle.
        for t in (0.3, 1.7, 4.0):
            p = tgt.markers_world(t)[i]
            assert np.min(np.linalg.norm(circle - p, axis=1)) < 2 * np.pi * radial[0] / 32


def test_marker_colours_are_distinct() -> None:
    cols = marker_colors(12)
    assert len(set(cols)) == 12


def test_update_validates_its_inputs(viewer: MeshcatViewer, scenario: Scenario) -> None:
    q = scenario.q_start
    with pytest.raises(ValueError, match="observed_px"):
        viewer.update(0.0, q, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="q"):
        viewer.update(0.0, q[:-1], np.zeros((4, 2)))
    with pytest.raises(ValueError, match="features_px"):
        viewer.update(0.0, q, np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="t must be finite"):
        viewer.update(math.nan, q, np.zeros((4, 2)))


def test_a_nan_time_leaves_a_recording_intact(scenario: Scenario) -> None:
    """A NaN time used to be stored, and every later recorded update then failed ("cannot
    convert float NaN to integer"); after close() an update raised zmq's error."""
    v = MeshcatViewer(scenario.arm, scenario.camera, scenario.target)
    try:
        v.record(30.0)
        px = np.zeros((scenario.target.k, 2))
        v.update(0.0, scenario.q_start, px)
        with pytest.raises(ValueError, match="t must be finite"):
            v.update(math.nan, scenario.q_start, px)
        v.update(0.1, scenario.q_start, px)
        assert v.recorded_frames == 2
        with pytest.raises(ValueError, match="eye_offset must have shape"):
            v.set_view(eye_offset=[1.0, 2.0])
        with pytest.raises(ValueError, match="look_at must be finite"):
            v.set_view(look_at=[np.nan, 0.0, 0.0])
        with pytest.raises(ValueError, match="aspect"):
            v.set_view(aspect=0.0)
    finally:
        v.close()
    with pytest.raises(RuntimeError, match="this viewer is closed"):
        v.update(0.2, scenario.q_start, px)


class FakeClock:
    """A wall clock the test sets by hand [s]."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _sent_times(v: MeshcatViewer, data: list, times: list[float], clock: FakeClock) -> list[float]:
    sent = []
    for now, (t, q, obs, feat, tr) in zip(times, itertools.cycle(data), strict=False):
        clock.now = now
        if v.update(t, q, obs, feat, tr):
            sent.append(now)
    return sent


def test_rate_limit_known_answers(viewer: MeshcatViewer, scenario: Scenario) -> None:
    """The limiter's schedule on a fake clock: no timing, so it cannot flake."""
    data = list(frames(scenario, 10))
    clock = FakeClock()
    v = MeshcatViewer(scenario.arm, scenario.camera, scenario.target, zmq_url=viewer.zmq_url,
                      set_view=False, rate_limit_hz=2.0, clock=clock)
    # Ticks divide the 0.5 s interval: every fifth of 10 Hz ticks goes.
    ticks = [i / 10 for i in range(31)]
    got = _sent_times(v, data, ticks, clock)
    assert len(got) == 7 and np.allclose(got, [0.5 * i for i in range(7)]), got
    assert v.flush() is False  # the last tick (3.0 s) was sent
    # Ticks that do not divide it (0.35 s): lateness is credited, so the average rate holds
    # (7 sends in 3.5 s, not the 6 of a plain "interval since the last send").
    v.rate_limit_hz = 2.0  # restarts the schedule
    ticks = [10.0 + 0.35 * i for i in range(10)]
    got = _sent_times(v, data, ticks, clock)
    assert np.allclose(got, [10.0, 10.7, 11.05, 11.75, 12.1, 12.8, 13.15]), got
    # After a stall, at most half an interval is credited: no burst.
    ticks = [20.0, 20.1, 20.2, 20.3, 20.4, 20.5, 20.6, 20.7, 20.8]
    got = _sent_times(v, data, ticks, clock)
    assert np.allclose(got, [20.0, 20.3, 20.8]), got
    # Held back frames are pending; flush sends the latest one once.
    clock.now = 20.9
    assert v.update(*data[3]) is False
    assert v.flush() is True
    assert v.flush() is False
    # No limit: every update goes.
    v.rate_limit_hz = None
    assert all(v.update(*d) for d in data)
    with pytest.raises(ValueError, match="rate_limit_hz"):
        v.rate_limit_hz = -1.0


def test_second_viewer_attaches_to_a_running_server(viewer: MeshcatViewer,
                                                     scenario: Scenario) -> None:
    other = MeshcatViewer(scenario.arm, scenario.camera, scenario.target,
                          zmq_url=viewer.zmq_url, set_view=False)
    try:
        assert other.url == viewer.url
        t, q, obs, feat, _ = next(frames(scenario, 1))
        assert other.update(t, q, obs, feat)
    finally:
        other.close()  # does not stop the server it did not start
    assert viewer.update(0.0, scenario.q_start, np.full((4, 2), np.nan))


def test_attaching_to_no_server_fails_fast(scenario: Scenario) -> None:
    t0 = time.time()
    with pytest.raises(ConnectionError, match="no meshcat server"):
        MeshcatViewer(scenario.arm, scenario.camera, scenario.target,
                      zmq_url="tcp://127.0.0.1:5999")
    assert time.time() - t0 < 10


def test_panda_viewer_records_and_saves_self_contained_html(tmp_path: Path,
                                                            scenario: Scenario) -> None:
    with MeshcatViewer(scenario.arm, scenario.camera, scenario.target,
                       desired_px=scenario.desired_pixels) as v:
        assert v.url.startswith("http://127.0.0.1:")
        v.record(fps=30.0)
        for t, q, obs, feat, tr in frames(scenario, 30):
            assert v.update(t, q, obs, feat, tr)
        assert v.recorded_frames == 30
        out = v.save_html(tmp_path / "replay.html")
        # The live viewer keeps working after the save.
        assert v.update(1.0, scenario.q_desired, np.full((4, 2), np.nan))
    html = out.read_text(encoding="utf-8")
    # meshcat's JavaScript (~0.85 MB) and the Panda's meshes (~11 MB of Collada) are embedded.
    assert out.stat().st_size > 5_000_000
    assert "new MeshCat.Viewer" in html and "viewer.connect()" not in html
    cmds = decode_commands(html)
    paths = {c.get("path", "") for c in cmds}
    robot = [p for p in paths if p.startswith("/meshcat/armservo/robot/visuals/")]
    assert len(robot) >= len(scenario.arm.visual_model().geometryObjects)
    for p in ("/meshcat/armservo/target/boxes/plate", "/meshcat/armservo/target/markers/3",
              "/meshcat/armservo/orbits/0", "/meshcat/armservo/camera/frustum",
              "/meshcat/armservo/camera/panel/observed/0",
              "/meshcat/armservo/camera/panel/desired/3",
              "/meshcat/armservo/camera/panel/traces/replay/0"):
        assert p in paths, p
    anims = [c for c in cmds if c["type"] == "set_animation"]
    assert len(anims) == 1
    tracks = {a["path"]: a["clip"] for a in anims[0]["animations"]}
    assert anims[0]["options"]["play"] is True
    clip = tracks["/meshcat/armservo/target"]
    assert clip["fps"] == 30.0
    pos = next(tr for tr in clip["tracks"] if tr["name"] == ".position")
    assert len(pos["keys"]) == 30
    quat = next(tr for tr in clip["tracks"] if tr["name"] == ".quaternion")
    assert quat["keys"][0]["value"] != quat["keys"][-1]["value"], "the target does not spin"
    assert "/meshcat/armservo/camera" in tracks
    assert any(p.startswith("/meshcat/armservo/robot/visuals/") for p in tracks)


# ---------------------------------------------------------------------------------- browser
def test_live_viewer_renders_in_chromium(tmp_path: Path, sat_scenario: Scenario) -> None:
    need_chromium()
    s = sat_scenario
    v = MeshcatViewer(s.arm, s.camera, s.target, desired_px=s.desired_pixels,
                      rate_limit_hz=30.0)
    stop = threading.Event()
    errors: list[BaseException] = []

    def loop() -> None:
        try:
            while not stop.is_set():
                for t, q, obs, feat, tr in frames(s, 600):
                    if stop.is_set():
                        return
                    v.update(t, q, obs, feat, tr)
                    time.sleep(1 / 60)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    thread = threading.Thread(target=loop, daemon=True)
    browser = None
    thread.start()
    try:
        browser = DevToolsBrowser()
        n_meshes = browser.load_scene(v.url, min_meshes=len(s.target.boxes) + 10)
        a = browser.screenshot(tmp_path / "live_a.png")
        time.sleep(0.6)
        b = browser.screenshot(tmp_path / "live_b.png")
    finally:
        stop.set()
        thread.join(timeout=10)
        if browser is not None:
            browser.close()
        v.close()
    assert not errors, errors
    assert n_meshes > 10
    keep(a)
    keep(b)
    ia, ib = read_png(a), read_png(b)
    assert ia.shape[:2] == (600, 800)
    check_scene_pixels(ia, "live_a")
    changed = (np.abs(ia - ib).sum(axis=2) > 30).mean()
    assert changed > 0.002, f"two live screenshots 0.6 s apart barely differ ({changed:.4f})"


def test_saved_html_renders_from_file_url(tmp_path: Path, sat_scenario: Scenario) -> None:
    need_chromium()
    s = sat_scenario
    with MeshcatViewer(s.arm, s.camera, s.target, desired_px=s.desired_pixels) as v:
        v.record()
        for t, q, obs, feat, tr in frames(s, 240):
            v.update(t, q, obs, feat, tr)
        html = v.save_html(tmp_path / "replay.html")
    url = html.resolve().as_uri()
    a = cli_screenshot(url, tmp_path / "file_a.png", 2000, tmp_path / "chromium_a")
    b = cli_screenshot(url, tmp_path / "file_b.png", 6000, tmp_path / "chromium_b")
    keep(a)
    keep(b)
    ia, ib = read_png(a), read_png(b)
    check_scene_pixels(ia, "file_a")
    check_scene_pixels(ib, "file_b")
    # The replay plays: 4 s later the satellite has turned 2 rad and the arm has moved.
    changed = (np.abs(ia - ib).sum(axis=2) > 30).mean()
    assert changed > 0.005, f"the replay does not move ({changed:.4f})"
