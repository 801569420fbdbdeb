"""Interaction matrices and the frame conventions that link them to the arm (DESIGN §1).

Finite differences of the true geometry, never of the formulas under test:

1. the point interaction matrix against the projection of a static 3D point when the camera
   moves by a small twist: camera pose ``M -> M·exp6(ε·ξ)``, so the point seen from the new
   camera is ``exp6(ε·ξ)⁻¹·P``;
2. the arm's camera Jacobian against ``log6(pose(q)⁻¹·pose(q + ε·dq))/ε``;
3. the composition: d(pixel)/dq of a fixed world point projected through ``arm.camera_pose(q)``
   equals ``diag(fx, fy)·L·J_c``. This proves that the LOCAL Jacobian and the optical axes of the
   camera frame are the ones the interaction matrix assumes.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from numpy.typing import NDArray

from armservo import Arm, Camera
from armservo.interaction import point_interaction

FloatArray = NDArray[np.float64]

# Points in the camera frame [m]: on the axis, off-axis in every quadrant, near and far.
POINTS = np.array([
    [0.0, 0.0, 0.5],
    [0.1, -0.05, 0.4],
    [-0.2, 0.15, 1.2],
    [0.3, 0.25, 0.8],
    [-0.05, -0.3, 0.3],
    [0.6, -0.4, 2.5],
])


def normalised(P: FloatArray) -> FloatArray:
    """(k, 2) normalised image coordinates of camera-frame points (k, 3)."""
    return P[:, :2] / P[:, 2:3]


def seen_after_camera_motion(P: FloatArray, twist: FloatArray, eps: float) -> FloatArray:
    """Normalised coordinates of static points P once the camera has moved by exp6(eps*twist)."""
    M = pin.exp6(pin.Motion(eps * twist))
    return normalised(np.array([M.actInv(p) for p in P]))


# --------------------------------------------------------------------------------------------------
# the point interaction matrix
# --------------------------------------------------------------------------------------------------
def test_point_interaction_known_answer() -> None:
    x, y, Z = 0.1, -0.2, 2.0
    expected = np.array([
        [-0.5, 0.0, 0.05, -0.02, -1.01, -0.2],
        [0.0, -0.5, -0.1, 1.04, 0.02, -0.1],
    ])
    np.testing.assert_allclose(point_interaction([[x, y]], Z), expected, rtol=0, atol=1e-15)


def test_point_interaction_stacking_and_per_point_depth() -> None:
    xy = normalised(POINTS)
    Z = POINTS[:, 2]
    L = point_interaction(xy, Z)
    assert L.shape == (2 * len(POINTS), 6)
    for i in range(len(POINTS)):
        np.testing.assert_array_equal(L[2 * i:2 * i + 2], point_interaction(xy[i:i + 1], Z[i]))
    # a scalar depth applies to every point
    L1 = point_interaction(xy, 0.7)
    np.testing.assert_allclose(L1[0::2, 0], -1 / 0.7)
    np.testing.assert_allclose(L1[1::2, 1], -1 / 0.7)


@pytest.mark.parametrize("axis", range(6), ids=["vx", "vy", "vz", "wx", "wy", "wz"])
def test_point_interaction_matches_finite_differences_per_twist_component(axis: int) -> None:
    twist = np.zeros(6)
    twist[axis] = 1.0
    eps = 1e-5
    fd = (seen_after_camera_motion(POINTS, twist, eps)
          - seen_after_camera_motion(POINTS, twist, -eps)) / (2 * eps)
    L = point_interaction(normalised(POINTS), POINTS[:, 2])
    predicted = (L @ twist).reshape(-1, 2)
    assert np.max(np.abs(fd)) > 0.1  # every component moves some point: not a vacuous check
    np.testing.assert_allclose(predicted, fd, rtol=1e-7, atol=1e-8)


def test_point_interaction_matches_finite_differences_random_twists() -> None:
    rng = np.random.default_rng(7)
    eps = 1e-5
    for _ in range(20):
        P = np.column_stack([rng.uniform(-0.5, 0.5, 5), rng.uniform(-0.5, 0.5, 5),
                             rng.uniform(0.2, 3.0, 5)])
        twist = rng.normal(size=6)
        fd = (seen_after_camera_motion(P, twist, eps)
              - seen_after_camera_motion(P, twist, -eps)) / (2 * eps)
        L = point_interaction(normalised(P), P[:, 2])
        np.testing.assert_allclose((L @ twist).reshape(-1, 2), fd, rtol=1e-6, atol=1e-7)


def test_wrong_depth_is_detected_by_the_finite_difference_check() -> None:
    """Control: the check above is sensitive to the depth (translation columns)."""
    twist = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    eps = 1e-5
    fd = (seen_after_camera_motion(POINTS, twist, eps)
          - seen_after_camera_motion(POINTS, twist, -eps)) / (2 * eps)
    wrong = (point_interaction(normalised(POINTS), 2 * POINTS[:, 2]) @ twist).reshape(-1, 2)
    assert np.max(np.abs(wrong - fd)) > 0.1


# --------------------------------------------------------------------------------------------------
# the arm's camera Jacobian
# --------------------------------------------------------------------------------------------------
def inside_limits(arm: Arm, rng: np.random.Generator) -> FloatArray:
    span = arm.q_max - arm.q_min
    return rng.uniform(arm.q_min + 0.1 * span, arm.q_max - 0.1 * span)


def fd_twist(arm: Arm, q: FloatArray, dq: FloatArray, eps: float) -> FloatArray:
    """Central finite difference of the camera twist (LOCAL frame) for joint motion dq."""
    M_minus = arm.camera_pose(q - eps * dq)
    M_plus = arm.camera_pose(q + eps * dq)
    M0 = arm.camera_pose(q)
    # log6(M(q)⁻¹ M(q ± ε dq)) ≈ ±ε J dq; central difference of the two
    return (pin.log6(M0.actInv(M_plus)).vector - pin.log6(M0.actInv(M_minus)).vector) / (2 * eps)


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_camera_jacobian_matches_finite_difference_twist(robot: str,
                                                         request: pytest.FixtureRequest) -> None:
    arm: Arm = request.getfixturevalue(robot)
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(8):
        q = inside_limits(arm, rng)
        J = arm.camera_jacobian(q)
        assert J.shape == (6, arm.nv)
        directions = [*np.eye(arm.nv), rng.normal(size=arm.nv)]
        for dq in directions:
            np.testing.assert_allclose(J @ dq, fd_twist(arm, q, dq, eps), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_camera_jacobian_is_not_the_world_frame_jacobian(robot: str,
                                                         request: pytest.FixtureRequest) -> None:
    """Control: the finite-difference twist is in the camera frame, not the world frame; the
    check above would fail for a WORLD or LOCAL_WORLD_ALIGNED Jacobian."""
    arm: Arm = request.getfixturevalue(robot)
    q = arm.q_home
    J_local = arm.camera_jacobian(q)
    J_aligned = pin.computeFrameJacobian(arm.model, arm.data, q, arm.camera_frame_id,
                                         pin.LOCAL_WORLD_ALIGNED)
    assert np.max(np.abs(J_local - J_aligned)) > 0.1


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_camera_kinematics_do_not_depend_on_previous_calls(robot: str,
                                                           request: pytest.FixtureRequest) -> None:
    arm: Arm = request.getfixturevalue(robot)
    rng = np.random.default_rng(3)
    q1, q2 = inside_limits(arm, rng), inside_limits(arm, rng)
    pose1, J1 = arm.camera_kinematics(q1)
    arm.camera_pose(q2)
    arm.camera_jacobian(q2)
    np.testing.assert_array_equal(arm.camera_jacobian(q1), J1)
    pose1b, J1b = arm.camera_kinematics(q1)
    np.testing.assert_array_equal(pose1b.homogeneous, pose1.homogeneous)
    np.testing.assert_array_equal(J1b, J1)
    np.testing.assert_allclose(arm.camera_pose(q1).homogeneous, pose1.homogeneous, atol=1e-15)


# --------------------------------------------------------------------------------------------------
# composition: pixels of a world point through the arm's camera pose
# --------------------------------------------------------------------------------------------------
def pixels_of_world_point(arm: Arm, camera: Camera, q: FloatArray,
                          P_world: FloatArray) -> FloatArray:
    M = arm.camera_pose(q)
    return camera.project((P_world - M.translation) @ M.rotation)


@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_pixel_jacobian_is_interaction_times_camera_jacobian(
        robot: str, camera: Camera, request: pytest.FixtureRequest) -> None:
    arm: Arm = request.getfixturevalue(robot)
    rng = np.random.default_rng(5)
    eps = 1e-6
    scale = np.diag([camera.fx, camera.fy])
    for _ in range(6):
        q = inside_limits(arm, rng)
        M = arm.camera_pose(q)
        # a few points in front of the camera, placed in the world, then held fixed
        P_cam = np.column_stack([rng.uniform(-0.15, 0.15, 4), rng.uniform(-0.1, 0.1, 4),
                                 rng.uniform(0.3, 1.0, 4)])
        P_world = P_cam @ M.rotation.T + M.translation
        s = pixels_of_world_point(arm, camera, q, P_world)
        np.testing.assert_allclose(s, camera.project(P_cam), atol=1e-9)
        L = point_interaction(normalised(P_cam), P_cam[:, 2])
        J = arm.camera_jacobian(q)
        predicted = np.vstack([scale @ L[2 * i:2 * i + 2] @ J for i in range(len(P_cam))])
        fd = np.zeros_like(predicted)
        for j in range(arm.nv):
            dq = np.zeros(arm.nv)
            dq[j] = eps
            d = (pixels_of_world_point(arm, camera, q + dq, P_world)
                 - pixels_of_world_point(arm, camera, q - dq, P_world)) / (2 * eps)
            fd[:, j] = d.ravel()
        assert np.max(np.abs(fd)) > 10.0  # px/rad: the joints do move the image
        np.testing.assert_allclose(predicted, fd, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize(("xy", "depth", "message"), [
    (np.zeros((4, 3)), 0.5, r"xy must have shape \(k, 2\), got \(4, 3\)"),
    (np.zeros(2), 0.5, r"xy must have shape \(k, 2\), got \(2,\)"),
    (np.zeros((1, 2)), 0.0, "depth must be finite and > 0"),
    (np.zeros((1, 2)), np.nan, "depth must be finite and > 0"),
    (np.zeros((2, 2)), [0.5, -0.5], "depth must be finite and > 0"),
    (np.zeros((3, 2)), [1.0, 2.0], r"depth must be a scalar or of shape \(3,\), got \(2,\)"),
])
def test_point_interaction_checks_its_arguments(xy: object, depth: object, message: str) -> None:
    """A (4, 3) array was read as 6 points, a zero depth gave infinite rows."""
    with pytest.raises(ValueError, match=message):
        point_interaction(xy, depth)  # type: ignore[arg-type]
