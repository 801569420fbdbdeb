"""Targets of the world simulation: rigid marker sets that may spin about one fixed axis.

Ground truth lives here (pose, axis, rate, phase). The controller never imports this module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from armservo._validate import as_vector, finite, positive

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Box:
    """A box of the target's visual geometry, in the body frame.

    Attributes:
        size: edge lengths (3,) [m].
        placement: body <- box centre.
        color: RGB in [0, 1].
    """

    size: tuple[float, float, float]
    placement: pin.SE3
    color: tuple[float, float, float] = (0.7, 0.7, 0.7)


@dataclass(frozen=True)
class RigidTarget:
    """A rigid body with markers, spinning at a constant rate about an axis through its origin.

    ``T_world_body(t) = [exp(ω(t) âxis) R0 | p0]`` with ``ω(t) = rate·t + phase0``.

    Attributes:
        markers: (k, 3) marker positions in the body frame [m].
        normals: (k, 3) outward unit normals of the faces carrying them (body frame); a marker
            is visible only when its face points at the camera. None: always facing.
        placement: world <- body at phase 0 (R0, p0).
        axis: spin axis (3,) in the world frame (unit; normalised on construction).
        rate: spin rate [rad/s] (0: a still target).
        phase0: phase at t = 0 [rad].
        boxes: visual geometry (for viewers only).
        name: a label.
    """

    markers: FloatArray
    normals: FloatArray | None = None
    placement: pin.SE3 = field(default_factory=pin.SE3.Identity)
    axis: FloatArray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    rate: float = 0.0
    phase0: float = 0.0
    boxes: tuple[Box, ...] = ()
    name: str = "target"

    def __post_init__(self) -> None:
        m = np.asarray(self.markers, dtype=float)
        if m.ndim != 2 or m.shape[1] != 3 or m.shape[0] == 0 or not np.all(np.isfinite(m)):
            raise ValueError(f"markers must be a finite (k, 3) array, got shape {m.shape}")
        object.__setattr__(self, "markers", m)
        if self.normals is not None:
            n = np.asarray(self.normals, dtype=float)
            if n.shape != m.shape or not np.all(np.isfinite(n)):
                raise ValueError("normals must be a finite array shaped like markers")
            norm = np.linalg.norm(n, axis=1, keepdims=True)
            if np.any(norm < 1e-12):
                raise ValueError("normals must be non-zero")
            object.__setattr__(self, "normals", n / norm)
        a = np.asarray(self.axis, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
            raise ValueError("axis must be a finite non-zero 3-vector")
        object.__setattr__(self, "axis", a / np.linalg.norm(a))
        object.__setattr__(self, "rate", finite(self.rate, "rate"))
        object.__setattr__(self, "phase0", finite(self.phase0, "phase0"))

    @property
    def k(self) -> int:
        """Number of markers."""
        return int(self.markers.shape[0])

    @property
    def center(self) -> FloatArray:
        """Point of the spin axis (the body origin) in the world frame [m]."""
        return np.array(self.placement.translation)

    def spin_rotation(self, t: float) -> FloatArray:
        """World-frame rotation by the spin angle at time t."""
        return np.array(pin.exp3(self.axis * (self.rate * t + self.phase0)))

    def pose(self, t: float) -> pin.SE3:
        """world <- body at time t [s]."""
        return pin.SE3(self.spin_rotation(t) @ self.placement.rotation, self.placement.translation)

    def markers_world(self, t: float) -> FloatArray:
        """(k, 3) marker positions in the world frame at time t [m]."""
        T = self.pose(t)
        return self.markers @ T.rotation.T + T.translation

    def normals_world(self, t: float) -> FloatArray | None:
        """(k, 3) face normals in the world frame at time t, or None."""
        if self.normals is None:
            return None
        return self.normals @ self.pose(t).rotation.T


def square_markers(side: float = 0.1) -> FloatArray:
    """The paper's target: the 4 corners of a square of edge ``side`` [m] in the z = 0 plane."""
    h = 0.5 * side
    return np.array([[-h, -h, 0.0], [h, -h, 0.0], [h, h, 0.0], [-h, h, 0.0]])


#: Marker layouts on the satellite's front face, as (u, v) in units of ``marker_span`` (the
#: square's edge: its corners at ±marker_span/2).
LAYOUTS: dict[str, tuple[tuple[float, float], ...]] = {
    # The paper's 4 corners of a square.
    "square": ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)),
    # An asymmetric 5-point pattern (no rotational symmetry: every marker is unique).
    "asymmetric": ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5), (0.2, -0.1)),
    # 8 points: corners and edge midpoints.
    "square8": ((-0.5, -0.5), (0.0, -0.5), (0.5, -0.5), (0.5, 0.0),
                (0.5, 0.5), (0.0, 0.5), (-0.5, 0.5), (-0.5, 0.0)),
}


def _sizes(value: ArrayLike, name: str) -> tuple[float, float, float]:
    """Three box edges [m], each finite and > 0."""
    v = as_vector(value, 3, name)
    if np.any(v <= 0):
        raise ValueError(f"{name} must be three edges > 0 [m], got {v.tolist()}")
    return float(v[0]), float(v[1]), float(v[2])


def satellite_mockup(
    layout: str = "square",
    *,
    bus_size: tuple[float, float, float] = (0.2, 0.2, 0.2),
    marker_span: float = 0.16,
    panel_size: tuple[float, float, float] = (0.35, 0.15, 0.01),
) -> RigidTarget:
    """A satellite mock-up: a bus box with two solar panels, markers on its front face.

    Body frame: origin at the bus centre (the spin axis passes through it), +z out of the
    marked front face, panels along ±x. Markers lie on the front face (z = bus_z/2) in the given
    layout scaled to ``marker_span`` [m] (edge of the square), normals +z.

    Args:
        layout: a key of :data:`LAYOUTS`.
        bus_size: bus edges [m].
        marker_span: size of the marker pattern [m].
        panel_size: each panel's (length, width, thickness) [m].

    Raises:
        ValueError: unknown layout (the message lists them), sizes not finite and > 0.
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown marker layout {layout!r}; layouts: {', '.join(sorted(LAYOUTS))}")
    bx, by, bz = _sizes(bus_size, "bus_size")
    px, py, pz = _sizes(panel_size, "panel_size")
    uv = np.array(LAYOUTS[layout]) * positive(marker_span, "marker_span")
    markers = np.column_stack([uv, np.full(len(uv), 0.5 * bz)])
    normals = np.tile([0.0, 0.0, 1.0], (len(uv), 1))
    boxes = (
        Box((bx, by, bz), pin.SE3.Identity(), (0.78, 0.66, 0.30)),  # gold foil
        Box((px, py, pz), pin.SE3(np.eye(3), np.array([0.5 * bx + 0.5 * px + 0.02, 0, 0])),
            (0.10, 0.16, 0.45)),
        Box((px, py, pz), pin.SE3(np.eye(3), np.array([-0.5 * bx - 0.5 * px - 0.02, 0, 0])),
            (0.10, 0.16, 0.45)),
        Box((0.04, 0.01, 0.01), pin.SE3(np.eye(3), np.array([0.5 * bx + 0.01, 0, 0])),
            (0.5, 0.5, 0.5)),  # panel boom
        Box((0.04, 0.01, 0.01), pin.SE3(np.eye(3), np.array([-0.5 * bx - 0.01, 0, 0])),
            (0.5, 0.5, 0.5)),
    )
    return RigidTarget(markers, normals, boxes=boxes, name=f"satellite-{layout}")


def grid_target(k: int) -> RigidTarget:
    """The satellite mock-up with ``k`` markers on a grid over its front face (edge 16 cm, like
    the mock-up's own square), each shifted by up to 4 mm so that no two are symmetric.

    Raises:
        ValueError: ``k`` not an integer >= 1.
    """
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
        raise ValueError(f"k must be an integer >= 1, got {k!r}")
    k = int(k)
    sat = satellite_mockup()
    n = math.ceil(math.sqrt(k))
    u = np.linspace(-0.08, 0.08, n)
    uv = np.array([(a, b) for b in u for a in u])[:k]
    uv = uv + 0.004 * np.sin(np.arange(k))[:, None]
    markers = np.column_stack([uv, np.full(k, 0.1)])
    return RigidTarget(markers, np.tile([0.0, 0.0, 1.0], (k, 1)), boxes=sat.boxes, name=f"grid{k}")
