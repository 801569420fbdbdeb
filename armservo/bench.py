"""Per-tick latency of the servo step, by stage (``armservo bench``).

Runs the phase law in continuous mode on a spinning satellite mock-up until the traces are
trusted, then times ``VisualServo.step`` over many ticks and, through timing wrappers installed
only for the measurement, its stages: camera kinematics, ego-motion compensation, the ω search,
the trajectory fits, the error law, and the QP (cost and solve). Reports median / p90 / p99 [ms].
Speed claims come from here, never from timed assertions in tests.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import armservo.laws.phase as phase_mod
import armservo.servo as servo_mod
import armservo.traces as traces_mod
from armservo.arm import Arm
from armservo.qp import QPSolver
from armservo.scenario import make_scenario
from armservo.target import RigidTarget, satellite_mockup

STAGES = ("kinematics", "compensation", "omega_search", "trajectory_fit", "error_law", "qp_cost",
          "qp_solve")


@dataclass(frozen=True)
class BenchCase:
    """One benchmark configuration."""

    robot: str = "panda"
    markers: int = 4
    window_revolutions: float = 1.0
    solver: str = "osqp"


@dataclass(frozen=True)
class BenchResult:
    """Latency statistics [ms] of one case: ``step`` and each stage -> (median, p90, p99, mean).

    Some stages run only every few ticks (the ω search): their mean is the amortised cost."""

    case: BenchCase
    ticks: int
    stats: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {"case": asdict(self.case), "ticks": self.ticks,
                "stats_ms": {k: list(v) for k, v in self.stats.items()}}


def grid_target(k: int) -> RigidTarget:
    """The satellite mock-up with ``k`` markers on a grid over its front face."""
    sat = satellite_mockup()
    n = math.ceil(math.sqrt(k))
    u = np.linspace(-0.08, 0.08, n)
    uv = np.array([(a, b) for b in u for a in u])[:k]
    # break the grid's symmetry a little so that every marker is distinct
    uv = uv + 0.004 * np.sin(np.arange(k))[:, None]
    markers = np.column_stack([uv, np.full(k, 0.1)])
    return RigidTarget(markers, np.tile([0.0, 0.0, 1.0], (k, 1)), boxes=sat.boxes, name=f"grid{k}")


@contextlib.contextmanager
def _timed(log: dict[str, float]) -> Iterator[None]:
    """Wrap the stage functions so that each call adds its duration to ``log[stage]``."""
    targets: list[tuple[Any, str, str]] = [
        (Arm, "camera_kinematics", "kinematics"),
        (traces_mod.TraceBuffer, "compensated", "compensation"),
        (traces_mod, "estimate_omega", "omega_search"),
        (traces_mod, "fit_trajectories", "trajectory_fit"),
        (phase_mod, "phase_task", "error_law"),
        (servo_mod, "task_cost", "qp_cost"),
        (QPSolver, "solve", "qp_solve"),
    ]
    saved = []
    for owner, name, stage in targets:
        fn = getattr(owner, name)
        saved.append((owner, name, fn))

        def wrapper(*a: Any, _fn: Callable[..., Any] = fn, _stage: str = stage, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return _fn(*a, **k)
            finally:
                log[_stage] += time.perf_counter() - t0

        setattr(owner, name, wrapper)
    try:
        yield
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)


def run_case(case: BenchCase, ticks: int = 300, rate: float = 1.0) -> BenchResult:
    """Bring the servo to steady tracking, then time ``ticks`` steps (each stage per tick)."""
    sc = make_scenario(case.robot, target=grid_target(case.markers), rate=rate, standoff=0.4,
                       seed=1, offset_m=(0.15, 0.25), offset_deg=(20, 45))
    servo = sc.servo(law="phase", solver=case.solver, window_revolutions=case.window_revolutions)
    world = sc.world(noise_px=0.5, seed=0)
    q = sc.q_start.copy()
    warmup = round(1.5 * 2 * math.pi / rate / servo.dt)  # traces trusted after ~0.75 rev
    steps: list[float] = []
    per_stage: dict[str, list[float]] = defaultdict(list)
    for i in range(warmup + ticks):
        t = i * servo.dt
        px = world.observe(t, q)
        log: dict[str, float] = defaultdict(float)
        if i >= warmup:
            with _timed(log):
                t0 = time.perf_counter()
                out = servo.step(t, q, px)
                steps.append(time.perf_counter() - t0)
            for s in STAGES:
                per_stage[s].append(log[s])
        else:
            out = servo.step(t, q, px)
        q = sc.arm.integrate(q, out.qdot, servo.dt)

    def stat(x: Sequence[float]) -> tuple[float, float, float, float]:
        a = np.asarray(x) * 1e3
        return (float(np.median(a)), float(np.percentile(a, 90)), float(np.percentile(a, 99)),
                float(np.mean(a)))

    stats = {"step": stat(steps)} | {s: stat(per_stage[s]) for s in STAGES}
    return BenchResult(case, ticks, stats)


def format_table(results: Sequence[BenchResult]) -> str:
    """Markdown table: one row per case; the step's median / p90 / p99 and each stage's mean [ms]."""
    head = "| robot | markers | window [rev] | solver | step median / p90 / p99 [ms] | " + " | ".join(
        f"{s} (mean)" for s in STAGES) + " |"
    sep = "|" + " --- |" * (5 + len(STAGES))
    rows = [head, sep]
    for r in results:
        c = r.case
        m, p90, p99, _ = r.stats["step"]
        stages = " | ".join(f"{r.stats[s][3]:.3f}" for s in STAGES)
        rows.append(f"| {c.robot} | {c.markers} | {c.window_revolutions:g} | {c.solver} | "
                    f"{m:.2f} / {p90:.2f} / {p99:.2f} | {stages} |")
    return "\n".join(rows)


def run_bench(cases: Sequence[BenchCase], ticks: int = 300, json_path: Path | None = None,
              progress: Callable[[BenchResult], None] | None = None) -> list[BenchResult]:
    """Run every case; optionally write the results as JSON."""
    results = []
    for case in cases:
        res = run_case(case, ticks)
        results.append(res)
        if progress is not None:
            progress(res)
    if json_path is not None:
        json_path.write_text(json.dumps([r.as_dict() for r in results], indent=2))
    return results
