"""`armservo bench`: the stage breakdown is measured and reported (no timing assertions)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from armservo import cli
from armservo.bench import STAGES, BenchCase, format_table, run_case


def test_run_case_reports_every_stage() -> None:
    res = run_case(BenchCase("panda", markers=5), ticks=20)
    assert res.ticks == 20 and set(res.stats) == {"step", *STAGES}
    for med, p90, p99, mean in res.stats.values():
        assert 0.0 <= med <= p90 <= p99 and mean >= 0.0
    # the stages happen inside the step
    assert sum(res.stats[s][3] for s in STAGES) <= res.stats["step"][3] * 1.05
    assert res.stats["qp_solve"][3] > 0 and res.stats["trajectory_fit"][3] > 0
    assert "| panda | 5 |" in format_table([res])


def test_cli_bench_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    assert cli.main(["bench", "--robots", "ur5", "--markers", "4", "--ticks", "10",
                     "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data[0]["case"]["robot"] == "ur5" and "step" in data[0]["stats_ms"]
    assert "step median" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [["--robots", "nope"], ["--solvers", "nosuch"], ["--markers", "2"],
                                  ["--markers", "x"]])
def test_cli_bench_bad_options_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    try:
        rc = cli.main(["bench", *argv])
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
