"""Command-line interface: ``armservo <command>``.

Commands: ``robots`` (list the configured robots), ``run`` (one headless closed-loop run and its
metrics), ``demo`` (the closed loop live in meshcat, see :mod:`armservo.demo`), ``compare`` (the
laws side by side, see :mod:`armservo.compare`), ``bench`` (the step's latency against pink,
:mod:`armservo.bench`), ``sweep`` (the Monte-Carlo sweep, :mod:`armservo.sweep`), ``warm-up``
(compile the kernels). Bad options print one clear line and exit with status 2; Ctrl-C exits
with status 130.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armservo._blas import single_threaded_blas
from armservo.compare import AXES
from armservo.laws import LAWS
from armservo.robots import RobotConfigError, available_robots, check_robot_name, load_robot_config
from armservo.servo import ServoOutput


class UsageError(Exception):
    """A bad option value: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad option on one line (no usage dump), exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _cmd_robots(args: argparse.Namespace) -> int:
    status = 0
    for name in available_robots():
        try:
            cfg = load_robot_config(name)
        except ValueError as exc:  # (one broken file: the others are still listed)
            print(f"armservo robots: {exc}", file=sys.stderr)
            status = 1
            continue
        print(f"{name:8s} {cfg.description}")
    return status


#: The longest simulated time a command takes [s]: a day, 2.6 million frames at 30 fps.
MAX_DURATION_S = 86400.0
#: The shortest: one frame at the commands' 30 fps [s].
MIN_DURATION_S = 1.0 / 30.0


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def nonnegative_arg(text: str) -> float:
    """argparse ``type``: a finite number >= 0 (for scripts' options too)."""
    v = _number(text)
    if not math.isfinite(v) or v < 0:
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return v


def _positive(text: str) -> float:
    v = _number(text)
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return v


def duration_arg(text: str) -> float:
    """argparse ``type``: a simulated time [s] from one frame to a day."""
    v = _number(text)
    if not MIN_DURATION_S <= v <= MAX_DURATION_S:  # (NaN fails)
        raise argparse.ArgumentTypeError(
            f"must be a simulated time from one frame ({MIN_DURATION_S:.3f} s) to a day "
            f"({MAX_DURATION_S:g} s), got {text}")
    return v


def seed_arg(text: str) -> int:
    """argparse ``type``: a seed, an integer >= 0."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text}")
    return v


def _cmd_run(args: argparse.Namespace) -> int:
    from armservo.demo import DemoConfig, build_scenario
    from armservo.metrics import evaluate
    from armservo.simulation import simulate

    # (the demo's scenario and its checks, headless)
    scenario = build_scenario(DemoConfig(robot=args.robot, axis=args.axis, rate=args.rate,
                                         standoff=args.standoff, seed=args.seed))
    servo = scenario.servo(law=args.law, mode=args.mode)
    world = scenario.world(noise_px=args.noise, seed=args.seed)
    d, a = scenario.start_offset
    print(f"{args.robot}: law {args.law} ({args.mode}), satellite spinning at {args.rate} rad/s "
          f"about the desired camera's {args.axis} axis, "
          f"start {d * 100:.1f} cm / {a:.1f} deg from the desired pose")
    every = max(1, round(1.0 / servo.dt))

    def progress(i: int, out: ServoOutput, q: np.ndarray) -> None:
        if i % every == 0:
            print(f"  t={out.t:6.2f} s  image error {out.image_error_px:8.2f} px  "
                  f"status {out.status.value:12s} law {out.law_status.value}", flush=True)

    log = simulate(servo, world, scenario.q_start, args.duration,
                   callback=None if args.quiet else progress)
    metrics = evaluate(log, scenario.arm, scenario.desired_pose, scenario.target)
    print(metrics.summary())
    return 0


def _law_list(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in LAWS]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown law {', '.join(map(repr, bad)) or repr(text)}; laws: {', '.join(sorted(LAWS))}")
    if len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"a law is repeated in {text!r}")
    return names


def _cmd_compare(args: argparse.Namespace) -> int:
    from armservo.compare import compare_laws, format_table

    try:
        result = compare_laws(robot=args.robot, axis=args.axis, rate=args.rate, noise=args.noise,
                              duration=args.duration, seed=args.seed, laws=args.laws,
                              mode=args.mode, out_dir=args.out)
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    print(f"{result.robot}, spin {result.rate:g} rad/s about the desired camera's {result.axis} axis, "
          f"{result.mode}, start {result.start_offset[0] * 100:.1f} cm / "
          f"{result.start_offset[1]:.1f} deg away, {result.duration:.1f} s simulated, "
          f"noise {result.noise:g} px")
    print(format_table(result))
    for path in result.files.values():
        print(f"wrote {path}")
    return 0


def _csv(kind: Callable[[str], Any]) -> Callable[[str], tuple[Any, ...]]:
    def parse(text: str) -> tuple[Any, ...]:
        try:
            items = tuple(kind(x.strip()) for x in text.split(",") if x.strip())
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if not items:
            raise argparse.ArgumentTypeError(f"empty list: {text!r}")
        return items

    return parse


def _cmd_bench(args: argparse.Namespace) -> int:
    from armservo.bench import (
        DEFAULT_SOLVERS,
        BenchCase,
        BenchResult,
        PinkResult,
        format_report,
        prepare_json,
        run_bench,
        split_solvers,
    )

    try:
        for robot in args.robots:
            check_robot_name(robot)
        solvers, skipped = split_solvers(args.solvers or DEFAULT_SOLVERS)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if any(m < 3 for m in args.markers) or not all(0 < w < math.inf for w in args.windows):
        raise UsageError("--markers must be >= 3 and --windows finite and > 0")
    if args.ticks < 1:
        raise UsageError(f"--ticks must be >= 1, got {args.ticks}")
    if not 0.0 <= args.idle < math.inf:
        raise UsageError(f"--idle must be a finite number of ms >= 0, got {args.idle:g}")
    try:  # BenchCase's own checks, before any skip note is printed
        for regime in args.regimes:
            BenchCase(regime=regime)
        for law in args.laws:
            BenchCase(law=law)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not solvers:
        raise UsageError(f"no requested QP solver is installed: {'; '.join(skipped)}")
    if args.json is not None:
        try:
            prepare_json(args.json)
        except (ValueError, OSError) as exc:
            raise UsageError(f"--json: {exc}") from None
    for note in skipped:
        print(f"armservo bench: {note}", file=sys.stderr)
    cases = [BenchCase(r, m, w, s, g, args.carry, law) for law in args.laws for r in args.robots
             for m in args.markers for w in args.windows for s in solvers for g in args.regimes]

    def progress(res: BenchResult) -> None:
        c, (med, p90, p99, _) = res.case, res.stats["step"]
        ref = "" if res.pink is None else f" (pink between them: {res.pink.stats['step'][0]:.3f} ms)"
        if res.pink_alone is not None:
            ref += (f"; alone {res.stats['step_alone'][0]:.2f} ms (pink alone "
                    f"{res.pink_alone.stats['step'][0]:.3f} ms)")
        print(f"  {c.robot} {c.markers} markers, window {c.window_revolutions:g} rev, {c.solver}, "
              f"{c.regime}: step median {med:.2f} ms, p90 {p90:.2f} ms, p99 {p99:.2f} ms{ref}",
              flush=True)

    def pink_progress(ref: PinkResult) -> None:
        med, p90, p99, _ = ref.stats["step"]
        print(f"  pink reference {ref.robot}, {ref.solver}, {ref.condition}, all its ticks: step "
              f"median {med:.3f} ms, p90 {p90:.3f} ms, p99 {p99:.3f} ms", flush=True)

    report = run_bench(cases, args.ticks, args.json, progress, pink=not args.no_pink,
                       pink_progress=pink_progress, skipped=skipped, idle_s=args.idle / 1e3)
    for note in report.skipped[len(skipped):]:
        print(f"armservo bench: {note}", file=sys.stderr)
    print()
    print(format_report(report))
    if args.json is not None:
        print(f"wrote {args.json}")
    return 0


def _cmd_warm_up(args: argparse.Namespace) -> int:
    from armservo.warmup import warm_up

    print(f"the servo's kernels are ready: {warm_up():.1f} s")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from armservo.demo import run_from_args

    return run_from_args(args)


def add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    """The scenario and servo options shared by ``run`` and ``demo``."""
    p.add_argument("--robot", default="panda", help="configured robot name (see 'armservo robots')")
    p.add_argument("--law", default="phase", choices=sorted(LAWS), help="error law (default phase)")
    p.add_argument("--mode", default="continuous", choices=("continuous", "stop_and_go"),
                   help="continuous servoing or the paper's stop-and-go")
    p.add_argument("--axis", default="z", choices=sorted(AXES),
                   help="spin axis in the desired camera frame")
    p.add_argument("--rate", type=nonnegative_arg, default=0.5, help="target spin rate [rad/s] (>= 0)")
    p.add_argument("--noise", type=nonnegative_arg, default=0.5, help="pixel noise std [px] (>= 0)")
    p.add_argument("--standoff", type=_positive, default=0.4, help="desired marker depth [m]")
    p.add_argument("--duration", type=duration_arg, default=60.0, help="simulated time [s]")
    p.add_argument("--seed", type=seed_arg, default=0, help="random seed (start offset, noise)")


def _cmd_sweep(args: argparse.Namespace) -> int:
    from armservo.sweep import (
        SATELLITE_MARKERS,
        RunRecord,
        SweepPlan,
        format_factor_tables,
        format_table,
        run_sweep,
    )

    try:
        plan = SweepPlan(robots=args.robots, axes=args.axes, rates=args.rates, noises=args.noise,
                         offsets=args.offsets, markers=args.markers, seeds=args.seeds,
                         laws=args.laws, modes=args.modes, samples=args.samples,
                         sample_seed=args.sample_seed, duration=args.duration, draw=args.draw)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(f"{len(plan.conditions())} conditions x {len(plan.laws)} laws x {len(plan.modes)} "
          f"modes = {len(plan.runs())} runs, {args.workers} workers, results in {args.out}")
    t0 = time.perf_counter()
    first: list[int] = []

    def progress(done: int, total: int, r: RunRecord) -> None:
        if not first:
            first.append(done - 1)  # runs already in the output folder
        eta = (time.perf_counter() - t0) / (done - first[0]) * (total - done)
        if not args.quiet:
            c = r.condition
            conv = r.metrics.get("convergence_time_s", math.nan)
            what = f"converged {conv:.1f} s" if r.success else r.reason
            markers = "" if c.markers == SATELLITE_MARKERS else f"{c.markers} markers "
            print(f"[{done}/{total}] {c.robot} {c.axis} {c.rate:g} rad/s {c.noise:g} px "
                  f"{c.offset} {markers}seed {c.seed} {r.law}/{r.mode}: {what} "
                  f"({r.wall_s:.1f} s wall, ETA {eta / 60:.1f} min)", flush=True)

    try:
        summary = run_sweep(plan, args.out, workers=args.workers, progress=progress,
                            plot=not args.no_plot)
    except (ValueError, OSError) as exc:
        raise UsageError(str(exc)) from None
    print(format_table(summary))
    print()
    print(format_factor_tables(summary))
    print(f"limit violations {summary.limit_violations}, non-finite commands "
          f"{summary.nonfinite_commands}, conditions without a start pose {summary.no_start}")
    for path in summary.files.values():
        print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for tests and docs)."""
    parser = _Parser(
        prog="armservo",
        description="Image-based visual servoing of an eye-in-hand arm toward a tumbling object.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    p = sub.add_parser("robots", help="list the configured robots")
    p.set_defaults(func=_cmd_robots)

    p = sub.add_parser("run", help="run one closed-loop simulation headless and print its metrics")
    add_scenario_arguments(p)
    p.add_argument("--quiet", action="store_true", help="print only the summary")
    p.set_defaults(func=_cmd_run)

    from armservo.compare import DEFAULT_LAWS, MODES

    p = sub.add_parser(
        "compare", help="run several laws on one tumbling scenario: one table and one figure",
        description="Each law on the same seeded scenario (two at a time, one process each); "
                    "prints a table of final pose error modulo spin, convergence time and the "
                    "speeds over the last revolution. --out DIR also writes comparison.png, "
                    "comparison.md and comparison.json.")
    p.add_argument("--robot", default="panda", help="configured robot name (see 'armservo robots')")
    p.add_argument("--axis", default="z", choices=list(AXES),
                   help="spin axis in the desired camera frame")
    p.add_argument("--rate", type=nonnegative_arg, default=0.5, help="spin rate [rad/s]")
    p.add_argument("--noise", type=nonnegative_arg, default=0.5, help="pixel noise std [px]")
    p.add_argument("--duration", type=duration_arg, default=None,
                   help="simulated time [s] (default eight revolutions)")
    p.add_argument("--seed", type=seed_arg, default=1, help="seed of the start pose")
    p.add_argument("--laws", type=_law_list, default=DEFAULT_LAWS,
                   help=f"comma-separated laws (default {','.join(DEFAULT_LAWS)})")
    p.add_argument("--mode", default="continuous", choices=MODES, help="servo mode")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="folder for comparison.png, comparison.md and comparison.json")
    p.set_defaults(func=_cmd_compare)

    p = sub.add_parser("bench", help="per-tick latency of the servo step, by stage, against pink",
                       description="Times VisualServo.step (phase law by default, continuous) "
                                   "after warm-up and its stages; medians, p90 and p99 in ms. In "
                                   "the same run, pink.solve_ik with one frame task on the same "
                                   "model and QP backend as the reference (pip install -e "
                                   "\".[bench]\"; "
                                   "--no-pink skips it), with the ratio of medians and its target "
                                   "per case. JSON with --json.")
    p.add_argument("--robots", type=_csv(str), default=("panda", "ur5"), help="comma-separated robots")
    p.add_argument("--markers", type=_csv(int), default=(4, 16, 64), help="comma-separated marker counts")
    p.add_argument("--laws", type=_csv(str), default=("phase",),
                   help="comma-separated error laws (default phase; classic keeps no traces: its "
                        "step is the floor of the others)")
    p.add_argument("--windows", type=_csv(float), default=(1.0,),
                   help="comma-separated trajectory windows [revolutions]")
    p.add_argument("--solvers", type=_csv(str), default=None,
                   help="comma-separated QP backends (default osqp,daqp,proxqp; those not "
                        "installed are skipped with a message)")
    p.add_argument("--regimes", type=_csv(str), default=("approach", "goal"),
                   help="comma-separated timing regimes: approach (from the first tick the servo "
                        "acts until the view is held), goal (once the desired view is held)")
    p.add_argument("--carry", action=argparse.BooleanOptionalAction, default=True,
                   help="carry the last fit between ω updates while it explains the images "
                        "(the default, TraceEstimator(carry=True)); --no-carry refits every "
                        "frame")
    p.add_argument("--ticks", type=int, default=300,
                   help="timed ticks per case and per pink reference (after warm-up)")
    p.add_argument("--no-pink", action="store_true", help="do not run the pink reference")
    p.add_argument("--idle", type=float, default=0.0, metavar="MS",
                   help="sleep this long [ms] before each timed tick, ours and pink's alike, as "
                        "a loop paced by its camera (33 at 30 fps; default 0: back to back)")
    p.add_argument("--json", type=Path, default=None, help="write the results to this JSON file")
    p.set_defaults(func=_cmd_bench)

    import armservo.sweep as sw
    p = sub.add_parser(
        "sweep", help="Monte-Carlo sweep of every law and mode: success rates, convergence times",
        description="Runs every law in every mode on conditions drawn from robots x spin axes x "
                    "rates x noise x start offsets x marker counts x seeds, in a pool of worker "
                    "processes. Each finished run is appended to OUT/runs.jsonl; running the same "
                    "command again resumes (runs already there are kept). Writes OUT/summary.md, "
                    "OUT/summary.json and OUT/sweep.png.")
    p.add_argument("--robots", type=_csv(str), default=sw.DEFAULT_ROBOTS, help="comma-separated robots")
    p.add_argument("--axes", type=_csv(str), default=sw.DEFAULT_AXES,
                   help=f"comma-separated spin axes ({', '.join(AXES)})")
    p.add_argument("--rates", type=_csv(float), default=sw.DEFAULT_RATES,
                   help="comma-separated spin rates [rad/s], in [0, 2]")
    p.add_argument("--noise", type=_csv(float), default=sw.DEFAULT_NOISES,
                   help="comma-separated pixel noise std [px], in [0, 2]")
    p.add_argument("--offsets", type=_csv(str), default=sw.DEFAULT_OFFSETS,
                   help=f"comma-separated start offset classes ({', '.join(sw.OFFSETS)})")
    p.add_argument("--markers", type=_csv(int), default=sw.DEFAULT_MARKERS,
                   help=f"comma-separated marker counts: {sw.SATELLITE_MARKERS} (default) the "
                        "satellite mock-up's own square, any other count in "
                        f"{sw.MARKERS_RANGE[0]}-{sw.MARKERS_RANGE[1]} a grid of that many on "
                        "its front face")
    p.add_argument("--seeds", type=int, default=sw.DEFAULT_SEEDS,
                   help="seeds per grid point: start poses and noise draws (default "
                        f"{sw.DEFAULT_SEEDS}: with --samples, nearly every condition has its own "
                        "start)")
    p.add_argument("--laws", type=_law_list, default=DEFAULT_LAWS, help="comma-separated laws")
    p.add_argument("--modes", type=_csv(str), default=MODES, help="comma-separated modes")
    p.add_argument("--samples", type=int, default=None,
                   help="draw this many conditions at random from the grid (default: all)")
    p.add_argument("--sample-seed", type=int, default=0, help="seed of that draw")
    p.add_argument("--draw", choices=sw.DRAWS, default="balanced",
                   help="balanced (default): each value of each factor in as many of the drawn "
                        "conditions as the others; random: a plain draw (that of earlier "
                        "versions)")
    p.add_argument("--duration", type=duration_arg, default=None,
                   help="simulated time per run [s] (default 5 revolutions, 30-180 s)")
    p.add_argument("--workers", type=int, default=2, help="worker processes")
    p.add_argument("--out", metavar="DIR", type=Path, default=Path("sweep-out"),
                   help="output folder (default ./sweep-out)")
    p.add_argument("--no-plot", action="store_true", help="do not write sweep.png")
    p.add_argument("--quiet", action="store_true", help="no line per run")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser(
        "warm-up", help="compile the servo's kernels before a real-time loop",
        description="Step short simulated episodes (every law, both modes, lost markers, a still "
                    "target) so that every compiled kernel of the servo's step is compiled, or "
                    "loaded from numba's cache: about 40 s the first time after an install, 1-3 s "
                    "after. Run it once before driving a real arm: a kernel compiled inside the "
                    "loop holds the last command meanwhile.")
    p.set_defaults(func=_cmd_warm_up)

    from armservo.demo import add_arguments as _demo_arguments

    p = sub.add_parser(
        "demo", help="servo toward the spinning satellite live in the browser (meshcat)",
        description="Run the closed loop live in meshcat: prints the viewer's URL, one progress "
                    "line per simulated second and a final summary (metrics, control-step timing). "
                    "Ctrl-C stops it cleanly (exit status 130).")
    _demo_arguments(p)
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armservo`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with single_threaded_blas():
            return int(args.func(args))
    except (UsageError, RobotConfigError) as exc:  # (a robot file, wherever it was read)
        print(f"armservo: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("armservo: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
