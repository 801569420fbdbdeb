"""Compare the error laws on one seeded tumbling-target scenario (DESIGN §4, §6).

:func:`compare_laws` builds the scenario (the satellite mock-up spinning about an axis of the
desired camera frame, start 15-25 cm / 20-45 deg away, as in ``tests/test_tumbling.py``), runs
each law in closed loop — two laws at a time, in a pool of worker processes that each build
their own scenario — and tabulates the final pose error modulo spin, the convergence time, the
camera speed and joint speed over the last revolution and the final status. With ``out_dir`` it
writes ``comparison.png`` (pose error modulo spin vs time per law), ``comparison.md`` and
``comparison.json``.

Evaluation tooling: it reads the world's truth; the controller never imports it.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from armservo._blas import single_threaded_blas
from armservo._io import check_out_dir, json_safe, mp_context
from armservo._validate import count
from armservo.laws import LAWS
from armservo.metrics import Metrics
from armservo.robots import check_robot_name
from armservo.scenario import Scenario, make_scenario
from armservo.simulation import SimulationLog
from armservo.target import satellite_mockup

__all__ = [
    "AXES",
    "DEFAULT_LAWS",
    "ComparisonResult",
    "LawRow",
    "compare_laws",
    "format_table",
    "make_comparison_scenario",
]

#: Spin axes by name, in the desired camera frame (the oblique one is normalised by the target).
AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0), "oblique": (1.0, 1.0, 1.0)}
DEFAULT_LAWS = ("classic", "paper", "on_ellipse", "phase")
MODES = ("continuous", "stop_and_go")
#: Start offset of the comparison scenario: ranges of distance [m] and angle [deg].
OFFSET_M = (0.15, 0.25)
OFFSET_DEG = (20.0, 45.0)
STANDOFF = 0.4  # [m]


@dataclass(frozen=True)
class LawRow:
    """One law's figures (units in the names).

    Attributes:
        law: the law's name.
        translation_error_mm, rotation_error_deg: final pose error modulo spin.
        convergence_time_s: first time after which the pose error stays under 1 cm and 1 deg;
            NaN if never.
        max_camera_speed_m_s: oscillation, the max camera linear speed over the last revolution.
        max_camera_rate_deg_s: max camera angular speed over the last revolution.
        max_qdot_rad_s: max |q̇| over the last revolution.
        image_error_px: final image error of the law (its own residual).
        final_status: the servo's status at the last tick.
        final_law_status: the law's status at the last tick.
        wall_time_s: time the run took [s, wall clock].
    """

    law: str
    translation_error_mm: float
    rotation_error_deg: float
    convergence_time_s: float
    max_camera_speed_m_s: float
    max_camera_rate_deg_s: float
    max_qdot_rad_s: float
    image_error_px: float
    final_status: str
    final_law_status: str
    wall_time_s: float

    @property
    def converged(self) -> bool:
        """Whether the run converged (1 cm, 1 deg) and stayed there."""
        return not math.isnan(self.convergence_time_s)


@dataclass(frozen=True)
class ComparisonResult:
    """The outcome of :func:`compare_laws`.

    Attributes:
        robot, axis, rate, noise, duration, seed, mode: the settings ([rad/s], [px], [s]).
        window_s: the "last revolution" window of the speed figures [s].
        start_offset: the start pose's distance from the desired pose ([m], [deg]).
        rows: one :class:`LawRow` per law, in the order asked.
        metrics: law -> full :class:`~armservo.metrics.Metrics`.
        logs: law -> :class:`~armservo.simulation.SimulationLog`.
        files: what was written: "png", "md", "json" -> path (empty without ``out_dir``).
    """

    robot: str
    axis: str
    rate: float
    noise: float
    duration: float
    seed: int
    mode: str
    window_s: float
    start_offset: tuple[float, float]
    rows: tuple[LawRow, ...]
    metrics: Mapping[str, Metrics] = field(repr=False)
    logs: Mapping[str, SimulationLog] = field(repr=False)
    files: Mapping[str, Path] = field(default_factory=dict)

    def row(self, law: str) -> LawRow:
        """The row of ``law``; KeyError if it was not compared."""
        for r in self.rows:
            if r.law == law:
                return r
        raise KeyError(f"law {law!r} was not compared; laws: {', '.join(r.law for r in self.rows)}")

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly summary (no logs): settings, rows, metrics; NaN as None."""
        return json_safe({
            "robot": self.robot, "axis": self.axis, "rate_rad_s": self.rate, "noise_px": self.noise,
            "duration_s": self.duration, "seed": self.seed, "mode": self.mode,
            "window_s": self.window_s,
            "start_offset": {"distance_m": self.start_offset[0], "angle_deg": self.start_offset[1]},
            "rows": [asdict(r) for r in self.rows],
            "metrics": {k: m.as_dict() for k, m in self.metrics.items()},
        })


def _axis_vector(axis: str) -> tuple[float, float, float]:
    if axis not in AXES:
        raise ValueError(f"unknown spin axis {axis!r}; axes: {', '.join(AXES)}")
    return AXES[axis]


def make_comparison_scenario(robot: str = "panda", axis: str = "z", rate: float = 0.5,
                             seed: int = 1) -> Scenario:
    """The comparison scenario: satellite mock-up spinning at ``rate`` [rad/s] about ``axis`` of the
    desired camera, standoff 0.4 m, seeded start 15-25 cm / 20-45 deg away.

    Raises:
        ValueError: unknown axis. RuntimeError: no admissible start pose.
    """
    return make_scenario(robot, target=satellite_mockup(), rate=rate, axis_camera=_axis_vector(axis),
                         standoff=STANDOFF, seed=seed, offset_m=OFFSET_M, offset_deg=OFFSET_DEG)


def _run_law(robot: str, axis: str, rate: float, noise: float, duration: float, seed: int,
             noise_seed: int, law: str, mode: str) -> tuple[SimulationLog, Metrics, float]:
    """Worker: build the scenario, run one law. Returns (log, metrics, wall time [s]).

    A SimulationLog pickles (numpy arrays, ServoOutputs and their TrajectoryFits are plain data).
    """
    t0 = time.perf_counter()
    sc = make_comparison_scenario(robot, axis, rate, seed)
    log, m = sc.run(duration, noise_px=noise, seed=noise_seed, law=law, mode=mode)
    return log, m, time.perf_counter() - t0


def _check_settings(robot: str, axis: str, rate: float, noise: float, duration: float,
                    laws: Sequence[str], mode: str, workers: int, seed: int,
                    noise_seed: int) -> None:
    check_robot_name(robot)
    _axis_vector(axis)
    for name, v in (("rate", rate), ("noise", noise)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if not (isinstance(duration, int | float) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0 [s], got {duration!r}")
    if isinstance(laws, str) or not laws:
        raise ValueError(f"laws must be a non-empty sequence of law names, got {laws!r}")
    for law in laws:
        if law not in LAWS:
            raise ValueError(f"unknown law {law!r}; laws: {', '.join(sorted(LAWS))}")
    if len(set(laws)) != len(laws):
        raise ValueError(f"laws must not repeat, got {list(laws)}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    count(workers, "workers")
    for name, v in (("seed", seed), ("noise_seed", noise_seed)):
        count(v, name, minimum=0)


#: The longest default run of the comparison [s] (eight revolutions at 0.1 rad/s take 503 s).
MAX_DEFAULT_DURATION_S = 600.0


def default_duration(rate: float) -> float:
    """Eight target revolutions plus half a second [s], at most :data:`MAX_DEFAULT_DURATION_S`
    (30 s for a still target)."""
    return min(8 * 2 * math.pi / rate + 0.5, MAX_DEFAULT_DURATION_S) if rate > 0 else 30.0


def compare_laws(
    robot: str = "panda",
    axis: str = "z",
    rate: float = 0.5,
    noise: float = 0.5,
    duration: float | None = None,
    seed: int = 1,
    laws: Sequence[str] = DEFAULT_LAWS,
    mode: str = "continuous",
    out_dir: str | os.PathLike[str] | None = None,
    *,
    noise_seed: int = 0,
    workers: int = 2,
) -> ComparisonResult:
    """Run each law on the same seeded scenario and tabulate DESIGN §6's figures.

    Args:
        robot: a configured robot name (``armservo robots``).
        axis: spin axis in the desired camera frame: ``x``, ``y``, ``z`` or ``oblique``.
        rate: target spin rate [rad/s] (>= 0; 0 is a still target).
        noise: pixel noise standard deviation [px].
        duration: simulated time [s]; default eight revolutions (:func:`default_duration`).
        seed: seed of the scenario's start pose.
        laws: law names (see :data:`armservo.laws.LAWS`), in table order.
        mode: ``continuous`` or ``stop_and_go``.
        out_dir: when given, the folder (created if needed) receiving ``comparison.png``,
            ``comparison.md`` and ``comparison.json``; checked writable before the runs.
        noise_seed: seed of the pixel noise.
        workers: worker processes (each runs one law at a time; 1 runs in this process).
            Workers are forked on Linux; elsewhere they are spawned, and a calling script
            needs an ``if __name__ == "__main__":`` guard.

    Returns:
        :class:`ComparisonResult`.

    Raises:
        ValueError: unknown robot, axis, law or mode; negative rate or noise; duration <= 0.
        OSError: ``out_dir`` cannot be created or written (the message names it).
        RuntimeError: no admissible start pose for this robot and seed.
    """
    if duration is None:
        duration = default_duration(float(rate)) if isinstance(rate, int | float) else math.nan
    laws = tuple(laws) if not isinstance(laws, str) else laws
    _check_settings(robot, axis, rate, noise, duration, laws, mode, workers, seed, noise_seed)
    rate, noise, duration = float(rate), float(noise), float(duration)
    out = check_out_dir(out_dir) if out_dir is not None else None
    scenario = make_comparison_scenario(robot, axis, rate, seed)  # fails early, and for the plot

    args = [(robot, axis, rate, noise, duration, seed, noise_seed, law, mode) for law in laws]
    n = min(int(workers), len(laws))
    if n == 1:
        results = [_run_law(*a) for a in args]
    else:
        with ProcessPoolExecutor(max_workers=n, mp_context=mp_context(),
                                 initializer=single_threaded_blas) as pool:
            futures = [pool.submit(_run_law, *a) for a in args]
            results = [f.result() for f in futures]

    logs: dict[str, SimulationLog] = {}
    metrics: dict[str, Metrics] = {}
    rows = []
    for law, (log, m, wall) in zip(laws, results, strict=True):
        logs[law], metrics[law] = log, m
        rows.append(LawRow(
            law=law, translation_error_mm=m.translation_error_mm, rotation_error_deg=m.rotation_error_deg,
            convergence_time_s=m.convergence_time_s, max_camera_speed_m_s=m.max_camera_speed_window,
            max_camera_rate_deg_s=m.max_camera_rate_window_deg, max_qdot_rad_s=m.max_qdot_window,
            image_error_px=m.image_error_px, final_status=log.status[-1],
            final_law_status=log.outputs[-1].law_status.value, wall_time_s=wall))
    window = next(iter(metrics.values())).window_s
    d, a = scenario.start_offset
    result = ComparisonResult(robot, axis, rate, noise, duration, int(seed), mode, window, (d, a),
                              tuple(rows), metrics, logs)
    if out is None:
        return result
    files = _write_outputs(result, scenario, out)
    return ComparisonResult(robot, axis, rate, noise, duration, int(seed), mode, window, (d, a),
                            tuple(rows), metrics, logs, files)


def _write_outputs(result: ComparisonResult, scenario: Scenario, out: Path) -> dict[str, Path]:
    from armservo.plots import plot_law_comparison  # here: the workers need no matplotlib

    files = {"png": out / "comparison.png", "md": out / "comparison.md", "json": out / "comparison.json"}
    plot_law_comparison(result.logs, scenario, files["png"], title=_title(result))
    md = (f"# {_title(result)}\n\n{_describe(result)}\n\n{format_table(result)}\n\n"
          f"![pose error modulo spin per law](comparison.png)\n")
    try:
        files["md"].write_text(md, encoding="utf-8")
        files["json"].write_text(json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n",
                                 encoding="utf-8")
    except OSError as exc:
        raise OSError(f"cannot write the comparison into {str(out)!r}: {exc.strerror or exc}") from exc
    return files


def _title(r: ComparisonResult) -> str:
    return (f"Law comparison: {r.robot}, spin {r.rate:g} rad/s about the desired camera's {r.axis} axis, "
            f"{r.mode}")


def _describe(r: ComparisonResult) -> str:
    d, a = r.start_offset
    return (f"Satellite mock-up (4 markers), standoff {STANDOFF:g} m, start {d * 100:.1f} cm / "
            f"{a:.1f} deg from the desired pose (seed {r.seed}), pixel noise {r.noise:g} px, "
            f"{r.duration:.1f} s simulated. Pose error is modulo the spin (DESIGN §6); the speed columns "
            f"are maxima over the last revolution ({r.window_s:.1f} s).")


def _fmt(v: float, spec: str) -> str:
    return "n/a" if math.isnan(v) else format(v, spec)


def format_table(result: ComparisonResult) -> str:
    """The comparison as a Markdown table, one row per law (units in the header)."""
    head = ("| law | final translation error [mm] | final rotation error [deg] | converged (1 cm, 1°) [s] "
            "| max camera speed, last rev. [m/s] | max camera rate, last rev. [deg/s] "
            "| max \\|q̇\\|, last rev. [rad/s] | final image error [px] | final status |")
    sep = "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"
    lines = [head, sep]
    for r in result.rows:
        conv = "never" if math.isnan(r.convergence_time_s) else f"{r.convergence_time_s:.1f}"
        status = r.final_status if r.final_law_status in ("ok", r.final_status) \
            else f"{r.final_status} ({r.final_law_status})"
        lines.append(
            f"| `{r.law}` | {_fmt(r.translation_error_mm, '.2f')} | {_fmt(r.rotation_error_deg, '.2f')} "
            f"| {conv} | {_fmt(r.max_camera_speed_m_s, '.3g')} | {_fmt(r.max_camera_rate_deg_s, '.3g')} "
            f"| {_fmt(r.max_qdot_rad_s, '.3g')} | {_fmt(r.image_error_px, '.2f')} | {status} |")
    return "\n".join(lines)
