"""compare_laws on a short run (2 laws), its table and files, and the demos/compare_laws.py script."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import pytest

from armservo.compare import ComparisonResult, compare_laws, default_duration, format_table
from armservo.simulation import SimulationLog

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "demos" / "compare_laws.py"
LAWS = ("classic", "phase")


@pytest.fixture(scope="module")
def result(tmp_path_factory: pytest.TempPathFactory) -> ComparisonResult:
    out = tmp_path_factory.mktemp("cmp") / "new" / "dir"  # created by compare_laws
    return compare_laws("panda", "z", rate=1.0, noise=0.5, duration=15.0, seed=1, laws=LAWS, out_dir=out)


def test_rows_and_logs(result: ComparisonResult) -> None:
    assert [r.law for r in result.rows] == list(LAWS)
    assert set(result.logs) == set(LAWS) == set(result.metrics)
    for log in result.logs.values():
        assert isinstance(log, SimulationLog)
        assert math.isclose(log.t[-1] + log.dt, 15.0)
    assert math.isclose(result.window_s, 2 * math.pi)  # one revolution at 1 rad/s
    phase, classic = result.row("phase"), result.row("classic")
    assert phase.converged and phase.translation_error_mm < 10 and phase.rotation_error_deg < 1
    assert not classic.converged and classic.translation_error_mm > 50
    assert phase.max_camera_speed_m_s == result.metrics["phase"].max_camera_speed_window
    assert phase.final_status == result.logs["phase"].status[-1]
    with pytest.raises(KeyError, match="paper"):
        result.row("paper")


def test_table_has_one_row_per_law(result: ComparisonResult) -> None:
    table = format_table(result)
    lines = table.splitlines()
    assert len(lines) == 2 + len(LAWS)
    assert lines[0].startswith("| law |") and set(lines[1]) <= set("|-: ")
    for line, law in zip(lines[2:], LAWS, strict=True):
        assert line.startswith(f"| `{law}` |")
        assert line.count("|") == lines[0].count("|") - lines[0].count("\\|")
    assert "never" in lines[2]  # classic never converges


def test_files_written(result: ComparisonResult) -> None:
    assert set(result.files) == {"png", "md", "json"}
    for p in result.files.values():
        assert p.is_file() and p.stat().st_size > 0
    img = mpimg.imread(result.files["png"])
    assert img.shape[:2] == (750, 1100)
    md = result.files["md"].read_text()
    assert format_table(result) in md and "comparison.png" in md
    data = json.loads(result.files["json"].read_text())
    assert [r["law"] for r in data["rows"]] == list(LAWS)
    assert data["rows"][0]["convergence_time_s"] is None  # NaN -> null: strict JSON
    assert data["rate_rad_s"] == 1.0 and data["duration_s"] == 15.0


def test_bad_settings_fail_before_running(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown robot"):
        compare_laws("nope", duration=1.0)
    with pytest.raises(ValueError, match="unknown law"):
        compare_laws(laws=("phase", "bogus"), duration=1.0)
    with pytest.raises(ValueError, match="rate"):
        compare_laws(rate=-1.0, duration=1.0)
    with pytest.raises(ValueError, match="axis"):
        compare_laws(axis="w", duration=1.0)
    with pytest.raises(ValueError, match="duration"):
        compare_laws(duration=0.0)
    # seeds: numpy's messages named none, and seed=None ran every law before failing
    with pytest.raises(ValueError, match="seed must be >= 0"):
        compare_laws(seed=-1, duration=1.0)
    with pytest.raises(TypeError, match="noise_seed must be an integer"):
        compare_laws(noise_seed=1.5, duration=1.0)
    with pytest.raises(TypeError, match="seed must be an integer, got None"):
        compare_laws(seed=None, duration=1.0)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="workers must be an integer"):
        compare_laws(workers="two", duration=1.0)  # type: ignore[arg-type]
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(OSError, match="a_file"):
        compare_laws(duration=1.0, out_dir=blocker / "out")
    assert default_duration(0.5) == pytest.approx(32 * math.pi + 0.5)
    # eight revolutions, at most 10 min (--rate 1e-300 ran for ever)
    assert default_duration(0.1) == pytest.approx(160 * math.pi + 0.5)
    assert default_duration(1e-300) == 600.0 and default_duration(0.0) == 30.0


def test_in_process_matches_the_pool() -> None:
    a = compare_laws(rate=1.0, duration=4.0, laws=("classic",), workers=1)
    b = compare_laws(rate=1.0, duration=4.0, laws=("classic", "paper"), workers=2)
    assert a.rows[0].translation_error_mm == b.rows[0].translation_error_mm  # seeded: identical


def _script(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)


def test_script_runs(tmp_path: Path) -> None:
    out = tmp_path / "out"
    p = _script("--duration", "6", "--rate", "1.0", "--laws", "classic,phase", "--out", str(out))
    assert p.returncode == 0, p.stderr
    assert "| `classic` |" in p.stdout and "| `phase` |" in p.stdout
    assert {f.name for f in out.iterdir()} == {"comparison.png", "comparison.md", "comparison.json"}


@pytest.mark.parametrize("args, words", [
    (("--robot", "nope"), "unknown robot"),
    (("--laws", "classic,bogus"), "unknown law"),
    (("--rate", "-1"), "--rate"),
    (("--duration", "0"), "--duration"),
    (("--axis", "w"), "--axis"),
    (("--out", "/dev/null/out"), "/dev/null/out"),
])
def test_script_bad_option_exits_2_with_one_line(args: tuple[str, ...], words: str) -> None:
    p = _script(*args, "--duration", "1") if "--duration" not in args else _script(*args)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], p.stderr
    assert p.stdout == ""


def test_cli_compare_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    from armservo.cli import main

    assert main(["compare", "--duration", "4", "--rate", "1.0", "--laws", "classic"]) == 0
    assert "| `classic` |" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exc:
        main(["compare", "--rate", "-1"])
    assert exc.value.code == 2
