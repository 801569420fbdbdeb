"""Evaluation metrics of DESIGN §6, computed from a simulation log and the world's truth.

- Pose error modulo spin: distance between the camera pose and the desired camera pose rotated
  by the best angle φ about the spin axis through the target centre (mm, degrees).
- Image error: RMS of the law's image residual [px] (phase-aligned for trajectory laws).
- Convergence time: first time after which the pose error stays under 1 cm and 1 degree.
- Oscillation: max camera speed over the last revolution (or last second for a still target).
- Safety: position-limit violations, max |q̇|/limit, max |q̈|/limit, non-finite commands.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from armservo.arm import Arm
from armservo.simulation import SimulationLog
from armservo.target import RigidTarget

FloatArray = NDArray[np.float64]

CONVERGED_TRANSLATION = 0.01  # [m]
CONVERGED_ROTATION = math.radians(1.0)  # [rad]


def _rotation_angle(R: FloatArray) -> FloatArray:
    """Angle [rad] of rotation matrices (..., 3, 3)."""
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def _axis_rotations(axis: FloatArray, phi: FloatArray) -> FloatArray:
    """(m, 3, 3) rotations by angles ``phi`` (m,) about the unit ``axis`` (Rodrigues)."""
    K = np.array(pin.skew(axis))
    s, c = np.sin(phi)[:, None, None], np.cos(phi)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def pose_error_modulo_spin(
    poses: ArrayLike, desired: pin.SE3, center: ArrayLike | None = None,
    axis: ArrayLike | None = None, grid: int = 360,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Translation [m] and rotation [rad] errors of camera poses modulo the target's spin.

    The desired pose is rotated by φ about ``axis`` through ``center``; φ minimises
    ``(Δp/1 cm)² + (Δθ/1°)²`` (grid over one turn, then a parabolic refinement).
    With ``axis=None`` the plain pose error (φ = 0) is returned.

    Args:
        poses: (N, 4, 4) world <- camera.
        desired: world <- desired camera.
        center: a point of the spin axis (3,) [m].
        axis: spin axis (3,), world frame.

    Returns:
        ``(translation (N,), rotation (N,), phi (N,))``.
    """
    P = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    Rd, pd = np.array(desired.rotation), np.array(desired.translation)
    if axis is None or center is None:
        dt = np.linalg.norm(P[:, :3, 3] - pd, axis=1)
        dr = _rotation_angle(np.swapaxes(P[:, :3, :3], 1, 2) @ Rd)
        return dt, dr, np.zeros(len(P))
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    c = np.asarray(center, dtype=float)

    def cost(phi: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        # phi: (N, m) -> errors (N, m)
        N, m = phi.shape
        Rphi = _axis_rotations(a, phi.ravel()).reshape(N, m, 3, 3)
        p_phi = c + np.einsum("nmij,j->nmi", Rphi, pd - c)
        dtr = np.linalg.norm(P[:, None, :3, 3] - p_phi, axis=2)
        rel = np.einsum("nji,nmjk->nmik", P[:, :3, :3], Rphi @ Rd)
        drot = _rotation_angle(rel)
        return dtr, drot, (dtr / CONVERGED_TRANSLATION) ** 2 + (drot / CONVERGED_ROTATION) ** 2

    step = 2 * math.pi / grid
    phis = np.tile(np.arange(grid) * step, (len(P), 1))
    _, _, J = cost(phis)
    i = np.argmin(J, axis=1)
    rows = np.arange(len(P))
    jm, j0, jp = J[rows, (i - 1) % grid], J[rows, i], J[rows, (i + 1) % grid]
    denom = jm - 2 * j0 + jp
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(denom > 0, 0.5 * (jm - jp) / denom, 0.0)
    phi = (i + np.clip(delta, -0.5, 0.5)) * step
    dtr, drot, _ = cost(phi[:, None])
    return dtr[:, 0], drot[:, 0], (phi + math.pi) % (2 * math.pi) - math.pi


def convergence_time(t: ArrayLike, translation: ArrayLike, rotation: ArrayLike,
                     tol_translation: float = CONVERGED_TRANSLATION,
                     tol_rotation: float = CONVERGED_ROTATION) -> float:
    """First time after which both errors stay under their tolerances; NaN if never."""
    t = np.asarray(t)
    ok = (np.asarray(translation) < tol_translation) & (np.asarray(rotation) < tol_rotation)
    if not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    return float(t[0] if bad.size == 0 else t[min(bad[-1] + 1, len(t) - 1)])


@dataclass(frozen=True)
class Metrics:
    """Closed-loop figures of one run (DESIGN §6). Units in the names."""

    translation_error_mm: float
    rotation_error_deg: float
    spin_phase_deg: float
    image_error_px: float
    convergence_time_s: float
    window_s: float
    max_camera_speed_window: float  # [m/s] over the final window
    max_camera_rate_window_deg: float  # [deg/s] over the final window
    max_qdot_window: float  # [rad/s] over the final window
    position_limit_violations: int
    max_qdot_ratio: float
    max_qddot_ratio: float
    nonfinite_commands: int

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-friendly)."""
        return asdict(self)

    def summary(self) -> str:
        """One readable line."""
        conv = "never" if math.isnan(self.convergence_time_s) else f"{self.convergence_time_s:.1f} s"
        return (f"pose error {self.translation_error_mm:.2f} mm / {self.rotation_error_deg:.3f} deg "
                f"(mod spin), image {self.image_error_px:.2f} px, converged {conv}, "
                f"final-window max |qdot| {self.max_qdot_window:.2e} rad/s, "
                f"limits: {self.position_limit_violations} position violations, "
                f"|qdot|/max {self.max_qdot_ratio:.2f}, |qddot|/max {self.max_qddot_ratio:.2f}")


def _finite_max(a: FloatArray) -> float:
    """The largest finite entry (0 if none): a non-finite command is counted on its own
    (``nonfinite_commands``), and must not turn the ratios into NaN, which compares as safe."""
    finite = a[np.isfinite(a)]
    return float(finite.max()) if finite.size else 0.0


def evaluate(log: SimulationLog, arm: Arm, desired_pose: pin.SE3, target: RigidTarget,
             window_s: float | None = None) -> Metrics:
    """Metrics of a run.

    Args:
        log: the simulation log.
        arm: the arm (limits).
        desired_pose: world <- desired camera (at target phase 0).
        target: the world's target (truth: centre, axis, rate).
        window_s: the final window [s]; default one revolution (1 s for a still target).
    """
    spinning = abs(target.rate) > 1e-9
    dtr, drot, phi = pose_error_modulo_spin(
        log.camera_poses, desired_pose,
        target.center if spinning else None, target.axis if spinning else None)
    if window_s is None:
        window_s = 2 * math.pi / abs(target.rate) if spinning else 1.0
    win = log.t >= log.t[-1] - window_s
    twists = np.array([o.camera_twist for o in log.outputs])
    qd = log.qdot
    qdd = np.diff(np.vstack([np.zeros(arm.nv), qd]), axis=0) / log.dt
    q_all = np.vstack([log.q, log.final_q])
    viol = int(np.sum(np.any((q_all < arm.q_min - 1e-9) | (q_all > arm.q_max + 1e-9), axis=1)))
    finite_err = log.image_error_px[np.isfinite(log.image_error_px)]
    return Metrics(
        translation_error_mm=float(dtr[-1] * 1e3),
        rotation_error_deg=float(np.degrees(drot[-1])),
        spin_phase_deg=float(np.degrees(phi[-1])),
        image_error_px=float(log.image_error_px[-1]) if np.isfinite(log.image_error_px[-1])
        else float(finite_err[-1]) if finite_err.size else math.nan,
        convergence_time_s=convergence_time(log.t, dtr, drot),
        window_s=float(window_s),
        max_camera_speed_window=float(np.max(np.linalg.norm(twists[win, :3], axis=1))),
        max_camera_rate_window_deg=float(np.degrees(np.max(np.linalg.norm(twists[win, 3:], axis=1)))),
        max_qdot_window=float(np.max(np.abs(qd[win]))),
        position_limit_violations=viol,
        max_qdot_ratio=_finite_max(np.abs(qd) / arm.v_max),
        max_qddot_ratio=_finite_max(np.abs(qdd) / arm.a_max),
        nonfinite_commands=int(np.sum(~np.all(np.isfinite(qd), axis=1))),
    )
