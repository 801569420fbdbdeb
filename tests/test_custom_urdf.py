"""Arms from URDFs the shipped robots do not cover: few or no joints, continuous and floating
joints, a link and a joint of the same name, meshes in a package layout, bad mounts and limits.

Each either works (an arm the servo can drive) or is refused with a message naming the problem,
never a crash inside Pinocchio or a servo that silently cannot move.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armservo import Arm, Camera, RobotConfigError, VisualServo
from armservo.robots import resolve_example_robot_data
from armservo.servo import ServoStatus

_INERTIAL = ('<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
             'ixz="0" iyz="0"/></inertial>')
_LIMIT = '<limit lower="-2.9" upper="2.9" effort="10" velocity="2.0"/>'
_AXES = ("0 0 1", "0 1 0", "0 1 0", "0 0 1", "0 1 0", "0 0 1")
DESIRED = np.array([[270.0, 190.0], [370.0, 190.0], [370.0, 290.0], [270.0, 290.0]])


def chain(n: int = 6, kinds: dict[int, str] | None = None, limits: dict[int, str] | None = None,
          mesh: str | None = None, same_name: bool = False) -> str:
    """A serial chain base - l1 - ... - ln - tool0 of ``n`` joints j0..j{n-1} (revolute unless
    ``kinds`` says otherwise, each with ``_LIMIT`` unless ``limits`` does)."""
    geometry = f'<mesh filename="{mesh}"/>' if mesh else '<box size="0.05 0.05 0.1"/>'

    def link(name: str) -> str:
        return f'<link name="{name}">{_INERTIAL}<visual><geometry>{geometry}</geometry></visual></link>'

    parts = ['<?xml version="1.0"?>', '<robot name="chain">', link("base")]
    prev = "base"
    for i in range(n):
        child = "j5" if same_name and i == n - 1 else f"l{i + 1}"  # (a link named like a joint)
        parts += [link(child), f'<joint name="j{i}" type="{(kinds or {}).get(i, "revolute")}">'
                  f'<parent link="{prev}"/><child link="{child}"/><origin xyz="0 0 0.1"/>'
                  f'<axis xyz="{_AXES[i % 6]}"/>{(limits or {}).get(i, _LIMIT)}</joint>']
        prev = child
    parts += [link("tool0"), f'<joint name="tool_fixed" type="fixed"><parent link="{prev}"/>'
              '<child link="tool0"/><origin xyz="0 0 0.05"/></joint>', "</robot>"]
    return "\n".join(parts)


def urdf(tmp_path: Path, text: str, name: str = "arm.urdf") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_an_arm_without_joints_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="no joint is left to move the camera"):
        Arm.from_urdf(urdf(tmp_path, chain(0)))
    with pytest.raises(ValueError, match=r"no joint is left.*locked: \['j0'\]"):
        Arm.from_urdf(urdf(tmp_path, chain(1)), locked_joints=["j0"])


def test_a_one_joint_arm_has_a_6x1_jacobian_and_servoes(tmp_path: Path) -> None:
    arm = Arm.from_urdf(urdf(tmp_path, chain(1)))
    q = arm.q_home + 0.3
    J = arm.camera_jacobian(q)
    assert J.shape == (6, 1)
    h = 1e-6  # the camera's LOCAL twist per unit joint velocity, by finite differences
    d = pin.log6(arm.camera_pose(q).actInv(arm.camera_pose(q + h))).vector / h
    np.testing.assert_allclose(J[:, 0], d, atol=1e-5)
    servo = VisualServo(arm, Camera(), DESIRED, law="classic")
    out = servo.step(0.0, q, DESIRED + 3.0)
    assert out.status is ServoStatus.OK and out.qdot.shape == (1,) and np.isfinite(out.qdot).all()


def test_continuous_joints_are_named_and_can_be_locked(tmp_path: Path) -> None:
    path = urdf(tmp_path, chain(kinds={3: "continuous", 5: "continuous"},
                                limits={3: '<limit effort="10" velocity="2"/>',
                                        5: '<limit effort="10" velocity="2"/>'}))
    with pytest.raises(ValueError, match=r"\['j3 \(.*\)', 'j5 \(.*\)'\] have no position limits"):
        Arm.from_urdf(path)
    arm = Arm.from_urdf(path, locked_joints={"j3": 0.5, "j5": -2.0})
    assert arm.nv == 4 and arm.model.nq == 4
    # locked at those angles: the camera sits where the full model puts it at q(j3, j5)
    full = pin.buildModelFromUrdf(str(path))
    q_full = pin.neutral(full)
    for name, theta in (("j3", 0.5), ("j5", -2.0)):
        i = full.joints[full.getJointId(name)].idx_q
        q_full[i:i + 2] = np.cos(theta), np.sin(theta)
    data = full.createData()
    pin.framesForwardKinematics(full, data, q_full)
    np.testing.assert_allclose(arm.camera_pose(np.zeros(4)).translation,
                               data.oMf[full.getFrameId("tool0")].translation, atol=1e-12)
    assert len(arm.visual_model().geometryObjects) == 8  # (base, 6 links, tool0)


def test_a_floating_joint_cannot_be_locked(tmp_path: Path) -> None:
    text = chain().replace('<robot name="chain">', '<robot name="chain"><link name="world"/>'
                           '<joint name="float" type="floating"><parent link="world"/>'
                           '<child link="base"/></joint>')
    path = urdf(tmp_path, text)
    with pytest.raises(ValueError, match="floating"):
        Arm.from_urdf(path)
    with pytest.raises(ValueError, match=r"'float' is a .*FreeFlyer joint: only joints of one"):
        Arm.from_urdf(path, locked_joints=["float"])


def test_a_link_named_like_a_joint() -> None:
    """so100's link and joint "gripper": the camera on the link works; locking the joint is
    refused with Pinocchio's reason (it cannot reduce a model with two frames of one name)."""
    path, dirs = resolve_example_robot_data("so_arm_description/urdf/so100.urdf")
    arm = Arm.from_urdf(path, package_dirs=dirs, camera_parent="gripper")
    frame = arm.model.frames[arm.camera_frame_id]
    gripper = [f for f in arm.model.frames if f.name == "gripper" and f.type == pin.FrameType.BODY]
    assert frame.parentFrame == arm.model.frames.tolist().index(gripper[0])
    with pytest.raises(ValueError, match=r"cannot lock joints \['gripper'\].*Several frames"):
        Arm.from_urdf(path, camera_parent="jaw", locked_joints={"gripper": 0.0})


def test_inverted_limits_and_locked_positions_outside_them(tmp_path: Path) -> None:
    inverted = urdf(tmp_path, chain(limits={2: '<limit lower="1" upper="-1" effort="1" '
                                                'velocity="2"/>'}))
    with pytest.raises(ValueError, match=r"\['j2'\] have a lower position limit above"):
        Arm.from_urdf(inverted)
    path = urdf(tmp_path, chain(), "ok.urdf")
    with pytest.raises(ValueError, match=r"'j5': position 100 is outside its limits \[-2.9, 2.9\]"):
        Arm.from_urdf(path, locked_joints={"j5": 100.0})
    assert Arm.from_urdf(path, locked_joints={"j5": 2.9}).nv == 5


@pytest.mark.parametrize(("mount", "message"), [
    (pin.SE3(np.eye(3), np.array([np.nan, 0.0, 0.0])), "finite"),
    (pin.SE3(np.eye(3), np.array([0.0, np.inf, 0.0])), "finite"),
    (pin.SE3(2.0 * np.eye(3), np.zeros(3)), "rotation matrix"),
    (pin.SE3(np.diag([1.0, 1.0, -1.0]), np.zeros(3)), "rotation matrix"),
])
def test_a_camera_mount_that_is_no_rigid_motion_is_refused(tmp_path: Path, mount: pin.SE3,
                                                           message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Arm.from_urdf(urdf(tmp_path, chain()), camera_mount=mount)


def test_a_camera_on_the_world_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="'base' is fixed to the world: no joint moves the camera"):
        Arm.from_urdf(urdf(tmp_path, chain()), camera_parent="base")


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"locked_joints": "j5"}, TypeError, "locked_joints must be a sequence of joint names"),
    ({"camera_parent": None}, TypeError, "camera_parent must be a frame name"),
    ({"camera_mount": np.eye(4)}, TypeError, "camera_mount must be a pinocchio.SE3"),
])
def test_from_urdf_arguments_of_the_wrong_type(tmp_path: Path, kwargs: dict[str, object],
                                               error: type[Exception], message: str) -> None:
    with pytest.raises(error, match=message):
        Arm.from_urdf(urdf(tmp_path, chain()), **kwargs)  # type: ignore[arg-type]


def test_one_package_dir_as_a_string_and_ik_of_no_pose(tmp_path: Path) -> None:
    arm = Arm.from_urdf(urdf(tmp_path, chain()), package_dirs=str(tmp_path))
    assert arm.package_dirs == (tmp_path,)
    with pytest.raises(TypeError, match=r"target must be a pinocchio.SE3, got ndarray"):
        arm.inverse_kinematics(np.eye(4))  # type: ignore[arg-type]


def _package(tmp_path: Path) -> tuple[Path, Path]:
    """``root/fakepkg/urdf/arm.urdf`` whose meshes are ``package://fakepkg/meshes/link.stl``."""
    root = tmp_path / "root"
    mesh = root / "fakepkg" / "meshes" / "link.stl"
    mesh.parent.mkdir(parents=True)
    # a one-triangle ASCII STL
    mesh.write_text("solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 0.01 0 0\n"
                    "vertex 0 0.01 0\nendloop\nendfacet\nendsolid t\n")
    path = urdf(root / "fakepkg" / "urdf", chain(mesh="package://fakepkg/meshes/link.stl"))
    return root, path


def test_meshes_that_cannot_be_found_are_named(tmp_path: Path) -> None:
    root, path = _package(tmp_path)
    arm = Arm.from_urdf(path, package_dirs=[tmp_path / "elsewhere"])
    with pytest.raises(ValueError, match=r"cannot load its meshes.*package_dirs"):
        arm.visual_model()
    assert len(Arm.from_urdf(path, package_dirs=[root]).visual_model().geometryObjects) == 8


def test_a_robot_file_finds_meshes_in_the_package_layout(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    """A URDF path in a robot file: its package:// meshes resolve from the folders above it,
    or from the file's ``package_dirs``."""
    _, path = _package(tmp_path)
    robots = tmp_path / "robots"
    robots.mkdir()
    body = (f'urdf = "{path}"\nq_home = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]\n'
            '[camera]\nparent = "tool0"\n')
    (robots / "mine.toml").write_text(body)
    elsewhere = tmp_path / "elsewhere"
    (elsewhere / "fakepkg").mkdir(parents=True)
    (robots / "other.toml").write_text('package_dirs = ["../elsewhere"]\n' + body)
    monkeypatch.setenv("ARMSERVO_ROBOTS_DIR", str(robots))
    assert len(Arm.from_robot("mine").visual_model().geometryObjects) == 8
    assert Arm.from_robot("other").package_dirs[0] == elsewhere.resolve()


def test_the_robots_command_lists_the_good_files_and_names_a_broken_one(tmp_path: Path) -> None:
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "broken.toml").write_text("urdf = \n")
    (robots / "good.toml").write_text(
        f'description = "fine"\nurdf = "{urdf(tmp_path, chain())}"\n'
        'q_home = [0, 0, 0, 0, 0, 0]\n[camera]\nparent = "tool0"\n')
    env = {"ARMSERVO_ROBOTS_DIR": str(robots), "PATH": "/usr/bin:/bin"}
    proc = subprocess.run([sys.executable, "-m", "armservo", "robots"], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 1
    assert proc.stdout.split() == ["good", "fine"], proc.stdout
    assert proc.stderr.startswith(f"armservo robots: {robots / 'broken.toml'}: not valid TOML")
    env["ARMSERVO_ROBOTS_DIR"] = str(tmp_path / "none")
    proc = subprocess.run([sys.executable, "-m", "armservo", "robots"], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (f"armservo: error: $ARMSERVO_ROBOTS_DIR is "
                                   f"'{tmp_path / 'none'}', not a folder"), proc.stderr


def test_robot_files_with_odd_joints_are_config_errors(tmp_path: Path) -> None:
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "zero.toml").write_text(f'urdf = "{urdf(tmp_path, chain(0), "zero.urdf")}"\n'
                                      'q_home = []\n[camera]\nparent = "tool0"\n')
    with pytest.raises(RobotConfigError, match=r"zero.toml: .*no joint is left"):
        Arm.from_robot(str(robots / "zero.toml"))


def test_a_mimic_joint_must_be_locked() -> None:
    """The Panda's second finger mimics the first; Pinocchio would servo it as a joint of its
    own (nv = 9)."""
    path, dirs = resolve_example_robot_data("panda_description/urdf/panda.urdf")
    with pytest.raises(ValueError, match=r"\['panda_finger_joint2'\] mimic others"):
        Arm.from_urdf(path, package_dirs=dirs, camera_parent="panda_hand")
    arm = Arm.from_urdf(path, package_dirs=dirs, camera_parent="panda_hand",
                        locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert arm.nv == 7
