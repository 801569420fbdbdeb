"""The paper's stated intent (DESIGN §4.3): each desired point on its marker's ellipse.

In the ellipse frame ``u = [C(x*-x0) + S(y*-y0)]/a``, ``w = [-S(x*-x0) + C(y*-y0)]/b``; the
residual is ``ρ - 1`` with ``ρ = √(u²+w²)``, one row per marker, its interaction matrix by the
chain rule through the 3-point ellipse-parameter matrices. k markers give only k constraints:
with 4 markers the pose is under-determined and the camera stops somewhere on a 2-D family of
poses where every desired point lies on its ellipse.
"""

from __future__ import annotations

import numpy as np

from armservo.ellipse_jacobians import on_ellipse_error, on_ellipse_error_jacobian
from armservo.laws.paper import EllipseLaw


class OnEllipseLaw(EllipseLaw):
    """``ρ - 1`` per marker: the desired point on the fitted ellipse (see module docstring)."""

    name = "on_ellipse"

    def _ellipse_task(self, ellipses: np.ndarray, desired: np.ndarray, depth: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x0, y0, a, b, al = ellipses
        xs, ys = desired
        e = on_ellipse_error(x0, y0, a, b, al, xs, ys)
        L = on_ellipse_error_jacobian(x0, y0, a, b, al, xs, ys, depth)
        # The image point: where the ellipse meets the ray from its centre to the desired point
        # in the ellipse frame.
        C, S = np.cos(al), np.sin(al)
        u = (C * (xs - x0) + S * (ys - y0)) / a
        w = (-S * (xs - x0) + C * (ys - y0)) / b
        rho = np.maximum(np.hypot(u, w), 1e-12)
        px = x0 + a * C * u / rho - b * S * w / rho
        py = y0 + a * S * u / rho + b * C * w / rho
        return e, L, np.column_stack([px, py])
