"""`armservo bench`: the stage breakdown and the pink reference are measured and reported (no
timing assertions: speed claims come from the bench itself)."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest
import qpsolvers

import armservo.bench as bench_mod
from armservo import Arm, cli
from armservo.bench import (
    PINK_KEYS,
    STAGES,
    TARGETS,
    BenchCase,
    BenchReport,
    BenchResult,
    PinkResult,
    PinkUnavailableError,
    compare_to_pink,
    format_comparison,
    format_report,
    format_table,
    pink_reference,
    run_bench,
    run_case,
    split_solvers,
)
from armservo.qp import INTERIOR
from armservo.scenario import make_scenario
from armservo.servo import ServoStatus
from armservo.target import grid_target


def _no_pink(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``import pink`` fail as if pin-pink were not installed."""
    monkeypatch.setitem(sys.modules, "pink", None)
    monkeypatch.setitem(sys.modules, "pink.tasks", None)


def _fake_case(case: BenchCase, ticks: int = 300, rate: float = 1.0,
               pink: bench_mod.PinkReference | None = None,
               pink_alone: bench_mod.PinkReference | None = None, idle_s: float = 0.0
               ) -> BenchResult:
    """Stand-in for :func:`run_case` where only the reporting is under test (no servo run)."""
    s = (1.0, 1.5, 2.0, 1.1)
    return BenchResult(case, ticks, {"step": s, "step_alone": (0.8, 1.2, 1.6, 0.9)}
                       | {k: (0.1, 0.1, 0.1, 0.1) for k in STAGES}, 0, {"solved": ticks})


@pytest.fixture
def fake_cases(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(bench_mod, "run_case", _fake_case)


def test_run_case_reports_every_stage() -> None:
    res = run_case(BenchCase("panda", markers=5), ticks=20)
    assert res.ticks == 20 and set(res.stats) == {"step", "step_alone", *STAGES}
    for med, p90, p99, mean in res.stats.values():
        assert 0.0 <= med <= p90 <= p99 and mean >= 0.0
    # the stages happen inside the step (timed on the replay, with the wrappers' overhead and
    # another pass's noise: a generous bound, which a stage counted twice would still break)
    assert sum(res.stats[s][3] for s in STAGES) <= res.stats["step"][3] * 2.0
    assert res.stats["qp_solve"][3] > 0 and res.stats["trajectory_fit"][3] > 0
    # at most one QP per tick, each counted
    assert 0 < sum(res.qp_detail.values()) <= 20 and 0 <= res.qp_failed <= sum(res.qp_detail.values())
    table = format_table([res])
    assert "| panda | phase | 5 " in table.replace("  ", " ").replace("  ", " ")
    assert "step median" in table and "QP failed" in table and "| alone |" in table


def test_the_approach_is_timed_from_the_first_tick_that_acts() -> None:
    """The first tick that acts on trusted traces (a refit, milliseconds) is the approach's
    first timed tick: the timing used to start one tick later. The same servo stepped on its
    own acts first at the tick the case starts at."""
    case = BenchCase("panda", markers=4, regime="approach")
    res = run_case(case, ticks=5)
    sc = make_scenario("panda", target=grid_target(4), rate=1.0, standoff=0.4, seed=1,
                       offset_m=(0.15, 0.25), offset_deg=(20, 45))
    servo = sc.servo(law="phase", solver="osqp", window_revolutions=1.0, carry=True)
    world, q, i = sc.world(noise_px=0.5, seed=0), sc.q_start.copy(), 0
    while True:
        out = servo.step(i * servo.dt, q, world.observe(i * servo.dt, q))
        if out.status in (ServoStatus.OK, ServoStatus.STILL_TARGET):
            break
        q, i = sc.arm.integrate(q, out.qdot, servo.dt), i + 1
    assert res.start_s == pytest.approx(i * servo.dt)


def test_pink_times_as_many_ticks_as_an_approach_keeps() -> None:
    """An approach ends before its held second, which is stepped but not timed: pink's blocks,
    which ran through that second too, keep as many ticks as ours (100 against 80 before)."""
    pytest.importorskip("pink")
    report = run_bench([BenchCase("panda", markers=4, regime="approach")], ticks=300,
                       pink_warmup=3)
    [res] = report.results
    assert res.ticks < 300 and res.pink is not None and res.pink_alone is not None
    assert res.pink.ticks == res.pink_alone.ticks == res.ticks


def test_stages_come_from_a_replay_that_must_match_the_run(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """The step is timed unwrapped in the run, the stages on a replay of its frames; a replay
    whose commands differ from the run's (here: a second servo with another gain) is an
    error, never a silent mix of two runs."""
    from armservo.scenario import Scenario

    built: list[int] = []
    original = Scenario.servo

    def servo(self: Scenario, **kw: object) -> object:
        built.append(1)
        if len(built) == 2:
            kw["gain"] = 2.0
        return original(self, **kw)

    monkeypatch.setattr(Scenario, "servo", servo)
    with pytest.raises(RuntimeError, match="bench replay diverged from the run at tick"):
        run_case(BenchCase("panda", markers=4), ticks=5)
    assert len(built) == 2


def test_goal_regime_times_the_arm_holding_the_desired_view() -> None:
    """The approach regime times the arm converging: from the first tick the servo acts (the
    traces trusted after 0.75 rev at 1 rad/s) until the view is held, that last second
    excluded. The goal regime starts once the image error stayed under GOAL_PX for a second,
    1.5 rev in at the earliest; there the camera barely moves and the fit is carried on most
    ticks (refitted on the ω updates, one frame in six)."""
    approach = run_case(BenchCase("panda", markers=4, carry=False), ticks=30)
    whole = run_case(BenchCase("panda", markers=4), ticks=1000)
    goal = run_case(BenchCase("panda", markers=4, regime="goal"), ticks=30)
    assert 0.75 * 2 * math.pi < approach.start_s < 0.8 * 2 * math.pi and approach.ticks == 30
    # the approach ends at the goal, well before its budget of ticks
    assert whole.start_s == approach.start_s and 30 < whole.ticks < 300
    assert whole.start_s + whole.ticks * bench_mod.DT + 1.0 <= goal.start_s + 1e-9
    assert 1.5 * 2 * math.pi <= goal.start_s < approach.start_s + bench_mod.GOAL_WAIT_S
    assert 20 <= goal.carried <= 26
    assert "| goal " in format_table([goal]) and approach.carried == 0  # carry=False: refit
    # converging, the camera moves too fast to carry the fit as it is: the frames since are
    # folded into it on most ticks (the ω updates, one frame in six, refit)
    assert whole.ticks / 2 < whole.folded <= whole.carried and approach.folded == 0
    assert whole.as_dict()["folded"] == whole.folded and "| folded |" in format_table([whole])
    # holding the view, no bound is active: every QP is the unconstrained minimiser
    assert goal.qp_detail == {INTERIOR: 30} and goal.qp_backend == 0
    assert goal.as_dict()["qp_backend"] == 0 and "QP backend" in format_table([goal])
    with pytest.raises(ValueError, match="unknown regime 'cruise'"):
        BenchCase(regime="cruise")


def test_classic_law_is_the_floor_without_traces() -> None:
    """The classic law keeps no traces: by default it servoes a still target from a near start
    (it loses a spinning one, and would time steps that hold still), solves a QP every tick,
    reaches and holds the desired view on both robots, and has no target of its own (only the
    floor of the others)."""
    assert not BenchCase(law="classic").traces and BenchCase(law="paper").traces
    for robot in ("panda", "ur5"):  # (from the far start, uncapped, it lost the UR5's markers)
        floor = BenchCase(robot, markers=4, solver="daqp", regime="goal", law="classic")
        res = run_case(floor, ticks=20)
        assert res.held and sum(res.qp_detail.values()) == 20 and res.qp_failed == 0
    assert res.carried == 0 and res.stats["trajectory_fit"][3] == 0.0
    row = next(line for line in format_table([res]).splitlines() if line.startswith("| ur5 "))
    cells = [c.strip() for c in row.split("|")]
    assert cells[2] == "classic" and cells[4] == "-" and cells[6] == "goal" and cells[7] == "-"
    [cmp] = compare_to_pink([res], [dataclasses.replace(_fake_pink("daqp", 0.1), robot="ur5")])
    assert cmp.target is None and cmp.passed is None and "report only" in format_comparison([cmp])
    with pytest.raises(ValueError, match="unknown law 'nope'; known laws: classic, on_ellipse"):
        BenchCase(law="nope")


def test_goal_never_held_is_timed_anyway_and_said() -> None:
    """A law that never holds the view (classic on a spinning target) is timed after the goal
    regime's wait, and the table says so."""
    res = run_case(BenchCase("panda", markers=4, regime="goal", law="classic"), ticks=5, rate=1.0)
    assert not res.held and res.as_dict()["held"] is False
    assert res.start_s == pytest.approx(1.5 * 2 * math.pi + bench_mod.GOAL_WAIT_S, abs=0.05)
    assert "| goal, not held " in format_table([res])


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_pink_reference_reports_finite_positive_stats(solver: str) -> None:
    pytest.importorskip("pink")
    if solver not in qpsolvers.available_solvers:
        pytest.skip(f"{solver} not installed")
    ref = pink_reference("panda", solver, ticks=15, warmup=5)
    assert (ref.robot, ref.solver, ref.ticks) == ("panda", solver, 15)
    assert set(ref.stats) == set(PINK_KEYS)
    for med, p90, p99, mean in ref.stats.values():
        assert all(math.isfinite(x) and x > 0 for x in (med, p90, p99, mean))
        assert med <= p90 <= p99
    # the step is the two timed parts
    assert ref.stats["step"][3] == pytest.approx(ref.stats["update"][3] + ref.stats["solve_ik"][3])
    assert ref.failures == 0 and math.isfinite(ref.final_error)
    d = ref.as_dict()
    assert set(d["stats_ms"]) == set(PINK_KEYS) and d["pink_version"] != "?"
    json.dumps(d)


def test_pink_is_timed_between_the_steps_of_each_case() -> None:
    """Each case is compared with the pink ticks timed between its own steps (the same machine
    load), in each condition: in the loop (each after a simulated camera frame) and alone
    (back to back, against a replay of ours); the report's references pool every tick of that
    robot, backend and condition."""
    pytest.importorskip("pink")
    cases = [BenchCase("panda", markers=4, regime="approach"),
             BenchCase("panda", markers=5, regime="approach")]
    report = run_bench(cases, ticks=12, pink_warmup=3)
    assert [(p.robot, p.solver, p.condition, p.ticks) for p in report.pink] == [
        ("panda", "osqp", "loop", 24), ("panda", "osqp", "alone", 24)]
    for res, cmp in zip(report.results, report.comparisons, strict=True):
        assert res.pink is not None and res.pink.ticks == 12 and res.pink.condition == "loop"
        assert res.pink_alone is not None and res.pink_alone.ticks == 12
        assert cmp.pink_ms == res.pink.stats["step"][0] and cmp.case == res.case
        assert cmp.ours_alone_ms == res.stats["step_alone"][0]
        assert cmp.pink_alone_ms == res.pink_alone.stats["step"][0]
        assert cmp.ratio_alone == pytest.approx(cmp.ours_alone_ms / cmp.pink_alone_ms)
        assert res.as_dict()["pink"]["ticks"] == 12
        assert res.as_dict()["pink_alone"]["condition"] == "alone"
    # pink's simulated frames come from a camera of their own: the run's are those it has
    # without pink (the same decisions)
    alone = run_case(cases[0], ticks=12)
    assert (alone.carried, alone.folded, alone.qp_detail, alone.start_s) == (
        report.results[0].carried, report.results[0].folded, report.results[0].qp_detail,
        report.results[0].start_s)
    # the interleaved reference wins over a pooled one of the same robot and backend
    res = report.results[0]
    assert res.pink is not None
    [c] = compare_to_pink([res], [_fake_pink("osqp", 1e3)])
    assert c.pink_ms == res.pink.stats["step"][0]
    ref = bench_mod.PinkReference("panda", "osqp")
    with pytest.raises(ValueError, match="no pink tick recorded"):
        ref.result()
    with pytest.raises(ValueError, match="unknown condition 'hot'; known: loop, alone"):
        bench_mod.PinkReference("panda", "osqp", condition="hot")
    ref.tick(record=False)
    assert ref.updates == [] and ref.failed == []


def test_pink_reference_never_gets_stuck_beyond_a_limit() -> None:
    """OSQP's loose tolerance once left a Panda joint 2e-9 past its limit after ~300 ticks;
    pink then refused every later tick, timed as 0.02 ms steps. The reference stays within
    the limits and every tick solves."""
    pytest.importorskip("pink")
    ref = bench_mod.PinkReference("panda", "osqp")
    for _ in range(450):
        ref.tick()
    assert not any(ref.failed)
    arm = Arm.from_robot("panda")
    assert (ref.q >= arm.q_min).all() and (ref.q <= arm.q_max).all()


def test_pink_missing_is_a_clear_skip(monkeypatch: pytest.MonkeyPatch) -> None:
    _no_pink(monkeypatch)
    with pytest.raises(PinkUnavailableError, match=r'pip install -e "\.\[bench\]"'):
        pink_reference("panda", "osqp", ticks=2)


def _fake_pink(solver: str, step_ms: float, condition: str = "loop") -> PinkResult:
    s = (step_ms, step_ms, step_ms, step_ms)
    return PinkResult("panda", solver, 10, {k: s for k in PINK_KEYS}, 0, 0.0, "test", condition)


def test_comparison_ratio_target_and_verdict() -> None:
    res = _fake_case(BenchCase("panda", markers=4), ticks=5)
    ours = res.stats["step"][0]
    refs = [_fake_pink("osqp", ours / 0.4), _fake_pink("daqp", ours / 0.4)]
    [c] = compare_to_pink([res], refs)  # only the osqp case has a case of its own
    assert c.ratio == pytest.approx(0.4) and c.target == TARGETS["osqp"] and c.passed is True
    assert c.ratio_alone is None and c.ours_alone_ms is None  # (no reference timed alone)
    [miss] = compare_to_pink([res], [_fake_pink("osqp", ours / 3.0)])
    assert miss.passed is False
    text = format_comparison([c, miss])
    assert "vs pink" in text and "PASS" in text and "MISS" in text and "<= 0.5" in text
    assert compare_to_pink([res], []) == []
    # both conditions must be within the target: here the loop's ratio is, alone it is not
    alone = res.stats["step_alone"][0]
    [both] = compare_to_pink([res], [_fake_pink("osqp", ours / 0.4),
                                     _fake_pink("osqp", alone / 0.6, "alone")])
    assert both.ratio == pytest.approx(0.4) and both.ratio_alone == pytest.approx(0.6)
    assert both.ours_alone_ms == alone and both.passed is False
    [ok] = compare_to_pink([res], [_fake_pink("osqp", ours / 0.4),
                                   _fake_pink("osqp", alone / 0.3, "alone")])
    assert ok.passed is True and " 0.30 | <= 0.5 |   PASS |" in format_comparison([ok])


def test_backend_without_target_is_reported_only() -> None:
    res = _fake_case(BenchCase("panda", 4, 1.0, "proxqp"), ticks=3)
    [c] = compare_to_pink([res], [_fake_pink("proxqp", 1.0)])
    assert c.target is None and c.passed is None
    assert "report only" in format_comparison([c])


def test_split_solvers_skips_missing_and_rejects_unknown(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(qpsolvers, "available_solvers", ["osqp"])
    run, skipped = split_solvers(["osqp", "daqp", "osqp"])
    assert run == ["osqp"]
    assert len(skipped) == 1 and "'daqp'" in skipped[0] and "not installed" in skipped[0]
    with pytest.raises(ValueError, match="unknown QP solver 'nosuch'"):
        split_solvers(["nosuch"])


def test_cli_bench_json_has_pink_and_ratios(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("pink")
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--robots", "panda", "--markers", "4", "--solvers", "osqp",
                     "--regimes", "approach", "--ticks", "5", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert [c["case"]["solver"] for c in data["cases"]] == ["osqp"]
    assert data["cases"][0]["case"]["regime"] == "approach"
    loop, alone = data["pink"]
    assert (loop["robot"], loop["solver"], loop["condition"]) == ("panda", "osqp", "loop")
    assert alone["condition"] == "alone" and loop["stats_ms"]["step"][0] > 0
    [cmp] = data["vs_pink"]
    assert cmp["target"] == 0.5
    assert cmp["passed"] is (cmp["ratio"] <= 0.5 and cmp["ratio_alone"] <= 0.5)
    assert cmp["ratio"] == pytest.approx(cmp["ours_step_median_ms"] / cmp["pink_step_median_ms"])
    assert cmp["ratio_alone"] == pytest.approx(cmp["ours_alone_step_median_ms"]
                                               / cmp["pink_alone_step_median_ms"])
    assert data["targets"] == TARGETS and data["skipped"] == []
    text = capsys.readouterr().out
    assert "vs pink" in text and "pink reference" in text and "<= 0.5" in text
    assert ("PASS" if cmp["passed"] else "MISS") in text


def test_cli_bench_without_pink(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """pink missing: the servo cases still run, one line says how to get the reference."""
    _no_pink(monkeypatch)
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--robots", "ur5", "--markers", "4", "--solvers", "osqp",
                     "--regimes", "approach", "--ticks", "5", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["cases"][0]["case"]["robot"] == "ur5" and "step" in data["cases"][0]["stats_ms"]
    assert data["pink"] == [] and data["vs_pink"] == []
    assert len(data["skipped"]) == 1 and 'pip install -e ".[bench]"' in data["skipped"][0]
    captured = capsys.readouterr()
    assert "step median" in captured.out and "vs pink" not in captured.out
    [line] = captured.err.strip().splitlines()
    assert "pink reference skipped" in line and 'pip install -e ".[bench]"' in line


@pytest.mark.usefixtures("fake_cases")
def test_cli_bench_no_pink_flag(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["bench", "--robots", "panda", "--markers", "4", "--solvers", "osqp",
                     "--ticks", "3", "--no-pink"]) == 0
    captured = capsys.readouterr()
    assert "step median" in captured.out and "vs pink" not in captured.out and captured.err == ""


@pytest.mark.usefixtures("fake_cases")
def test_cli_bench_idle_is_in_ms(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--idle 33`` reaches every case as 0.033 s and the JSON says so; the default is 0."""
    seen: list[float] = []

    def fake(case: BenchCase, ticks: int = 300, *_: object, idle_s: float = 0.0, **__: object
             ) -> BenchResult:
        seen.append(idle_s)
        return _fake_case(case, ticks)

    monkeypatch.setattr(bench_mod, "run_case", fake)
    out = tmp_path / "bench.json"
    base = ["bench", "--robots", "panda", "--markers", "4,16", "--solvers", "osqp",
            "--regimes", "goal", "--ticks", "3", "--no-pink", "--json", str(out)]
    assert cli.main([*base, "--idle", "33"]) == 0
    assert seen == [0.033, 0.033] and json.loads(out.read_text())["idle_s"] == 0.033
    seen.clear()
    assert cli.main(base) == 0
    assert seen == [0.0, 0.0] and json.loads(out.read_text())["idle_s"] == 0.0


@pytest.mark.usefixtures("fake_cases")
def test_cli_bench_carries_fits_unless_told_not_to(capsys: pytest.CaptureFixture[str]) -> None:
    """The bench times the servo as it runs by default (carried fits); --no-carry refits."""
    base = ["bench", "--robots", "panda", "--markers", "4", "--solvers", "osqp",
            "--regimes", "goal", "--ticks", "3", "--no-pink"]
    for flag, shown in (([], "yes"), (["--carry"], "yes"), (["--no-carry"], "no")):
        assert cli.main([*base, *flag]) == 0
        row = next(line for line in capsys.readouterr().out.splitlines()
                   if line.startswith("| panda "))
        assert [c.strip() for c in row.split("|")][7] == shown


@pytest.mark.usefixtures("fake_cases")
def test_cli_bench_missing_backend_is_skipped(capsys: pytest.CaptureFixture[str],
                                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(qpsolvers, "available_solvers", ["osqp"])
    assert cli.main(["bench", "--robots", "panda", "--markers", "4", "--solvers", "osqp,proxqp",
                     "--ticks", "3", "--no-pink"]) == 0
    captured = capsys.readouterr()
    [line] = captured.err.strip().splitlines()
    assert "skipping QP solver 'proxqp': not installed" in line
    assert "| osqp " in captured.out and "proxqp" not in captured.out
    # nothing left to run: one clear line, exit 2
    assert cli.main(["bench", "--solvers", "proxqp", "--no-pink"]) == 2
    [line] = capsys.readouterr().err.strip().splitlines()
    assert "no requested QP solver is installed" in line and "proxqp" in line


@pytest.mark.usefixtures("fake_cases")
def test_run_bench_report_is_json_ready(monkeypatch: pytest.MonkeyPatch) -> None:
    _no_pink(monkeypatch)
    report = run_bench([BenchCase("panda", 4)], ticks=3, skipped=["skipping x"])
    assert isinstance(report, BenchReport) and report.pink == []
    assert report.skipped[0] == "skipping x" and "pink reference skipped" in report.skipped[1]
    assert set(report.as_dict()) == {"ticks", "cases", "pink", "vs_pink", "targets", "skipped",
                                     "idle_s"}
    assert "vs pink" not in format_report(report)


@pytest.mark.parametrize("argv", [["--robots", "nope"], ["--solvers", "nosuch"], ["--markers", "2"],
                                  ["--markers", "x"], ["--ticks", "0"], ["--regimes", "cruise"],
                                  ["--laws", "phase,nope"], ["--idle", "-1"], ["--idle", "nan"],
                                  ["--idle", "inf"], ["--idle", "soon"], ["--windows", "nan"],
                                  ["--windows", "inf"], ["--windows", "0"], ["--json", "DIR"]])
def test_cli_bench_bad_options_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    if argv == ["--json", "DIR"]:
        argv = ["--json", str(Path(__file__).parent)]
    try:
        rc = cli.main(["bench", *argv])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1


def test_idle_sleeps_before_every_timed_tick_of_both_sides(monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    """``--idle``: one sleep of that length before each timed step of ours (in the loop and
    alone, not in the stages' replay) and each pink tick of both conditions, and in the loop
    before each step that led to the approach (its first timed tick is known only once it
    ran); said in the report and its JSON."""
    pytest.importorskip("pink")
    sleeps: list[float] = []
    monkeypatch.setattr(bench_mod.time, "sleep", sleeps.append)
    report = run_bench([BenchCase("panda", markers=4, regime="approach")], ticks=7, pink_warmup=2,
                       idle_s=0.004)
    [res] = report.results
    assert res.ticks == 7 and res.pink is not None and res.pink_alone is not None
    before = round(res.start_s * 30.0)  # (the untimed steps before the first that acts)
    assert before > 0 and sleeps == [0.004] * (before + 4 * 7)  # ours and pink's, both ways
    assert report.as_dict()["idle_s"] == 0.004
    assert "alone columns without one; every tick of both after 4 ms of sleep" in \
        format_report(report)
    sleeps.clear()
    run_bench([BenchCase("panda", markers=4, regime="approach")], ticks=3, pink=False)
    assert sleeps == []  # (0: back to back)


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"robot": "nao"}, ValueError, "unknown robot 'nao'"),
    ({"markers": 2}, ValueError, "markers"),
    ({"markers": 2.5}, TypeError, "markers"),
    ({"window_revolutions": 0.0}, ValueError, "window_revolutions"),
    ({"window_revolutions": math.inf}, ValueError, "window_revolutions"),
    ({"carry": "no"}, TypeError, "carry must be True or False"),
    ({"solver": 3}, TypeError, "solver must be a QP backend's name"),
])
def test_a_bad_case_is_refused_when_it_is_made(kwargs: dict[str, Any], error: type,
                                               message: str) -> None:
    """Not when its turn comes minutes into the benchmark (``carry="no"`` ran with the carry
    on and the table said "yes")."""
    with pytest.raises(error, match=message):
        BenchCase(**kwargs)


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"ticks": 0}, ValueError, "ticks"),
    ({"idle_s": -1.0}, ValueError, "idle_s"),
    ({"json_path": "DIR"}, ValueError, "is a folder; give a file name"),
    ({"cases": [BenchCase(solver="nosuch")]}, ValueError, r"QP solvers \['nosuch'\] are not "
                                                           "installed"),
])
def test_run_bench_refuses_bad_settings_before_any_case(
        kwargs: dict[str, Any], error: type, message: str, tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    ran: list[object] = []
    monkeypatch.setattr(bench_mod, "warm_up", lambda: ran.append("warm_up"))
    if kwargs.get("json_path") == "DIR":
        kwargs["json_path"] = str(tmp_path)
    with pytest.raises(error, match=message):
        run_bench(kwargs.pop("cases", [BenchCase()]), pink=False, **kwargs)
    assert not ran


def test_run_bench_takes_a_json_path_as_a_string(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "b.json"
    run_bench([BenchCase(regime="goal")], ticks=3, pink=False, json_path=str(path))
    assert json.loads(path.read_text())["ticks"] == 3
