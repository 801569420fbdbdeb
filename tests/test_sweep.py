"""`armservo sweep`: the CI-sized subset's safety, resuming, the failure reasons, the options."""

from __future__ import annotations

import json
import math
import signal
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, wait
from dataclasses import replace
from multiprocessing.connection import wait as mp_wait
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import armservo.sweep as sweep_mod
from armservo._io import mp_context
from armservo.cli import main
from armservo.compare import AXES
from armservo.metrics import Metrics
from armservo.sweep import (
    REASONS,
    Condition,
    RunRecord,
    SweepPlan,
    SweepSummary,
    classify,
    load_records,
    noise_seed,
    run_key,
    run_one,
    run_sweep,
    sweep_target,
)

#: The CI-sized subset: two conditions (both robots, two axes, high rates, noise) x every law x
#: every mode, 8 s each.
SUBSET = SweepPlan(robots=("panda", "ur5"), axes=("oblique", "x"), rates=(1.0, 2.0),
                   noises=(2.0,), offsets=("far",), seeds=1, samples=2, sample_seed=3,
                   duration=8.0)


@pytest.fixture(scope="module")
def subset(tmp_path_factory: pytest.TempPathFactory) -> SweepSummary:
    return run_sweep(SUBSET, tmp_path_factory.mktemp("sweep"), workers=2, plot=True)


def test_subset_covers_every_law_and_mode_on_both_robots(subset: SweepSummary) -> None:
    conds = SUBSET.conditions()
    assert len(conds) == 2 and {c.robot for c in conds} == {"panda", "ur5"}
    assert len(subset.records) == 2 * 4 * 2
    assert {(c.law, c.mode) for c in subset.cells} == {
        (law, mode) for law in SUBSET.laws for mode in SUBSET.modes}
    assert all(c.runs == 2 for c in subset.cells)  # every condition had a start pose


def test_subset_has_no_limit_violation_and_no_non_finite_command(subset: SweepSummary) -> None:
    assert subset.limit_violations == 0
    assert subset.nonfinite_commands == 0
    for c in subset.cells:
        assert c.max_qdot_ratio <= 1 + 1e-6, c
        assert c.max_qddot_ratio <= 1 + 1e-6, c
    reasons = {r.reason for r in subset.records}
    assert not reasons & {"unsafe", "error", "no_start"}, reasons
    assert reasons <= {"ok", *REASONS}


def test_subset_writes_its_files(subset: SweepSummary) -> None:
    files = subset.files
    assert set(files) == {"runs", "summary_md", "summary_json", "plot"}
    assert files["plot"].stat().st_size > 10_000
    lines = files["runs"].read_text().splitlines()
    assert len(lines) == len(subset.records)
    summary = json.loads(files["summary_json"].read_text())
    assert len(summary["cells"]) == 8
    md = files["summary_md"].read_text()
    assert "| phase | continuous |" in md and "Success by spin rate" in md


def test_rerun_resumes_and_reruns_only_missing_runs(subset: SweepSummary, tmp_path: Path) -> None:
    out = tmp_path / "resume"
    out.mkdir()
    lines = subset.files["runs"].read_text().splitlines()
    # one run lost, and the last line cut short as by a kill during the write
    kept = [ln for ln in lines if '"law": "classic", "mode": "continuous"' not in ln
            or '"robot": "ur5"' not in ln]
    assert len(kept) == len(lines) - 1
    (out / "runs.jsonl").write_text("\n".join(kept) + "\n" + lines[0][:40])
    records, bad = load_records(out / "runs.jsonl")
    assert bad == 1 and len(records) == len(lines) - 1
    seen: list[RunRecord] = []
    again = run_sweep(SUBSET, out, workers=1, plot=False,
                      progress=lambda done, total, r: seen.append(r))
    assert [(r.condition.robot, r.law, r.mode) for r in seen] == [("ur5", "classic", "continuous")]
    assert len(again.records) == len(lines)
    assert "plot" not in again.files
    # nothing left to run
    seen.clear()
    run_sweep(SUBSET, out, workers=2, plot=False, progress=lambda d, t, r: seen.append(r))
    assert seen == []


def test_record_round_trips_through_json(subset: SweepSummary) -> None:
    for r in subset.records:
        back = RunRecord.from_dict(json.loads(json.dumps(r.as_dict())))
        assert back.key == r.key and back.reason == r.reason and back.success == r.success
        for k, v in r.metrics.items():
            assert (math.isnan(v) and math.isnan(back.metrics[k])) or back.metrics[k] == v


def test_a_converging_run_is_a_success() -> None:
    r = run_one(Condition("panda", "z", 1.0, 0.5, "near", 1), "phase", "continuous", 30.0)
    assert r.success and r.reason == "ok", r
    assert r.metrics["convergence_time_s"] < 25.0
    assert r.metrics["translation_error_mm"] < 10.0


def test_a_condition_without_start_pose_is_counted_apart(monkeypatch: pytest.MonkeyPatch) -> None:
    import armservo.sweep as sweep

    def no_start(*a: Any, **k: Any) -> None:
        raise RuntimeError("no admissible start pose found in 500 draws")

    monkeypatch.setattr(sweep, "make_scenario", no_start)
    r = run_one(Condition("panda", "z", 1.0, 0.0, "near", 1), "phase", "continuous", 5.0)
    assert not r.success and r.reason == "no_start" and r.metrics == {}
    summary = sweep.summarise(replace(SUBSET, laws=("phase",), modes=("continuous",)), [r])
    assert summary.no_start == 1 and summary.cells[0].runs == 0
    assert math.isnan(summary.cells[0].success_rate)


def _metrics(**kw: float) -> Metrics:
    base: dict[str, Any] = dict(
        translation_error_mm=1.0, rotation_error_deg=0.1, spin_phase_deg=0.0, image_error_px=0.5,
        convergence_time_s=10.0, window_s=6.0, max_camera_speed_window=0.001,
        max_camera_rate_window_deg=0.1, max_qdot_window=0.001, position_limit_violations=0,
        max_qdot_ratio=0.5, max_qddot_ratio=0.5, nonfinite_commands=0)
    return Metrics(**(base | kw))


def _log(statuses: tuple[str, ...] = ("ok",), n_visible: tuple[int, ...] = (4, 0)) -> Any:
    """A log whose last two ticks (t = 23 s, 29 s; final window 6 s) saw ``n_visible``."""
    outs = tuple(SimpleNamespace(t=t, n_visible=n) for t, n in zip((23.0, 29.0), n_visible,
                                                                    strict=True))
    return SimpleNamespace(status=statuses, outputs=outs)


@pytest.mark.parametrize(("metrics", "log", "expected"), [
    (_metrics(), _log(), (True, "ok")),
    (_metrics(position_limit_violations=1), _log(), (False, "unsafe")),
    (_metrics(nonfinite_commands=2), _log(), (False, "unsafe")),
    (_metrics(max_qdot_ratio=1.01), _log(), (False, "unsafe")),
    (_metrics(max_qddot_ratio=1.01), _log(), (False, "unsafe")),
    (_metrics(convergence_time_s=math.nan), _log(("ok", "qp_failed")), (False, "qp_failed")),
    (_metrics(convergence_time_s=math.nan), _log(n_visible=(0, 0)), (False, "lost_target")),
    (_metrics(convergence_time_s=math.nan, window_s=5.0), _log(n_visible=(4, 0)),
     (False, "lost_target")),
    (_metrics(convergence_time_s=math.nan), _log(("hold", "observing")), (False, "no_task")),
    (_metrics(convergence_time_s=27.0), _log(), (False, "late")),
    (_metrics(convergence_time_s=math.nan, translation_error_mm=50.0), _log(), (False, "stalled")),
    (_metrics(convergence_time_s=math.nan, translation_error_mm=50.0,
              max_camera_speed_window=0.1), _log(), (False, "moving")),
    (_metrics(convergence_time_s=math.nan, rotation_error_deg=5.0), _log(), (False, "stalled")),
])
def test_classify_known_answers(metrics: Metrics, log: Any, expected: tuple[bool, str]) -> None:
    assert classify(metrics, log, duration=30.0) == expected


def test_sampling_is_seeded_and_without_replacement() -> None:
    full = SweepPlan().conditions()
    assert len(full) == 2 * 4 * 4 * 3 * 2 * 100
    a = SweepPlan(samples=20, sample_seed=5).conditions()
    assert a == SweepPlan(samples=20, sample_seed=5).conditions()
    assert len({c.key for c in a}) == 20 and set(a) <= set(full)
    assert a != SweepPlan(samples=20, sample_seed=6).conditions()
    one = SweepPlan(seeds=1).conditions()
    assert SweepPlan(seeds=1, samples=10_000).conditions() == one
    assert len(SweepPlan(seeds=3).conditions()) == 3 * len(one)
    # a start pose is a (robot, offset class, seed): by default nearly every drawn condition
    # has its own (with one seed, 48 conditions had 4)
    starts = {(c.robot, c.offset, c.seed) for c in SweepPlan(samples=48).conditions()}
    assert len(starts) >= 40
    assert len({(c.robot, c.offset, c.seed) for c in
                SweepPlan(seeds=1, samples=48).conditions()}) == 4


def _counts(conds: list[Condition], factor: str) -> list[int]:
    return list(Counter(getattr(c, factor) for c in conds).values())


@pytest.mark.parametrize("kw", [{}, {"seeds": 1}, {"markers": (4, 16, 64)}, {"sample_seed": 7}])
def test_balanced_draw_gives_every_value_of_every_factor_its_share(kw: dict[str, Any]) -> None:
    plan = SweepPlan(samples=48, **kw)
    conds = plan.conditions()
    assert conds == SweepPlan(samples=48, **kw).conditions()  # seeded
    assert len({c.key for c in conds}) == 48 and set(conds) <= set(replace(plan, samples=None)
                                                                  .conditions())
    for factor, values in (("robot", 2), ("axis", 4), ("rate", 4), ("noise", 3), ("offset", 2),
                           ("markers", len(plan.markers))):
        assert sorted(_counts(conds, factor)) == [48 // values] * values, factor
    # the plain draw, as earlier versions drew: 18 of the 48 at 0.1 rad/s, 4 at 1 rad/s
    plain = SweepPlan(samples=48, draw="random", **kw).conditions()
    if not kw:
        assert Counter(c.rate for c in plain) == {0.1: 18, 0.3: 16, 1.0: 4, 2.0: 10}


@settings(max_examples=40, deadline=None)
@given(robots=st.sampled_from([("panda",), ("panda", "ur5")]),
       axes=st.lists(st.sampled_from(list(AXES)), min_size=1, max_size=4, unique=True),
       rates=st.lists(st.sampled_from([0.1, 0.3, 1.0, 2.0]), min_size=1, max_size=4, unique=True),
       noises=st.lists(st.sampled_from([0.0, 1.0, 2.0]), min_size=1, max_size=3, unique=True),
       seeds=st.integers(1, 3), samples=st.integers(1, 300), sample_seed=st.integers(0, 99))
def test_balanced_draw_takes_distinct_grid_conditions_with_counts_within_one(
        robots: tuple[str, ...], axes: list[str], rates: list[float], noises: list[float],
        seeds: int, samples: int, sample_seed: int) -> None:
    plan = SweepPlan(robots=robots, axes=tuple(axes), rates=tuple(rates), noises=tuple(noises),
                     seeds=seeds, samples=samples, sample_seed=sample_seed)
    grid = replace(plan, samples=None).conditions()
    conds = plan.conditions()
    assert len(conds) == min(samples, len(grid)) == len(set(conds)) and set(conds) <= set(grid)
    assert conds == sorted(conds, key=grid.index)  # in the grid's order
    if samples <= len(grid) // 2:  # (nearly all of a small grid cannot always be balanced)
        for factor in ("robot", "axis", "rate", "noise", "offset"):
            counts = _counts(conds, factor)
            assert max(counts) - min(counts) <= 1, factor


@pytest.mark.parametrize(("kw", "message"), [
    ({"robots": ("nao",)}, "unknown robot 'nao'"),
    ({"axes": ("w",)}, "unknown axis 'w'"),
    ({"laws": ("pid",)}, "unknown law 'pid'"),
    ({"modes": ("fast",)}, "unknown mode 'fast'"),
    ({"offsets": ("medium",)}, "unknown offset 'medium'"),
    ({"rates": (2.5,)}, "rates must lie in [0, 2]"),
    ({"rates": (math.nan,)}, "rates must lie in [0, 2]"),
    ({"noises": (-1.0,)}, "noises must lie in [0, 2]"),
    ({"robots": ()}, "robots must be a non-empty sequence"),
    ({"robots": "panda"}, "robots must be a non-empty sequence"),
    ({"laws": ("phase", "phase")}, "laws must not repeat"),
    ({"seeds": 0}, "seeds must be an integer >= 1"),
    ({"seeds": True}, "seeds must be an integer >= 1"),
    ({"rates": (1.0, 1.0)}, "rates must not repeat"),
    ({"noises": (0.3, 0.3000001)}, "noises must not repeat"),
    ({"samples": 0}, "samples must be an integer >= 1"),
    ({"duration": -1.0}, "duration must be a finite number > 0"),
    ({"markers": (2,)}, "markers must be integers in [3, 100], got 2"),
    ({"markers": (101,)}, "markers must be integers in [3, 100], got 101"),
    ({"markers": (16.0,)}, "markers must be integers in [3, 100], got 16.0"),
    ({"markers": (True,)}, "markers must be integers in [3, 100], got True"),
    ({"markers": 16}, "markers must be a non-empty sequence"),
    ({"markers": ()}, "markers must be a non-empty sequence"),
    ({"markers": (16, 16)}, "markers must not repeat"),
    ({"draw": "latin"}, "unknown draw 'latin'; draws: balanced, random"),
    ({"sample_seed": -1}, "sample_seed must be an integer >= 0, got -1"),
    ({"sample_seed": 1.5}, "sample_seed must be an integer >= 0"),
    ({"seeds": 10**7}, "the grid would hold 1,920,000,000 conditions, more than 1,000,000"),
])
def test_bad_plans_raise_naming_the_problem(kw: dict[str, Any], message: str) -> None:
    with pytest.raises(ValueError) as exc:
        SweepPlan(**kw)
    assert message in str(exc.value)


@pytest.mark.parametrize("argv", [
    ["--rates", "3"], ["--robots", "nao"], ["--laws", "pid"], ["--modes", "x"], ["--seeds", "0"],
    ["--noise", "a"], ["--workers", "0"], ["--duration", "-2"], ["--markers", "1"],
    ["--markers", "4.5"], ["--draw", "latin"], ["--sample-seed", "-1"], ["--seeds", "10000000"],
])
def test_cli_bad_options_exit_2(argv: list[str], tmp_path: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    try:
        rc = main(["sweep", "--out", str(tmp_path / "o"), *argv])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error" in err[0]


def test_cli_sweep_prints_progress_and_tables(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["sweep", "--robots", "panda", "--axes", "z", "--rates", "2", "--noise", "0",
                 "--offsets", "near", "--seeds", "1", "--laws", "classic", "--duration", "3", "--out",
                 str(tmp_path), "--no-plot"])
    assert code == 0
    out = capsys.readouterr().out
    assert "1 conditions x 1 laws x 2 modes = 2 runs" in out
    assert "[2/2] panda z 2 rad/s 0 px near seed 1 classic/" in out
    assert "| classic | continuous |" in out and "limit violations 0, non-finite commands 0" in out
    assert not (tmp_path / "sweep.png").exists()


def test_resume_reruns_records_of_another_duration_or_version(subset: SweepSummary,
                                                               tmp_path: Path) -> None:
    lines = subset.files["runs"].read_text().splitlines()
    first, second = json.loads(lines[0]), json.loads(lines[1])
    first["duration"] = 99.0
    second["version"] = 0
    (tmp_path / "runs.jsonl").write_text("\n".join([json.dumps(first), json.dumps(second),
                                                    *lines[2:]]) + "\n")
    seen: list[str] = []
    run_sweep(SUBSET, tmp_path, workers=1, plot=False, progress=lambda d, t, r: seen.append(r.key))
    assert sorted(seen) == sorted([first["key"], second["key"]])


def test_resume_reruns_a_record_whose_key_names_another_condition(subset: SweepSummary,
                                                                  tmp_path: Path) -> None:
    """Keys print rates and noises to 6 digits: a record of 0.1234561 rad/s must not stand for
    a run at 0.1234564 (it used to be reported as that run's)."""
    lines = subset.files["runs"].read_text().splitlines()
    first = json.loads(lines[0])
    first["condition"]["rate"] = first["condition"]["rate"] + 1e-9  # (the same key)
    (tmp_path / "runs.jsonl").write_text("\n".join([json.dumps(first), *lines[1:]]) + "\n")
    seen: list[str] = []
    run_sweep(SUBSET, tmp_path, workers=1, plot=False, progress=lambda d, t, r: seen.append(r.key))
    assert seen == [first["key"]]


def test_the_pixel_noise_draws_from_a_stream_of_its_own() -> None:
    """The start pose draws from the condition's seed; the noise, drawn from the same seed,
    repeated those draws in the first frames (seed 7: the start axis' three normals were the
    first frame's noise)."""
    seeds = range(1, 101)
    assert len({noise_seed(s) for s in seeds} | set(seeds)) == 200
    assert noise_seed(7) == noise_seed(7)
    start = np.random.default_rng(7).normal(size=3)
    assert not np.any(np.isclose(np.random.default_rng(noise_seed(7)).normal(size=3), start))


def test_an_interrupted_sweep_keeps_the_runs_that_ended_and_waits_for_none() -> None:
    """On Ctrl-C (the workers ignore it: the parent stops them) the runs that ended are
    recorded, the queue is dropped and a run under way is killed, not waited for (a sweep took
    17 s to stop and lost its finished runs)."""
    recorded: list[object] = []
    with ProcessPoolExecutor(2, mp_context=mp_context(), initializer=sweep_mod._worker_init) as pool:
        assert pool.submit(signal.getsignal, signal.SIGINT).result() == signal.SIG_IGN
        ended = pool.submit(abs, -3)
        wait([ended])
        later = [pool.submit(time.sleep, 60) for _ in range(6)]  # (under way, then queued)
        sentinels = [w.sentinel for w in pool._processes.values()]  # type: ignore[attr-defined]
        t0 = time.perf_counter()
        sweep_mod._stop(pool, {ended, *later}, recorded.append)  # type: ignore[arg-type]
    # (each worker's sentinel is ready once it has exited, whoever reaps it; wait returns as
    # soon as one is)
    exited: set[object] = set()
    while exited != set(sentinels) and time.perf_counter() - t0 < 10.0:
        exited |= set(mp_wait([s for s in sentinels if s not in exited], timeout=1.0))
    assert time.perf_counter() - t0 < 10.0 and recorded == [3]
    assert exited == set(sentinels)
    assert not any(f.done() and not f.cancelled() and f.exception() is None
                   for f in later)  # (none ran to its end)


def test_an_error_run_is_recorded_and_summarised(monkeypatch: pytest.MonkeyPatch) -> None:
    import armservo.sweep as sweep
    from armservo.scenario import Scenario

    def broken(self: Scenario, *a: Any, **k: Any) -> None:
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(Scenario, "run", broken)
    r = run_one(Condition("panda", "z", 1.0, 0.0, "near", 1), "phase", "continuous", 5.0)
    assert (r.success, r.reason, r.metrics) == (False, "error", {})
    assert r.detail == "ZeroDivisionError: planted"
    plan = replace(SUBSET, laws=("phase",), modes=("continuous",))
    summary = sweep.summarise(plan, [r])
    assert summary.cells[0].runs == 1 and summary.cells[0].reasons == {"error": 1}
    assert summary.limit_violations == 0
    assert RunRecord.from_dict(json.loads(json.dumps(r.as_dict()))).detail == r.detail


def test_marker_counts_are_a_factor_whose_default_keeps_the_old_keys() -> None:
    # the satellite's own markers add nothing to the keys, so the README's command finds every
    # run of the published sweep done (and sweeps made before the factor existed keep theirs)
    base = SweepPlan(samples=48)
    assert SweepPlan(markers=(4,), samples=48).conditions() == base.conditions()
    published, _ = load_records(Path(__file__).parents[1] / "docs" / "sweep" / "runs.jsonl")
    assert {run_key(*run) for run in base.runs()} == set(published)
    assert Condition("ur5", "z", 1.0, 2.0, "near", 3, 16).key == "ur5/z/1/2/near/3/16m"
    both = SweepPlan(robots=("panda",), axes=("z",), rates=(1.0,), noises=(0.0,),
                     offsets=("near",), markers=(4, 16), seeds=1)
    conds = both.conditions()
    assert [c.markers for c in conds] == [4, 16] and len({c.key for c in conds}) == 2
    assert sweep_target(4).name == "satellite-square" and sweep_target(4).k == 4
    assert sweep_target(16).k == 16 and sweep_target(16).name == "grid16"


def test_a_record_without_a_marker_count_is_the_satellites() -> None:
    r = RunRecord(Condition("ur5", "z", 1.0, 2.0, "near", 3, 16), "phase", "continuous", 5.0,
                  False, "stalled")
    d = json.loads(json.dumps(r.as_dict()))
    assert RunRecord.from_dict(d).condition.markers == 16
    del d["condition"]["markers"]  # a line written before the factor existed
    old = RunRecord.from_dict(d)
    assert old.condition.markers == 4 and old.key == "ur5/z/1/2/near/3/phase/continuous"


def test_cli_sweep_over_marker_counts(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import armservo.sweep as sweep

    seen: list[int] = []
    make = sweep.make_scenario

    def spy(*a: Any, **k: Any) -> Any:
        seen.append(k["target"].k)
        return make(*a, **k)

    monkeypatch.setattr(sweep, "make_scenario", spy)
    code = main(["sweep", "--robots", "panda", "--axes", "z", "--rates", "2", "--noise", "0",
                 "--offsets", "near", "--seeds", "1", "--markers", "4,16", "--laws", "phase",
                 "--modes", "continuous", "--duration", "2", "--workers", "1", "--out",
                 str(tmp_path), "--no-plot"])
    assert code == 0 and sorted(seen) == [4, 16]
    out = capsys.readouterr().out
    assert "2 conditions x 1 laws x 1 modes = 2 runs" in out
    assert "near 16 markers seed 1 phase/continuous" in out
    assert "| law | mode | 4 markers | 16 markers |" in out
    md = (tmp_path / "summary.md").read_text()
    assert "Success by marker count" in md
    by = json.loads((tmp_path / "summary.json").read_text())["success_by_markers"]
    assert set(by["phase/continuous"]) == {"4", "16"}
    keys = [json.loads(ln)["key"] for ln in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert sorted(keys) == ["panda/z/2/0/near/1/16m/phase/continuous",
                            "panda/z/2/0/near/1/phase/continuous"]


def test_factor_tables_count_successes_per_value_of_every_varied_factor() -> None:
    import armservo.sweep as sweep

    plan = SweepPlan(robots=("panda", "ur5"), axes=("z",), rates=(0.1, 2.0), noises=(0.0, 2.0),
                     offsets=("near",), laws=("phase",), modes=("continuous",))

    def rec(robot: str, rate: float, noise: float, ok: bool, reason: str = "stalled") -> RunRecord:
        metrics = {"convergence_time_s": 5.0 if ok else None, "position_limit_violations": 0,
                   "nonfinite_commands": 0, "max_qdot_ratio": 0.5, "max_qddot_ratio": 0.5}
        return RunRecord(Condition(robot, "z", rate, noise, "near", 1), "phase", "continuous",
                         30.0, ok, "ok" if ok else reason, metrics)  # type: ignore[arg-type]

    records = [rec("panda", 0.1, 0.0, True), rec("panda", 2.0, 2.0, False),
               rec("ur5", 0.1, 2.0, True), rec("ur5", 0.1, 0.0, False),
               rec("ur5", 2.0, 0.0, False, "no_start")]  # not a run: left out everywhere
    summary = sweep.summarise(plan, records)
    assert sweep.tally_by(summary.records, "robot") == {
        ("phase", "continuous"): {"panda": (1, 2), "ur5": (1, 2)}}
    rate = sweep.format_factor_table(summary, "rate")
    assert rate.splitlines()[0] == "| law | mode | 0.1 rad/s | 2 rad/s |"
    assert rate.splitlines()[2] == "| phase | continuous | 2/3 (67 %) | 0/1 (0 %) |"
    noise = sweep.format_factor_table(summary, "noise")
    assert noise.splitlines()[2] == "| phase | continuous | 1/2 (50 %) | 1/2 (50 %) |"
    tables = sweep.format_factor_tables(summary)
    # the rate always; robots, rates and noises vary in this plan, axes, offsets, markers not
    assert [ln for ln in tables.splitlines() if ln.startswith("Success by")] == [
        "Success by spin rate:", "Success by robot:", "Success by pixel noise:"]
    by = summary.as_dict()
    assert by["success_by_noise"]["phase/continuous"] == {"0": 0.5, "2": 0.5}
    assert by["success_by_axis"]["phase/continuous"] == {"z": 0.5}
    with pytest.raises(ValueError, match="unknown factor 'speed'; known: rate, axis"):
        sweep.format_factor_table(summary, "speed")


def test_the_summary_adds_up_the_runs_safety_figures() -> None:
    """Known answers for what the CI subset asserts is zero: a summary that never counted
    violations or non-finite commands would pass that test too."""
    import armservo.sweep as sweep

    plan = SweepPlan(robots=("panda",), axes=("z",), rates=(1.0,), noises=(0.0,),
                     offsets=("near",), laws=("phase", "classic"), modes=("continuous",))

    def rec(law: str, violations: int, nonfinite: int, v: float, a: float) -> RunRecord:
        metrics = {"convergence_time_s": None, "position_limit_violations": violations,
                   "nonfinite_commands": nonfinite, "max_qdot_ratio": v, "max_qddot_ratio": a}
        return RunRecord(Condition("panda", "z", 1.0, 0.0, "near", 1), law, "continuous", 30.0,
                         False, "unsafe", metrics)  # type: ignore[arg-type]

    records = [rec("phase", 2, 0, 0.7, 0.9), rec("phase", 1, 3, 1.3, 0.4),
               rec("classic", 0, 0, 0.2, 1.6), rec("classic", 0, 1, 0.5, 0.1)]
    summary = sweep.summarise(plan, records)
    phase, classic = summary.cell("phase", "continuous"), summary.cell("classic", "continuous")
    assert (phase.limit_violations, phase.nonfinite_commands) == (3, 3)
    assert (phase.max_qdot_ratio, phase.max_qddot_ratio) == (1.3, 0.9)
    assert (classic.limit_violations, classic.nonfinite_commands) == (0, 1)
    assert (classic.max_qdot_ratio, classic.max_qddot_ratio) == (0.5, 1.6)
    assert (summary.limit_violations, summary.nonfinite_commands) == (3, 4)
    assert phase.reasons == {"unsafe": 2}


def test_records_edited_into_no_records_are_skipped_as_unreadable(tmp_path: Path) -> None:
    """Each line is a published record changed one way; each used to crash the resume
    (AttributeError, UnicodeDecodeError for the whole file, RecursionError) or the summary
    after every run (KeyError), or to count a failure as a success ("false")."""
    published = (Path(__file__).parents[1] / "docs" / "sweep" / "runs.jsonl").read_text()
    good = json.loads(published.splitlines()[0])
    assert good["metrics"] and good["success"] in (True, False)

    def edited(**change: Any) -> str:
        return json.dumps({**good, **change})

    no_time = {k: v for k, v in good["metrics"].items() if k != "convergence_time_s"}
    lines = [edited(metrics=[1, 2]), edited(metrics=no_time), edited(success="false"),
             "[" * 100_000, json.dumps([good]), json.dumps(good)]
    path = tmp_path / "runs.jsonl"
    path.write_bytes("\n".join(lines).encode() + b"\n\xff\xfe not utf-8\n")
    records, bad = load_records(path)
    assert bad == 6 and len(records) == 1
    assert next(iter(records.values())) == RunRecord.from_dict(good)
    error_run = edited(metrics={}, success=False, reason="error")
    path.write_text(error_run + "\n")
    assert load_records(path)[1] == 0  # a run that raised has no metrics: still a record
