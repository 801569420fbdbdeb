"""The camera speed limits of :class:`VisualServo` (``max_camera_speed``, ``max_camera_rate``).

A tick whose task would move the camera faster than allowed is solved with λ scaled down
(``ServoOutput.speed_scale``): the same image-space direction, slower. Closed loops judged on the
truth, as everywhere (DESIGN §6).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from armservo import Arm, ServoStatus
from armservo.scenario import Scenario, make_scenario
from armservo.simulation import SimulationLog
from armservo.target import grid_target

FloatArray = NDArray[np.float64]

FAR = {"offset_m": (0.15, 0.25), "offset_deg": (20.0, 45.0)}


def speeds(log: SimulationLog) -> tuple[FloatArray, FloatArray]:
    """Commanded camera linear [m/s] and angular [rad/s] speeds per tick."""
    tw = np.array([o.camera_twist for o in log.outputs])
    return np.linalg.norm(tw[:, :3], axis=1), np.linalg.norm(tw[:, 3:], axis=1)


def assert_safe(log: SimulationLog, arm: Arm) -> None:
    assert np.all(np.isfinite(log.qdot))
    q_all = np.vstack([log.q, log.final_q])
    assert np.all(q_all >= arm.q_min) and np.all(q_all <= arm.q_max)
    assert np.all(np.abs(log.qdot) <= arm.v_max + 1e-9)
    qddot = np.diff(np.vstack([np.zeros(arm.nv), log.qdot]), axis=0) / log.dt
    assert np.all(np.abs(qddot) <= arm.a_max + 1e-6)


@pytest.fixture(scope="module")
def scene(panda: Arm) -> Scenario:
    return make_scenario(panda, seed=0)


@pytest.mark.parametrize("name", ["max_camera_speed", "max_camera_rate"])
@pytest.mark.parametrize("bad", [0.0, -0.3, math.nan, math.inf])
def test_bad_limits_raise_naming_them(scene: Scenario, name: str, bad: float) -> None:
    with pytest.raises(ValueError, match=name):
        scene.servo(law="classic", **{name: bad})
    with pytest.raises(TypeError, match=name):
        scene.servo(law="classic", **{name: "fast"})


def test_speed_scale_known_answers(scene: Scenario) -> None:
    s = scene.servo(law="classic", max_camera_speed=0.3, max_camera_rate=0.5)
    assert s._speed_scale(np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0])) == pytest.approx(0.5)
    assert s._speed_scale(np.array([0.0, 0.3, 0.4, 0.0, 0.0, 0.0])) == pytest.approx(0.6)
    assert s._speed_scale(np.array([0.0, 0.0, 0.0, 0.0, 0.0, -2.0])) == pytest.approx(0.25)
    assert s._speed_scale(np.array([0.6, 0.0, 0.0, 2.0, 0.0, 0.0])) == pytest.approx(0.25)
    assert s._speed_scale(np.array([0.1, 0.1, 0.1, 0.2, 0.2, 0.2])) == 1.0
    free = scene.servo(law="classic", max_camera_speed=None)
    assert free._speed_scale(np.array([100.0, 0, 0, 100.0, 0, 0])) == 1.0
    assert scene.servo(law="classic").max_camera_speed == 0.3  # on by default


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_far_start_asks_at_most_the_capped_speed(robot: str, request: pytest.FixtureRequest
                                                 ) -> None:
    """Classic IBVS on a still target from far starts (15-25 cm, 20-45°): uncapped, the
    camera moves at up to 0.28-0.42 m/s; capped at 0.15 m/s it moves at that speed, a few
    % more only while the arm decelerates within its acceleration limits, and still
    converges. Seed 1 of the UR5 (near the wrist singularity) loses its markers uncapped."""
    arm: Arm = request.getfixturevalue(robot)
    cap = 0.15
    for seed in (0, 2):
        sc = make_scenario(arm, seed=seed, **FAR)  # type: ignore[arg-type]
        free, m_free = sc.run(15.0, law="classic", max_camera_speed=None)
        capped, m_cap = sc.run(15.0, law="classic", max_camera_speed=cap)
        v_free, v_cap = speeds(free)[0], speeds(capped)[0]
        print(f"\n{robot} seed {seed}: max camera speed {v_free.max():.3f} m/s uncapped "
              f"(converged {m_free.convergence_time_s:.1f} s), {v_cap.max():.3f} m/s capped "
              f"(converged {m_cap.convergence_time_s:.1f} s)")
        assert v_free.max() > 1.5 * cap
        assert v_cap.max() <= 1.05 * cap
        scale = np.array([o.speed_scale for o in capped.outputs])
        assert np.all((scale > 0) & (scale <= 1)) and np.any(scale < 0.9)
        assert all(o.speed_scale == 1.0 for o in free.outputs)
        for m in (m_free, m_cap):
            assert m.convergence_time_s is not None and m.convergence_time_s <= 6.0
            assert m.translation_error_mm < 1.0
        assert_safe(capped, arm)
    sc = make_scenario(arm, seed=1, **FAR)  # type: ignore[arg-type]
    _, m = sc.run(15.0, law="classic", max_camera_speed=cap)
    assert m.convergence_time_s is not None and m.translation_error_mm < 1.0


def test_angular_cap(panda: Arm) -> None:
    sc = make_scenario(panda, seed=2, **FAR)  # type: ignore[arg-type]
    free, _ = sc.run(10.0, law="classic", max_camera_speed=None)
    capped, m = sc.run(10.0, law="classic", max_camera_speed=None, max_camera_rate=0.3)
    w_free, w_cap = speeds(free)[1], speeds(capped)[1]
    print(f"\nmax camera rate {w_free.max():.3f} rad/s uncapped, {w_cap.max():.3f} capped at 0.3")
    assert w_free.max() > 0.45 and w_cap.max() <= 0.3 * 1.05
    assert m.convergence_time_s is not None and m.rotation_error_deg < 0.1
    assert_safe(capped, panda)


def test_a_held_frame_is_not_scaled(scene: Scenario) -> None:
    s = scene.servo(law="classic", max_camera_speed=0.01)
    out = s.step(0.0, scene.q_start, np.full((4, 2), np.nan))
    assert out.status is ServoStatus.HOLD and out.speed_scale == 1.0


def test_the_cap_keeps_the_tumbling_rate_estimate(ur5: Arm) -> None:
    """The UR5's far start with 16 markers spinning at 1 rad/s (the benchmark's case): uncapped,
    its first moves reach 0.8 m/s, and the traces compensated across them send ω to 0.997-1.093
    rad/s (converged at 8.1 s; 8.3 s before the fold); capped at the default 0.3 m/s, ω stays
    within 0.99-1.03 rad/s and the arm converges at 7.2 s. Before the depth search
    (``depth_search=False``: samples compensated with Ẑ = 0.4 m, the target being at 0.6 m) ω
    went to 0.77-1.15 rad/s uncapped (converged at 13.0 s; earlier code ended 340 mm off or at
    23.8 s, by the BLAS kernel's round-off) and 0.96-1.00 capped (7.6 s)."""
    sc = make_scenario(ur5, target=grid_target(16), rate=1.0, standoff=0.4, seed=1, **FAR)
    log, m = sc.run(20.0, noise_px=0.5, seed=0, law="phase")
    free, _ = sc.run(8.0, noise_px=0.5, seed=0, law="phase", max_camera_speed=None)
    omega: dict[str, list[float]] = {}
    for name, run in (("capped", log), ("uncapped", free)):
        omega[name] = [o.info["omega"] for o in run.outputs if o.status is ServoStatus.OK]
        print(f"\n{name}: ω over the acting ticks {min(omega[name]):.3f}-{max(omega[name]):.3f} "
              f"rad/s, max camera speed {speeds(run)[0].max():.3f} m/s")
    assert min(omega["capped"]) >= 0.95 and max(omega["capped"]) <= 1.05
    def drift(w: list[float]) -> float:
        return max(abs(v - 1.0) for v in w)  # [rad/s] from the true rate

    assert drift(omega["uncapped"]) > 2 * drift(omega["capped"])
    # the depth the traces compensate with: farther than Ẑ = 0.4 m while the target is (0.47 m
    # at 3 s), Ẑ again at the goal, whose view is the desired one
    depth = [o.info["depth"] for o in log.outputs if o.status is ServoStatus.OK]
    assert max(depth) > 0.44 and abs(depth[-1] - 0.4) < 0.01
    assert speeds(free)[0].max() > 0.6 and speeds(log)[0].max() <= 0.3 * 1.05
    assert m.convergence_time_s is not None and m.convergence_time_s <= 16.0
    assert m.translation_error_mm < 2.0 and m.rotation_error_deg < 0.3
    assert_safe(log, ur5)
