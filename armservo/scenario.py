"""Scenarios: a desired view of a target, a start posture, and the world/servo built from them.

The desired pixels come from placing the camera at a desired arm configuration and rendering the
target at phase 0 (DESIGN §6). The start posture is a seeded random camera offset, solved by IK.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from armservo._validate import as_points, as_vector, count, positive
from armservo.arm import Arm
from armservo.camera import Camera
from armservo.metrics import Metrics, evaluate
from armservo.servo import VisualServo
from armservo.simulation import SimulationLog, World, simulate
from armservo.target import RigidTarget, square_markers

FloatArray = NDArray[np.float64]

#: body <- camera-facing orientation: body z toward the camera, body x along image x.
_FACING = pin.SE3(np.diag([1.0, -1.0, -1.0]), np.zeros(3))


@dataclass(frozen=True)
class Scenario:
    """A servoing problem with its truth.

    Attributes:
        arm, camera: the robot and its camera.
        target: the world's target (truth).
        q_desired: configuration giving the desired view.
        q_start: start configuration.
        desired_pose: world <- camera at ``q_desired``.
        desired_pixels: (k, 2) target markers seen from ``desired_pose`` at phase 0 [px].
        standoff: depth of the markers in the desired view [m], the user's depth estimate.
    """

    arm: Arm
    camera: Camera
    target: RigidTarget
    q_desired: FloatArray
    q_start: FloatArray
    desired_pose: pin.SE3
    desired_pixels: FloatArray
    standoff: float

    def world(self, noise_px: float = 0.0, seed: int = 0, **kw: Any) -> World:
        """The simulated world of this scenario."""
        return World(self.arm, self.camera, self.target, noise_px=noise_px, seed=seed, **kw)

    def servo(self, **kw: Any) -> VisualServo:
        """A servo for this scenario; ``depth`` defaults to the standoff (a user's estimate)."""
        kw.setdefault("depth", self.standoff)
        return VisualServo(self.arm, self.camera, self.desired_pixels, **kw)

    def run(self, duration: float, noise_px: float = 0.0, seed: int = 0,
            world_options: dict[str, Any] | None = None,
            **servo_kw: Any) -> tuple[SimulationLog, Metrics]:
        """Closed-loop run from ``q_start`` and its metrics.

        Args:
            duration: simulated time [s].
            noise_px, seed: pixel noise of the world.
            world_options: more :class:`~armservo.simulation.World` options (``blackouts``...).
            servo_kw: :class:`~armservo.servo.VisualServo` options (``law``, ``mode``...).
        """
        world = self.world(noise_px, seed, **(world_options or {}))
        log = simulate(self.servo(**servo_kw), world, self.q_start, duration)
        return log, evaluate(log, self.arm, self.desired_pose, self.target)

    @property
    def start_offset(self) -> tuple[float, float]:
        """Start camera pose's distance from the desired pose: ([m], [deg])."""
        T = self.desired_pose.actInv(self.arm.camera_pose(self.q_start))
        return float(np.linalg.norm(T.translation)), float(np.degrees(np.linalg.norm(pin.log3(T.rotation))))


def place_target(desired_pose: pin.SE3, markers: FloatArray, standoff: float) -> pin.SE3:
    """world <- body putting the markers' mean depth at ``standoff`` on the optical axis,
    body z facing the camera."""
    depth_body = standoff + float(np.mean(markers[:, 2]))
    return desired_pose * pin.SE3(np.eye(3), np.array([0.0, 0.0, depth_body])) * _FACING


def _range(value: ArrayLike, name: str) -> tuple[float, float]:
    """``(low, high)`` with ``0 <= low <= high``, or a ValueError naming ``name``."""
    lo, hi = as_vector(value, 2, name)
    if not 0 <= lo <= hi:
        raise ValueError(f"{name} must be a range (low, high) with 0 <= low <= high, got "
                         f"{tuple(np.asarray(value).tolist())}")
    return float(lo), float(hi)


def make_scenario(
    arm: Arm | str,
    *,
    camera: Camera | None = None,
    markers: ArrayLike | None = None,
    normals: ArrayLike | None = None,
    standoff: float = 0.4,
    rate: float = 0.0,
    axis_camera: ArrayLike = (0.0, 0.0, 1.0),
    phase0: float = 0.0,
    offset_m: tuple[float, float] = (0.10, 0.20),
    offset_deg: tuple[float, float] = (10.0, 30.0),
    seed: int = 0,
    q_desired: ArrayLike | None = None,
    target: RigidTarget | None = None,
    max_tries: int = 500,
) -> Scenario:
    """Build a seeded scenario.

    Args:
        arm: an Arm or a robot name.
        camera: intrinsics (default 640x480, f = 600 px).
        markers: (k, 3) marker positions in the body frame [m] (default the paper's 10 cm square).
        normals: their face normals (body frame), default facing the camera (+z).
        standoff: marker depth in the desired view [m].
        rate: spin rate [rad/s].
        axis_camera: spin axis expressed in the desired camera frame.
        phase0: spin phase at t = 0 [rad].
        offset_m, offset_deg: ranges of the start camera offset from the desired pose.
        seed: random seed of the start offset.
        q_desired: desired configuration (default the arm's home).
        target: a ready target body (its markers, normals and boxes are used; it is re-placed
            in front of the desired camera with the given axis/rate/phase).
        max_tries: start offsets drawn before giving up.

    Raises:
        TypeError / ValueError: arguments of the wrong type or shape, or out of range (the
            message names the argument).
        RuntimeError: no admissible start found (all markers visible, IK converged, joints
            inside their limits) within ``max_tries`` draws.
    """
    arm = Arm.from_robot(arm) if isinstance(arm, str) else arm
    if not isinstance(arm, Arm):
        raise TypeError(f"arm must be an armservo.Arm or a robot name, got {type(arm).__name__}")
    camera = Camera() if camera is None else camera
    if not isinstance(camera, Camera):
        raise TypeError(f"camera must be an armservo.Camera, got {type(camera).__name__}")
    if target is not None and not isinstance(target, RigidTarget):
        raise TypeError(f"target must be an armservo.target.RigidTarget, got {type(target).__name__}")
    standoff = positive(standoff, "standoff")
    offset_m, offset_deg = _range(offset_m, "offset_m"), _range(offset_deg, "offset_deg")
    max_tries = count(max_tries, "max_tries")
    q_des = arm.q_home.copy() if q_desired is None else arm.check_q(q_desired)
    T_des = arm.camera_pose(q_des)
    if target is not None:
        m, n, boxes, name = target.markers, target.normals, target.boxes, target.name
    else:
        m = square_markers() if markers is None else as_points(markers, 3, "markers",
                                                                    allow_nan=False)
        n = np.tile([0.0, 0.0, 1.0], (len(m), 1)) if normals is None else np.asarray(normals)
        boxes, name = (), "square"
    axis_world = T_des.rotation @ as_vector(axis_camera, 3, "axis_camera")
    tgt = RigidTarget(m, n, place_target(T_des, m, standoff), axis_world, rate, phase0, boxes, name)
    world = World(arm, camera, tgt)
    desired_px = world.true_pixels(0.0, q_des)
    if not np.all(world.visible(0.0, q_des)):
        raise RuntimeError("not every marker is visible in the desired view")

    rng = np.random.default_rng(seed)
    pivot = np.array([0.0, 0.0, standoff])
    for _ in range(max_tries):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        ang = math.radians(rng.uniform(*offset_deg))
        R = np.array(pin.exp3(ax * ang))
        # Rotate about the target so it stays in view, then shift by a random translation.
        shift = rng.normal(size=3)
        shift *= rng.uniform(0.0, offset_m[1]) / np.linalg.norm(shift)
        p = pivot - R @ pivot + shift
        T_start = T_des * pin.SE3(R, p)
        dist = float(np.linalg.norm(p))
        if not offset_m[0] <= dist <= offset_m[1]:
            continue
        q0, ok = arm.inverse_kinematics(T_start, q_des)
        margin = 0.05 * (arm.q_max - arm.q_min)
        if not ok or np.any(q0 < arm.q_min + margin) or np.any(q0 > arm.q_max - margin):
            continue
        if not np.all(World(arm, camera, tgt, margin_px=20.0).visible(0.0, q0)):
            continue
        return Scenario(arm, camera, tgt, q_des, q0, T_des, desired_px, float(standoff))
    raise RuntimeError(f"no admissible start pose found in {max_tries} draws")
