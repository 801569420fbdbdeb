"""The library API on an arm that has no file in ``robots/``: a UR3 from example-robot-data.

    python demos/custom_arm.py            # headless: prints progress and the metrics
    python demos/custom_arm.py --view     # the same run live in meshcat, in real time (prints the URL)

Steps: load the URDF, mount a camera on the flange with a ``pin.SE3`` written here, find a
forward-looking home posture by inverse kinematics, build a scenario around it (a small
satellite mock-up: the UR3 reaches about 0.5 m), run the phase-aligned servo and print the
metrics. Exit status 0 when the run converged (pose error under 1 cm and 1 degree), 1 otherwise.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import pinocchio as pin

import armservo
from armservo.cli import duration_arg, nonnegative_arg, seed_arg
from armservo.metrics import evaluate
from armservo.robots import resolve_example_robot_data
from armservo.scenario import make_scenario
from armservo.simulation import simulate
from armservo.target import satellite_mockup


def camera_mount() -> pin.SE3:
    """tool0 <- camera optical frame: optical axis along tool0's z (out of the flange), lens 5 cm
    off the flange axis and 2 cm out, image x along tool0's x."""
    return pin.SE3(np.eye(3), np.array([0.0, 0.05, 0.02]))


def look_pose(position: np.ndarray, pitch_down_deg: float) -> pin.SE3:
    """world <- camera at ``position`` [m] looking along +x tilted ``pitch_down_deg`` down, image
    x to the robot's right (-y), image y down."""
    p = math.radians(pitch_down_deg)
    z = np.array([math.cos(p), 0.0, -math.sin(p)])  # optical axis
    x = np.array([0.0, -1.0, 0.0])  # image right
    y = np.cross(z, x)  # image down
    return pin.SE3(np.column_stack([x, y, z]), np.asarray(position, dtype=float))


def home_posture(arm: armservo.Arm, pose: pin.SE3, tries: int = 60, seed: int = 0) -> np.ndarray:
    """A configuration placing the camera at ``pose``: multi-start ``arm.inverse_kinematics``
    (the IK is local), keeping the solution farthest from the joint limits.

    Raises:
        RuntimeError: no solution at least 10 % of every joint's range away from its limits.
    """
    rng = np.random.default_rng(seed)
    span = arm.q_max - arm.q_min
    best, best_margin = None, -np.inf
    for _ in range(tries):
        q0 = rng.uniform(arm.q_min + 0.1 * span, arm.q_max - 0.1 * span)
        q, ok = arm.inverse_kinematics(pose, q0)
        if not ok:
            continue
        margin = float(np.min(np.minimum(q - arm.q_min, arm.q_max - q) / span))
        if margin > best_margin:
            best, best_margin = q, margin
    if best is None or best_margin < 0.1:
        raise RuntimeError(f"no home posture 10 % away from the joint limits (best margin {best_margin:.2f})")
    return best


def build_arm() -> armservo.Arm:
    urdf, package_dirs = resolve_example_robot_data("ur_description/urdf/ur3_joint_limited_robot.urdf")
    arm = armservo.Arm.from_urdf(urdf, package_dirs=package_dirs, camera_parent="tool0",
                                 camera_mount=camera_mount(), name="ur3")
    # Home posture: the camera 30 cm in front of the base, 30 cm up, looking forward (+x) and
    # 15 deg down, image x to the robot's right.
    q_home = home_posture(arm, look_pose(np.array([0.30, 0.0, 0.30]), 15.0))
    # Rebuild with that home: scenarios use it as the desired posture and the servo's posture
    # task pulls the redundant motion toward it.
    return armservo.Arm.from_urdf(urdf, package_dirs=package_dirs, camera_parent="tool0",
                                  camera_mount=camera_mount(), q_home=q_home, name="ur3")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--view", action="store_true", help="show the run live in meshcat (in real time)")
    ap.add_argument("--duration", type=duration_arg, default=60.0, help="simulated time [s]")
    ap.add_argument("--rate", type=nonnegative_arg, default=0.5, help="spin rate [rad/s]")
    ap.add_argument("--seed", type=seed_arg, default=0)
    args = ap.parse_args(argv)

    arm = build_arm()
    print(f"{arm}: home camera at {np.round(arm.camera_pose(arm.q_home).translation, 3)} m")
    # The UR3 is small: a smaller mock-up at 30 cm, start 5-12 cm / 10-25 deg from the desired pose.
    target = satellite_mockup(bus_size=(0.12, 0.12, 0.12), marker_span=0.08,
                              panel_size=(0.18, 0.08, 0.01))
    scenario = make_scenario(arm, target=target, rate=args.rate, axis_camera=(0.0, 0.0, 1.0),
                             standoff=0.3, seed=args.seed, offset_m=(0.05, 0.12), offset_deg=(10.0, 25.0))
    d, a = scenario.start_offset
    print(f"start {d * 100:.1f} cm / {a:.1f} deg from the desired pose; "
          f"desired pixels {np.round(scenario.desired_pixels).tolist()}")
    servo = scenario.servo(law="phase")
    world = scenario.world(noise_px=0.5, seed=args.seed)

    viewer = None
    if args.view:
        from armservo.demo import fitted_traces
        from armservo.viewer import MeshcatViewer

        viewer = MeshcatViewer(arm, scenario.camera, scenario.target,
                               desired_px=scenario.desired_pixels, rate_limit_hz=30.0)
        print(f"viewer: {viewer.url}", flush=True)
        view_cb = viewer.simulation_callback(world, traces=lambda out: fitted_traces(out, scenario.camera))
    every = round(1.0 / servo.dt)
    wall0 = time.perf_counter()

    def progress(i: int, out: armservo.ServoOutput, q: np.ndarray) -> None:
        if viewer is not None:
            view_cb(i, out, q)
            time.sleep(max(0.0, wall0 + out.t + servo.dt - time.perf_counter()))  # real time
        if i % (5 * every) == 0:
            print(f"  t={out.t:5.1f} s  image error {out.image_error_px:7.2f} px  status {out.status.value}",
                  flush=True)

    try:
        log = simulate(servo, world, scenario.q_start, args.duration, callback=progress)
    except KeyboardInterrupt:
        print("interrupted")
        return 130
    finally:
        if viewer is not None:
            viewer.close()
    metrics = evaluate(log, arm, scenario.desired_pose, scenario.target)
    print(metrics.summary())
    converged = metrics.translation_error_mm < 10.0 and metrics.rotation_error_deg < 1.0
    print("converged" if converged else "did not converge")
    return 0 if converged else 1


if __name__ == "__main__":
    sys.exit(main())
