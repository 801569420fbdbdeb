"""The live demo: ``armservo demo`` (and ``demos/tumbling_satellite.py``).

Servoes an arm (default the Panda) toward the satellite mock-up spinning about an axis of the
desired camera frame, and shows the closed loop live in meshcat (:class:`~armservo.viewer.MeshcatViewer`):
the arm with its meshes, the satellite with its markers and their orbits, the camera frustum and
the image panel (observed markers, fitted traces, the points the law servoes on, the desired
points). It prints the viewer's URL, one progress line per simulated second and a final summary
with the metrics (:func:`armservo.metrics.evaluate`) and the measured cost of the control step
with and without the viewer.

The loop is :func:`armservo.simulation.simulate`'s (same world calls in the same order, so the
same seed gives the same run as ``armservo run``), written out here to time ``servo.step`` and
``viewer.update`` separately, to pace simulated time on wall time (``realtime``), and to keep
what was simulated when the run is interrupted (Ctrl-C: the viewer is closed, the summary so
far printed, exit status 130).

The viewer never slows the loop beyond its send budget: updates go through the viewer's wall-time
rate limit (30 Hz by default); a held-back update costs microseconds.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from armservo.cli import AXES, UsageError, _Parser, add_scenario_arguments
from armservo.compare import OFFSET_DEG, OFFSET_M
from armservo.laws import LAWS

if TYPE_CHECKING:
    from armservo.camera import Camera
    from armservo.metrics import Metrics
    from armservo.scenario import Scenario
    from armservo.servo import ServoOutput
    from armservo.simulation import SimulationLog
    from armservo.viewer import MeshcatViewer

FloatArray = NDArray[np.float64]

#: Sample points of each fitted trace drawn on the image panel.
TRACE_SAMPLES = 60
#: Fitted traces are sampled for the viewer every this many control ticks (the viewer sends
#: trace geometry at most every 10 sent frames anyway).
TRACE_EVERY_TICKS = 5
#: Start offset ranges of the demo scenario (the same as ``armservo run``).


@dataclass
class DemoConfig:
    """Options of one demo run (the command-line options, see :func:`add_arguments`).

    Attributes:
        robot: configured robot name (``armservo robots``).
        law, mode: the servo's error law and mode.
        axis: spin axis in the desired camera frame (a key of :data:`armservo.cli.AXES`).
        rate: spin rate [rad/s] (>= 0).
        noise: pixel noise standard deviation [px] (>= 0).
        standoff: marker depth in the desired view [m].
        duration: simulated time [s].
        seed: start offset and noise seed.
        realtime: pace simulated time on wall time; None: realtime with a live viewer, as fast
            as possible when headless.
        headless: no live viewer (a background meshcat server is still used for ``record``).
        record: write a self-contained HTML replay here.
        plots: write PNG figures into this folder (needs :mod:`armservo.plots`).
        zmq_url: attach to a running meshcat server instead of starting one.
        viewer_rate_hz: the viewer's wall-time rate limit [Hz].
        progress: print one progress line per simulated second.
    """

    robot: str = "panda"
    law: str = "phase"
    mode: str = "continuous"
    axis: str = "z"
    rate: float = 0.5
    noise: float = 0.5
    standoff: float = 0.4
    duration: float = 60.0
    seed: int = 0
    realtime: bool | None = None
    headless: bool = False
    record: Path | None = None
    plots: Path | None = None
    zmq_url: str | None = None
    viewer_rate_hz: float = 30.0
    progress: bool = True


@dataclass
class DemoTiming:
    """Measured wall-clock costs per control tick [s].

    Attributes:
        step: ``servo.step`` alone.
        tick: the control tick without the viewer: observe, ``servo.step``, logging, integrate.
        viewer: ``viewer.update`` (including sampling the fitted traces); empty without a viewer.
        sent: per ``viewer.update``, whether it sent the frame (False: held back by the viewer's
            rate limit, then it only stores the state).
        max_lag: realtime only: how far simulated time fell behind wall time at worst [s].
        wall_s: wall time of the whole loop [s].
    """

    step: list[float] = field(default_factory=list)
    tick: list[float] = field(default_factory=list)
    viewer: list[float] = field(default_factory=list)
    sent: list[bool] = field(default_factory=list)
    max_lag: float = 0.0
    wall_s: float = 0.0

    @staticmethod
    def _ms(values: Sequence[float] | FloatArray, q: float = 50.0) -> float:
        return float(np.percentile(values, q) * 1e3) if len(values) else math.nan

    @property
    def frames_sent(self) -> int:
        """Frames the viewer actually sent."""
        return int(sum(self.sent))

    def viewer_split_ms(self) -> tuple[float, float]:
        """Median ``viewer.update`` time of a sent frame and of a held-back one [ms]."""
        v, s = np.asarray(self.viewer[:len(self.sent)]), np.asarray(self.sent[:len(self.viewer)], dtype=bool)
        return self._ms(v[s]), self._ms(v[~s])

    @property
    def step_median_ms(self) -> float:
        """Median ``servo.step`` time [ms]."""
        return self._ms(self.step)

    @property
    def tick_median_ms(self) -> float:
        """Median control tick without the viewer [ms]."""
        return self._ms(self.tick)

    @property
    def with_viewer_median_ms(self) -> float:
        """Median control tick plus ``viewer.update`` [ms] (NaN without a viewer)."""
        m = min(len(self.tick), len(self.viewer))
        if m == 0:
            return math.nan
        return self._ms(np.add(self.tick[:m], self.viewer[:m]))

    @property
    def viewer_median_ms(self) -> float:
        """Median ``viewer.update`` time [ms]."""
        return self._ms(self.viewer)

    @property
    def viewer_share(self) -> float:
        """Share of the loop's wall time spent in ``viewer.update`` (NaN without a viewer)."""
        return float(sum(self.viewer) / self.wall_s) if self.viewer and self.wall_s > 0 else math.nan

    def summary(self, realtime: bool, dt: float) -> str:
        """The timing lines of the demo's summary (one without a viewer, two with)."""
        s = (f"timing: control step median {self.tick_median_ms:.2f} ms without the viewer "
             f"(servo.step {self.step_median_ms:.2f} ms)")
        if self.viewer:
            s += f", {self.with_viewer_median_ms:.2f} ms with it"
        s += (f"; frame period {dt * 1e3:.1f} ms; {len(self.step) * dt:.1f} s simulated in "
              f"{self.wall_s:.1f} s wall")
        if realtime:
            s += f", lag behind real time at worst {self.max_lag:.2f} s"
        if self.viewer:
            sent_ms, held_ms = self.viewer_split_ms()
            s += (f"\nviewer timing: viewer.update median {self.viewer_median_ms:.3f} ms "
                  f"({sent_ms:.2f} ms for a sent frame, {held_ms:.3f} ms for one held back by the rate "
                  f"limit), {self.frames_sent} of {len(self.viewer)} frames sent, "
                  f"{100 * self.viewer_share:.1f} % of the loop's wall time")
        return s


@dataclass
class DemoResult:
    """What a demo run produced.

    Attributes:
        scenario: the scenario (truth, desired view, start).
        log: the run (what was simulated before an interruption); None if no tick ran.
        metrics: the metrics of ``log``.
        timing: measured costs.
        interrupted: stopped by Ctrl-C or the ``stop`` event before the end.
        url: the live viewer's address (None when headless).
        outputs: files written (``"record"``, ``"errors"``, ``"image"``).
        exit_status: 0 done, 1 an output failed, 130 interrupted.
    """

    scenario: Scenario
    log: SimulationLog | None
    metrics: Metrics | None
    timing: DemoTiming
    interrupted: bool
    url: str | None
    outputs: dict[str, Path]
    exit_status: int


# ---------------------------------------------------------------------------------- checks
def check_writable(path: Path, what: str, *, directory: bool) -> Path:
    """Raise UsageError unless ``path`` can be written (a file, or a folder when ``directory``):
    it exists with the right kind and is writable, or its nearest existing ancestor is a
    writable folder (missing folders are created later). Nothing is created here."""
    p = Path(path).expanduser()
    if p.exists():
        if directory and not p.is_dir():
            raise UsageError(f"{what} {str(path)!r} exists and is not a folder")
        if not directory and p.is_dir():
            raise UsageError(f"{what} {str(path)!r} is a folder, not a file")
        if not os.access(p, os.W_OK | (os.X_OK if directory else 0)):
            raise UsageError(f"{what} {str(path)!r} is not writable")
        return p
    anc = p.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise UsageError(f"cannot write {what} {str(path)!r}: {str(anc)!r} is not a folder")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise UsageError(f"cannot write {what} {str(path)!r}: folder {str(anc)!r} is not writable")
    return p


def _plots_module() -> Any | None:
    """armservo.plots if it is importable and has the two functions the demo uses."""
    try:
        from armservo import plots
    except ImportError:
        return None
    if not all(hasattr(plots, f) for f in ("plot_errors_and_velocities", "plot_image_trajectories")):
        return None
    return plots


def fitted_traces(out: ServoOutput, camera: Camera, n: int = TRACE_SAMPLES) -> list[FloatArray]:
    """Each marker's fitted trace as an (n, 2) pixel polyline (a closed orbit), from the law's
    ``info["fit"]`` sampled over one period; an empty (0, 2) array for markers without a valid
    fit (``info["valid"]``), for every marker when the law has no fit (e.g. ``classic``)."""
    k = len(out.features_px)
    fit = out.info.get("fit")
    valid = out.info.get("valid")
    if fit is None or valid is None:
        return [np.zeros((0, 2)) for _ in range(k)]
    P = fit.predict(np.linspace(0.0, 2 * math.pi, n))  # (k, n, 2) normalised
    return [camera.to_pixels(P[i]) if bool(valid[i]) else np.zeros((0, 2)) for i in range(k)]


def build_scenario(cfg: DemoConfig) -> Scenario:
    """The demo's scenario: the satellite mock-up in front of ``cfg.robot``'s home view."""
    from armservo.robots import RobotConfigError, check_robot_name
    from armservo.scenario import make_scenario
    from armservo.target import satellite_mockup

    try:
        check_robot_name(cfg.robot)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    try:
        return make_scenario(cfg.robot, target=satellite_mockup(), rate=cfg.rate,
                             axis_camera=AXES[cfg.axis], standoff=cfg.standoff, seed=cfg.seed,
                             offset_m=OFFSET_M, offset_deg=OFFSET_DEG)
    except (RobotConfigError, RuntimeError) as exc:
        raise UsageError(f"cannot build the {cfg.robot} scenario: {exc}") from None


def validate(cfg: DemoConfig) -> None:
    """Check the options that argparse does not (raises UsageError)."""
    if cfg.law not in LAWS:
        raise UsageError(f"unknown law {cfg.law!r}; laws: {', '.join(sorted(LAWS))}")
    if cfg.axis not in AXES:
        raise UsageError(f"unknown axis {cfg.axis!r}; axes: {', '.join(sorted(AXES))}")
    for name in ("rate", "noise"):
        v = getattr(cfg, name)
        if not math.isfinite(v) or v < 0:
            raise UsageError(f"--{name} must be a finite number >= 0, got {v}")
    for name in ("standoff", "duration", "viewer_rate_hz"):
        v = getattr(cfg, name)
        if not math.isfinite(v) or v <= 0:
            raise UsageError(f"{name} must be a finite number > 0, got {v}")
    if cfg.record is not None:
        check_writable(cfg.record, "--record file", directory=False)
    if cfg.plots is not None:
        check_writable(cfg.plots, "--plots folder", directory=True)
    if cfg.zmq_url is not None and (not cfg.headless or cfg.record is not None):
        from armservo.viewer import _check_server

        try:
            _check_server(cfg.zmq_url)
        except ConnectionError as exc:
            raise UsageError(str(exc)) from None


# ---------------------------------------------------------------------------------- the run
def run_demo(
    cfg: DemoConfig,
    *,
    stream: IO[str] | None = None,
    stop: threading.Event | None = None,
    on_viewer: Callable[[MeshcatViewer], None] | None = None,
    on_tick: Callable[[int, ServoOutput, FloatArray], None] | None = None,
) -> DemoResult:
    """Run the demo: build the scenario, start (or attach) the viewer, run the closed loop,
    print progress and the summary, write the replay and the plots.

    Args:
        cfg: the options (checked first: bad ones raise before anything starts).
        stream: where to print (default stdout).
        stop: set it (from another thread) to end the run early, like Ctrl-C.
        on_viewer: called with the live viewer once it is up (before the loop starts).
        on_tick: called after each tick with (index, output, q), like ``simulate``'s callback.

    Raises:
        UsageError: a bad option, an unwritable output path, no meshcat server at ``zmq_url``.
    """
    out_stream = sys.stdout if stream is None else stream

    def say(text: str) -> None:
        print(text, file=out_stream, flush=True)

    validate(cfg)
    plots = None
    if cfg.plots is not None:
        plots = _plots_module()
        if plots is None:
            print("armservo: --plots skipped: armservo.plots is not available", file=sys.stderr,
                  flush=True)
    scenario = build_scenario(cfg)
    servo = scenario.servo(law=cfg.law, mode=cfg.mode)
    world = scenario.world(noise_px=cfg.noise, seed=cfg.seed)
    arm, camera = scenario.arm, scenario.camera
    realtime = (not cfg.headless) if cfg.realtime is None else bool(cfg.realtime)
    d, a = scenario.start_offset
    say(f"{cfg.robot}: law {cfg.law} ({cfg.mode}), satellite spinning at {cfg.rate} rad/s about the "
        f"desired camera's {cfg.axis} axis, start {d * 100:.1f} cm / {a:.1f} deg from the desired pose, "
        f"{cfg.duration:g} s {'in real time' if realtime else 'as fast as possible'}")
    if realtime:  # (a kernel compiled inside the paced loop would stall it: armservo.warmup)
        from armservo.warmup import warm_up

        say("preparing the servo's kernels (compiled on the first run after an install, about "
            "40 s; loaded from the cache after)")
        say(f"kernels ready in {warm_up():.1f} s")

    viewer: MeshcatViewer | None = None
    url: str | None = None
    timing = DemoTiming()
    outputs: dict[str, Path] = {}
    interrupted = False
    status = 0
    try:
        if not cfg.headless or cfg.record is not None:
            from armservo.viewer import MeshcatViewer

            try:
                viewer = MeshcatViewer(arm, camera, scenario.target, zmq_url=cfg.zmq_url,
                                       desired_px=scenario.desired_pixels,
                                       rate_limit_hz=1.0 if cfg.headless else cfg.viewer_rate_hz)
            except (ConnectionError, ValueError) as exc:  # (no server; meshes not found)
                raise UsageError(str(exc)) from None
            if not cfg.headless:
                url = viewer.url
                say(f"viewer: {url}  (open it in a browser)")
            if cfg.record is not None:
                viewer.record(fps=1.0 / servo.dt)
            if on_viewer is not None:
                on_viewer(viewer)

        log, interrupted = _loop(cfg, scenario, servo, world, viewer, timing, realtime, stop, on_tick,
                                 say)
        if viewer is not None and not interrupted:
            # (After Ctrl-C the viewer's socket may be mid-request: it is only closed.)
            viewer.flush()
        metrics = None
        if log is not None:
            from armservo.metrics import evaluate

            metrics = evaluate(log, arm, scenario.desired_pose, scenario.target)
        if interrupted:
            t_end = 0.0 if log is None else float(log.t[-1])
            say(f"interrupted at t={t_end:.2f} s: summary so far")
        if metrics is not None:
            say(f"summary: {metrics.summary()}")
        else:
            say("summary: nothing was simulated")
        say(timing.summary(realtime, servo.dt))

        if interrupted:
            if cfg.record is not None or cfg.plots is not None:
                say("--record / --plots not written (interrupted)")
        else:
            if cfg.record is not None and viewer is not None:
                try:
                    outputs["record"] = viewer.save_html(cfg.record)
                    say(f"replay: {outputs['record']} "
                        f"({outputs['record'].stat().st_size / 1e6:.1f} MB)")
                except OSError as exc:  # (checked writable at the start; a disk can still fail)
                    print(f"armservo: --record failed: {exc}", file=sys.stderr, flush=True)
                    status = 1
            if plots is not None and cfg.plots is not None and log is not None:
                status = max(status, _write_plots(plots, log, scenario, cfg.plots, outputs, say,
                                                  cfg.law))
    finally:
        if viewer is not None:
            viewer.close()
    return DemoResult(scenario, log, metrics, timing, interrupted, url, outputs,
                      130 if interrupted else status)


def _write_plots(plots: Any, log: SimulationLog, scenario: Scenario, folder: Path,
                 outputs: dict[str, Path], say: Callable[[str], None], law: str) -> int:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        outputs["errors"] = Path(plots.plot_errors_and_velocities(
            log, folder / "errors.png", desired_px=scenario.desired_pixels, law=law))
        outputs["image"] = Path(plots.plot_image_trajectories(log, scenario, folder / "image.png",
                                                              law=law))
    except Exception as exc:  # another module's failure: report it, keep the run's results
        print(f"armservo: --plots failed: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        return 1
    say(f"plots: {outputs['errors']}, {outputs['image']}")
    return 0


def _loop(cfg: DemoConfig, scenario: Scenario, servo: Any, world: Any, viewer: MeshcatViewer | None,
          timing: DemoTiming, realtime: bool, stop: threading.Event | None,
          on_tick: Callable[[int, ServoOutput, FloatArray], None] | None,
          say: Callable[[str], None]) -> tuple[SimulationLog | None, bool]:
    """The closed loop of :func:`armservo.simulation.simulate`, timed, paced, interruptible."""
    from armservo.simulation import LogRecorder

    arm, camera = scenario.arm, scenario.camera
    dt = servo.dt
    n = round(cfg.duration / dt)
    every = max(1, round(1.0 / dt))
    q = arm.check_q(scenario.q_start).copy()
    servo.reset()
    rec = LogRecorder(world, dt)
    interrupted = False
    perf = time.perf_counter
    wall0 = perf()
    try:
        for i in range(n):
            if stop is not None and stop.is_set():
                interrupted = True
                break
            t = i * dt
            c0 = perf()
            px = world.observe(t, q)
            c1 = perf()
            out = servo.step(t, q, px)
            c2 = perf()
            rec.add(t, q, px, out)
            q_next = arm.integrate(q, out.qdot, dt)
            c3 = perf()
            timing.step.append(c2 - c1)
            timing.tick.append(c3 - c0)
            if viewer is not None:
                traces = fitted_traces(out, camera) if i % TRACE_EVERY_TICKS == 0 else None
                sent = viewer.update(t, q, px, out.features_px, traces)
                timing.viewer.append(perf() - c3)
                timing.sent.append(sent)
            if cfg.progress and i % every == 0:
                say(f"  t={t:6.2f} s  image error {out.image_error_px:8.2f} px  "
                    f"status {out.status.value:12s} law {out.law_status.value}")
            if on_tick is not None:
                on_tick(i, out, q)
            q = q_next
            if realtime:
                lag = perf() - (wall0 + (i + 1) * dt)
                if lag < 0:
                    time.sleep(-lag)
                else:
                    timing.max_lag = max(timing.max_lag, lag)
    except KeyboardInterrupt:
        interrupted = True
    timing.wall_s = perf() - wall0
    if not len(rec):
        return None, interrupted
    return rec.log(), interrupted


# ---------------------------------------------------------------------------------- command line
def add_arguments(p: argparse.ArgumentParser) -> None:
    """The demo's options (shared by ``armservo demo`` and ``demos/tumbling_satellite.py``)."""
    add_scenario_arguments(p)
    pace = p.add_mutually_exclusive_group()
    pace.add_argument("--realtime", dest="realtime", action="store_true", default=None,
                      help="simulated time tracks wall time (default with the viewer)")
    pace.add_argument("--fast", dest="realtime", action="store_false",
                      help="run as fast as possible (default when headless)")
    p.add_argument("--headless", action="store_true",
                   help="no live viewer, console output only (with --record a background meshcat "
                        "server still builds the replay)")
    p.add_argument("--record", type=Path, metavar="FILE.html",
                   help="write a self-contained HTML replay of the run")
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="write errors.png and image.png into DIR (needs armservo.plots)")
    p.add_argument("--zmq-url", metavar="URL",
                   help="attach to a running meshcat-server (e.g. tcp://127.0.0.1:6000)")
    p.add_argument("--quiet", action="store_true", help="no per-second progress lines")


def config_from_args(args: argparse.Namespace) -> DemoConfig:
    """DemoConfig from parsed :func:`add_arguments` options."""
    return DemoConfig(robot=args.robot, law=args.law, mode=args.mode, axis=args.axis, rate=args.rate,
                      noise=args.noise, standoff=args.standoff, duration=args.duration, seed=args.seed,
                      realtime=args.realtime, headless=args.headless, record=args.record,
                      plots=args.plots, zmq_url=args.zmq_url, progress=not args.quiet)


def run_from_args(args: argparse.Namespace) -> int:
    """Run the demo from parsed options; returns the exit status (UsageError propagates)."""
    return run_demo(config_from_args(args)).exit_status


def main(argv: Sequence[str] | None = None, prog: str = "tumbling_satellite.py") -> int:
    """Stand-alone entry point (``demos/tumbling_satellite.py``): same options and exit statuses
    as ``armservo demo``."""
    parser = _Parser(prog=prog, description=__doc__.splitlines()[0] if __doc__ else None)
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run_from_args(args)
    except UsageError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


__all__ = ["DemoConfig", "DemoResult", "DemoTiming", "add_arguments", "build_scenario", "check_writable",
           "config_from_args", "fitted_traces", "main", "run_demo", "validate"]
