"""World simulation: renders what the camera sees and integrates the arm (DESIGN §6).

The world owns the truth (target geometry and motion); it renders pixels from the true camera
pose with image bounds, face occlusion and optional Gaussian pixel noise, and integrates
``q += q̇·dt`` (zero-order hold at the camera rate). The servo only gets ``(t, q, pixels)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armservo._validate import nonnegative, positive
from armservo.arm import Arm
from armservo.camera import Camera
from armservo.servo import ServoOutput, VisualServo
from armservo.target import RigidTarget

FloatArray = NDArray[np.float64]


class World:
    """A camera on an arm looking at a target.

    Args:
        arm, camera, target: the scene.
        noise_px: standard deviation of the Gaussian pixel noise [px].
        seed: noise seed.
        facing_cos: a marker is visible when the cosine between its face normal and the
            direction to the camera exceeds this.
        margin_px: markers closer than this to the image border are not detected [px].
        blackouts: time intervals ``[t0, t1)`` [s] during which no marker is detected (an
            occluder, sun glare, a tracker failure).
    """

    def __init__(self, arm: Arm, camera: Camera, target: RigidTarget, noise_px: float = 0.0,
                 seed: int = 0, facing_cos: float = 0.1, margin_px: float = 0.0,
                 blackouts: Sequence[tuple[float, float]] = ()) -> None:
        noise_px = nonnegative(noise_px, "noise_px")
        for b in blackouts:
            if len(b) != 2 or not b[0] <= b[1]:
                raise ValueError(f"blackouts must be (t0, t1) pairs with t0 <= t1, got {b!r}")
        self.blackouts = tuple((float(a), float(b)) for a, b in blackouts)
        self.arm, self.camera, self.target = arm, camera, target
        self.noise_px = float(noise_px)
        self.rng = np.random.default_rng(seed)
        self.facing_cos = float(facing_cos)
        self.margin_px = float(margin_px)

    def markers_camera(self, t: float, q: ArrayLike) -> FloatArray:
        """(k, 3) true marker positions in the camera frame [m]."""
        T = self.arm.camera_pose(q)
        return (self.target.markers_world(t) - T.translation) @ T.rotation

    def visible(self, t: float, q: ArrayLike) -> NDArray[np.bool_]:
        """(k,) which markers face the camera and lie inside the image."""
        T = self.arm.camera_pose(q)
        P = self.target.markers_world(t)
        px = self.camera.project((P - T.translation) @ T.rotation)
        ok = self.camera.in_image(px, self.margin_px)
        if any(a <= t < b for a, b in self.blackouts):
            ok[:] = False
        n = self.target.normals_world(t)
        if n is not None:
            to_cam = T.translation - P
            cosang = np.sum(n * to_cam, axis=1) / np.linalg.norm(to_cam, axis=1)
            ok &= cosang > self.facing_cos
        return ok

    def true_pixels(self, t: float, q: ArrayLike) -> FloatArray:
        """(k, 2) noiseless projections [px] whether visible or not (NaN behind the camera)."""
        return self.camera.project(self.markers_camera(t, q))

    def observe(self, t: float, q: ArrayLike) -> FloatArray:
        """(k, 2) what the camera reports [px]: noisy, NaN rows for markers not visible."""
        px = self.true_pixels(t, q)
        if self.noise_px > 0:
            px = px + self.rng.normal(scale=self.noise_px, size=px.shape)
        px[~self.visible(t, q)] = np.nan
        return px


@dataclass(frozen=True)
class SimulationLog:
    """Everything that happened in a closed-loop run (arrays over N ticks).

    Attributes:
        t: (N,) [s]. q: (N, nq) [rad] at each frame. qdot: (N, nv) command [rad/s].
        camera_poses: (N, 4, 4) world <- camera. pixels: (N, k, 2) observations [px].
        true_pixels: (N, k, 2) noiseless projections [px]. status: (N,) servo status strings.
        image_error_px: (N,) servo-reported image error [px]. outputs: the ServoOutputs.
        dt: frame period [s].
    """

    t: FloatArray
    q: FloatArray
    qdot: FloatArray
    camera_poses: FloatArray
    pixels: FloatArray
    true_pixels: FloatArray
    status: tuple[str, ...]
    image_error_px: FloatArray
    outputs: tuple[ServoOutput, ...]
    dt: float

    @property
    def final_q(self) -> FloatArray:
        """Joint positions after the last command was held for dt."""
        return self.q[-1] + self.qdot[-1] * self.dt


class LogRecorder:
    """Collects the ticks of a closed-loop run and builds the :class:`SimulationLog`.

    Each tick is stored as one tuple, so a run interrupted between two ticks (Ctrl-C) still
    leaves only whole ticks.
    """

    def __init__(self, world: World, dt: float) -> None:
        self.world, self.dt = world, float(dt)
        self._ticks: list[tuple[Any, ...]] = []

    def __len__(self) -> int:
        return len(self._ticks)

    def add(self, t: float, q: FloatArray, px: FloatArray, out: ServoOutput) -> None:
        """Record one frame: time [s], joints at capture, observed pixels, the servo's output."""
        w = self.world
        self._ticks.append((t, q.copy(), out.qdot, w.arm.camera_pose(q).homogeneous, px,
                            w.true_pixels(t, q), out.status.value, out.image_error_px, out))

    def log(self) -> SimulationLog:
        """The log of the recorded ticks (at least one)."""
        if not self._ticks:
            raise ValueError("no tick was recorded")
        t, q, qd, poses, px, tpx, st, err, outs = zip(*self._ticks, strict=True)
        return SimulationLog(np.array(t), np.array(q), np.array(qd), np.array(poses), np.array(px),
                             np.array(tpx), tuple(st), np.array(err), tuple(outs), self.dt)


def simulate(
    servo: VisualServo,
    world: World,
    q0: ArrayLike,
    duration: float,
    *,
    callback: Callable[[int, ServoOutput, FloatArray], None] | None = None,
    stop: Callable[[int, ServoOutput], bool] | None = None,
) -> SimulationLog:
    """Run the closed loop for ``duration`` [s] at the servo's frame period.

    Args:
        servo: the controller (reset before the run).
        world: the simulated scene.
        q0: initial joint positions.
        duration: simulated time [s].
        callback: called after each tick with (index, output, q) (for viewers, progress).
        stop: return True to end the run early.

    Raises:
        ValueError: a duration that is not finite or shorter than one frame.
    """
    dt = servo.dt
    arm = world.arm
    duration = positive(duration, "duration")
    if round(duration / dt) < 1:
        raise ValueError(f"duration ({duration:g} s) is shorter than one frame ({dt:g} s)")
    q = arm.check_q(q0).copy()
    servo.reset()
    rec = LogRecorder(world, dt)
    for i in range(round(duration / dt)):
        t = i * dt
        px = world.observe(t, q)
        out = servo.step(t, q, px)
        rec.add(t, q, px, out)
        if callback is not None:
            callback(i, out, q)
        q = arm.integrate(q, out.qdot, dt)
        if stop is not None and stop(i, out):
            break
    return rec.log()
