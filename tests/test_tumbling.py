"""Closed-loop acceptance on the tumbling satellite mock-up (issue: the tumbling-object servo).

Scenario (all seeded): camera at 30 fps, target spinning at 0.5 rad/s about an axis along the
desired camera's x, y, z or an oblique direction, 4 markers, start 15-25 cm and 20-45 deg away,
standoff 0.4 m, pixel noise 0.5 px. The controller sees only (t, q, pixels).
Each run is simulated once per session (cached) and several tests read its metrics.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import pytest
from conftest import assert_safe

from armservo.laws import LawStatus
from armservo.metrics import Metrics
from armservo.scenario import Scenario, make_scenario
from armservo.servo import ServoStatus
from armservo.simulation import SimulationLog
from armservo.target import satellite_mockup

RATE = 0.5  # [rad/s]
REV = 2 * math.pi / RATE  # one revolution [s]
EIGHT_REVS = 8 * REV + 0.5
AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
        "oblique": (1.0, 1.0, 1.0)}


@cache
def scenario(robot: str, axis: str, rate: float = RATE) -> Scenario:
    return make_scenario(robot, target=satellite_mockup(), rate=rate, axis_camera=AXES[axis],
                         standoff=0.4, seed=1, offset_m=(0.15, 0.25), offset_deg=(20, 45))


@cache
def run(robot: str, axis: str, law: str, mode: str = "continuous", duration: float = EIGHT_REVS,
        rate: float = RATE) -> tuple[SimulationLog, Metrics]:
    sc = scenario(robot, axis, rate)
    log, m = sc.run(duration, noise_px=0.5, seed=0, law=law, mode=mode)
    print(f"\n{robot} {axis} {law} {mode}: {m.summary()}")
    return log, m


@pytest.mark.parametrize("axis", list(AXES))
def test_phase_continuous_reaches_the_desired_pose(axis: str) -> None:
    _, m = run("panda", axis, "phase")
    assert_safe(m)
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5
    assert m.convergence_time_s <= 8 * REV
    # joint velocities decay: max |q̇| over the last revolution
    assert m.max_qdot_window < 0.01


@pytest.mark.parametrize("axis", list(AXES))
def test_phase_stop_and_go_reaches_the_desired_pose_observing_at_rest(axis: str) -> None:
    log, m = run("panda", axis, "phase", "stop_and_go", duration=16 * REV)
    assert_safe(m)
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5
    # Until it converged the arm spent most ticks holding still to observe (0.75 rev per
    # cycle), moving 1/λ between observations.
    before = np.asarray(log.status)[np.asarray(log.t) < m.convergence_time_s]
    assert np.mean(before == "observing") > 0.7
    _, mc = run("panda", axis, "phase")
    print(f"\nstop-and-go / continuous convergence time ({axis}): "
          f"{m.convergence_time_s:.1f} s / {mc.convergence_time_s:.1f} s, "
          f"{100 * np.mean(before == 'observing'):.0f} % of the ticks before it observing")


@pytest.mark.parametrize("axis", list(AXES))
def test_classic_does_not_settle_on_a_tumbling_target(axis: str) -> None:
    """Classic IBVS chases the moving points (DESIGN §4): a proportional law behind points moving
    at a steady rate lags them, so the image error stays tens of pixels and the arm never comes
    to rest. (The pose modulo spin may still end near the desired one: within the camera speed
    limit the chase about the oblique axis ended 5 mm from it modulo spin while the joints moved
    at up to 2.2 rad/s; uncapped it stayed 3-31 cm off.)"""
    log, m = run("panda", axis, "classic")
    assert_safe(m)
    last_rev = log.t >= log.t[-1] - REV
    lag = np.nanmedian(log.image_error_px[last_rev])
    print(f"median image error over the last revolution: {lag:.1f} px")
    assert lag > 5.0
    assert m.max_camera_speed_window > 0.05 and m.max_qdot_window > 0.1
    _, mp = run("panda", axis, "phase")  # the phase law, on the same run, settles
    assert mp.max_qdot_window < 0.01


def test_classic_converges_on_a_still_satellite() -> None:
    _, m = run("panda", "z", "classic", duration=20.0, rate=0.0)
    assert_safe(m)
    # 0.5 px of noise on 4 points keeps a noise-driven jitter (no averaging in classic IBVS)
    assert m.translation_error_mm < 2.0 and m.rotation_error_deg < 0.3
    assert m.convergence_time_s < 10.0


@pytest.mark.parametrize("axis", ["z", "y"])
def test_paper_law_drives_the_markers_out_of_view(axis: str) -> None:
    """Eq. 15 is zero only when each desired point is its ellipse *centre*. The four corner
    markers' ellipses have centres far from the desired corners (for z all four share one
    centre): the task is contradictory, the camera is driven off until the markers leave the
    image, and the servo holds (no task, no limit violated). About z it then stays at rest.
    About y the markers come back into view now and then, and each time the servo chases the
    task again (since the fold; before, this run lost them for good after 2.3 s of task): held
    on much of the last revolution, and never near the pose."""
    log, m = run("panda", axis, "paper")
    assert_safe(m)
    assert m.translation_error_mm > 100.0
    late = log.outputs[-int(REV * 30):]
    held = [o.status is ServoStatus.HOLD for o in late]
    if axis == "z":
        assert all(held)
        assert all(np.all(o.qdot == 0.0) for o in late)
    else:
        assert sum(held) > len(late) / 4  # (60 % in this run)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_on_ellipse_puts_desired_points_on_the_ellipses_but_not_the_pose(axis: str) -> None:
    """The stated intent of the paper: each desired point ends on its marker's ellipse (image
    residual well under a pixel), but 4 markers give 4 constraints for 6 DoF: the camera stops
    somewhere on a 2-D family of poses, which one depends on the run (it may or may not be the
    desired pose, so the pose error is reported, not asserted). Nor does every run get there, as
    on_ellipse runs of the sweep do not (``moving``, ``stalled``): one of 16 (about y, noise seed
    0, with OpenBLAS's SkylakeX kernels; not with its Haswell ones) ended in a limit cycle, 7 px
    off and moving at 0.4 rad/s; one of 8 about x (noise seed 1, after the refits' kernels moved
    ω by ~1e-7) left two markers on a 0.7 rad arc at 39 s and held there, 156 mm off, its traces
    too short to fit. So three noise seeds, of which at least two must come to rest on the
    ellipses; every run safe."""
    at_rest = 0
    for seed in (0, 1, 2):
        log, m = run("panda", axis, "on_ellipse") if seed == 0 else \
            scenario("panda", axis).run(EIGHT_REVS, noise_px=0.5, seed=seed, law="on_ellipse")
        print(f"\nnoise seed {seed}: {m.summary()}")
        assert_safe(m)
        final = log.outputs[-1]
        if final.status is ServoStatus.OK:
            assert final.error.shape == (4,), "one row per marker"
            at_rest += m.image_error_px < 0.5 and m.max_qdot_window < 0.01
    assert at_rest >= 2


@pytest.mark.parametrize("axis", ["z", "x"])
def test_ur5_phase_continuous_converges(axis: str) -> None:
    _, m = run("ur5", axis, "phase")
    assert_safe(m)
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5
    assert m.convergence_time_s <= 8 * REV


def test_still_target_degrades_to_classic_ibvs() -> None:
    log, m = run("panda", "z", "phase", duration=20.0, rate=0.0)
    assert_safe(m)
    assert ServoStatus.STILL_TARGET.value in log.status
    assert log.outputs[-1].law_status is LawStatus.STILL_TARGET
    assert m.translation_error_mm < 2.0 and m.rotation_error_deg < 0.3
    assert m.convergence_time_s < 10.0


def test_markers_hidden_for_two_seconds() -> None:
    """All markers vanish for 2 s mid-approach: the traces keep their samples, the servo keeps
    a finite, in-limit command, and it still converges."""
    sc = scenario("panda", "z")
    t_hide = 20.0
    log, m = sc.run(EIGHT_REVS, noise_px=0.5, seed=0, world_options={"blackouts": [(t_hide, 22.0)]},
                    law="phase")
    assert_safe(m)
    hidden = (log.t >= t_hide) & (log.t < 22.0)
    assert np.all(np.isnan(log.pixels[hidden]))
    assert all(o.n_visible == 0 for o, h in zip(log.outputs, hidden, strict=True) if h)
    assert np.all(np.isfinite(log.qdot))
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5


def test_phase_continuous_with_more_markers_than_the_omega_search_uses() -> None:
    """16 markers on the satellite's face (the benchmark's grid), spinning at 1 rad/s: ω is
    searched on the 8 seen most (only those compensated over its long window), the fits and the
    law use all 16, and the arm reaches the desired pose as with 4 markers."""
    from armservo.target import grid_target

    sc = make_scenario("ur5", target=grid_target(16), rate=1.0, standoff=0.4, seed=1,
                       offset_m=(0.15, 0.25), offset_deg=(20, 45))
    servo = sc.servo(law="phase")
    assert servo.k == 16 and servo.law.traces is not None and servo.law.traces.omega_markers == 8
    _, m = sc.run(40.0, noise_px=0.5, seed=0, law="phase")
    print(f"\nur5 grid16 phase continuous: {m.summary()}")
    assert_safe(m)
    assert m.translation_error_mm <= 2.0 and m.rotation_error_deg <= 0.3
    assert m.convergence_time_s <= 30.0 and m.max_qdot_window < 0.02
