"""The paper's law, eq. 15 as printed, with the correct Jacobian (DESIGN §4.2).

``e1 = C(x0-x*)/a + S(y0-y*)/b``, ``e2 = -S(x0-x*)/a + C(y0-y*)/b`` per marker, from the fitted
ellipse ``(x0, y0, a, b, α)`` of its trace. Its interaction matrix chains the exact partial
derivatives of ``e`` with the paper's 3-point ellipse-parameter matrices (eq. 12-13, corrected).
Note: (15) is zero only when ``s*`` is the ellipse *centre*, not when it is on the ellipse as the
paper's text says. Kept to reproduce the paper; documented as such.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any

import numpy as np

from armservo.ellipse_jacobians import paper_error, paper_error_jacobian
from armservo.laws.base import LawInput, LawOutput, LawStatus, inactive
from armservo.laws.trajectory import TrajectoryLaw
from armservo.traces import TraceEstimate


def ellipse_arrays(est: TraceEstimate) -> tuple[np.ndarray, np.ndarray]:
    """Ellipse parameters (k, 5) ``x0, y0, a, b, α`` of the trusted traces and the mask (k,)."""
    assert est.fit is not None
    params, ok = est.fit.ellipse_params()
    ok &= est.valid & (params[:, 3] > 1e-9)
    return np.where(ok[:, None], params, 0.0), ok


class EllipseLaw(TrajectoryLaw):
    """Base of the laws built on the fitted ellipses ``(x0, y0, a, b, α)`` of the traces."""

    def _task(self, inp: LawInput, est: TraceEstimate, info: dict[str, Any]) -> LawOutput:
        params, ok = ellipse_arrays(est)
        k = inp.xy.shape[0]
        if int(ok.sum()) < self._estimator().min_markers:
            return inactive(LawStatus.DEGENERATE, k, **info)
        e, L, points = self._ellipse_task(params[ok].T, inp.desired[ok].T, inp.depth)
        features = np.full((k, 2), np.nan)
        features[ok] = points
        info.update(ellipses=params, ellipse_ok=ok)
        return LawOutput(LawStatus.OK, e, L, features, features - inp.desired, info)

    @abstractmethod
    def _ellipse_task(self, ellipses: np.ndarray, desired: np.ndarray, depth: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Error, interaction matrix and the (m, 2) image points the error is measured at, from
        the ellipses (5, m) and desired points (2, m) of the m trusted markers."""


class PaperLaw(EllipseLaw):
    """Eq. 15 of the paper with the corrected interaction matrix (see module docstring)."""

    name = "paper"

    def _ellipse_task(self, ellipses: np.ndarray, desired: np.ndarray, depth: float
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x0, y0, a, b, al = ellipses
        xs, ys = desired
        e = paper_error(x0, y0, a, b, al, xs, ys).ravel()
        L = paper_error_jacobian(x0, y0, a, b, al, xs, ys, depth).reshape(-1, 6)
        return e, L, np.column_stack([x0, y0])  # the law servoes the centres
