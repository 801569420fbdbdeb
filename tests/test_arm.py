"""armservo.Arm: integration, limits, inverse kinematics and argument checks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

from armservo import Arm

FloatArray = NDArray[np.float64]


def inside(arm: Arm, rng: np.random.Generator, shrink: float = 0.1) -> FloatArray:
    span = arm.q_max - arm.q_min
    return rng.uniform(arm.q_min + shrink * span, arm.q_max - shrink * span)


# --------------------------------------------------------------------------------------------------
# integrate
# --------------------------------------------------------------------------------------------------
def test_integrate_holds_the_velocity_for_dt(arm: Arm) -> None:
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = inside(arm, rng)
        v = rng.normal(size=arm.nv)
        dt = float(rng.uniform(1e-3, 0.1))
        q1 = arm.integrate(q, v, dt)
        # revolute joints: q + v*dt exactly
        np.testing.assert_allclose(q1, q + v * dt, rtol=0, atol=1e-14)
        # and the camera moved by the integrated twist, to first order
        twist = arm.camera_jacobian(q) @ v
        moved = pin.log6(arm.camera_pose(q).actInv(arm.camera_pose(q1))).vector / dt
        np.testing.assert_allclose(moved, twist, atol=10 * dt * (1 + np.linalg.norm(v)) ** 2)
    np.testing.assert_array_equal(arm.integrate(arm.q_home, np.zeros(arm.nv), 1.0), arm.q_home)


def test_integrate_does_not_modify_its_input(arm: Arm) -> None:
    q = arm.q_home.copy()
    arm.integrate(q, np.ones(arm.nv), 0.1)
    np.testing.assert_array_equal(q, arm.q_home)


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf")])
def test_integrate_rejects_bad_dt(arm: Arm, dt: float) -> None:
    with pytest.raises(ValueError, match="dt"):
        arm.integrate(arm.q_home, np.zeros(arm.nv), dt)


def test_integrate_rejects_bad_velocity(arm: Arm) -> None:
    with pytest.raises(ValueError, match="qdot"):
        arm.integrate(arm.q_home, np.zeros(arm.nv + 1), 0.1)
    with pytest.raises(ValueError, match="qdot"):
        arm.integrate(arm.q_home, np.full(arm.nv, np.nan), 0.1)


# --------------------------------------------------------------------------------------------------
# within_limits
# --------------------------------------------------------------------------------------------------
def test_within_limits(arm: Arm) -> None:
    assert arm.within_limits(arm.q_home)
    assert arm.within_limits(arm.q_min) and arm.within_limits(arm.q_max)
    for j in range(arm.nq):
        for bound, sign in ((arm.q_max, 1.0), (arm.q_min, -1.0)):
            q = arm.q_home.copy()
            q[j] = bound[j] + sign * 1e-6
            assert not arm.within_limits(q), (j, sign)
            q[j] = bound[j] + sign * 1e-10  # inside the default tolerance
            assert arm.within_limits(q)
            assert not arm.within_limits(q, tol=0.0)
            q[j] = bound[j] + sign * 0.1
            assert arm.within_limits(q, tol=0.2)


# --------------------------------------------------------------------------------------------------
# check_q and the shape errors of every q-taking method
# --------------------------------------------------------------------------------------------------
def bad_qs(arm: Arm) -> list[object]:
    return [np.zeros(arm.nq - 1), np.zeros(arm.nq + 1), np.zeros((1, arm.nq)),
            np.zeros((arm.nq, 1)), 0.0, [], np.full(arm.nq, np.nan),
            np.r_[np.zeros(arm.nq - 1), np.inf]]


@pytest.mark.parametrize("method", ["check_q", "camera_pose", "camera_jacobian",
                                    "camera_kinematics", "within_limits"])
def test_q_shape_and_value_errors_name_q(arm: Arm, method: str) -> None:
    for q in bad_qs(arm):
        with pytest.raises(ValueError, match="q"):
            getattr(arm, method)(q)


def test_check_q_returns_a_float_vector(arm: Arm) -> None:
    q = arm.check_q([0] * arm.nq)
    assert q.dtype == np.float64 and q.shape == (arm.nq,)
    with pytest.raises(TypeError, match="q"):
        arm.check_q(["a"] * arm.nq)


def test_integrate_rejects_bad_q(arm: Arm) -> None:
    with pytest.raises(ValueError, match="q"):
        arm.integrate(np.zeros(arm.nq + 1), np.zeros(arm.nv), 0.1)


# --------------------------------------------------------------------------------------------------
# inverse kinematics
# --------------------------------------------------------------------------------------------------
def test_inverse_kinematics_reaches_a_reachable_pose(arm: Arm) -> None:
    rng = np.random.default_rng(42)
    for _ in range(5):
        # a pose known to be reachable: that of a configuration near home
        q_goal = np.clip(arm.q_home + rng.uniform(-0.3, 0.3, arm.nq), arm.q_min, arm.q_max)
        target = arm.camera_pose(q_goal)
        q, ok = arm.inverse_kinematics(target)
        assert ok
        assert arm.within_limits(q, tol=0.0)
        err = pin.log6(arm.camera_pose(q).actInv(target)).vector
        assert np.linalg.norm(err) < 1e-6


def test_inverse_kinematics_from_given_start(arm: Arm) -> None:
    rng = np.random.default_rng(1)
    for _ in range(5):
        q0 = inside(arm, rng, 0.3)
        target = arm.camera_pose(q0 + rng.uniform(-0.2, 0.2, arm.nq))  # reachable
        assert np.linalg.norm(pin.log6(arm.camera_pose(q0).actInv(target)).vector) > 1e-2
        q, ok = arm.inverse_kinematics(target, q0)
        assert ok and arm.within_limits(q, tol=0.0)
        np.testing.assert_allclose(arm.camera_pose(q).homogeneous, target.homogeneous,
                                   atol=1e-6)


def test_inverse_kinematics_unreachable_pose_reports_failure_within_limits(arm: Arm) -> None:
    target = pin.SE3(np.eye(3), np.array([5.0, 0.0, 0.5]))  # 5 m away: out of reach
    q, ok = arm.inverse_kinematics(target, iterations=100)
    assert not ok
    assert np.all(np.isfinite(q))
    assert arm.within_limits(q, tol=0.0)


def test_inverse_kinematics_rejects_bad_start(arm: Arm) -> None:
    with pytest.raises(ValueError, match="q"):
        arm.inverse_kinematics(arm.camera_pose(arm.q_home), np.zeros(arm.nq + 2))


def test_repr_and_sizes(panda: Arm, ur5: Arm) -> None:
    assert (panda.nq, panda.nv, ur5.nq, ur5.nv) == (7, 7, 6, 6)
    assert "panda" in repr(panda) and "ur5" in repr(ur5)
