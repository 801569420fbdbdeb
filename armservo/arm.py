"""Arm kinematics with Pinocchio: reduced model, camera frame, pose, LOCAL Jacobian, limits.

The camera is an operational frame at the optical centre with the optical axes of DESIGN §1
(z forward, x right, y down). ``J_c = camera_jacobian(q)`` is Pinocchio's ``LOCAL`` frame
Jacobian, so ``v_c = J_c q̇`` is the camera twist ``(v, w)`` expressed in the camera frame, which
is what the interaction matrices expect.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING
from xml.etree import ElementTree

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from armservo._validate import as_vector, positive
from armservo.robots import RobotConfigError, load_robot_config

if TYPE_CHECKING:
    from armservo.robots import RobotConfig

FloatArray = NDArray[np.float64]

CAMERA_FRAME = "armservo_camera"
#: Acceleration limit used when a URDF arm is given none: reach the velocity limit in 0.5 s.
DEFAULT_ACCEL_PER_VELOCITY = 2.0  # [1/s]


def _joints_at(model: pin.Model, coordinates: NDArray[np.intp]) -> list[str]:
    """Names of the joints that own the given position coordinates (indices into q)."""
    owners = [model.names[j] for j in range(1, model.njoints) for _ in range(model.joints[j].nq)]
    return sorted({owners[int(i)] for i in coordinates})


def _set_locked(full: pin.Model, jid: int, position: float, q_ref: FloatArray) -> None:
    """Write a locked joint's position [rad or m] into ``q_ref`` (a continuous joint's as
    ``(cos, sin)``)."""
    j = full.joints[jid]
    if j.nq == 2:
        q_ref[j.idx_q:j.idx_q + 2] = math.cos(position), math.sin(position)
    else:
        q_ref[j.idx_q] = position


def _mimic_joints(urdf: Path) -> list[str]:
    """Names of the URDF's joints that mimic another (``<joint><mimic joint=.../></joint>``)."""
    try:
        root = ElementTree.parse(urdf).getroot()
    except ElementTree.ParseError:
        return []  # (Pinocchio parsed it: a dialect ElementTree does not read, no check)
    return [str(j.get("name")) for j in root.iter("joint") if j.find("mimic") is not None]


def _frame_id(model: pin.Model, name: str, where: str) -> int:
    """Index of the frame ``name``; a link's when a joint has the same name (URDFs may)."""
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        frames = sorted({f.name for f in model.frames})
        raise ValueError(f"camera_parent {name!r} is not a frame of {where}; frames: {frames}")
    bodies = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or ids)[0]


class Arm:
    """A fixed-base serial arm with an eye-in-hand camera.

    Build with :meth:`from_robot` (a file in ``robots/``) or :meth:`from_urdf` (any URDF).

    Attributes:
        model: reduced Pinocchio model (locked joints removed) with the camera frame added.
        data: its Pinocchio data (not thread-safe: one Arm per thread).
        camera_frame_id: index of the camera frame in ``model.frames``.
        q_home: home posture (nq,) [rad].
        q_min, q_max: position limits (nq,) [rad or m].
        v_max: velocity limits (nv,) [rad/s or m/s].
        a_max: acceleration limits (nv,) [rad/s² or m/s²].
    """

    def __init__(
        self,
        model: pin.Model,
        camera_frame_id: int,
        q_home: FloatArray,
        v_max: FloatArray,
        a_max: FloatArray,
        *,
        name: str = "arm",
        urdf: Path | None = None,
        package_dirs: Sequence[Path] = (),
        locked: Mapping[str, float] | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.camera_frame_id = int(camera_frame_id)
        self.name = name
        self.q_min = np.array(model.lowerPositionLimit, dtype=float)
        self.q_max = np.array(model.upperPositionLimit, dtype=float)
        self.v_max = np.array(v_max, dtype=float)
        self.a_max = np.array(a_max, dtype=float)
        self.q_home = as_vector(q_home, model.nq, "q_home")
        if np.any(self.q_home < self.q_min) or np.any(self.q_home > self.q_max):
            bad = _joints_at(model, np.flatnonzero(
                (self.q_home < self.q_min) | (self.q_home > self.q_max)))
            raise ValueError(f"q_home is outside the position limits of joints {bad}")
        self._urdf = urdf
        self._package_dirs = tuple(package_dirs)
        self._locked = dict(locked or {})
        self._visual: pin.GeometryModel | None = None

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_robot(cls, name: str) -> Arm:
        """Arm from a configured robot file, e.g. ``"panda"``, ``"ur5"``, ``"ur10"``.

        Raises:
            ValueError: unknown name (lists the known ones) or a file that does not fit its URDF.
        """
        cfg: RobotConfig = load_robot_config(name)
        try:
            return cls.from_urdf(
                cfg.urdf,
                package_dirs=cfg.package_dirs,
                camera_parent=cfg.camera_parent,
                camera_mount=cfg.camera_mount,
                locked_joints=dict(zip(cfg.locked_joints, cfg.locked_positions, strict=True)),
                q_home=cfg.q_home,
                velocity_limits=cfg.velocity_limits,
                acceleration_limits=cfg.acceleration_limits,
                name=cfg.name,
            )
        except ValueError as exc:
            raise RobotConfigError(f"{cfg.path}: {exc}") from None

    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        package_dirs: Sequence[str | Path] = (),
        camera_parent: str = "tool0",
        camera_mount: pin.SE3 | None = None,
        locked_joints: Sequence[str] | Mapping[str, float] = (),
        q_home: ArrayLike | None = None,
        velocity_limits: ArrayLike | None = None,
        acceleration_limits: ArrayLike | None = None,
        name: str | None = None,
    ) -> Arm:
        """Arm from any URDF plus a camera mount.

        Args:
            urdf_path: the URDF file.
            package_dirs: folders resolving ``package://`` URIs (meshes; visualisation only).
            camera_parent: name of the frame (link or joint) the camera is fixed to.
            camera_mount: ``camera_parent`` <- camera optical frame (z forward, x right, y down).
                Default identity.
            locked_joints: joint names to remove (held at 0 clipped into limits), or a mapping
                name -> position [rad or m], within the joint's limits; a continuous joint
                (no limits) can be locked at any angle.
            q_home: home posture of the remaining joints; default: 0 clipped into the limits.
            velocity_limits: (nv,) [rad/s]; default the URDF's.
            acceleration_limits: (nv,) [rad/s²]; default ``2/s`` x the velocity limits.
            name: a label.

        Raises:
            FileNotFoundError: no such URDF.
            TypeError: an argument of the wrong type (a string for ``locked_joints``...).
            ValueError: a joint or frame name that the URDF does not have (the message lists
                those it has); continuous or mimic joints not locked, a floating joint, no
                joint left; a camera on a frame no joint moves, a mount that is not a rigid
                motion; limits of the wrong size or sign, inverted, or a locked position
                outside them.
        """
        path = Path(urdf_path)
        if not path.is_file():
            raise FileNotFoundError(f"URDF not found: {path}")
        if not isinstance(camera_parent, str):
            raise TypeError(f"camera_parent must be a frame name (str), got {camera_parent!r}")
        if isinstance(package_dirs, str | Path):
            package_dirs = (package_dirs,)  # (one folder, not its characters)
        if isinstance(locked_joints, str):
            raise TypeError(f"locked_joints must be a sequence of joint names or a mapping, "
                            f"got the string {locked_joints!r}")
        try:
            full = pin.buildModelFromUrdf(str(path))
        except (RuntimeError, ValueError) as exc:
            raise ValueError(f"{path}: Pinocchio cannot parse this URDF: {exc}") from None

        locked: dict[str, float | None] = {}
        if isinstance(locked_joints, Mapping):
            for k, v in locked_joints.items():
                try:
                    locked[str(k)] = float(v)
                except (TypeError, ValueError):
                    raise TypeError(f"locked joint {k!r}: position must be a number, got {v!r}"
                                    ) from None
        else:
            locked = {str(k): None for k in locked_joints}
        joint_names = list(full.names)[1:]
        lock_ids: list[int] = []
        q_ref = pin.neutral(full)
        for jname, pos in locked.items():
            if pos is not None and not math.isfinite(pos):
                raise ValueError(f"locked joint {jname!r}: position must be finite, got {pos!r}")
            if not full.existJointName(jname):
                raise ValueError(f"locked joint {jname!r} is not in the URDF; joints: {joint_names}")
            jid = full.getJointId(jname)
            lock_ids.append(jid)
            j = full.joints[jid]
            if j.nv != 1 or j.nq not in (1, 2):
                raise ValueError(f"locked joint {jname!r} is a {j.shortname()} joint: only joints "
                                 "of one degree of freedom can be locked")
            position = 0.0 if pos is None else pos  # (a continuous joint: any angle)
            if j.nq == 1:
                lo, hi = full.lowerPositionLimit[j.idx_q], full.upperPositionLimit[j.idx_q]
                if pos is not None and not lo <= pos <= hi:
                    raise ValueError(f"locked joint {jname!r}: position {pos:g} is outside its "
                                     f"limits [{lo:g}, {hi:g}]")
                position = float(np.clip(position, lo, hi))  # (the default 0, into the limits)
            locked[jname] = position
            _set_locked(full, jid, position, q_ref)
        try:
            model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
        except (RuntimeError, ValueError) as exc:  # e.g. a link and a joint of the same name
            raise ValueError(f"{path}: Pinocchio cannot lock joints {sorted(locked)} of this URDF "
                             f"(rename what the message names): {exc}") from None

        mimics = sorted(set(_mimic_joints(path)) - set(locked))
        if mimics:
            raise ValueError(f"{path}: joints {mimics} mimic others (URDF <mimic>), which "
                             "Pinocchio builds as joints of their own: lock them (locked_joints)")
        unsupported = [f"{model.names[i]} ({model.joints[i].shortname()})"
                       for i in range(1, model.njoints) if model.joints[i].nq != model.joints[i].nv]
        if unsupported:
            raise ValueError(
                f"{path}: joints {unsupported} have no position limits (continuous) or are "
                "floating; lock the continuous ones (locked_joints) or give them limits in the "
                "URDF; a floating base is not supported"
            )
        if model.nv < 1:
            raise ValueError(f"{path}: no joint is left to move the camera"
                             + (f" (locked: {sorted(locked)})" if locked else ""))
        parent_id = _frame_id(model, camera_parent, path.name)
        parent = model.frames[parent_id]
        if parent.parentJoint == 0:
            raise ValueError(f"camera_parent {camera_parent!r} is fixed to the world: no joint "
                             "moves the camera")
        mount = camera_mount if camera_mount is not None else pin.SE3.Identity()
        if not isinstance(mount, pin.SE3):
            raise TypeError(f"camera_mount must be a pinocchio.SE3, got {type(mount).__name__}")
        R, p = np.asarray(mount.rotation), np.asarray(mount.translation)
        if not (np.all(np.isfinite(R)) and np.all(np.isfinite(p))):
            raise ValueError("camera_mount must be finite")
        if not (np.allclose(R.T @ R, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0):
            raise ValueError("camera_mount's rotation must be a rotation matrix (orthonormal, "
                             "det +1)")
        frame = pin.Frame(CAMERA_FRAME, parent.parentJoint, parent_id,
                          parent.placement * mount, pin.FrameType.OP_FRAME)
        cam_id = model.addFrame(frame, False)

        q_min, q_max = model.lowerPositionLimit, model.upperPositionLimit
        if not (np.all(np.isfinite(q_min)) and np.all(np.isfinite(q_max))):
            raise ValueError(f"{path}: every joint needs finite position limits")
        inverted = _joints_at(model, np.flatnonzero(q_min > q_max))
        if inverted:
            raise ValueError(f"{path}: joints {inverted} have a lower position limit above the "
                             "upper one")
        if q_home is None:
            home = np.clip(np.zeros(model.nq), q_min, q_max)
        else:
            home = as_vector(q_home, model.nq, "q_home")

        if velocity_limits is None:
            v_max = np.array(model.velocityLimit, dtype=float)
            if np.any(~np.isfinite(v_max)) or np.any(v_max <= 0):
                raise ValueError(f"{path}: the URDF lacks velocity limits; pass velocity_limits")
        else:
            v_max = as_vector(velocity_limits, model.nv, "velocity_limits")
        if acceleration_limits is None:
            a_max = DEFAULT_ACCEL_PER_VELOCITY * v_max
        else:
            a_max = as_vector(acceleration_limits, model.nv, "acceleration_limits")
        if np.any(v_max <= 0) or np.any(a_max <= 0):
            raise ValueError("velocity and acceleration limits must be > 0")
        return cls(model, cam_id, home, v_max, a_max, name=name or path.stem, urdf=path,
                   package_dirs=[Path(p) for p in package_dirs],
                   locked={k: float(v) for k, v in locked.items() if v is not None})

    # ----------------------------------------------------------------- kinematics
    @property
    def nq(self) -> int:
        """Number of position coordinates."""
        return int(self.model.nq)

    @property
    def nv(self) -> int:
        """Degrees of freedom."""
        return int(self.model.nv)

    def check_q(self, q: ArrayLike) -> FloatArray:
        """Return q as a finite (nq,) array or raise ValueError."""
        return as_vector(q, self.nq, "q")

    def camera_pose(self, q: ArrayLike) -> pin.SE3:
        """world <- camera optical frame (z forward, x right, y down) at configuration q."""
        qv = self.check_q(q)
        pin.framesForwardKinematics(self.model, self.data, qv)
        return pin.SE3(self.data.oMf[self.camera_frame_id])

    def camera_jacobian(self, q: ArrayLike) -> FloatArray:
        """(6, nv) LOCAL Jacobian: camera twist ``(v [m/s], w [rad/s])`` in the camera frame."""
        return self.camera_kinematics(q)[1]

    def camera_kinematics(self, q: ArrayLike) -> tuple[pin.SE3, FloatArray]:
        """Camera pose and LOCAL Jacobian from one forward-kinematics pass."""
        return self._camera_kinematics(self.check_q(q))

    def _camera_kinematics(self, qv: FloatArray) -> tuple[pin.SE3, FloatArray]:
        """:meth:`camera_kinematics` of a finite float (nq,) array (checked by the caller: the
        servo, every frame)."""
        # computeJointJacobians also runs forward kinematics (data.oMi), which
        # updateFramePlacement needs; computeFrameJacobian alone leaves oMi stale.
        pin.computeJointJacobians(self.model, self.data, qv)
        pose = pin.updateFramePlacement(self.model, self.data, self.camera_frame_id)
        # (a new array: eigenpy copies the returned matrix)
        J = pin.getFrameJacobian(self.model, self.data, self.camera_frame_id, pin.LOCAL)
        if J.ndim == 1:  # (eigenpy returns a (6, 1) matrix as a vector)
            J = J.reshape(6, 1)
        return pin.SE3(pose), J

    def integrate(self, q: ArrayLike, qdot: ArrayLike, dt: float) -> FloatArray:
        """Joint positions after holding velocity ``qdot`` [rad/s] for ``dt`` [s]."""
        qv = self.check_q(q)
        v = as_vector(qdot, self.nv, "qdot")
        return np.array(pin.integrate(self.model, qv, v * positive(dt, "dt")))

    def within_limits(self, q: ArrayLike, tol: float = 1e-9) -> bool:
        """True if every joint lies within its position limits (± tol)."""
        qv = self.check_q(q)
        return bool(np.all(qv >= self.q_min - tol) and np.all(qv <= self.q_max + tol))

    def inverse_kinematics(
        self,
        target: pin.SE3,
        q0: ArrayLike | None = None,
        *,
        iterations: int = 300,
        tol: float = 1e-8,
        damping: float = 1e-6,
    ) -> tuple[FloatArray, bool]:
        """Configuration placing the camera at ``target`` (world <- camera), by damped Gauss-Newton.

        For building scenarios (desired and start postures), not for the servo loop.

        Returns:
            ``(q, converged)``; q always respects the position limits.
        """
        if not isinstance(target, pin.SE3):
            raise TypeError(f"target must be a pinocchio.SE3, got {type(target).__name__}")
        q = self.q_home.copy() if q0 is None else self.check_q(q0).copy()
        for _ in range(iterations):
            pose, J = self.camera_kinematics(q)
            # err = log(M⁻¹ T); moving q by dq gives M exp(J dq), so d err = -Jlog(err⁻¹) J dq.
            i_m_d = pose.actInv(target)
            err = pin.log6(i_m_d).vector
            if np.linalg.norm(err) < tol:
                return q, True
            Jl = -pin.Jlog6(i_m_d.inverse()) @ J
            dq = -Jl.T @ np.linalg.solve(Jl @ Jl.T + damping * np.eye(6), err)
            step = min(1.0, 0.5 / max(np.max(np.abs(dq)), 1e-12))
            q = np.clip(np.array(pin.integrate(self.model, q, step * dq)), self.q_min, self.q_max)
        pose = self.camera_pose(q)
        return q, bool(np.linalg.norm(pin.log6(pose.actInv(target)).vector) < 1e3 * tol)

    # ----------------------------------------------------------------- visualisation
    @property
    def urdf(self) -> Path | None:
        """URDF the arm was built from."""
        return self._urdf

    @property
    def package_dirs(self) -> tuple[Path, ...]:
        """Folders resolving the URDF's ``package://`` URIs."""
        return self._package_dirs

    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry of the reduced model (loaded on first use; meshes may be slow)."""
        if self._visual is None:
            if self._urdf is None:
                raise ValueError("this Arm was not built from a URDF: no visual model")
            full = pin.buildModelFromUrdf(str(self._urdf))
            try:
                geom = pin.buildGeomFromUrdf(full, str(self._urdf), pin.GeometryType.VISUAL,
                                             package_dirs=[str(p) for p in self._package_dirs])
            except (RuntimeError, ValueError) as exc:
                raise ValueError(f"{self._urdf}: cannot load its meshes ({exc}); package_dirs "
                                 f"(searched: {[str(p) for p in self._package_dirs]}) must hold "
                                 "the packages of its package:// URIs") from None
            if self._locked:
                q_ref = pin.neutral(full)
                ids = [full.getJointId(jname) for jname in self._locked]
                for jid, pos in zip(ids, self._locked.values(), strict=True):
                    _set_locked(full, jid, pos, q_ref)
                _, geom = pin.buildReducedModel(full, geom, ids, q_ref)
            self._visual = geom
        return self._visual

    def __repr__(self) -> str:
        parent = self.model.frames[self.camera_frame_id].parentJoint
        return f"Arm({self.name!r}, nv={self.nv}, camera on joint {self.model.names[parent]})"


__all__ = ["CAMERA_FRAME", "Arm", "RobotConfigError"]
