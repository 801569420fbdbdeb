"""Pinhole camera model: intrinsics, projection, pixel <-> normalised conversion.

Convention (DESIGN §1): camera optical frame with z forward, x right, y down.
Normalised coordinates ``x = X/Z, y = Y/Z``; pixels ``u = fx*x + cx, v = fy*y + cy``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armservo._validate import as_points

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Camera:
    """Ideal pinhole camera (no distortion).

    Attributes:
        fx, fy: focal lengths [px].
        cx, cy: principal point [px].
        width, height: image size [px]; pixels ``0 <= u < width, 0 <= v < height`` are inside.
        min_depth: points closer than this along the optical axis are not imaged [m].
    """

    fx: float = 600.0
    fy: float = 600.0
    cx: float = 320.0
    cy: float = 240.0
    width: int = 640
    height: int = 480
    min_depth: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("fx", "fy", "cx", "cy", "min_depth", "width", "height"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"Camera.{name} must be a finite number, got {value!r}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"Camera focal lengths must be > 0, got fx={self.fx}, fy={self.fy}")
        if int(self.width) != self.width or int(self.height) != self.height:
            raise ValueError("Camera width and height must be whole numbers of pixels")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Camera image size must be > 0, got {self.width}x{self.height}")
        if self.min_depth <= 0:
            raise ValueError(f"Camera.min_depth must be > 0, got {self.min_depth}")

    @property
    def K(self) -> FloatArray:
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_camera: ArrayLike) -> FloatArray:
        """Project 3D points given in the camera optical frame.

        Args:
            points_camera: (k, 3) points [m].

        Returns:
            (k, 2) pixels [px]; NaN rows for points behind the camera (Z < min_depth).
            Points outside the image are still projected: use :meth:`in_image`.
        """
        P = as_points(points_camera, 3, "points_camera")
        Z = P[:, 2]
        ahead = self.min_depth <= Z
        out = np.full((P.shape[0], 2), np.nan)
        Zs = Z[ahead]
        out[ahead, 0] = self.fx * P[ahead, 0] / Zs + self.cx
        out[ahead, 1] = self.fy * P[ahead, 1] / Zs + self.cy
        return out

    def to_normalized(self, pixels: ArrayLike) -> FloatArray:
        """Pixels (k, 2) [px] -> normalised coordinates (k, 2) [-]. NaN rows stay NaN."""
        p = as_points(pixels, 2, "pixels", allow_nan=True)
        return np.column_stack(((p[:, 0] - self.cx) / self.fx, (p[:, 1] - self.cy) / self.fy))

    def to_pixels(self, normalized: ArrayLike) -> FloatArray:
        """Normalised coordinates (k, 2) [-] -> pixels (k, 2) [px]. NaN rows stay NaN."""
        x = as_points(normalized, 2, "normalized", allow_nan=True)
        return np.column_stack((self.fx * x[:, 0] + self.cx, self.fy * x[:, 1] + self.cy))

    def in_image(self, pixels: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """(k,) True where a pixel lies inside the image, ``margin`` [px] away from the border.

        NaN rows are outside.
        """
        p = as_points(pixels, 2, "pixels", allow_nan=True)
        with np.errstate(invalid="ignore"):
            return (
                (p[:, 0] >= margin)
                & (p[:, 0] < self.width - margin)
                & (p[:, 1] >= margin)
                & (p[:, 1] < self.height - margin)
            )

    @property
    def pixel_scale(self) -> float:
        """Mean focal length [px per normalised unit], to express normalised errors in pixels."""
        return 0.5 * (self.fx + self.fy)
