"""Smoke tests of armservo.plots: each figure writes a PNG of the stated pixel size that is not blank.

The runs are short (the target spins at 1 rad/s, a revolution is 6.3 s) and shared by the module.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.colors import to_rgb

from armservo import plots
from armservo.colors import marker_colors
from armservo.compare import make_comparison_scenario
from armservo.scenario import Scenario
from armservo.simulation import SimulationLog

RATE = 1.0  # [rad/s]
DURATION = 15.0  # [s]


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return make_comparison_scenario("panda", "z", RATE, seed=1)


@pytest.fixture(scope="module")
def logs(scenario: Scenario) -> dict[str, SimulationLog]:
    return {law: scenario.run(DURATION, noise_px=0.5, seed=0, law=law)[0] for law in ("classic", "phase")}


@pytest.fixture(scope="module")
def spin_logs(logs: dict[str, SimulationLog]) -> dict[str, SimulationLog]:
    out = {a: make_comparison_scenario("panda", a, RATE, seed=1).run(8.0, noise_px=0.5, law="phase")[0]
           for a in ("y", "x")}
    out["z"] = logs["phase"]
    return out


def assert_png(path: Path, width: int, height: int) -> None:
    """A PNG of ``width x height`` px with several distinct colours (not blank)."""
    assert path.is_file()
    img = mpimg.imread(path)
    assert img.shape[:2] == (height, width)
    colours = np.unique((img[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0)
    assert len(colours) >= 8, f"{path.name} looks blank: {len(colours)} colours"


def test_errors_and_velocities(logs: dict[str, SimulationLog], scenario: Scenario, tmp_path: Path) -> None:
    for law, log in logs.items():
        p = plots.plot_errors_and_velocities(log, tmp_path / f"err_{law}.png",
                                             desired_px=scenario.desired_pixels, law=law)
        assert p == tmp_path / f"err_{law}.png"
        assert_png(p, 1000, 1100)
    # without desired points, at another resolution
    assert_png(plots.plot_errors_and_velocities(logs["phase"], tmp_path / "e.png", dpi=50), 500, 550)


def test_errors_and_velocities_rejects_wrong_desired(logs: dict[str, SimulationLog], tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="desired_px"):
        plots.plot_errors_and_velocities(logs["phase"], tmp_path / "e.png", desired_px=np.zeros((3, 2)))


def test_image_trajectories(logs: dict[str, SimulationLog], scenario: Scenario, tmp_path: Path) -> None:
    assert_png(plots.plot_image_trajectories(logs["phase"], scenario, tmp_path / "img.png"), 1200, 750)
    # classic has no trajectory fits: tracks, desired and final points only
    assert_png(plots.plot_image_trajectories(logs["classic"], scenario, tmp_path / "img_c.png"), 1200, 750)


def test_fits_are_drawn_from_the_log(logs: dict[str, SimulationLog]) -> None:
    idx = plots._fit_indices(logs["phase"])
    assert idx and plots._fit_indices(logs["classic"]) == []
    picked = plots._pick(idx, 3)
    assert len(picked) == 3 and picked[0] == idx[0] and picked[-1] == idx[-1]


def test_spin_axes(spin_logs: dict[str, SimulationLog], tmp_path: Path) -> None:
    assert_png(plots.plot_spin_axes(spin_logs, tmp_path / "axes.png"), 1400, 900)
    assert_png(plots.plot_spin_axes({"z": spin_logs["z"]}, tmp_path / "one.png"), 1400, 340)


def test_classic_vs_phase(logs: dict[str, SimulationLog], tmp_path: Path) -> None:
    assert_png(plots.plot_classic_vs_phase(logs["classic"], logs["phase"], tmp_path / "cvp.png"), 1000, 700)


def test_law_comparison(logs: dict[str, SimulationLog], scenario: Scenario, tmp_path: Path) -> None:
    assert_png(plots.plot_law_comparison(logs, scenario, tmp_path / "laws.png"), 1100, 750)
    dtr, drot = plots.pose_errors(logs["phase"], scenario)
    assert dtr.shape == drot.shape == logs["phase"].t.shape
    assert dtr[-1] < 10.0 and drot[-1] < 1.0  # [mm], [deg]: the phase law converged


def test_status_spans() -> None:
    t = np.arange(6) * 0.5
    st = ("hold", "hold", "ok", "observing", "hold", "ok")
    assert plots._spans(t, st, plots.HELD_STATUSES, 0.5) == [(0.0, 1.0), (2.0, 2.5)]
    assert plots._spans(t, st, plots.OBSERVING_STATUSES, 0.5) == [(1.5, 2.0)]
    assert plots._spans(t, ("ok",) * 6, plots.HELD_STATUSES, 0.5) == []


def test_bad_paths_are_named(logs: dict[str, SimulationLog], scenario: Scenario, tmp_path: Path) -> None:
    log = logs["phase"]
    missing = tmp_path / "no" / "such" / "folder" / "e.png"
    with pytest.raises(OSError, match="folder"):
        plots.plot_errors_and_velocities(log, missing)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(OSError, match=r"file\.txt"):
        plots.plot_classic_vs_phase(log, log, a_file / "x.png")
    with pytest.raises(ValueError, match=r"\.png"):
        plots.plot_law_comparison({"phase": log}, scenario, tmp_path / "laws.pdf")
    with pytest.raises(ValueError, match="empty"):
        plots.plot_spin_axes({}, tmp_path / "a.png")
    assert not list(tmp_path.glob("*.png"))


def test_titles_name_the_law_given_and_guess_only_the_phase_law() -> None:
    """on_ellipse and paper runs were both titled 'ellipse', a law that does not exist."""
    ellipses = SimpleNamespace(outputs=[SimpleNamespace(info={"ellipses": []})])
    phase = SimpleNamespace(outputs=[SimpleNamespace(info={"tau": 0.3})])
    assert plots._law_label(ellipses, None) == ""  # type: ignore[arg-type]
    assert plots._law_label(ellipses, "on_ellipse") == " (law: on_ellipse)"  # type: ignore[arg-type]
    assert plots._law_label(phase, None) == " (law: phase)"  # type: ignore[arg-type]


def test_a_marker_has_the_viewers_colour_in_the_plots(logs: dict[str, SimulationLog], scenario: Scenario,
                                                     tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Marker 0 was red in the viewer and its replay, blue (matplotlib's C0) in the plots."""
    figures: list[Any] = []
    new = plots._new_figure
    monkeypatch.setattr(plots, "_new_figure", lambda *a: figures.append(new(*a)) or figures[-1])
    plots.plot_image_trajectories(logs["phase"], scenario, tmp_path / "img.png")
    plots.plot_errors_and_velocities(logs["phase"], tmp_path / "e.png", desired_px=scenario.desired_pixels)
    colors = marker_colors(4)
    image_ax, error_ax = figures[0].axes[0], figures[1].axes[0]
    for i in range(4):  # (each marker's observed track first, then the markers' image errors)
        assert to_rgb(image_ax.lines[2 * i].get_color()) == pytest.approx(colors[i])
        marker_line = next(ln for ln in error_ax.lines if ln.get_label() == f"marker {i}")
        assert to_rgb(marker_line.get_color()) == pytest.approx(colors[i])
