"""armservo: image-based visual servoing of an eye-in-hand arm toward a tumbling object.

The controller (camera, interaction, laws, arm, limits, QP, servo) sees only timestamps, joint
positions and pixels. The world simulation, targets, scenarios and metrics are evaluation tools
built on top of it.
"""

from armservo._numba_cache import source_keyed_cache

with source_keyed_cache():  # (every module with compiled kernels is imported from here)
    from armservo.arm import Arm
    from armservo.camera import Camera
    from armservo.gain import AdaptiveGain
    from armservo.laws import LAWS, ErrorLaw, LawInput, LawOutput, LawStatus, make_law
    from armservo.limits import JointLimits, VelocityBounds
    from armservo.qp import QPResult, QPSolver, QPStatus
    from armservo.robots import RobotConfigError, available_robots
    from armservo.servo import ServoOutput, ServoStatus, VisualServo

__version__ = "0.1.0"

__all__ = [
    "LAWS",
    "AdaptiveGain",
    "Arm",
    "Camera",
    "ErrorLaw",
    "JointLimits",
    "LawInput",
    "LawOutput",
    "LawStatus",
    "QPResult",
    "QPSolver",
    "QPStatus",
    "RobotConfigError",
    "ServoOutput",
    "ServoStatus",
    "VelocityBounds",
    "VisualServo",
    "__version__",
    "available_robots",
    "make_law",
]
