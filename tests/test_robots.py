"""Robot files (``robots/*.toml``), their loader, and ``Arm.from_robot`` / ``Arm.from_urdf``.

Malformed files are written to a temporary folder from a template that is first shown to load;
each case changes one thing, and the error must be a :class:`armservo.RobotConfigError` (a
ValueError) naming the file and the offending key (and, for names, what the URDF has).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import armservo
from armservo import Arm, RobotConfigError
from armservo.arm import CAMERA_FRAME
from armservo.robots import check_robot_name, load_robot_config, resolve_example_robot_data

KNOWN = ("panda", "ur5", "ur10")
EXPECTED_NV = {"panda": 7, "ur5": 6, "ur10": 6}

UR5_URDF = "example-robot-data:ur_description/urdf/ur5_joint_limited_robot.urdf"
UR3_URDF = "ur_description/urdf/ur3_joint_limited_robot.urdf"
UR_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
             "wrist_2_joint", "wrist_3_joint")


# --------------------------------------------------------------------------------------------------
# the shipped robots
# --------------------------------------------------------------------------------------------------
def test_available_robots_lists_the_shipped_ones() -> None:
    names = armservo.available_robots()
    assert set(KNOWN) <= set(names)
    assert names == sorted(names)


@pytest.mark.parametrize("name", KNOWN)
def test_from_robot_builds_each_shipped_robot(name: str) -> None:
    arm = Arm.from_robot(name)
    assert arm.nv == EXPECTED_NV[name]
    assert arm.nq == arm.nv
    assert arm.name == name
    assert arm.model.frames[arm.camera_frame_id].name == CAMERA_FRAME
    assert arm.q_home.shape == (arm.nq,)
    assert arm.v_max.shape == arm.a_max.shape == (arm.nv,)
    assert np.all(arm.v_max > 0) and np.all(arm.a_max > 0)
    assert np.all(np.isfinite(arm.q_min)) and np.all(np.isfinite(arm.q_max))
    assert arm.within_limits(arm.q_home)
    # the limits of the file, not the URDF's defaults
    cfg = load_robot_config(name)
    np.testing.assert_array_equal(arm.a_max, cfg.acceleration_limits)
    if cfg.velocity_limits is not None:
        np.testing.assert_array_equal(arm.v_max, cfg.velocity_limits)
    np.testing.assert_array_equal(arm.q_home, cfg.q_home)


def test_panda_fingers_are_locked(panda: Arm) -> None:
    names = list(panda.model.names)
    assert not any("finger" in n for n in names), names
    assert [n for n in names if n != "universe"] == [f"panda_joint{i}" for i in range(1, 8)]


@pytest.mark.parametrize("name", KNOWN)
def test_camera_at_home_looks_forward(name: str) -> None:
    arm = Arm.from_robot(name)
    R = arm.camera_pose(arm.q_home).rotation
    cos30 = math.cos(math.radians(30))
    optical_axis = R[:, 2]
    assert optical_axis @ np.array([1.0, 0.0, 0.0]) > cos30, optical_axis  # forward (+x of base)
    horizontal = np.array([optical_axis[0], optical_axis[1], 0.0])
    elevation = math.degrees(math.atan2(abs(optical_axis[2]), np.linalg.norm(horizontal)))
    assert elevation < 30.0
    # and the image is upright: x to the robot's right (-y), y down (-z)
    assert R[:, 0] @ np.array([0.0, -1.0, 0.0]) > cos30, R[:, 0]
    assert R[:, 1] @ np.array([0.0, 0.0, -1.0]) > cos30, R[:, 1]


def test_camera_frame_is_the_configured_mount(panda: Arm) -> None:
    """Camera pose = pose of the configured parent frame x the configured mount."""
    cfg = load_robot_config("panda")
    rng = np.random.default_rng(0)
    span = panda.q_max - panda.q_min
    q = rng.uniform(panda.q_min + 0.1 * span, panda.q_max - 0.1 * span)
    M = panda.camera_pose(q)
    pin.framesForwardKinematics(panda.model, panda.data, q)
    parent = panda.data.oMf[panda.model.getFrameId(cfg.camera_parent)]
    np.testing.assert_allclose(M.homogeneous, (parent * cfg.camera_mount).homogeneous, atol=1e-12)
    np.testing.assert_allclose(cfg.camera_mount.translation, [0.05, 0.0, 0.05])


@pytest.mark.parametrize("loader", [load_robot_config, Arm.from_robot, check_robot_name])
def test_unknown_robot_name_lists_the_known_ones(loader: object) -> None:
    with pytest.raises(ValueError, match="nosuchrobot") as exc:
        loader("nosuchrobot")  # type: ignore[operator]
    for name in KNOWN:
        assert name in str(exc.value)
        assert check_robot_name(name) == name


def test_robots_dir_environment_variable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "myarm.toml").write_text(template())
    (tmp_path / "notes.txt").write_text("not a robot")
    monkeypatch.setenv("ARMSERVO_ROBOTS_DIR", str(tmp_path))
    assert armservo.available_robots() == ["myarm"]
    arm = Arm.from_robot("myarm")
    assert arm.name == "myarm" and arm.nv == 6
    with pytest.raises(ValueError, match="myarm"):
        Arm.from_robot("panda")  # not in that folder; the message lists what is


# --------------------------------------------------------------------------------------------------
# malformed files
# --------------------------------------------------------------------------------------------------
def template(
    *,
    urdf: str | None = f'"{UR5_URDF}"',
    q_home: str = "[-0.304, -1.634, 1.12, -2.263, -1.286, -0.107]",
    locked: str = "",
    parent: str = '"tool0"',
    xyz: str = "[0.0, 0.06, 0.03]",
    camera_extra: str = "",
    velocity: str | None = "[3.15, 3.15, 3.15, 3.2, 3.2, 3.2]",
    acceleration: str | None = "[5.0, 5.0, 5.0, 8.0, 8.0, 8.0]",
    top_extra: str = "",
    limits_extra: str = "",
) -> str:
    """A UR5 robot file; each argument replaces one entry (None removes it)."""
    lines = ['description = "test arm"']
    if urdf is not None:
        lines.append(f"urdf = {urdf}")
    lines.append(f"q_home = {q_home}")
    lines.append(top_extra)
    if locked:
        lines += ["[locked_joints]", locked]
    lines += ["[camera]", f"parent = {parent}", f"xyz = {xyz}", "rpy = [0.0, 0.0, 0.0]",
              camera_extra, "[limits]"]
    if velocity is not None:
        lines.append(f"velocity = {velocity}")
    if acceleration is not None:
        lines.append(f"acceleration = {acceleration}")
    lines.append(limits_extra)
    return "\n".join(lines) + "\n"


def write(tmp_path: Path, text: str, name: str = "broken.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_template_is_valid(tmp_path: Path) -> None:
    """Control: the cases below fail because of their one change, not the template."""
    path = write(tmp_path, template(), "good.toml")
    cfg = load_robot_config(path)
    assert cfg.name == "good" and cfg.path == path
    assert cfg.acceleration_limits == (5.0, 5.0, 5.0, 8.0, 8.0, 8.0)
    arm = Arm.from_robot(str(path))
    assert arm.nv == 6 and arm.name == "good"
    arm2 = Arm.from_robot(path)  # type: ignore[arg-type]  # a Path works too
    np.testing.assert_array_equal(arm2.q_home, arm.q_home)


def test_limits_left_out_are_the_urdfs(tmp_path: Path) -> None:
    """No [limits]: the URDF's velocity limits, and acceleration limits reaching them in 0.5 s;
    [limits] with the velocity only: those, and the same rule for the acceleration."""
    urdf_v = Arm.from_robot(str(write(tmp_path, template(), "ref.toml")))
    none = write(tmp_path, template(velocity=None, acceleration=None).replace("[limits]", ""),
                 "none.toml")
    cfg = load_robot_config(none)
    assert cfg.velocity_limits is None and cfg.acceleration_limits is None
    arm = Arm.from_robot(str(none))
    np.testing.assert_array_equal(arm.v_max, arm.model.velocityLimit)
    np.testing.assert_allclose(arm.a_max, 2.0 * arm.v_max)
    vel = Arm.from_robot(str(write(tmp_path, template(acceleration=None), "vel.toml")))
    np.testing.assert_array_equal(vel.v_max, urdf_v.v_max)
    np.testing.assert_allclose(vel.a_max, 2.0 * urdf_v.v_max)


# (case id, file text, words the message must contain besides the file path)
LOAD_ERRORS = [
    ("invalid-toml", template() + 'oops = "unterminated\n', ["TOML"]),
    ("invalid-toml-table", template().replace("[camera]", "[camera"), ["TOML"]),
    ("missing-urdf", template(urdf=None), ["urdf"]),
    ("urdf-not-a-string", template(urdf="3"), ["urdf"]),
    ("urdf-not-in-example-robot-data", template(urdf='"example-robot-data:nope/x.urdf"'),
     ["urdf", "nope/x.urdf"]),
    ("urdf-relative-missing", template(urdf='"no/such/file.urdf"'), ["urdf", "file.urdf"]),
    ("limits-not-a-table", template(velocity=None, acceleration=None).replace(
        "[limits]", "").replace('description = "test arm"', 'description = "test arm"\nlimits = 3'),
     ["limits", "wrong type"]),
    ("description-not-a-string", template().replace('"test arm"', "5"), ["description"]),
    ("package-dirs-not-a-list", template(top_extra='package_dirs = "meshes"'), ["package_dirs"]),
    ("package-dirs-missing-folder", template(top_extra='package_dirs = ["no_such_folder"]'),
     ["package_dirs", "no_such_folder"]),
    ("acceleration-not-a-list", template(acceleration="5.0"), ["acceleration"]),
    ("acceleration-non-number", template(acceleration='[5.0, "fast", 5.0, 8.0, 8.0, 8.0]'),
     ["acceleration"]),
    ("acceleration-boolean", template(acceleration="[5.0, true, 5.0, 8.0, 8.0, 8.0]"),
     ["acceleration"]),
    ("acceleration-negative", template(acceleration="[5.0, -5.0, 5.0, 8.0, 8.0, 8.0]"),
     ["acceleration"]),
    ("acceleration-infinite", template(acceleration="[5.0, inf, 5.0, 8.0, 8.0, 8.0]"),
     ["acceleration"]),
    ("velocity-non-number", template(velocity='[3.15, 3.15, "x", 3.2, 3.2, 3.2]'), ["velocity"]),
    ("velocity-zero", template(velocity="[3.15, 3.15, 0.0, 3.2, 3.2, 3.2]"), ["velocity"]),
    ("q-home-non-number", template(q_home='[0.0, "home", 1.0, 0.0, 0.0, 0.0]'), ["q_home"]),
    ("q-home-nan", template(q_home="[0.0, nan, 1.0, 0.0, 0.0, 0.0]"), ["q_home"]),
    ("missing-q-home", template().replace("q_home = [-0.304, -1.634, 1.12, -2.263, -1.286, "
                                          "-0.107]", ""), ["q_home"]),
    ("xyz-non-number", template(xyz='[0.0, "a", 0.0]'), ["xyz"]),
    ("xyz-wrong-length", template(xyz="[0.0, 0.0]"), ["xyz"]),
    ("unknown-top-level-key", template(top_extra="colour = 'red'"), ["colour"]),
    ("unknown-camera-key", template(camera_extra="fov = 60.0"), ["fov"]),
    ("unknown-limits-key", template(limits_extra="jerk = [1, 1, 1, 1, 1, 1]"), ["jerk"]),
    ("missing-camera-parent", template().replace('parent = "tool0"', ""), ["camera.parent"]),

    ("locked-value-non-number", template(locked='wrist_3_joint = "closed"'),
     ["locked_joints", "wrist_3_joint"]),
    ("locked-value-nan", template(locked="wrist_3_joint = nan"), ["locked_joints", "wrist_3_joint",
                                                                 "finite"]),
    ("locked-value-inf", template(locked="wrist_3_joint = -inf"), ["locked_joints",
                                                                  "wrist_3_joint", "finite"]),
]


@pytest.mark.parametrize(("text", "words"), [c[1:] for c in LOAD_ERRORS],
                         ids=[c[0] for c in LOAD_ERRORS])
def test_malformed_file_is_reported_with_file_and_key(tmp_path: Path, text: str,
                                                      words: list[str]) -> None:
    path = write(tmp_path, text)
    for load in (load_robot_config, Arm.from_robot):
        with pytest.raises(RobotConfigError) as exc:
            load(str(path))  # type: ignore[operator]
        assert isinstance(exc.value, ValueError)
        message = str(exc.value)
        assert str(path) in message, message
        for word in words:
            assert word in message, (word, message)


# Files that parse but do not fit their URDF: only Arm.from_robot can tell.
URDF_ERRORS = [
    ("acceleration-wrong-length", template(acceleration="[5.0, 5.0, 5.0, 8.0, 8.0]"),
     ["acceleration", "6"]),
    ("acceleration-too-long", template(acceleration="[5.0, 5.0, 5.0, 8.0, 8.0, 8.0, 8.0]"),
     ["acceleration", "6"]),
    ("velocity-wrong-length", template(velocity="[3.15, 3.15]"), ["velocity", "6"]),
    ("q-home-wrong-length", template(q_home="[0.0, -1.6, 1.1, -2.2, -1.3]"), ["q_home", "6"]),
    ("camera-parent-not-in-urdf", template(parent='"flange_of_dreams"'),
     ["parent", "flange_of_dreams", "tool0", "wrist_3_link"]),
    ("locked-joint-not-in-urdf", template(locked="gripper_joint = 0.0"),
     ["locked", "gripper_joint", *UR_JOINTS]),
    ("camera-on-the-world", template(parent='"world"'), ["world", "no joint moves the camera"]),
    ("locked-outside-limits", template(locked="wrist_3_joint = 100.0",
                                       q_home="[-0.304, -1.634, 1.12, -2.263, -1.286]",
                                       velocity=None, acceleration=None),
     ["wrist_3_joint", "position 100 is outside its limits"]),
]


@pytest.mark.parametrize(("text", "words"), [c[1:] for c in URDF_ERRORS],
                         ids=[c[0] for c in URDF_ERRORS])
def test_file_not_matching_its_urdf_is_reported(tmp_path: Path, text: str,
                                                words: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(RobotConfigError) as exc:
        Arm.from_robot(str(path))
    message = str(exc.value)
    assert str(path) in message, message
    for word in words:
        assert word in message, (word, message)


def test_q_home_outside_limits_is_reported(tmp_path: Path) -> None:
    path = write(tmp_path, template(q_home="[0.0, -1.6, 1.1, -2.2, -1.3, 7.0]"))
    with pytest.raises(RobotConfigError) as exc:
        Arm.from_robot(str(path))
    assert str(path) in str(exc.value)
    assert "q_home" in str(exc.value) and "wrist_3_joint" in str(exc.value)


def test_from_urdf_q_home_outside_limits_raises_value_error() -> None:
    urdf, _ = resolve_example_robot_data(UR3_URDF)
    with pytest.raises(ValueError, match="wrist_3_joint"):
        Arm.from_urdf(urdf, q_home=[0.0, 0.0, 0.0, 0.0, 0.0, 7.0])


def test_missing_toml_file_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    with pytest.raises(RobotConfigError, match=r"absent\.toml"):
        load_robot_config(path)


def test_relative_urdf_path_is_resolved_next_to_the_file(tmp_path: Path) -> None:
    urdf, _ = resolve_example_robot_data("ur_description/urdf/ur5_joint_limited_robot.urdf")
    (tmp_path / "ur5.urdf").write_text(urdf.read_text())
    path = write(tmp_path, template(urdf='"ur5.urdf"'), "local.toml")
    cfg = load_robot_config(path)
    assert cfg.urdf == (tmp_path / "ur5.urdf").resolve()
    assert Arm.from_robot(str(path)).nv == 6


def test_locked_joint_position_is_used(tmp_path: Path) -> None:
    """A locked joint is removed and held at its configured position."""
    path = write(tmp_path, template(locked="wrist_3_joint = 0.5",
                                    q_home="[-0.304, -1.634, 1.12, -2.263, -1.286]",
                                    velocity="[3.15, 3.15, 3.15, 3.2, 3.2]",
                                    acceleration="[5.0, 5.0, 5.0, 8.0, 8.0]"), "locked.toml")
    arm = Arm.from_robot(str(path))
    assert arm.nv == 5 and "wrist_3_joint" not in list(arm.model.names)
    full = Arm.from_robot(str(write(tmp_path, template(), "full.toml")))
    q5 = arm.q_home
    q6 = np.append(q5, 0.5)
    np.testing.assert_allclose(arm.camera_pose(q5).homogeneous, full.camera_pose(q6).homogeneous,
                               atol=1e-12)


# --------------------------------------------------------------------------------------------------
# any URDF
# --------------------------------------------------------------------------------------------------
def test_from_urdf_without_robot_file() -> None:
    assert "ur3" not in armservo.available_robots()
    urdf, package_dirs = resolve_example_robot_data(UR3_URDF)
    mount = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.3), np.array([0.01, 0.05, 0.02]))
    arm = Arm.from_urdf(urdf, package_dirs=package_dirs, camera_parent="tool0",
                        camera_mount=mount, name="ur3")
    assert arm.nv == 6 and arm.name == "ur3"
    assert arm.urdf == urdf
    # defaults: URDF velocity limits, acceleration 2/s x velocity, home = 0 clipped into limits
    np.testing.assert_allclose(arm.v_max, np.array(arm.model.velocityLimit))
    np.testing.assert_allclose(arm.a_max, 2.0 * arm.v_max)
    np.testing.assert_array_equal(arm.q_home, np.clip(0.0, arm.q_min, arm.q_max))
    # the camera is the mount on tool0, at any configuration
    q = np.array([0.3, -1.0, 1.2, -0.5, 0.7, 0.1])
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    tool0 = data.oMf[model.getFrameId("tool0")]
    np.testing.assert_allclose(arm.camera_pose(q).homogeneous, (tool0 * mount).homogeneous,
                               atol=1e-12)
    # and its Jacobian is usable
    assert arm.camera_jacobian(q).shape == (6, 6)


def test_from_urdf_explicit_limits_and_home() -> None:
    urdf, _ = resolve_example_robot_data(UR3_URDF)
    home = [0.1, -1.0, 1.0, -1.5, -1.5, 0.0]
    arm = Arm.from_urdf(urdf, q_home=home, velocity_limits=[1.0] * 6,
                        acceleration_limits=[3.0] * 6)
    np.testing.assert_array_equal(arm.q_home, home)
    np.testing.assert_array_equal(arm.v_max, np.ones(6))
    np.testing.assert_array_equal(arm.a_max, 3 * np.ones(6))
    with pytest.raises(ValueError, match="acceleration_limits"):
        Arm.from_urdf(urdf, acceleration_limits=[3.0] * 5)
    with pytest.raises(ValueError):
        Arm.from_urdf(urdf, velocity_limits=[1.0, 1.0, 1.0, 1.0, 1.0, -1.0])


def test_from_urdf_missing_file(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match=r"nothing\.urdf"):
        Arm.from_urdf(tmp_path / "nothing.urdf")


def test_from_urdf_unknown_names_list_what_the_urdf_has() -> None:
    urdf, _ = resolve_example_robot_data(UR3_URDF)
    with pytest.raises(ValueError, match="no_such_link") as exc:
        Arm.from_urdf(urdf, camera_parent="no_such_link")
    assert "tool0" in str(exc.value) and "wrist_3_link" in str(exc.value)
    with pytest.raises(ValueError, match="no_such_joint") as exc:
        Arm.from_urdf(urdf, locked_joints=["no_such_joint"])
    for joint in UR_JOINTS:
        assert joint in str(exc.value)


@pytest.mark.parametrize(("position", "error"), [(math.nan, ValueError), (math.inf, ValueError),
                                                 ("closed", TypeError), (None, TypeError)])
def test_from_urdf_locked_position_must_be_a_finite_number(position: object, error: type) -> None:
    """A NaN position used to build an arm whose camera pose was NaN; inf was clipped
    silently."""
    urdf, _ = resolve_example_robot_data(UR3_URDF)
    with pytest.raises(error, match="wrist_3_joint"):
        Arm.from_urdf(urdf, locked_joints={"wrist_3_joint": position})


def test_resolve_example_robot_data_unknown_file() -> None:
    with pytest.raises(FileNotFoundError, match="no_such_description"):
        resolve_example_robot_data("no_such_description/robot.urdf")
