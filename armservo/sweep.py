"""Monte-Carlo sweep of the laws and modes over conditions nobody tuned for (``armservo sweep``).

A *condition* is one draw of robot x spin axis x spin rate [rad/s] x pixel noise [px] x start
offset class x marker count x seed; every law in every mode runs on every condition, each from
the same seeded start and with the same seeded noise. A *cell* is one (law, mode) pair: per cell the
sweep reports the success rate, the distribution of convergence times (DESIGN §6: first time
after which the pose error modulo spin stays under 1 cm and 1°) and the failure reasons.

The runs are spread over a pool of worker processes (both cores by default). Each finished run
is appended as one JSON line to ``runs.jsonl`` in the output folder, so an interrupted sweep
resumes where it stopped: runs already in the file are not run again. ``summary.md``,
``summary.json`` and ``sweep.png`` are written at the end from every run of the plan.

Evaluation tooling: it reads the world's truth; the controller never imports it.
"""

from __future__ import annotations

import itertools
import json
import math
import signal
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armservo._blas import single_threaded_blas
from armservo._io import check_out_dir, json_safe, mp_context
from armservo.compare import AXES, DEFAULT_LAWS, MODES, OFFSET_DEG, OFFSET_M, STANDOFF
from armservo.laws import LAWS
from armservo.metrics import Metrics
from armservo.robots import available_robots
from armservo.scenario import make_scenario
from armservo.simulation import SimulationLog
from armservo.target import RigidTarget, grid_target, satellite_mockup

__all__ = [
    "OFFSETS",
    "Condition",
    "RunRecord",
    "SweepPlan",
    "SweepSummary",
    "classify",
    "format_table",
    "run_sweep",
    "sweep_duration",
    "sweep_target",
]

#: Start offset classes: (distance range [m], angle range [deg]) from the desired camera pose.
OFFSETS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "near": ((0.05, 0.10), (5.0, 15.0)),
    "far": (OFFSET_M, OFFSET_DEG),  # the law comparison's
}
#: A run counts as converged only if it stayed converged for this long before the end [s].
SETTLE_S = 5.0
#: Camera speed [m/s] over the last revolution above which a run that ended away from the
#: desired pose is called ``moving`` (oscillating, or an approach not finished) not ``stalled``.
MOVING_SPEED = 0.02
#: Failure reasons, in the order they are checked (see :func:`classify`).
REASONS = ("no_start", "error", "unsafe", "qp_failed", "lost_target", "no_task", "late",
           "moving", "stalled")
#: Version of what a record means (run and classification); records of another are run again.
#: 2: the pixel noise draws from a stream of its own (:func:`noise_seed`).
RECORD_VERSION = 2
#: The most conditions a grid may hold (it is built in memory before a sample is drawn).
MAX_GRID = 1_000_000
#: The default factors (also the command's defaults).
DEFAULT_ROBOTS = ("panda", "ur5")
DEFAULT_AXES = ("x", "y", "z", "oblique")
DEFAULT_RATES = (0.1, 0.3, 1.0, 2.0)
DEFAULT_NOISES = (0.0, 1.0, 2.0)
DEFAULT_OFFSETS = ("near", "far")
#: Seeds per grid point. A seed is a start pose (drawn in its offset class) and the pixel noise;
#: a condition's start depends on its robot, offset class and seed only. With one seed, the 48
#: conditions drawn had one near and one far start per robot (the UR5's far one, near a wrist
#: singularity, was the start of 4 of the phase law's 5 continuous failures); with 100 nearly
#: every drawn condition has its own (43 starts among the default 48).
DEFAULT_SEEDS = 100
#: The satellite mock-up's own 4 markers (a square on its front face); any other count is a grid
#: of that many over the face (:func:`~armservo.target.grid_target`, the benchmark's targets).
SATELLITE_MARKERS = 4
DEFAULT_MARKERS = (SATELLITE_MARKERS,)
#: Marker counts a plan may ask for (the phase law needs 3 trusted markers).
MARKERS_RANGE = (3, 100)
#: How ``samples`` conditions are drawn from the grid (see :attr:`SweepPlan.draw`).
DRAWS = ("balanced", "random")
#: Scans of the grid a balanced draw tries before it accepts one short of its quotas.
_BALANCED_SCANS = 20


def sweep_target(markers: int) -> RigidTarget:
    """The target of a condition with ``markers`` markers (see :data:`SATELLITE_MARKERS`)."""
    return satellite_mockup() if markers == SATELLITE_MARKERS else grid_target(markers)


def sweep_duration(rate: float) -> float:
    """Simulated time of a run [s]: five revolutions, at least 30 s and at most 180 s.

    At 0.1 rad/s this is under three revolutions: the trajectory laws need 0.75 of one before
    they trust ω, so slow rates test whether they converge within two turns after that.
    """
    if rate <= 0:
        return 30.0
    return float(min(max(5 * 2 * math.pi / rate, 30.0), 180.0))


@dataclass(frozen=True)
class Condition:
    """One draw of the world: what every law and mode is run on."""

    robot: str
    axis: str
    rate: float  # [rad/s]
    noise: float  # [px]
    offset: str  # a key of OFFSETS
    seed: int
    markers: int = SATELLITE_MARKERS  # see sweep_target

    @property
    def key(self) -> str:
        """Stable identifier (also of the runs' lines in ``runs.jsonl``). The satellite's own
        markers add nothing to it, so the keys of sweeps made before the marker factor existed
        still name their runs."""
        key = f"{self.robot}/{self.axis}/{self.rate:g}/{self.noise:g}/{self.offset}/{self.seed}"
        return key if self.markers == SATELLITE_MARKERS else f"{key}/{self.markers}m"


@dataclass(frozen=True)
class SweepPlan:
    """The grid the conditions are drawn from, and the cells run on each.

    Attributes:
        robots, axes, rates [rad/s], noises [px], offsets, markers: the factors (markers:
            :data:`SATELLITE_MARKERS` for the mock-up's own square, any other count in
            :data:`MARKERS_RANGE` for a grid of that many on its front face).
        seeds: seeds per grid point (each gives its own start pose and noise).
        laws, modes: the cells.
        samples: when given, that many conditions drawn at random (without replacement,
            seeded by ``sample_seed``) from the full factorial; else all of them.
        draw: how they are drawn. ``"balanced"``: every value of every factor (robot, axis,
            rate, noise, offset, markers) in as many of them as the others, to within one
            (seeds are not a factor: any seed of a grid point will do); ``"random"``: a plain
            draw, in which the default 48 of the 4 rates had 18 at 0.1 rad/s and 4 at 1 rad/s
            (the sweeps published before the balanced draw; ``--draw random``).
        duration: simulated time per run [s]; default :func:`sweep_duration` of the rate.
    """

    robots: tuple[str, ...] = DEFAULT_ROBOTS
    axes: tuple[str, ...] = DEFAULT_AXES
    rates: tuple[float, ...] = DEFAULT_RATES
    noises: tuple[float, ...] = DEFAULT_NOISES
    offsets: tuple[str, ...] = DEFAULT_OFFSETS
    markers: tuple[int, ...] = DEFAULT_MARKERS
    seeds: int = DEFAULT_SEEDS
    laws: tuple[str, ...] = DEFAULT_LAWS
    modes: tuple[str, ...] = MODES
    samples: int | None = None
    sample_seed: int = 0
    duration: float | None = None
    draw: str = "balanced"

    def __post_init__(self) -> None:
        known = available_robots()
        checks: list[tuple[str, Sequence[Any], Iterable[Any]]] = [
            ("robots", self.robots, known), ("axes", self.axes, AXES), ("laws", self.laws, LAWS),
            ("modes", self.modes, MODES), ("offsets", self.offsets, OFFSETS)]
        for name, values, allowed in checks:
            allowed = list(allowed)
            if isinstance(values, str) or not values:
                raise ValueError(f"{name} must be a non-empty sequence, got {values!r}")
            for v in values:
                if v not in allowed:
                    raise ValueError(f"unknown {name[:-1] if name != 'axes' else 'axis'} {v!r}; "
                                     f"{name}: {', '.join(map(str, allowed))}")
            if len(set(values)) != len(values):
                raise ValueError(f"{name} must not repeat, got {list(values)}")
        for name, vals, lo, hi in (("rates", self.rates, 0.0, 2.0), ("noises", self.noises, 0.0, 2.0)):
            if not vals:
                raise ValueError(f"{name} must be a non-empty sequence")
            for v in vals:
                if not (isinstance(v, int | float) and math.isfinite(v) and lo <= v <= hi):
                    raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {v!r}")
            if len({f"{v:g}" for v in vals}) != len(vals):  # the run keys print them so
                raise ValueError(f"{name} must not repeat, got {list(vals)}")
        lo, hi = MARKERS_RANGE
        if isinstance(self.markers, str | int) or not self.markers:
            raise ValueError(f"markers must be a non-empty sequence, got {self.markers!r}")
        for k in self.markers:
            if isinstance(k, bool) or not isinstance(k, int) or not lo <= k <= hi:
                raise ValueError(f"markers must be integers in [{lo}, {hi}], got {k!r}")
        if len(set(self.markers)) != len(self.markers):
            raise ValueError(f"markers must not repeat, got {list(self.markers)}")
        if isinstance(self.seeds, bool) or not (isinstance(self.seeds, int) and self.seeds >= 1):
            raise ValueError(f"seeds must be an integer >= 1, got {self.seeds!r}")
        size = self.seeds * math.prod(len(f) for f in (self.robots, self.axes, self.rates,
                                                      self.noises, self.offsets, self.markers))
        if size > MAX_GRID:
            raise ValueError(f"the grid would hold {size:,} conditions, more than {MAX_GRID:,}: "
                             "fewer seeds or factor values")
        if isinstance(self.sample_seed, bool) or not (
                isinstance(self.sample_seed, int) and self.sample_seed >= 0):
            raise ValueError(f"sample_seed must be an integer >= 0, got {self.sample_seed!r}")
        if self.samples is not None and (isinstance(self.samples, bool) or not (
                isinstance(self.samples, int) and self.samples >= 1)):
            raise ValueError(f"samples must be an integer >= 1, got {self.samples!r}")
        if self.draw not in DRAWS:
            raise ValueError(f"unknown draw {self.draw!r}; draws: {', '.join(DRAWS)}")
        if self.duration is not None and not (
                isinstance(self.duration, int | float) and math.isfinite(self.duration)
                and self.duration > 0):
            raise ValueError(f"duration must be a finite number > 0 [s], got {self.duration!r}")

    def conditions(self) -> list[Condition]:
        """The conditions, in a stable order."""
        grid = [Condition(r, a, float(w), float(n), o, s, k)
                for r, a, w, n, o, k, s in itertools.product(
                    self.robots, self.axes, self.rates, self.noises, self.offsets, self.markers,
                    range(1, self.seeds + 1))]
        if self.samples is None or self.samples >= len(grid):
            return grid
        rng = np.random.default_rng(self.sample_seed)
        if self.draw == "random":
            return [grid[i] for i in np.sort(rng.choice(len(grid), size=self.samples, replace=False))]
        return [grid[i] for i in self._balanced_pick(grid, rng)]

    def _balanced_pick(self, grid: Sequence[Condition], rng: np.random.Generator) -> list[int]:
        """Indices (sorted) of ``samples`` grid conditions in which each value of each factor
        appears ``samples / (its number of values)`` times, rounded either way.

        The grid is scanned in a random order and a condition taken while each of its values
        fits its factor's quota: ``floor(samples / values)`` for every value, one more for as
        many values as the division leaves over. A scan can end short when a small grid has no
        condition left that fits every quota (48 of the 192 with one seed: two scans in three);
        then another order is tried, and after :data:`_BALANCED_SCANS` of them the fullest scan
        is filled up from the conditions it left, in its order.
        """
        n = int(self.samples or 0)
        # (each factor: a Condition attribute, and the plan attribute of its values)
        columns = [(f, getattr(self, attr)) for f, (attr, _, _) in _FACTOR_TABLES.items()]
        shares = [divmod(n, len(values)) for _, values in columns]  # (floor, values given one more)
        rows = [tuple(getattr(c, f) for f, _ in columns) for c in grid]
        best: tuple[NDArray[np.intp], NDArray[np.bool_], int] | None = None
        for _ in range(_BALANCED_SCANS):
            order = rng.permutation(len(grid))
            taken = np.zeros(len(grid), dtype=bool)
            counts: list[Counter[Any]] = [Counter() for _ in columns]
            over = [0] * len(columns)  # values of each factor given one more
            left = n
            for i in order:
                if not all(cnt[v] < lo or (cnt[v] == lo and o < extra) for cnt, v, (lo, extra), o
                           in zip(counts, rows[i], shares, over, strict=True)):
                    continue
                taken[i] = True
                for f, (cnt, v) in enumerate(zip(counts, rows[i], strict=True)):
                    over[f] += cnt[v] == shares[f][0]
                    cnt[v] += 1
                left -= 1
                if left == 0:
                    return [int(i) for i in np.flatnonzero(taken)]
            if best is None or left < best[2]:
                best = order, taken, left
        assert best is not None
        order, taken, left = best
        taken[order[~taken[order]][:left]] = True
        return [int(i) for i in np.flatnonzero(taken)]

    def runs(self) -> list[tuple[Condition, str, str]]:
        """Every (condition, law, mode) of the plan."""
        return [(c, law, mode) for c in self.conditions() for law in self.laws for mode in self.modes]

    def duration_for(self, rate: float) -> float:
        """Simulated time of a run at ``rate`` [s]."""
        return float(self.duration) if self.duration is not None else sweep_duration(rate)


@dataclass(frozen=True)
class RunRecord:
    """One run's outcome (one line of ``runs.jsonl``).

    Attributes:
        condition, law, mode: what was run.
        duration: simulated time [s].
        success: converged (and stayed so for ``SETTLE_S``), with no safety fault.
        reason: ``"ok"`` or the first failure reason of :data:`REASONS`.
        metrics: :class:`~armservo.metrics.Metrics` as a dict (empty when no start was found).
        start_offset: start camera distance [m] and angle [deg] from the desired pose.
        statuses: servo status counts over the run.
        final_status: the last tick's status.
        wall_s: wall time of the run [s].
        detail: the exception of an ``"error"`` run.
        version: :data:`RECORD_VERSION` of the code that made it.
    """

    condition: Condition
    law: str
    mode: str
    duration: float
    success: bool
    reason: str
    metrics: dict[str, float] = field(default_factory=dict)
    start_offset: tuple[float, float] = (math.nan, math.nan)
    statuses: dict[str, int] = field(default_factory=dict)
    final_status: str = ""
    wall_s: float = 0.0
    detail: str = ""
    version: int = RECORD_VERSION

    @property
    def key(self) -> str:
        """``condition/law/mode``."""
        return run_key(self.condition, self.law, self.mode)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (NaN as null)."""
        d = asdict(self)
        d["key"] = self.key
        return json_safe(d)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RunRecord:
        """Inverse of :meth:`as_dict` (null back to NaN).

        Raises:
            ValueError / KeyError / TypeError: not a record (a line cut short or edited): a
                field missing or of the wrong kind, metrics neither empty (a run that raised)
                nor complete.
        """
        if not isinstance(d.get("success"), bool):
            raise ValueError(f"'success' must be true or false, got {d.get('success')!r}")
        metrics = d["metrics"]
        if not isinstance(metrics, dict) or (metrics and not set(metrics) >= _METRICS):
            raise ValueError(f"'metrics' must be empty or hold {sorted(_METRICS)}")
        c = d["condition"]
        cond = Condition(str(c["robot"]), str(c["axis"]), float(c["rate"]), float(c["noise"]),
                         str(c["offset"]), int(c["seed"]),
                         int(c.get("markers", SATELLITE_MARKERS)))  # (older records: none)
        nan = math.nan
        return cls(cond, str(d["law"]), str(d["mode"]), float(d["duration"]), d["success"],
                   str(d["reason"]),
                   {k: nan if v is None else float(v) for k, v in metrics.items()},
                   tuple(nan if v is None else float(v) for v in d["start_offset"]),  # type: ignore[arg-type]
                   {k: int(v) for k, v in d["statuses"].items()}, str(d["final_status"]),
                   float(d["wall_s"]), str(d.get("detail", "")), int(d.get("version", 1)))


#: The metrics a record of a run that finished holds (:class:`~armservo.metrics.Metrics`).
_METRICS = frozenset(Metrics.__dataclass_fields__)


def run_key(cond: Condition, law: str, mode: str) -> str:
    """Identifier of one run: ``condition/law/mode``."""
    return f"{cond.key}/{law}/{mode}"


def classify(m: Metrics, log: SimulationLog, duration: float) -> tuple[bool, str]:
    """Success and the reason of a run, checked in the order of :data:`REASONS`.

    - ``unsafe``: a position limit violated, a non-finite command, or |q̇| or |q̈| above its
      limit (round-off tolerance 1e-6);
    - ``qp_failed``: the QP failed on some tick and the run did not converge;
    - ``lost_target``: no marker seen over the final window (one revolution; a face spinning
      about an axis across the view is unseen for half of each turn, which is not lost);
    - ``no_task``: the servo never acted (every tick held or observed);
    - ``late``: converged less than ``SETTLE_S`` before the end;
    - ``moving``: ends away, the camera still moving faster than ``MOVING_SPEED`` over the
      last revolution (it oscillates, or its approach was not finished: stop-and-go at low
      rates);
    - ``stalled``: ends away, and slow (the law's fixed point is not the desired pose, or it
      gave up).
    """
    if (m.position_limit_violations or m.nonfinite_commands or m.max_qdot_ratio > 1 + 1e-6
            or m.max_qddot_ratio > 1 + 1e-6):
        return False, "unsafe"
    conv = m.convergence_time_s
    converged = math.isfinite(conv) and conv <= duration - SETTLE_S
    if converged:
        return True, "ok"
    statuses = set(log.status)
    if "qp_failed" in statuses:
        return False, "qp_failed"
    t_end = log.outputs[-1].t
    if not any(o.n_visible for o in log.outputs if o.t >= t_end - m.window_s):
        return False, "lost_target"
    if not statuses & {"ok", "still_target"}:
        return False, "no_task"
    if math.isfinite(conv):
        return False, "late"
    if m.max_camera_speed_window > MOVING_SPEED:
        return False, "moving"
    return False, "stalled"


def noise_seed(seed: int) -> int:
    """The seed of a condition's pixel noise: a stream of its own, drawn from ``seed`` (the
    start pose's seed). With ``seed`` itself the first frames' noise repeated the start pose's
    draws."""
    return int(np.random.SeedSequence((seed, 1)).generate_state(1)[0])


def _worker_init() -> None:
    """A sweep worker: one BLAS thread, and Ctrl-C left to the parent, which stops the workers
    (a worker that caught it went on to the call queued next before it ended)."""
    single_threaded_blas()
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _stop(pool: ProcessPoolExecutor, pending: set[Future[RunRecord]],
          record: Callable[[RunRecord], None]) -> None:
    """Stop a sweep's workers at once: the runs that ended are recorded (a resume then has only
    the others to run), the queue is dropped, the runs under way are killed (their results
    would be discarded anyway)."""
    for f in pending:
        if f.done() and not f.cancelled() and f.exception() is None:
            try:
                record(f.result())
            except OSError:  # (the disk that ended the sweep)
                break
    # (no public way to end a pool's runs under way: its processes, as the executor keeps them
    # until it shuts down)
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.kill()  # (SIGKILL: nothing in a worker can catch or delay it)


def run_one(cond: Condition, law: str, mode: str, duration: float) -> RunRecord:
    """Worker: build the condition's scenario and run one law in one mode."""
    t0 = time.perf_counter()
    (off_m, off_deg) = OFFSETS[cond.offset]
    try:
        sc = make_scenario(cond.robot, target=sweep_target(cond.markers), rate=cond.rate,
                           axis_camera=AXES[cond.axis], standoff=STANDOFF, seed=cond.seed,
                           offset_m=off_m, offset_deg=off_deg)
    except RuntimeError:
        return RunRecord(cond, law, mode, duration, False, "no_start",
                         wall_s=time.perf_counter() - t0)
    try:
        log, m = sc.run(duration, noise_px=cond.noise, seed=noise_seed(cond.seed), law=law,
                        mode=mode)
    except Exception as exc:  # a bug must not end a long sweep: record it, report it
        return RunRecord(cond, law, mode, duration, False, "error",
                         detail=f"{type(exc).__name__}: {exc}"[:500],
                         start_offset=sc.start_offset, wall_s=time.perf_counter() - t0)
    ok, reason = classify(m, log, duration)
    return RunRecord(cond, law, mode, duration, ok, reason, m.as_dict(), sc.start_offset,
                     dict(Counter(log.status)), log.status[-1], time.perf_counter() - t0)


def load_records(path: Path) -> tuple[dict[str, RunRecord], int]:
    """The records of ``runs.jsonl`` by key, and the number of unreadable lines skipped (a line
    cut short when a sweep was killed mid-write, or edited into something that is no record;
    their runs are run again)."""
    records: dict[str, RunRecord] = {}
    bad = 0
    if not path.exists():
        return records, bad
    for raw in path.read_bytes().splitlines():
        if not raw.strip():
            continue
        try:  # (UnicodeDecodeError is a ValueError; a pathologically nested line, RecursionError)
            d = json.loads(raw.decode("utf-8"))
            if not isinstance(d, dict):
                raise TypeError("not a record")
            r = RunRecord.from_dict(d)
        except (ValueError, KeyError, TypeError, AttributeError, RecursionError):
            bad += 1
            continue
        records[r.key] = r
    return records, bad


@dataclass(frozen=True)
class CellRow:
    """Figures of one (law, mode) cell over the conditions that had a start pose."""

    law: str
    mode: str
    runs: int
    successes: int
    convergence_s: tuple[float, float, float]  # (p10, median, p90) over the successes [s]
    reasons: dict[str, int]
    limit_violations: int
    nonfinite_commands: int
    max_qdot_ratio: float
    max_qddot_ratio: float

    @property
    def success_rate(self) -> float:
        """Successes / runs (NaN without runs)."""
        return self.successes / self.runs if self.runs else math.nan


@dataclass(frozen=True)
class SweepSummary:
    """Everything a sweep found."""

    plan: SweepPlan
    records: tuple[RunRecord, ...]
    cells: tuple[CellRow, ...]
    no_start: int  # conditions without an admissible start pose (not counted in the cells)
    files: dict[str, Path] = field(default_factory=dict)

    @property
    def limit_violations(self) -> int:
        """Position-limit violations over every run."""
        return sum(c.limit_violations for c in self.cells)

    @property
    def nonfinite_commands(self) -> int:
        """Non-finite commands over every run."""
        return sum(c.nonfinite_commands for c in self.cells)

    def cell(self, law: str, mode: str) -> CellRow:
        """The row of one cell."""
        for c in self.cells:
            if (c.law, c.mode) == (law, mode):
                return c
        raise KeyError(f"no cell {law}/{mode}")

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict (plan, cells, ``success_by_<factor>``: the success rates per value of
        each factor of the plan; the runs are in runs.jsonl)."""
        return json_safe({
            "plan": asdict(self.plan),
            "no_start": self.no_start,
            "cells": [asdict(c) | {"success_rate": c.success_rate} for c in self.cells],
        } | {f"success_by_{factor}": {f"{law}/{mode}": by for (law, mode), by in
                                       success_by(self.records, factor).items()}
             for factor in _FACTOR_TABLES})


def summarise(plan: SweepPlan, records: Sequence[RunRecord]) -> SweepSummary:
    """Per-cell figures of the plan's records."""
    started = [r for r in records if r.reason != "no_start"]
    cells = []
    for law, mode in itertools.product(plan.laws, plan.modes):
        rs = [r for r in started if r.law == law and r.mode == mode]
        conv = np.array([r.metrics["convergence_time_s"] for r in rs if r.success])
        pct = tuple(float(np.percentile(conv, p)) for p in (10, 50, 90)) if conv.size else (
            math.nan,) * 3
        m = [r.metrics for r in rs if r.metrics]  # an "error" run has none
        cells.append(CellRow(
            law, mode, len(rs), sum(r.success for r in rs), pct,  # type: ignore[arg-type]
            dict(Counter(r.reason for r in rs if not r.success).most_common()),
            int(sum(x["position_limit_violations"] for x in m)),
            int(sum(x["nonfinite_commands"] for x in m)),
            max((x["max_qdot_ratio"] for x in m), default=0.0),
            max((x["max_qddot_ratio"] for x in m), default=0.0)))
    no_start = len({r.condition.key for r in records if r.reason == "no_start"})
    return SweepSummary(plan, tuple(records), tuple(cells), no_start)


def _label(v: Any) -> str:
    """A factor's value as the tables and JSON name it (``0.1``, ``16``, ``far``)."""
    return f"{v:g}" if isinstance(v, float) else str(v)


def tally_by(records: Sequence[RunRecord], factor: str
             ) -> dict[tuple[str, str], dict[str, tuple[int, int]]]:
    """Successes and runs per (law, mode) and value of a condition factor (``rate``,
    ``noise``...); runs without a start pose are left out."""
    out: dict[tuple[str, str], dict[str, list[bool]]] = {}
    for r in records:
        if r.reason == "no_start":
            continue
        v = getattr(r.condition, factor)
        out.setdefault((r.law, r.mode), {}).setdefault(_label(v), []).append(r.success)
    return {cell: {v: (sum(s), len(s)) for v, s in by.items()} for cell, by in out.items()}


def success_by(records: Sequence[RunRecord], factor: str) -> dict[tuple[str, str], dict[str, float]]:
    """Success rate per (law, mode) and value of a condition factor (see :func:`tally_by`)."""
    return {cell: {v: ok / n for v, (ok, n) in by.items()}
            for cell, by in tally_by(records, factor).items()}


def format_table(summary: SweepSummary) -> str:
    """Markdown table: one row per cell."""
    rows = ["| law | mode | success | convergence p10 / median / p90 [s] | failure reasons | "
            "limit violations | non-finite | max \\|q̇\\|/limit | max \\|q̈\\|/limit |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for c in summary.cells:
        conv = " / ".join("–" if math.isnan(x) else f"{x:.1f}" for x in c.convergence_s)
        reasons = ", ".join(f"{k} {v}" for k, v in c.reasons.items()) or "–"
        rate = "–" if math.isnan(c.success_rate) else f"{100 * c.success_rate:.0f} %"
        rows.append(f"| {c.law} | {c.mode} | {c.successes}/{c.runs} ({rate}) | {conv} | {reasons} | "
                    f"{c.limit_violations} | {c.nonfinite_commands} | {c.max_qdot_ratio:.2f} | "
                    f"{c.max_qddot_ratio:.2f} |")
    return "\n".join(rows)


#: Tables of success by factor: the Condition attribute -> (the plan's attribute, the section's
#: title, the column heading of a value).
_FACTOR_TABLES = {
    "rate": ("rates", "spin rate", "{} rad/s"),
    "axis": ("axes", "spin axis", "{} axis"),
    "robot": ("robots", "robot", "{}"),
    "noise": ("noises", "pixel noise", "{} px"),
    "offset": ("offsets", "start offset", "{} start"),
    "markers": ("markers", "marker count", "{} markers"),
}


def format_factor_table(summary: SweepSummary, factor: str = "rate") -> str:
    """Markdown table: successes / runs (and the rate) per cell and value of ``factor`` (a key
    of ``_FACTOR_TABLES``: ``rate``, ``axis``, ``robot``, ``noise``, ``offset``, ``markers``)."""
    if factor not in _FACTOR_TABLES:
        raise ValueError(f"unknown factor {factor!r}; known: {', '.join(_FACTOR_TABLES)}")
    attr, _, heading = _FACTOR_TABLES[factor]
    by = tally_by(summary.records, factor)
    values = [_label(v) for v in getattr(summary.plan, attr)]
    rows = ["| law | mode | " + " | ".join(heading.format(v) for v in values) + " |",
            "| --- | --- |" + " --- |" * len(values)]
    for c in summary.cells:
        vals = by.get((c.law, c.mode), {})
        rows.append(f"| {c.law} | {c.mode} | " + " | ".join(
            f"{vals[v][0]}/{vals[v][1]} ({100 * vals[v][0] / vals[v][1]:.0f} %)" if v in vals
            else "–" for v in values) + " |")
    return "\n".join(rows)


def format_factor_tables(summary: SweepSummary) -> str:
    """Markdown sections "Success by ...": the spin rate's always, every other factor's when the
    plan has more than one value of it."""
    return "\n\n".join(
        f"Success by {title}:\n\n{format_factor_table(summary, factor)}"
        for factor, (attr, title, _) in _FACTOR_TABLES.items()
        if factor == "rate" or len(getattr(summary.plan, attr)) > 1)


def plot_summary(summary: SweepSummary, path: Path) -> None:
    """``sweep.png``: success rate vs spin rate per cell, and convergence-time distributions."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    by = success_by(summary.records, "rate")
    rates = [f"{w:g}" for w in summary.plan.rates]
    for c in summary.cells:
        vals = by.get((c.law, c.mode), {})
        y = [100 * vals.get(w, math.nan) for w in rates]
        color = f"C{summary.plan.laws.index(c.law)}"  # one colour per law, a style per mode
        ax1.plot([float(w) for w in rates], y, "o-" if c.mode == "continuous" else "s--",
                 color=color, label=f"{c.law} / {c.mode}")
    ax1.set(xlabel="spin rate [rad/s]", ylabel="success [%]", ylim=(-5, 105),
            title="success rate by spin rate")
    ax1.legend(fontsize=7)
    data, labels = [], []
    for c in summary.cells:
        conv = [r.metrics["convergence_time_s"] for r in summary.records
                if r.law == c.law and r.mode == c.mode and r.success]
        if conv:
            data.append(conv)
            labels.append(f"{c.law}\n{c.mode}")
    if data:
        ax2.boxplot(data, tick_labels=labels)
        ax2.tick_params(axis="x", labelsize=7)
    ax2.set(ylabel="convergence time [s]", title="convergence time of the successes")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run_sweep(
    plan: SweepPlan,
    out_dir: str | Path,
    *,
    workers: int = 2,
    progress: Callable[[int, int, RunRecord], None] | None = None,
    plot: bool = True,
) -> SweepSummary:
    """Run the plan's runs not yet in ``out_dir/runs.jsonl`` and summarise all of them.

    Args:
        plan: the grid and cells.
        out_dir: output folder (created if needed, checked writable first); receives
            ``runs.jsonl`` (appended to as runs finish), ``summary.md``, ``summary.json`` and,
            with ``plot``, ``sweep.png``.
        workers: worker processes (1 runs in this process).
        progress: called after each new run with (runs done, runs in the plan, record).

    Returns:
        :class:`SweepSummary` of every run of the plan (earlier ones included).

    Raises:
        ValueError: workers < 1. OSError: ``out_dir`` not writable.
    """
    if int(workers) < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    out = check_out_dir(out_dir)
    jsonl = out / "runs.jsonl"
    done, _ = load_records(jsonl)
    plan_runs = plan.runs()
    keys = [run_key(c, law, mode) for c, law, mode in plan_runs]
    # a record counts only if it ran this long, with this version of the code
    todo = [(c, law, mode, plan.duration_for(c.rate)) for (c, law, mode), k in
            zip(plan_runs, keys, strict=True)
            if k not in done or done[k].duration != plan.duration_for(c.rate)
            or done[k].version != RECORD_VERSION or done[k].condition != c]
    # the slowest runs (low rates, long durations) first: keeps both workers busy to the end
    todo.sort(key=lambda a: -a[3])
    n_done = len(plan_runs) - len(todo)

    with jsonl.open("a") as fh:
        if jsonl.stat().st_size and not jsonl.read_bytes().endswith(b"\n"):
            fh.write("\n")  # after a line cut short by a kill: start a new one
        def record(r: RunRecord) -> None:
            nonlocal n_done
            fh.write(json.dumps(r.as_dict()) + "\n")
            fh.flush()
            done[r.key] = r
            n_done += 1
            if progress is not None:
                progress(n_done, len(plan_runs), r)

        if int(workers) == 1 or len(todo) <= 1:
            for a in todo:
                record(run_one(*a))
        else:
            with ProcessPoolExecutor(max_workers=int(workers), mp_context=mp_context(),
                                     initializer=_worker_init) as pool:
                pending: set[Future[RunRecord]] = {pool.submit(run_one, *a) for a in todo}
                try:
                    while pending:
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for f in finished:
                            record(f.result())
                except BaseException:  # Ctrl-C, a full disk: keep what ended, wait for nothing
                    _stop(pool, pending, record)
                    raise

    summary = summarise(plan, [done[k] for k in keys])
    files = {"runs": jsonl, "summary_md": out / "summary.md", "summary_json": out / "summary.json"}
    files["summary_md"].write_text(
        f"# armservo sweep\n\n{len(plan.conditions())} conditions x {len(plan.laws)} laws x "
        f"{len(plan.modes)} modes; {summary.no_start} conditions without a start pose.\n\n"
        f"{format_table(summary)}\n\n{format_factor_tables(summary)}\n")
    files["summary_json"].write_text(json.dumps(summary.as_dict(), indent=2))
    if plot:
        files["plot"] = out / "sweep.png"
        plot_summary(summary, files["plot"])
    return replace(summary, files=files)
