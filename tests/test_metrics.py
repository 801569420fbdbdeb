"""Known answers for the evaluation metrics of DESIGN §6 (``armservo.metrics``): every
convergence and safety figure the README and the tests report comes from these functions."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from armservo.metrics import convergence_time, evaluate, pose_error_modulo_spin
from armservo.scenario import Scenario, make_scenario
from armservo.simulation import SimulationLog

DESIRED = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.5, 0.1, 0.6]))
CENTER = np.array([0.9, 0.2, 0.5])
AXIS = np.array([1.0, 0.5, -0.2]) / np.linalg.norm([1.0, 0.5, -0.2])


def spun(pose: pin.SE3, phi: float) -> pin.SE3:
    """``pose`` rotated by ``phi`` about AXIS through CENTER."""
    R = pin.exp3(AXIS * phi)
    return pin.SE3(R @ pose.rotation, CENTER + R @ (pose.translation - CENTER))


@pytest.mark.parametrize("phi", [0.0, 0.4, -2.0, 3.0])
def test_a_pose_spun_about_the_axis_has_no_error_and_that_phase(phi: float) -> None:
    dt, dr, ph = pose_error_modulo_spin(spun(DESIRED, phi).homogeneous[None], DESIRED, CENTER,
                                        AXIS)
    assert dt[0] < 1e-6 and dr[0] < 1e-5
    assert ph[0] == pytest.approx(phi, abs=1e-4)


def test_a_shift_and_a_tilt_of_the_spun_pose_are_the_error() -> None:
    """No spin phase explains a 5 mm shift along the axis (the error, at the spin's phase) nor
    a 0.5 deg tilt of the camera about an axis across the spin (the rotation error)."""
    perp = np.cross(AXIS, [0.0, 0.0, 1.0])
    perp /= np.linalg.norm(perp)
    base = spun(DESIRED, 1.0)
    shifted = pin.SE3(base.rotation, base.translation + 0.005 * AXIS)
    tilted = pin.SE3(pin.exp3(perp * math.radians(0.5)) @ base.rotation, base.translation)
    dt, dr, ph = pose_error_modulo_spin(np.stack([shifted.homogeneous, tilted.homogeneous]),
                                        DESIRED, CENTER, AXIS)
    assert dt[0] == pytest.approx(0.005, rel=1e-3) and dr[0] < 1e-5
    assert ph[0] == pytest.approx(1.0, abs=1e-3)
    assert dr[1] == pytest.approx(math.radians(0.5), rel=2e-2) and dt[1] < 2e-4


def test_without_an_axis_the_plain_pose_error() -> None:
    other = pin.SE3(pin.exp3(np.array([0.0, 0.0, 0.2])) @ DESIRED.rotation,
                    DESIRED.translation + np.array([0.03, 0.0, 0.04]))
    dt, dr, ph = pose_error_modulo_spin(other.homogeneous[None], DESIRED)
    np.testing.assert_allclose([dt[0], dr[0], ph[0]], [0.05, 0.2, 0.0], atol=1e-12)


@pytest.mark.parametrize(("translation", "rotation", "expected"), [
    ([0.02, 0.005, 0.004, 0.003], [0.0] * 4, 1.0),         # under from t = 1 on
    ([0.005] * 4, [0.0] * 4, 0.0),                          # always under
    ([0.005, 0.02, 0.005, 0.005], [0.0] * 4, 2.0),          # left once: from the last entry
    ([0.005, 0.005, 0.005, 0.02], [0.0] * 4, math.nan),     # not under at the end
    ([0.005] * 4, [0.0, 0.02, 0.0, 0.0], 2.0),              # the rotation too (0.02 rad > 1 deg)
    ([0.01] * 4, [0.0] * 4, math.nan),                      # the tolerance is strict
])
def test_convergence_time_is_when_both_errors_stay_under_their_tolerances(
        translation: list[float], rotation: list[float], expected: float) -> None:
    got = convergence_time([0.0, 1.0, 2.0, 3.0], translation, rotation)
    assert (math.isnan(got) and math.isnan(expected)) or got == expected


@pytest.fixture(scope="module")
def run() -> tuple[Scenario, SimulationLog]:
    sc = make_scenario("ur5", rate=0.5, seed=1)
    log, _ = sc.run(3.0, law="classic")
    return sc, log


def test_evaluate_counts_what_went_wrong(run: tuple[Scenario, SimulationLog]) -> None:
    """A clean log, then the same log with a NaN command, a posture past a limit, a command
    at twice the velocity limit: each counted once, as the sweep's safety verdict needs."""
    sc, log = run
    clean = evaluate(log, sc.arm, sc.desired_pose, sc.target)
    assert clean.nonfinite_commands == 0 and clean.position_limit_violations == 0
    assert clean.max_qdot_ratio <= 1.0 and clean.max_qddot_ratio <= 1.0 + 1e-9

    qdot, q = log.qdot.copy(), log.q.copy()
    qdot[10, 2] = np.nan
    q[20, 1] = sc.arm.q_max[1] + 1e-3
    fast = 2.0 * sc.arm.v_max[4]
    qdot[30, 4] = fast
    bad = evaluate(replace(log, q=q, qdot=qdot), sc.arm, sc.desired_pose, sc.target)
    assert bad.nonfinite_commands == 1
    assert bad.position_limit_violations == 1
    # the ratios over the finite commands (a NaN ratio would compare as within the limits)
    assert bad.max_qdot_ratio == pytest.approx(2.0) and math.isfinite(bad.max_qddot_ratio)

    qdot = log.qdot.copy()
    qdot[30, 4] = fast
    v = evaluate(replace(log, qdot=qdot), sc.arm, sc.desired_pose, sc.target)
    assert v.max_qdot_ratio == pytest.approx(2.0)
    assert v.max_qddot_ratio >= (fast - abs(log.qdot[29, 4])) / log.dt / sc.arm.a_max[4] - 1e-9
    assert v.nonfinite_commands == 0

    # the last command held for dt may carry the arm out: that counts too
    qdot = log.qdot.copy()
    qdot[-1, 0] = (sc.arm.q_max[0] + 1e-3 - log.q[-1, 0]) / log.dt
    out = evaluate(replace(log, qdot=qdot), sc.arm, sc.desired_pose, sc.target)
    assert out.position_limit_violations == 1


def test_evaluate_reports_the_final_pose_error_and_convergence(
        run: tuple[Scenario, SimulationLog]) -> None:
    sc, log = run
    m = evaluate(log, sc.arm, sc.desired_pose, sc.target)
    dt, dr, _ = pose_error_modulo_spin(log.camera_poses, sc.desired_pose, sc.target.center,
                                       sc.target.axis)
    assert m.translation_error_mm == pytest.approx(dt[-1] * 1e3)
    assert m.rotation_error_deg == pytest.approx(math.degrees(dr[-1]))
    assert (math.isnan(m.convergence_time_s) and not (dt[-1] < 0.01 and dr[-1] < math.radians(1)))\
        or m.convergence_time_s == convergence_time(log.t, dt, dr)
    # the start is the scenario's offset from the desired pose, spun or not
    assert dt[0] == pytest.approx(sc.start_offset[0], abs=0.02)
