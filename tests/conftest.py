"""Shared fixtures of the foundation tests: the configured arms, the default camera, helpers.

The arms are session-scoped (building one takes milliseconds, but the suite asks for them
hundreds of times). An :class:`armservo.Arm` carries a Pinocchio ``data`` workspace: no test may
rely on state another left in it (test_interaction checks that the kinematics do not).
"""

from __future__ import annotations

import pytest

import armservo
from armservo import Arm, Camera
from armservo.metrics import Metrics

#: Robots of ``robots/`` the foundation is tested on in closed loop.
SERVO_ROBOTS = ("panda", "ur5")


@pytest.fixture(scope="session")
def panda() -> Arm:
    """Franka Panda from ``robots/panda.toml`` (7 DoF, fingers locked)."""
    return Arm.from_robot("panda")


@pytest.fixture(scope="session")
def ur5() -> Arm:
    """UR5 from ``robots/ur5.toml`` (6 DoF)."""
    return Arm.from_robot("ur5")


@pytest.fixture(scope="session")
def camera() -> Camera:
    """The default 640x480, f = 600 px camera."""
    return armservo.Camera()


@pytest.fixture(scope="session", params=SERVO_ROBOTS)
def arm(request: pytest.FixtureRequest) -> Arm:
    """Each of the closed-loop robots in turn (Panda, UR5)."""
    return request.getfixturevalue(request.param)


def assert_safe(m: Metrics, violations: int = 0) -> None:
    """A closed loop's safety metrics (DESIGN §6): finite commands, ``violations`` ticks outside
    the position limits, velocities and accelerations within their limits."""
    assert m.nonfinite_commands == 0
    assert m.position_limit_violations == violations
    assert m.max_qdot_ratio <= 1.0 + 1e-9
    assert m.max_qddot_ratio <= 1.0 + 1e-6
