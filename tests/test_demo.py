"""The live demo (``armservo demo``, ``demos/*.py``): smoke runs, outputs, a real browser, bad options.

Closed-loop runs here are short (8-12 s simulated, ``--fast``): they check that the demo runs,
prints what it promises and writes its outputs, not how well the servo converges (that is
``test_tumbling.py``'s job). The browser tests use headless Chromium like ``test_viewer.py``
(helpers in ``tests/browser.py``) and skip when it is missing.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from browser import (  # tests/browser.py
    DevToolsBrowser,
    changed_fraction,
    check_scene_pixels,
    cli_screenshot,
    keep,
    need_chromium,
    read_png,
)

from armservo import cli
from armservo.demo import DemoConfig, DemoResult, _plots_module, run_demo
from armservo.metrics import evaluate
from armservo.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent
DEMOS = ROOT / "demos"
PY = sys.executable
SUMMARY = re.compile(r"^summary: pose error [\d.]+ mm / [\d.]+ deg \(mod spin\)", re.MULTILINE)
TIMING = re.compile(r"^timing: control step median [\d.]+ ms without the viewer", re.MULTILINE)
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``armservo <argv>`` in-process: (exit status, stdout, stderr)."""
    try:
        rc = cli.main(argv)
    except SystemExit as exc:  # argparse errors
        rc = int(exc.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


# ---------------------------------------------------------------------------------- smoke runs
def test_cli_demo_headless_runs_and_prints_progress_and_summary(capsys: pytest.CaptureFixture[str]) -> None:
    t0 = time.time()
    rc, out, err = run_cli(["demo", "--headless", "--fast", "--duration", "8"], capsys)
    wall = time.time() - t0
    assert rc == 0, err
    assert out.startswith("panda: law phase (continuous)"), out
    assert "viewer:" not in out  # headless: no server, no URL
    progress = re.findall(r"^  t=\s*([\d.]+) s  image error", out, re.MULTILINE)
    assert [float(t) for t in progress] == [float(i) for i in range(8)], "one line per simulated second"
    assert SUMMARY.search(out), out
    assert TIMING.search(out), out
    assert "with it" not in out  # no viewer timing when headless
    assert wall < 20.0, f"8 simulated seconds took {wall:.1f} s"


def test_demo_loop_is_the_simulation_loop() -> None:
    """Same seed, same run as ``simulate`` (what ``armservo run`` uses): the demo's own loop only
    adds timing, pacing and interruption."""
    cfg = DemoConfig(headless=True, realtime=False, duration=8.0, seed=3, progress=False)
    res = run_demo(cfg, stream=io.StringIO())
    assert res.exit_status == 0 and not res.interrupted and res.log is not None
    s = res.scenario
    log = simulate(s.servo(law="phase"), s.world(noise_px=cfg.noise, seed=cfg.seed), s.q_start,
                   cfg.duration)
    np.testing.assert_array_equal(res.log.q, log.q)
    np.testing.assert_array_equal(res.log.qdot, log.qdot)
    np.testing.assert_array_equal(res.log.pixels, log.pixels)
    assert res.metrics == evaluate(log, s.arm, s.desired_pose, s.target)
    assert len(res.timing.step) == len(log.t) and not res.timing.viewer


def test_stop_event_ends_the_run_like_ctrl_c() -> None:
    stop = threading.Event()

    def on_tick(i: int, out, q) -> None:
        if i == 44:
            stop.set()

    stream = io.StringIO()
    res = run_demo(DemoConfig(headless=True, duration=30.0, progress=False), stream=stream, stop=stop,
                   on_tick=on_tick)
    assert res.interrupted and res.exit_status == 130
    assert res.log is not None and len(res.log.t) == 45 and res.metrics is not None
    text = stream.getvalue()
    assert "interrupted at t=1.47 s: summary so far" in text and SUMMARY.search(text), text


def test_demo_attaches_to_a_running_meshcat_server(capsys: pytest.CaptureFixture[str]) -> None:
    import meshcat

    server = meshcat.Visualizer()  # starts a meshcat-server subprocess
    try:
        rc, out, err = run_cli(["demo", "--fast", "--duration", "2", "--quiet",
                                "--zmq-url", server.window.zmq_url], capsys)
        assert rc == 0, err
        assert f"viewer: {server.url()}" in out
        assert "viewer timing:" in out
    finally:
        proc = server.window.server_proc
        proc.kill()
        proc.wait(10)


def test_tumbling_satellite_script_runs(tmp_path: Path) -> None:
    proc = subprocess.run([PY, str(DEMOS / "tumbling_satellite.py"), "--headless", "--fast",
                           "--duration", "8", "--axis", "y", "--quiet"],
                          capture_output=True, text=True, timeout=120, cwd=tmp_path, env=ENV)
    assert proc.returncode == 0, proc.stderr
    assert "about the desired camera's y axis" in proc.stdout
    assert SUMMARY.search(proc.stdout), proc.stdout
    assert "  t=" not in proc.stdout  # --quiet


def test_custom_arm_script_converges(tmp_path: Path) -> None:
    proc = subprocess.run([PY, str(DEMOS / "custom_arm.py"), "--duration", "25"],
                          capture_output=True, text=True, timeout=180, cwd=tmp_path, env=ENV)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stdout.startswith("Arm('ur3', nv=6"), proc.stdout
    assert "pose error" in proc.stdout and proc.stdout.rstrip().endswith("converged")


# ---------------------------------------------------------------------------------- outputs
@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[DemoResult, str, float, Path]:
    """One run with the viewer (no browser), --fast, --record and --plots."""
    d = tmp_path_factory.mktemp("demo")
    stream = io.StringIO()
    cfg = DemoConfig(duration=12.0, realtime=False, record=d / "sub" / "out.html", plots=d / "plots",
                     progress=False)
    t0 = time.perf_counter()
    res = run_demo(cfg, stream=stream)
    return res, stream.getvalue(), time.perf_counter() - t0, d


def test_record_writes_a_self_contained_replay(recorded: tuple[DemoResult, str, float, Path]) -> None:
    res, out, _, d = recorded
    assert res.exit_status == 0, out
    html = d / "sub" / "out.html"
    assert res.outputs["record"] == html
    assert html.stat().st_size > 1_000_000
    text = html.read_text(encoding="utf-8")
    assert "meshcat" in text and "new MeshCat.Viewer" in text
    assert "set_animation" in text or "animation" in text
    assert re.search(r"^replay: .*out\.html \([\d.]+ MB\)$", out, re.MULTILINE), out


def test_viewer_timing_is_reported(recorded: tuple[DemoResult, str, float, Path]) -> None:
    """The rate limit holds frames back and the summary reports what was measured.

    The costs themselves are speed claims: ``armservo demo`` prints them and ``armservo bench``
    measures them; a timed assertion here would only flake on a loaded machine.
    """
    res, out, _, _ = recorded
    tm = res.timing
    assert res.url is not None and f"viewer: {res.url}" in out
    assert len(tm.viewer) == len(tm.step) == len(tm.sent) == 360
    # Fast mode: the 30 Hz wall-clock limit bounds the sends whatever the tick rate.
    assert tm.frames_sent <= 30.0 * tm.wall_s + 2, (tm.frames_sent, tm.wall_s)
    assert tm.sent[0], "the first frame is always sent"
    assert 0.0 < tm.viewer_share < 1.0
    line = next(line for line in out.splitlines() if line.startswith("timing:"))
    assert re.search(r"[\d.]+ ms with it;", line), line
    line = next(line for line in out.splitlines() if line.startswith("viewer timing:"))
    assert f"{tm.frames_sent} of 360 frames sent" in line, line
    assert f"{100 * tm.viewer_share:.1f} % of the loop's wall time" in line, line


def test_recorded_html_renders_from_file_url(tmp_path: Path,
                                             recorded: tuple[DemoResult, str, float, Path]) -> None:
    need_chromium()
    url = (recorded[3] / "sub" / "out.html").resolve().as_uri()
    a = cli_screenshot(url, tmp_path / "demo_file.png", 3000, tmp_path / "chromium")
    keep(a)
    check_scene_pixels(read_png(a), "demo_file")


def test_plots_are_written(recorded: tuple[DemoResult, str, float, Path]) -> None:
    if _plots_module() is None:
        pytest.skip("armservo.plots is not available")
    res, out, _, d = recorded
    for name in ("errors", "image"):
        p = d / "plots" / f"{name}.png"
        assert res.outputs[name] == p
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, (p, len(data))
    assert "plots: " in out


def test_a_replay_that_cannot_be_written_after_the_run_fails_the_demo_but_keeps_the_plots(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """The file was checked writable at the start; a disk can still fail at the end: the run's
    results stand, the plots are still written, the failure is named and the status is 1."""
    from armservo.viewer import MeshcatViewer

    def full_disk(self: MeshcatViewer, path: Path) -> Path:
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(MeshcatViewer, "save_html", full_disk)
    stream = io.StringIO()
    cfg = DemoConfig(duration=2.0, realtime=False, headless=True, record=tmp_path / "out.html",
                     plots=tmp_path / "plots", progress=False)
    res = run_demo(cfg, stream=stream)
    err = capsys.readouterr().err
    assert res.exit_status == 1 and not res.interrupted
    assert "armservo: --record failed: [Errno 28] No space left on device" in err, err
    assert "record" not in res.outputs and not (tmp_path / "out.html").exists()
    assert res.metrics is not None and SUMMARY.search(stream.getvalue()), stream.getvalue()
    if _plots_module() is not None:
        assert (tmp_path / "plots" / "errors.png").is_file() and "errors" in res.outputs


def test_a_robot_whose_meshes_cannot_be_found_is_a_usage_error(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """A copy of the UR5's URDF away from its package: the kinematics load, the meshes do
    not; the viewer names them and the folders searched, instead of a traceback."""
    from armservo.robots import resolve_example_robot_data, robots_dir

    src, _ = resolve_example_robot_data("ur_description/urdf/ur5_joint_limited_robot.urdf")
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "ur5.urdf").write_text(src.read_text())
    text = (robots_dir() / "ur5.toml").read_text()
    (robots / "myur5.toml").write_text(text.replace(
        "example-robot-data:ur_description/urdf/ur5_joint_limited_robot.urdf", "ur5.urdf"))
    monkeypatch.setenv("ARMSERVO_ROBOTS_DIR", str(robots))
    rc, out, err = run_cli(["demo", "--robot", "myur5", "--headless", "--fast", "--duration", "1",
                            "--record", str(tmp_path / "r.html")], capsys)
    assert rc == 2, out + err
    assert re.search(r"^armservo: error: .*ur5\.urdf: cannot load its meshes \(.*base\.dae.*"
                     r"package_dirs \(searched: ", err), err
    assert not (tmp_path / "r.html").exists()


# ---------------------------------------------------------------------------------- live, in a browser
class _Lines:
    """Collect a pipe's lines in a thread (so reading never blocks the test)."""

    def __init__(self, stream: io.TextIOBase) -> None:
        self.lines: list[str] = []
        self.thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self.thread.start()

    def _read(self, stream: io.TextIOBase) -> None:
        for line in iter(stream.readline, ""):
            self.lines.append(line)

    def wait_for(self, pattern: str, timeout: float) -> re.Match[str]:
        deadline = time.time() + timeout
        while time.time() < deadline:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            time.sleep(0.1)
        raise TimeoutError(f"no line matching {pattern!r} in {self.lines}")

    @property
    def text(self) -> str:
        return "".join(self.lines)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(x) for x in path.read_text().split()] if path.exists() else []


def test_live_demo_renders_in_chromium_and_ctrl_c_leaves_cleanly(tmp_path: Path) -> None:
    need_chromium()
    # A shell starts background jobs with SIGINT ignored, and Python then installs no Ctrl-C
    # handler: the demo gets the terminal's default, as when a user runs it.
    proc = subprocess.Popen([PY, "-m", "armservo", "demo", "--realtime", "--duration", "120", "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=ENV, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    out, err = _Lines(proc.stdout), _Lines(proc.stderr)  # type: ignore[arg-type]
    browser = None
    try:
        # (120 s: on a fresh install the warm-up compiles the kernels before the viewer starts)
        url = out.wait_for(r"^viewer: (http://\S+)", 120).group(1)
        servers = _children(proc.pid)
        assert servers, "no meshcat server subprocess"
        browser = DevToolsBrowser()
        n_meshes = browser.load_scene(url, min_meshes=25)
        a = browser.screenshot(tmp_path / "demo_live_a.png")
        time.sleep(0.6)
        b = browser.screenshot(tmp_path / "demo_live_b.png")
        assert proc.poll() is None, "the demo ended before the screenshots"
    finally:
        if browser is not None:
            browser.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)  # Ctrl-C
        try:
            rc = proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            kids = _children(proc.pid)
            status = Path(f"/proc/{proc.pid}/status").read_text()
            masks = [ln for ln in status.splitlines() if ln.startswith(("SigBlk", "SigIgn"))]
            proc.kill()
            for pid in kids:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)  # never leave a meshcat server behind
            raise AssertionError(f"no exit 30 s after Ctrl-C ({', '.join(masks)})\n"
                                 f"stdout: {out.text}\nstderr: {err.text}") from None
        out.thread.join(5)
        err.thread.join(5)
    keep(a)
    keep(b)
    assert n_meshes >= 25
    ia, ib = read_png(a), read_png(b)
    check_scene_pixels(ia, "demo_live_a")
    check_scene_pixels(ib, "demo_live_b")
    changed = changed_fraction(ia, ib)
    assert changed > 0.002, f"two live screenshots 0.6 s apart barely differ ({changed:.4f})"
    # Ctrl-C: the summary so far, exit status 130, the meshcat server stopped.
    assert rc == 130, (rc, out.text, err.text)
    assert re.search(r"^interrupted at t=[\d.]+ s: summary so far$", out.text, re.MULTILINE), out.text
    assert SUMMARY.search(out.text) and TIMING.search(out.text), out.text
    assert "ms with it;" in out.text and "viewer timing: viewer.update median" in out.text
    assert err.text == "", err.text
    for pid in servers:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


# ---------------------------------------------------------------------------------- bad options
@pytest.fixture()
def a_file(tmp_path: Path) -> Path:
    f = tmp_path / "plain.txt"
    f.write_text("not a folder")
    return f


@pytest.mark.parametrize("case", ["robot", "law", "rate", "noise", "record_under_file", "record_is_dir",
                                  "plots_is_file", "zmq", "seed", "short", "long", "word"])
def test_bad_options_exit_2_with_one_line(case: str, a_file: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    args = {
        "robot": ["--robot", "nosuch"],
        "law": ["--law", "nosuch"],
        "rate": ["--rate", "-0.5"],
        "noise": ["--noise", "-1"],
        "record_under_file": ["--record", str(a_file / "out.html")],
        "record_is_dir": ["--record", str(tmp_path)],
        "plots_is_file": ["--plots", str(a_file)],
        "zmq": ["--zmq-url", "tcp://127.0.0.1:5998"],
        "seed": ["--seed", "-1"],  # (numpy's traceback before)
        "short": ["--duration", "0.01"],  # (under one frame: nothing simulated)
        "long": ["--duration", "1e308"],  # (an OverflowError counting its ticks)
        "word": ["--rate", "abc"],  # ("invalid _nonneg value")
    }[case]
    t0 = time.time()
    rc, out, err = run_cli(["demo", "--fast", *args], capsys)
    assert rc == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("armservo"), err
    expected = {"robot": "nosuch", "law": "nosuch", "rate": "-0.5", "noise": "-1",
                "record_under_file": "plain.txt", "record_is_dir": "folder", "plots_is_file": "plain.txt",
                "zmq": "no meshcat server", "seed": "--seed", "short": "one frame",
                "long": "a day", "word": "must be a number, got 'abc'"}[case]
    assert expected in lines[0], lines[0]
    assert "summary" not in out  # checked before any simulation
    assert time.time() - t0 < 15


@pytest.mark.parametrize(("args", "words"), [
    (["--seed", "-2"], "--seed"), (["--duration", "0.001"], "--duration"),
    (["--duration", "1e308"], "--duration"), (["--standoff", "100"], "cannot build the panda scenario"),
])
def test_run_bad_options_exit_2_with_one_line(args: list[str], words: str,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run_cli(["run", "--quiet", *args], capsys)
    assert rc == 2, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1 and words in lines[0], err


def test_script_bad_option_exits_2_with_one_line(tmp_path: Path) -> None:
    proc = subprocess.run([PY, str(DEMOS / "tumbling_satellite.py"), "--rate", "-1"],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path, env=ENV)
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1 and "--rate" in proc.stderr, proc.stderr
    proc = subprocess.run([PY, str(DEMOS / "tumbling_satellite.py"), "--robot", "nosuch", "--headless"],
                          capture_output=True, text=True, timeout=60, cwd=tmp_path, env=ENV)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        "tumbling_satellite.py: error: unknown robot 'nosuch'; known robots: panda, ur10, ur5"], proc.stderr
    assert proc.stdout == ""


def test_run_and_robots_still_work(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run_cli(["robots"], capsys)
    assert rc == 0 and "panda" in out and "ur5" in out
    rc, _, err = run_cli(["run", "--robot", "nosuch"], capsys)
    assert rc == 2 and len(err.splitlines()) == 1


def test_screenshot_script_writes_a_png(tmp_path: Path) -> None:
    need_chromium()
    out = tmp_path / "shot.png"
    p = subprocess.run([sys.executable, str(ROOT / "demos" / "screenshot.py"), "--out", str(out),
                        "--at", "4", "--width", "480", "--height", "320"],
                       capture_output=True, text=True, timeout=240, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    import matplotlib.image as mpimg

    img = mpimg.imread(out)
    assert img.shape[:2] == (320, 480)
    # not a blank page: many distinct colours
    assert len(np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
