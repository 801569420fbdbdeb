"""Per-tick latency of the servo step, by stage, against a pink reference (``armservo bench``).

Runs an error law (the phase law by default; ``BenchCase.law``) in continuous mode on a spinning
satellite mock-up, then times ``VisualServo.step`` over many ticks in one of two regimes
(:data:`REGIMES`): ``approach`` (from the moment the traces are trusted, the arm converging) and
``goal`` (from the moment the desired view is held, the arm following the spin). As by default,
the traces carry their fit between ω updates while it explains the images
(``TraceEstimator(carry=True)``), which they can do as it is where the camera barely moves (the
goal), and otherwise with the frames since folded into its orbits (``fold=True``);
``BenchCase.carry=False`` (``armservo bench --no-carry``) refits every frame. The full step is
timed as it runs; its stages (camera kinematics, the carried frame's one compiled call,
ego-motion compensation, the ω search, the trajectory fits, the folds outside that call, the
error law, and the QP cost and solve) on a replay of the same
frames, through timing wrappers installed only for that (see :func:`run_case`). Reports median
/ p90 / p99 [ms].

Interleaved with the timed steps, in blocks of :data:`PINK_BLOCK` ticks,
:class:`PinkReference` times a plain differential-IK step of `pink
<https://github.com/stephane-caron/pink>`_ (``pink.solve_ik`` with one frame task) on exactly
the same reduced Pinocchio model and QP backend, the reference our full step is held to
(:data:`TARGETS`); both thus see the same machine load, which on a shared machine drifts by
more than the targets' margins within a run. Both are timed under the same two conditions
(:data:`CONDITIONS`): ``loop``, each step or tick after a simulated camera frame (ours as it
runs; pink's after the same work for a second camera), and ``alone``, back to back (ours on
a replay of the run's frames). After a simulated frame our step's median took 1.21x as long
as back to back and pink's 1.13x (the medians over the phase law's cases of three runs): a
ratio of ours in the loop to pink's alone, as this bench reported before, mixed the steps'
costs with how each was timed. The classic law
(``armservo bench --laws classic``) keeps no traces: its step is the floor of the others, the
cost of everything but the traces and the trajectory error (input checks, kinematics, bounds,
QP, output). pink is optional: ``pip install -e ".[bench]"``.

``armservo bench --idle MS`` sleeps before every timed tick of both sides, as a loop paced by
its camera does. On the 2-core virtual machine these figures come from, a tick's time depends
on how long the machine did something else before it, not only on what: after a 4 ms busy
loop that touches no data, the next 64-marker fold took 100-160 µs instead of 58; after 33 ms
of sleep (a 30 fps camera's wait) 380-540 µs, and pink's daqp tick 610-680 µs instead of
99-116. Back to back, each tick runs on what the last one left in the caches.

Speed claims come from here, never from timed assertions in tests.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
import warnings
from collections import Counter, defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import qpsolvers

import armservo.laws.phase as phase_mod
import armservo.servo as servo_mod
import armservo.traces as traces_mod
from armservo._blas import single_threaded_blas
from armservo._io import json_safe
from armservo._validate import count, nonnegative, positive
from armservo.arm import CAMERA_FRAME, Arm
from armservo.laws import LAWS, keeps_traces
from armservo.qp import INTERIOR, QPResult, QPSolver, QPStatus, available_solvers
from armservo.robots import check_robot_name
from armservo.scenario import make_scenario
from armservo.target import grid_target
from armservo.warmup import warm_up

STAGES = ("kinematics", "carried_frame", "compensation", "omega_search", "trajectory_fit", "fold",
          "error_law", "qp_cost", "qp_solve")
#: Backends benchmarked by default, those installed (osqp always is).
DEFAULT_SOLVERS = ("osqp", "daqp", "proxqp")
#: Timing regimes: ``approach`` from the first tick the servo acts (traces trusted) until the
#: desired view is held, ``goal`` once the servo's image error stayed under :data:`GOAL_PX` for
#: a second.
REGIMES = ("approach", "goal")
#: Servo statuses of a tick that acts on the target (the approach regime starts at the first).
_ACTING = (servo_mod.ServoStatus.OK, servo_mod.ServoStatus.STILL_TARGET)
GOAL_PX = 1.0
#: The most simulated time [s] the ``goal`` regime waits for the goal before timing anyway.
GOAL_WAIT_S = 120.0
#: Our full step's median over pink's step median, per backend, that a case must not exceed.
#: Backends not listed (proxqp...), and the classic law (no traces: the floor), are reported
#: without a target.
TARGETS: dict[str, float] = {"osqp": 0.5, "daqp": 1.0}
#: Timing keys of a pink reference: ``update`` (forward kinematics and Jacobians), ``solve_ik``
#: (QP build and solve) and ``step``, their sum, per tick.
PINK_KEYS = ("step", "update", "solve_ik")
#: How far [rad/s] a replayed command may be from the run's (:func:`run_case`). In one run of
#: every case, a ProxQP replay differed from its run (not reproduced with that case alone):
#: round-off in a backend must not fail the bench; another decision differs by far more.
REPLAY_ATOL = 1e-6
#: Camera period of the servo and of the pink reference [s] (``VisualServo``'s default).
DT = 1.0 / 30.0
INSTALL_HINT = 'pip install -e ".[bench]"'
#: The pink reference is timed in blocks of this many ticks between blocks of the servo's
#: timed steps (:func:`run_case`): close enough in time to share the machine's load, and
#: long enough that neither side's caches are the other's (one tick each in turn made both
#: steps 1.7-1.8x slower than alone).
PINK_BLOCK = 25
#: The conditions both sides are timed under, each against the other's under the same one:
#: ``loop``, each step after a simulated camera frame (``World.observe``; the servo's as it
#: runs, pink's after the same call for a second camera), and ``alone``, back to back (the
#: servo's on a replay of the run's frames, pink's ticks in a row).
CONDITIONS = ("loop", "alone")

Stats = tuple[float, float, float, float]


class PinkUnavailableError(ImportError):
    """pin-pink is not installed: the reference is skipped (the message says how to get it)."""


@dataclass(frozen=True)
class BenchCase:
    """One benchmark configuration (``window_revolutions`` and ``carry`` apply to the laws that
    keep traces, see :attr:`traces`)."""

    robot: str = "panda"
    markers: int = 4
    window_revolutions: float = 1.0
    solver: str = "osqp"
    regime: str = "approach"
    carry: bool = True
    law: str = "phase"

    def __post_init__(self) -> None:
        if self.regime not in REGIMES:
            raise ValueError(f"unknown regime {self.regime!r}; known: {', '.join(REGIMES)}")
        if self.law not in LAWS:
            raise ValueError(f"unknown law {self.law!r}; known laws: {', '.join(sorted(LAWS))}")
        # (checked here, not when the case's turn comes, minutes into a benchmark)
        check_robot_name(self.robot)
        count(self.markers, "markers", minimum=3)
        positive(self.window_revolutions, "window_revolutions")
        if not isinstance(self.carry, bool):
            raise TypeError(f"carry must be True or False, got {self.carry!r}")
        if not isinstance(self.solver, str):
            raise TypeError(f"solver must be a QP backend's name, got {self.solver!r}")

    @property
    def traces(self) -> bool:
        """Whether the law keeps and fits traces (all but ``classic``)."""
        return keeps_traces(self.law)


@dataclass(frozen=True)
class BenchResult:
    """Latency statistics [ms] of one case: ``step`` and each stage -> (median, p90, p99, mean).

    Some stages run only every few ticks (the ω search): their mean is the amortised cost.
    ``ticks`` counts the timed ticks (in the approach regime fewer than asked when the arm
    reached the goal sooner), ``qp_failed`` the QP solves of the timed ticks that failed (the
    servo then decelerates instead of following the backend), ``qp_detail`` the backend's
    status texts,
    ``carried`` the timed ticks whose fit was carried rather than refitted (``folded`` those
    of them with the frames since folded in), ``start_s`` the
    simulated time [s] at which timing started, ``held`` whether the goal regime found the
    desired view held (False: it timed after :data:`GOAL_WAIT_S` anyway; True in the approach
    regime), ``pink`` and ``pink_alone`` the pink references timed in blocks between this
    case's steps in the ``loop`` and in the ``alone`` condition (:data:`CONDITIONS`; None
    without them). ``stats["step"]`` is the step in the loop, ``stats["step_alone"]`` alone.
    :attr:`qp_backend` counts the solves that needed the backend (the others had their
    unconstrained minimiser within the bounds)."""

    case: BenchCase
    ticks: int
    stats: dict[str, Stats] = field(default_factory=dict)
    qp_failed: int = 0
    qp_detail: dict[str, int] = field(default_factory=dict)
    carried: int = 0
    start_s: float = 0.0
    pink: PinkResult | None = None
    held: bool = True
    folded: int = 0
    pink_alone: PinkResult | None = None

    @property
    def qp_backend(self) -> int:
        """Timed solves that went to the QP backend (bounds active)."""
        return sum(n for detail, n in self.qp_detail.items() if detail != INTERIOR)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {"case": asdict(self.case), "ticks": self.ticks,
                "stats_ms": {k: list(v) for k, v in self.stats.items()},
                "qp_failed": self.qp_failed, "qp_detail": dict(self.qp_detail),
                "qp_backend": self.qp_backend, "carried": self.carried,
                "folded": self.folded, "start_s": self.start_s,
                "held": self.held,
                "pink": None if self.pink is None else self.pink.as_dict(),
                "pink_alone": None if self.pink_alone is None else self.pink_alone.as_dict()}


@dataclass(frozen=True)
class PinkResult:
    """Latency statistics [ms] of the pink reference: each of :data:`PINK_KEYS` ->
    (median, p90, p99, mean).

    Attributes:
        robot, solver: the model and the QP backend.
        ticks: timed ticks (after warm-up).
        failures: timed ticks where ``solve_ik`` raised (the arm then holds still).
        final_error: norm of the frame task's error after the last tick [m, rad mixed].
        pink_version: version of the installed pin-pink.
        condition: how its ticks were timed (:data:`CONDITIONS`).
    """

    robot: str
    solver: str
    ticks: int
    stats: dict[str, Stats]
    failures: int
    final_error: float
    pink_version: str
    condition: str = "loop"

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {"robot": self.robot, "solver": self.solver, "ticks": self.ticks,
                "stats_ms": {k: list(v) for k, v in self.stats.items()},
                "failures": self.failures, "final_error": self.final_error,
                "pink_version": self.pink_version, "condition": self.condition}


@dataclass(frozen=True)
class Comparison:
    """One case against the pink reference of the same robot and backend.

    Attributes:
        ours_ms, pink_ms: the step medians [ms] in the ``loop`` condition (:data:`CONDITIONS`).
        ratio: our full-step median over pink's step median [-], in the loop.
        target: the ratio not to exceed (:data:`TARGETS`), None when only reported.
        passed: every ratio measured within the target (in the loop, and alone where both
            were timed alone), None without a target.
        ours_alone_ms, pink_alone_ms, ratio_alone: the same, back to back (None when pink was
            not timed alone).
    """

    case: BenchCase
    ours_ms: float
    pink_ms: float
    ratio: float
    target: float | None
    passed: bool | None
    ours_alone_ms: float | None = None
    pink_alone_ms: float | None = None
    ratio_alone: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {"case": asdict(self.case), "ours_step_median_ms": self.ours_ms,
                "pink_step_median_ms": self.pink_ms, "ratio": self.ratio, "target": self.target,
                "passed": self.passed, "ours_alone_step_median_ms": self.ours_alone_ms,
                "pink_alone_step_median_ms": self.pink_alone_ms, "ratio_alone": self.ratio_alone}


@dataclass(frozen=True)
class BenchReport:
    """Everything one ``armservo bench`` run measured, and what it skipped (one line each);
    ``idle_s`` [s]: the sleep before each timed tick (0: back to back, see :func:`run_case`)."""

    ticks: int
    results: list[BenchResult]
    pink: list[PinkResult] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    idle_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly dict: ``cases``, ``pink``, ``vs_pink``, ``targets``, ``skipped``,
        ``idle_s``."""
        return {"ticks": self.ticks, "cases": [r.as_dict() for r in self.results],
                "pink": [p.as_dict() for p in self.pink],
                "vs_pink": [c.as_dict() for c in self.comparisons],
                "targets": dict(TARGETS), "skipped": list(self.skipped), "idle_s": self.idle_s}


# --------------------------------------------------------------------------- QP backends
def split_solvers(requested: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split requested backends into those installed and one skip message per missing one.

    Raises:
        ValueError: a name that qpsolvers does not know at all (a typo): the message lists the
            installed backends.
    """
    installed = available_solvers()
    run: list[str] = []
    skipped: list[str] = []
    for name in dict.fromkeys(requested):  # unique, in order
        if name in installed:
            run.append(name)
        elif hasattr(qpsolvers.solvers, f"{name}_solve_problem"):
            skipped.append(f"skipping QP solver {name!r}: not installed "
                           f"(qpsolvers[{name}], or {INSTALL_HINT} for daqp and proxqp)")
        else:
            raise ValueError(f"unknown QP solver {name!r}; installed: {', '.join(installed)}")
    return run, skipped


# --------------------------------------------------------------------------- our servo
@contextlib.contextmanager
def _timed(log: dict[str, float], qp_results: list[QPResult] | None = None) -> Iterator[None]:
    """Wrap the stage functions so that each call adds its duration to ``log[stage]`` (and each
    ``QPSolver.solve`` its result to ``qp_results``)."""
    targets: list[tuple[Any, str, str]] = [
        (Arm, "_camera_kinematics", "kinematics"),
        (traces_mod.TraceBuffer, "_compensated", "compensation"),  # (compensated's too)
        (traces_mod, "estimate_omega", "omega_search"),
        (traces_mod, "fit_trajectories", "trajectory_fit"),
        (traces_mod, "fit_window", "trajectory_fit"),
        (traces_mod, "_carry_frame", "carried_frame"),
        (traces_mod, "ray_sums", "fold"),
        (traces_mod, "accumulate_ray_sums", "fold"),
        (traces_mod, "solve_orbits", "fold"),
        (phase_mod, "_grid_start", "error_law"),
        (phase_mod, "_trusted_task", "error_law"),
        (servo_mod, "_cost_and_minimiser", "qp_cost"),
        (QPSolver, "solve", "qp_solve"),
    ]
    saved = []
    for owner, name, stage in targets:
        fn = getattr(owner, name)
        saved.append((owner, name, fn))

        def wrapper(*a: Any, _fn: Callable[..., Any] = fn, _stage: str = stage, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                out = _fn(*a, **k)
            finally:
                log[_stage] += time.perf_counter() - t0
            if _stage == "qp_solve" and qp_results is not None:
                qp_results.append(out)
            return out

        setattr(owner, name, wrapper)
    try:
        yield
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)


def _stats(seconds: Sequence[float]) -> Stats:
    """(median, p90, p99, mean) [ms] of durations [s]."""
    a = np.asarray(seconds, dtype=float) * 1e3
    return (float(np.median(a)), float(np.percentile(a, 90)), float(np.percentile(a, 99)),
            float(np.mean(a)))


def run_case(case: BenchCase, ticks: int = 300, rate: float | None = None,
             pink: PinkReference | None = None, pink_alone: PinkReference | None = None,
             idle_s: float = 0.0) -> BenchResult:
    """Bring the servo to the case's regime, then time ``ticks`` steps (each stage per tick).

    The full step is timed in the closed loop as it runs, with nothing else installed, each
    step after the world simulated its frame (``stats["step"]``: the ``loop`` condition of
    :data:`CONDITIONS`); with ``pink``, as many ticks of that reference are timed, in blocks of
    :data:`PINK_BLOCK` between blocks of steps, each tick after the same simulation of a
    second camera, at the run's time and posture (``BenchResult.pink``). The stages are timed on
    a replay: a second servo, built the same way, is fed the recorded frames ``(t, q,
    pixels)`` with the timing wrappers installed (they cost tens of µs per tick, which the
    step's own figure must not carry). The servo is deterministic, so the replay takes every
    decision the run took; its commands are checked to match the run's (within
    :data:`REPLAY_ATOL`). A third servo replays the frames unwrapped, back to back
    (``stats["step_alone"]``: the ``alone`` condition), with ``pink_alone``'s ticks timed in
    blocks between its blocks, back to back too (``BenchResult.pink_alone``).

    Args:
        case: robot, law, marker count, trajectory window [rev], QP backend, carried fits
            (``TraceEstimator(carry=...)``) and regime. ``approach``: timing starts at the
            first tick the servo acts on the target (status ``ok`` or ``still_target``: the
            traces trusted, after about 0.75 rev) and ends when the image error has stayed
            under :data:`GOAL_PX` for 1 s, the ticks of that second excluded: only ticks of
            the arm converging (``BenchResult.ticks`` then counts fewer than ``ticks``).
            ``goal``: timing starts 1.5 revolutions in, once the image error stayed under
            :data:`GOAL_PX` for 1 s (at most :data:`GOAL_WAIT_S` later, ``BenchResult.held``
            False: the classic law never holds a spinning target's view).
        ticks: the most ticks timed (all of them at the goal).
        rate: spin rate of the target [rad/s]; default 1 for the laws that keep traces, 0
            for the classic law, which loses a spinning target and would time steps that hold
            still instead of servoing. The regimes' times are then those at 1 rad/s. The
            classic law also starts nearer (5-10 cm, 5-15° from the desired view, instead of
            15-25 cm, 20-45°): from the far start, without the servo's camera speed limit, it
            lost the UR5's markers within 1.4 s even on a still target (up to 1 m/s of camera
            speed, near the wrist singularity).
        pink, pink_alone: the references to interleave with the timed steps in the loop and
            alone (warmed up by the caller).
        idle_s: time [s] to sleep before each timed step and each pink tick, in both
            conditions, as a loop paced by its camera waits for the next frame (the stages'
            replay is not paced; in the loop, the approach's steps before its first timed one
            too, which is known only once it ran). 0: none.

    Raises:
        RuntimeError: the replay's commands differ from the run's (hidden state in the servo).
    """
    if rate is None:
        rate = 1.0 if case.traces else 0.0
    offset_m, offset_deg = ((0.15, 0.25), (20, 45)) if case.traces else ((0.05, 0.10), (5, 15))
    sc = make_scenario(case.robot, target=grid_target(case.markers), rate=rate, standoff=0.4,
                       seed=1, offset_m=offset_m, offset_deg=offset_deg)

    trace_options = ({"window_revolutions": case.window_revolutions, "carry": case.carry}
                     if case.traces else {})

    def make_servo() -> servo_mod.VisualServo:
        return sc.servo(law=case.law, solver=case.solver, **trace_options)

    servo = make_servo()
    world = sc.world(noise_px=0.5, seed=0)
    shadow = sc.world(noise_px=0.5, seed=1)  # (pink's frames: the run's noise left alone)
    q = sc.q_start.copy()
    fps = 1.0 / servo.dt
    approach = case.regime == "approach"
    hold_ticks = round(fps)  # "held": under GOAL_PX for a second
    # (the goal regime from 1.5 rev in: the traces are trusted after ~0.75 rev)
    warmup = 0 if approach else round(1.5 * 2 * math.pi / (rate or 1.0) * fps)
    wait = warmup + round(GOAL_WAIT_S * fps)
    steps: list[float] = []
    frames: list[tuple[float, Any, Any]] = []
    commands: list[Any] = []
    start, held, i, goal_held, end = -1, 0, 0, True, ticks
    pink_from = len(pink.updates) if pink is not None else 0
    while start < 0 or i < start + end:
        t = i * servo.dt
        px = world.observe(t, q)
        frames.append((t, q, px))
        # (the approach's first timed tick is the first that acts, known only once it ran:
        # every step before it is timed alike, and kept from there)
        if start >= 0 or approach:
            _idle(idle_s)
        t0 = time.perf_counter()
        out = servo.step(t, q, px)
        elapsed = time.perf_counter() - t0
        if start < 0 and approach and (out.status in _ACTING or i + 1 >= wait):
            start = i if out.status in _ACTING else i + 1
        if start >= 0 and i >= start:
            steps.append(elapsed)
            commands.append(out.qdot)
            if pink is not None and (len(steps) % PINK_BLOCK == 0 or len(steps) == ticks):
                done = len(pink.updates) - pink_from
                _pink_block(pink, frames[start + done:], shadow, idle_s)
            if approach:
                held = held + 1 if out.image_error_px < GOAL_PX else 0
                if held >= hold_ticks:  # at the goal: the approach ended where this began
                    end = max(len(steps) - held, 1)
        elif not approach:
            held = held + 1 if out.image_error_px < GOAL_PX else 0
            if i + 1 >= warmup and (held >= hold_ticks or i + 1 >= wait):
                start = i + 1
                goal_held = held >= hold_ticks
        q = sc.arm.integrate(q, out.qdot, servo.dt)
        i += 1
    del steps[end:], commands[end:], frames[start + end:]
    if pink is not None:
        pink.keep(pink_from + len(steps))  # (its blocks also ran through the held second)

    replay = make_servo()
    per_stage: dict[str, list[float]] = defaultdict(list)
    qp_results: list[QPResult] = []
    carried = folded = 0
    for j, (t, qj, px) in enumerate(frames):
        if j < start:
            replay.step(t, qj, px)
            continue
        log: dict[str, float] = defaultdict(float)
        with _timed(log, qp_results):
            out = replay.step(t, qj, px)
        if not np.allclose(out.qdot, commands[j - start], rtol=0.0, atol=REPLAY_ATOL):
            raise RuntimeError(f"bench replay diverged from the run at tick {j} (t = {t:.3f} s)")
        for s in STAGES:
            per_stage[s].append(log[s])
        carried += out.info.get("refitted") is False
        folded += out.info.get("folded") is True

    alone = make_servo()
    alone_steps: list[float] = []
    alone_from = len(pink_alone.updates) if pink_alone is not None else 0
    for j, (t, qj, px) in enumerate(frames):
        if j < start:
            alone.step(t, qj, px)
            continue
        _idle(idle_s)
        t0 = time.perf_counter()
        alone.step(t, qj, px)
        alone_steps.append(time.perf_counter() - t0)
        if pink_alone is not None and (len(alone_steps) % PINK_BLOCK == 0
                                       or len(alone_steps) == len(steps)):
            done = len(pink_alone.updates) - alone_from
            _pink_block(pink_alone, frames[start + done:j + 1], idle_s=idle_s)

    details: Counter[str] = Counter(r.detail for r in qp_results)
    failed = sum(r.status is QPStatus.FAILED for r in qp_results)
    stats = {"step": _stats(steps), "step_alone": _stats(alone_steps)} \
        | {s: _stats(per_stage[s]) for s in STAGES}
    return BenchResult(case, len(steps), stats, failed, dict(details), carried, start * servo.dt,
                       None if pink is None else pink.result(pink_from), goal_held, folded,
                       None if pink_alone is None else pink_alone.result(alone_from))


def _pink_block(ref: PinkReference, frames: Sequence[tuple[float, Any, Any]],
                shadow: Any = None, idle_s: float = 0.0) -> None:
    """One timed tick of ``ref`` per frame ``(t, q, pixels)`` of the steps timed since its last
    block: each after ``shadow`` (a world) simulated that frame for a camera of its own (the
    ``loop`` condition), else back to back (``alone``); each after ``idle_s`` [s] of sleep."""
    for t, q, _ in frames:
        if shadow is not None:
            shadow.observe(t, q)
        _idle(idle_s)
        ref.tick()


def _idle(seconds: float) -> None:
    """Sleep ``seconds`` [s] (none for 0), as a loop waiting for its camera's next frame."""
    if seconds > 0.0:
        time.sleep(seconds)


# --------------------------------------------------------------------------- pink reference
def _import_pink() -> Any:
    try:
        import pink
    except ImportError:
        raise PinkUnavailableError(
            f"pink reference skipped: pin-pink is not installed ({INSTALL_HINT})") from None
    return pink


class PinkReference:
    """pink's differential IK on our model, one timed tick at a time: the reference for one QP
    step (see :func:`pink_reference` for what a tick does).

    :func:`run_case` times its ticks in blocks between blocks of the servo's timed steps, so
    that both are timed under the same machine load: on a shared machine, timing them minutes
    apart moved the ratio by more than the targets' margins.

    Args:
        robot: configured robot name.
        solver: a backend installed in qpsolvers (``osqp``, ``daqp``, ``proxqp``...).
        dt: tick period [s].
        offset_m: target's distance from the home camera position [m].
        offset_deg: target's rotation from the home camera orientation [deg].
        orbit_rate: turning rate of the offset's direction [rad/s].
        condition: how the caller times its ticks (:data:`CONDITIONS`), a label for its results.

    Attributes:
        updates, solves: durations [s] of ``configuration.update`` and ``pink.solve_ik`` of
            each recorded tick.
        failed: whether ``solve_ik`` failed (raised or gave a non-finite velocity), per
            recorded tick.

    Raises:
        PinkUnavailableError: pin-pink is not installed (the message says how to install it).
        ValueError: a backend that qpsolvers does not have.
    """

    def __init__(self, robot: str = "panda", solver: str = "osqp", *, dt: float = DT,
                 offset_m: float = 0.10, offset_deg: float = 5.0, orbit_rate: float = 1.0,
                 condition: str = "loop") -> None:
        pink = _import_pink()
        from pink.tasks import FrameTask

        if solver not in qpsolvers.available_solvers:
            raise ValueError(f"QP solver {solver!r} is not available in qpsolvers; "
                             f"installed: {', '.join(sorted(qpsolvers.available_solvers))}")
        if condition not in CONDITIONS:
            raise ValueError(f"unknown condition {condition!r}; known: {', '.join(CONDITIONS)}")
        self.robot, self.solver, self.dt, self.condition = robot, solver, dt, condition
        self._pink = pink
        arm = Arm.from_robot(robot)
        self._model = arm.model
        self._q = arm.q_home.copy()
        self._configuration = pink.Configuration(self._model, arm.data, self._q)
        self._task = FrameTask(CAMERA_FRAME, position_cost=1.0, orientation_cost=1.0)
        self._home = pin.SE3(self._configuration.get_transform_frame_to_world(CAMERA_FRAME))
        self._angle = math.radians(offset_deg)
        self._offset_m, self._orbit_rate = offset_m, orbit_rate
        self._i = 0
        self.updates: list[float] = []
        self.solves: list[float] = []
        self.failed: list[bool] = []

    @property
    def q(self) -> np.ndarray:
        """The reference arm's joint positions now [rad] (a copy)."""
        return self._q.copy()

    def _target(self, t: float) -> pin.SE3:
        c, s = math.cos(self._orbit_rate * t), math.sin(self._orbit_rate * t)
        axis = np.array([c, s, 1.0]) / math.sqrt(2.0)
        return self._home * pin.SE3(pin.exp3(self._angle * axis), self._offset_m * np.array([c, s, 0.0]))

    def tick(self, record: bool = True) -> None:
        """One tick: ``configuration.update(q)`` and ``pink.solve_ik`` timed (appended to
        :attr:`updates` and :attr:`solves` [s] when ``record``), then ``q`` integrated and
        held within the position limits."""
        self._task.set_target(self._target(self._i * self.dt))
        self._i += 1
        with warnings.catch_warnings():
            with contextlib.suppress(AttributeError):  # qpsolvers < 4.5 has no such category
                warnings.filterwarnings("ignore", category=qpsolvers.warnings.SparseConversionWarning)
            warnings.filterwarnings("ignore", message=r"Converted matrix .* to scipy\.sparse")
            # osqp >= 1 on qpsolvers' call without raise_error: noise, not a measurement
            warnings.filterwarnings("ignore", message="The default value of raise_error",
                                    category=PendingDeprecationWarning)
            t0 = time.perf_counter()
            self._configuration.update(self._q)
            t1 = time.perf_counter()
            try:
                v = self._pink.solve_ik(self._configuration, [self._task], self.dt,
                                        solver=self.solver)
                ok = bool(np.all(np.isfinite(v)))
            except Exception:  # pink's NoSolutionFound (AssertionError before pink 3.2)
                ok = False
            t2 = time.perf_counter()
        if record:
            self.updates.append(t1 - t0)
            self.solves.append(t2 - t1)
            self.failed.append(not ok)
        if ok:
            q = pin.integrate(self._model, self._q, v * self.dt)
            # OSQP's and ProxQP's tolerances (1e-3 by qpsolvers' defaults) let a joint end up
            # 2e-9 beyond its limit; pink then raises NotWithinConfigurationLimits on every
            # later tick, which the first version timed as 0.02 ms "steps". A real arm stops
            # at its limit: so does this one.
            self._q = np.clip(q, self._model.lowerPositionLimit, self._model.upperPositionLimit)

    def keep(self, n: int) -> None:
        """Forget the records of every tick after the first ``n``."""
        del self.updates[n:], self.solves[n:], self.failed[n:]

    def result(self, since: int = 0) -> PinkResult:
        """Statistics of the recorded ticks from index ``since`` on."""
        updates, solves = self.updates[since:], self.solves[since:]
        if not updates:
            raise ValueError("no pink tick recorded")
        self._configuration.update(self._q)
        error = float(np.linalg.norm(self._task.compute_error(self._configuration)))
        steps = [a + b for a, b in zip(updates, solves, strict=True)]
        stats = {"step": _stats(steps), "update": _stats(updates), "solve_ik": _stats(solves)}
        return PinkResult(self.robot, self.solver, len(updates), stats, sum(self.failed[since:]),
                          error, str(getattr(self._pink, "__version__", "?")), self.condition)


def pink_reference(robot: str = "panda", solver: str = "osqp", ticks: int = 300, *,
                   warmup: int = 60, dt: float = DT, offset_m: float = 0.10,
                   offset_deg: float = 5.0, orbit_rate: float = 1.0) -> PinkResult:
    """Time pink's differential IK on our model on its own: the reference for one QP step.

    A ``pink.Configuration`` on exactly the reduced model of ``Arm.from_robot(robot)`` (locked
    joints removed, our camera frame added), one ``FrameTask`` on that camera frame
    (:data:`~armservo.arm.CAMERA_FRAME`, unit position and orientation costs, pink's default
    gain), pink's default limits (configuration limits and the URDF's velocity limits) and
    damping. The target sits ``offset_m`` and ``offset_deg`` away from the home camera pose, the
    direction of the offset turning about the camera's optical axis at ``orbit_rate`` so the
    task never converges to a trivial zero-error QP (``orbit_rate=0`` holds the target still).

    Each tick times ``configuration.update(q)`` (forward kinematics and Jacobians, like our
    kinematics stage) plus ``pink.solve_ik(configuration, [task], dt, solver=solver)`` with the
    backend's qpsolvers defaults (OSQP: eps_abs = eps_rel = 1e-3, where our workspace uses 1e-8),
    then integrates ``q`` (untimed).

    pink hands qpsolvers a dense problem: for OSQP, qpsolvers converts it to sparse matrices and
    sets up a new OSQP workspace on every call (no warm start). That is pink's real per-tick
    cost, so it is measured as is; only the SparseConversionWarning it raises each call is
    silenced. Our OSQP path keeps one workspace and updates it.

    Args:
        robot, solver, dt, offset_m, offset_deg, orbit_rate: see :class:`PinkReference`.
        ticks: timed ticks, after ``warmup`` untimed ones.

    Raises:
        PinkUnavailableError: pin-pink is not installed (the message says how to install it).
        ValueError: a backend that qpsolvers does not have, or no tick to time.
    """
    if ticks < 1 or warmup < 0:
        raise ValueError("ticks must be >= 1 and warmup >= 0")
    ref = PinkReference(robot, solver, dt=dt, offset_m=offset_m, offset_deg=offset_deg,
                        orbit_rate=orbit_rate)
    for i in range(warmup + ticks):
        ref.tick(record=i >= warmup)
    return ref.result()


def compare_to_pink(results: Sequence[BenchResult], pink: Sequence[PinkResult]) -> list[Comparison]:
    """Each case against the pink references timed between its own steps (``BenchResult.pink``
    and ``pink_alone``), else those of its robot, backend and condition in ``pink`` (cases
    without one in the loop are left out; alone, the ratio is then None)."""
    ref = {(p.robot, p.solver, p.condition): p for p in pink}

    def ratio(ours: float, theirs: float) -> float:
        return ours / theirs if theirs > 0 else math.inf

    out = []
    for r in results:
        key = (r.case.robot, r.case.solver)
        p = r.pink if r.pink is not None else ref.get((*key, "loop"))
        if p is None:
            continue
        ours, theirs = r.stats["step"][0], p.stats["step"][0]
        ratio_loop = ratio(ours, theirs)
        a = r.pink_alone if r.pink_alone is not None else ref.get((*key, "alone"))
        alone = r.stats.get("step_alone")
        ours_a, theirs_a = (alone[0], a.stats["step"][0]) if a is not None and alone else (None, None)
        ratio_a = None if ours_a is None or theirs_a is None else ratio(ours_a, theirs_a)
        # the targets are the full trace step's; the classic law's is only the floor
        target = TARGETS.get(r.case.solver) if r.case.traces else None
        passed = None if target is None else ratio_loop <= target \
            and (ratio_a is None or ratio_a <= target)
        out.append(Comparison(r.case, ours, theirs, ratio_loop, target, passed, ours_a, theirs_a,
                              ratio_a))
    return out


# --------------------------------------------------------------------------- report
def _markdown(head: Sequence[str], rows: Sequence[Sequence[str]], right: int) -> str:
    """A markdown table padded to aligned columns; columns from ``right`` on are numbers."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.rjust(w) if i >= right else c.ljust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths, strict=True))) + " |"

    sep = "|" + "|".join(("-" * (w + 1) + ":") if i >= right else ("-" * (w + 2))
                         for i, w in enumerate(widths)) + "|"
    return "\n".join([line(head), sep, *(line(r) for r in rows)])


def format_table(results: Sequence[BenchResult]) -> str:
    """Markdown table, one row per case: the step's median / p90 / p99 and each stage's mean
    per tick [ms]."""
    head = ["robot", "law", "markers", "window [rev]", "solver", "regime", "carry", "step median",
            "p90", "p99", "mean", "alone", *STAGES, "carried", "folded", "QP backend", "QP failed"]
    rows = []
    for r in results:
        c = r.case
        m, p90, p99, mean = r.stats["step"]
        window = f"{c.window_revolutions:g}" if c.traces else "-"
        carry = ("yes" if c.carry else "no") if c.traces else "-"
        rows.append([c.robot, c.law, str(c.markers), window, c.solver,
                     c.regime if r.held else f"{c.regime}, not held", carry,
                     f"{m:.2f}", f"{p90:.2f}", f"{p99:.2f}", f"{mean:.2f}",
                     f"{r.stats['step_alone'][0]:.2f}" if "step_alone" in r.stats else "-",
                     *(f"{r.stats[s][3]:.3f}" for s in STAGES), f"{r.carried}/{r.ticks}",
                     f"{r.folded}/{r.ticks}",
                     f"{r.qp_backend}/{sum(r.qp_detail.values())}",
                     f"{r.qp_failed}/{sum(r.qp_detail.values())}"])
    return ("Servo step [ms]: median / p90 / p99 / mean of the full step as it runs (each "
            "step after the world simulated its frame); alone: its median on a replay of the "
            "same frames, back to back; stage columns are means per tick (the ω search and "
            "the refits run every few ticks when the fit is carried: amortised; "
            "carried_frame: the one compiled call of a frame for the carried fit, its push, "
            "carry or fold; fold: folds outside it); regime: "
            "approach (timed from the first tick the servo acts until the view is held: the "
            "arm converging) or goal (timed once the "
            "desired view is held); carried: ticks whose fit was carried, not refitted, out "
            "of the ticks timed; folded: those of them with the frames since folded into the "
            "carried orbits; QP backend: solves with active bounds, sent to "
            "the backend (the others are the unconstrained minimiser, within the bounds); "
            "QP failed: solves whose result the QP guard rejected (the arm then "
            "decelerates); \"not held\": timed after the goal regime's wait without the "
            "desired view held; window and carry \"-\": the law keeps no traces.\n"
            + _markdown(head, rows, right=7))


def format_pink_table(pink: Sequence[PinkResult]) -> str:
    """Markdown table of the pink references [ms]."""
    head = ["robot", "solver", "timed", "step median", "p90", "p99", "update", "solve_ik",
            "failed ticks"]
    rows = []
    for p in pink:
        m, p90, p99, _ = p.stats["step"]
        rows.append([p.robot, p.solver, p.condition, f"{m:.3f}", f"{p90:.3f}", f"{p99:.3f}",
                     f"{p.stats['update'][3]:.3f}", f"{p.stats['solve_ik'][3]:.3f}",
                     f"{p.failures}/{p.ticks}"])
    version = pink[0].pink_version if pink else "?"
    return (f"pink {version} reference [ms]: configuration.update + pink.solve_ik, one FrameTask "
            "on the camera frame, default limits (update and solve_ik columns are means; the "
            "ticks interleaved with every case of the robot and backend, pooled; timed: loop, "
            "each tick after a simulated camera frame, or alone, back to back).\n"
            + _markdown(head, rows, right=3))


def format_comparison(comparisons: Sequence[Comparison], idle_s: float = 0.0) -> str:
    """The "vs pink" section: ratio of medians per case, its target and PASS / MISS (``idle_s``
    [s]: the sleep before each tick, said in the heading)."""
    head = ["robot", "law", "markers", "window [rev]", "solver", "regime", "ours", "pink",
            "ratio", "ours alone", "pink alone", "ratio alone", "target", "result"]

    def cell(v: float | None, digits: int) -> str:
        return "-" if v is None else f"{v:.{digits}f}"

    rows = []
    for c in comparisons:
        k = c.case
        target = "report only" if c.target is None else f"<= {c.target:g}"
        result = "-" if c.passed is None else ("PASS" if c.passed else "MISS")
        rows.append([k.robot, k.law, str(k.markers), f"{k.window_revolutions:g}" if k.traces else "-",
                     k.solver, k.regime, f"{c.ours_ms:.2f}", f"{c.pink_ms:.3f}", f"{c.ratio:.2f}",
                     cell(c.ours_alone_ms, 2), cell(c.pink_alone_ms, 3), cell(c.ratio_alone, 2),
                     target, result])
    alone = (f"without one; every tick of both after {idle_s * 1e3:g} ms of sleep" if idle_s > 0
             else "back to back")
    return ("vs pink [ms]: our full-step median / pink's step median (same robot, same backend; "
            "pink timed in blocks between blocks of the case's steps, under the same "
            "condition: ours, pink and ratio each after a simulated camera frame, the alone "
            f"columns {alone}; PASS: both ratios within the target, which holds the "
            "steps of the laws that keep traces; the classic law's is the floor)\n"
            + _markdown(head, rows, right=6))


def format_report(report: BenchReport) -> str:
    """Our table, then (when pink ran) the pink table and the "vs pink" section."""
    parts = [format_table(report.results)]
    if report.pink:
        parts += [format_pink_table(report.pink),
                  format_comparison(report.comparisons, report.idle_s)]
    return "\n\n".join(parts)


def prepare_json(path: str | Path) -> Path:
    """``path`` as a JSON file that can be written: its folders made, the file touched (so
    that a bad path fails before the benchmark, not after it).

    Raises:
        ValueError: ``path`` is a folder.
        OSError: it cannot be written.
    """
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{p} is a folder; give a file name for the JSON")
    p.parent.mkdir(parents=True, exist_ok=True)
    p.touch()
    return p


def run_bench(cases: Sequence[BenchCase], ticks: int = 300, json_path: Path | None = None,
              progress: Callable[[BenchResult], None] | None = None, *, pink: bool = True,
              pink_progress: Callable[[PinkResult], None] | None = None,
              skipped: Sequence[str] = (), pink_warmup: int = 60, idle_s: float = 0.0
              ) -> BenchReport:
    """Run every case, with (``pink=True``) the pink references of its robot and backend timed
    in blocks between its steps, in the loop and alone (see :func:`run_case`).

    Each pair of references (one per robot and backend, each warmed up by ``pink_warmup``
    untimed ticks) is shared by that robot's and backend's cases; each case is compared with
    the reference ticks interleaved with its own, and the report's ``pink`` pools all of them,
    per condition.

    Args:
        cases: the cases; their backends must be installed (see :func:`split_solvers`).
        ticks: timed ticks per case (and so pink ticks per case).
        json_path: where to write :meth:`BenchReport.as_dict` as JSON, if given.
        progress, pink_progress: called after each case / for each pooled reference.
        pink: time the pink references; skipped with one message when pink is missing.
        skipped: messages about what was left out before (missing backends), kept in the report.
        pink_warmup: untimed ticks of each reference before its first case.
        idle_s: sleep [s] before each timed tick of both sides (see :func:`run_case`).

    Both sides run with one BLAS thread (:mod:`armservo._blas`), as the commands do. The
    servo's kernels are loaded first (:func:`armservo.warmup.warm_up`, 1-3 s once cached):
    without it the first case's first ticks carried the loading, 30-100 ms each.

    Raises:
        ValueError / TypeError / OSError: ``ticks``, ``pink_warmup`` or ``idle_s`` out of
            range, a case's backend not installed, or a ``json_path`` that cannot be written
            (:func:`prepare_json`; all checked before any case runs).
    """
    ticks = count(ticks, "ticks")
    pink_warmup = count(pink_warmup, "pink_warmup", minimum=0)
    idle_s = nonnegative(idle_s, "idle_s")
    if json_path is not None:
        json_path = prepare_json(json_path)
    missing = sorted({c.solver for c in cases} - set(available_solvers()))
    if missing:  # (see split_solvers)
        raise ValueError(f"QP solvers {missing} are not installed; installed: "
                         f"{', '.join(available_solvers())}")
    notes = list(skipped)
    warm_up()
    references: dict[tuple[str, str], tuple[PinkReference, PinkReference]] = {}
    if pink:
        try:
            _import_pink()
        except PinkUnavailableError as exc:
            notes.append(str(exc))
            pink = False
    with single_threaded_blas():
        results = []
        for case in cases:
            loop = alone = None
            if pink:
                if (case.robot, case.solver) not in references:
                    new = (PinkReference(case.robot, case.solver, condition="loop"),
                           PinkReference(case.robot, case.solver, condition="alone"))
                    for ref in new:
                        for _ in range(pink_warmup):
                            ref.tick(record=False)
                    references[case.robot, case.solver] = new
                loop, alone = references[case.robot, case.solver]
            res = run_case(case, ticks, pink=loop, pink_alone=alone, idle_s=idle_s)
            results.append(res)
            if progress is not None:
                progress(res)
    refs = [r.result() for pair in references.values() for r in pair if r.updates]
    if pink_progress is not None:
        for p in refs:
            pink_progress(p)
    report = BenchReport(ticks, results, refs, compare_to_pink(results, refs), notes, idle_s)
    if json_path is not None:
        json_path.write_text(json.dumps(json_safe(report.as_dict()), indent=2))
    return report
