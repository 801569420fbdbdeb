"""The phase-aligned law (DESIGN §4.4, beyond the paper; the default).

Rigid body, one clock: at the desired pose every marker passes through its desired point at the
same phase. From the trajectory models predict ``x̂_i(τ)`` and take

    τ* = argmin_τ Σ_i ‖x̂_i(τ) - s*_i‖²          (grid over one period, then Gauss-Newton)
    e  = stack_i(x̂_i(τ*) - s*_i)                 (2k rows)
    L  = (I - t̂ t̂ᵀ) L_points(x̂(τ*), Ẑ),  t̂ = stacked dx̂/dτ, normalised.

``x̂_i(τ*)`` is the image of a fixed 3D point (the marker at that phase), so its interaction matrix
is the point matrix; removing the tangent component accounts for τ* sliding as the camera moves
(envelope theorem at the optimum). The one-dimensional null space left is the orbit about the
spin axis, the problem's true symmetry (made exact by dropping the smallest singular
direction): the camera reaches the desired pose up to a rotation about
the spin axis. No ellipse axes are needed, so edge-on traces are fine.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from armservo._linalg import sym_eig
from armservo.fits import trajectory_point, trajectory_points
from armservo.interaction import point_interaction
from armservo.laws.base import LawInput, LawOutput, LawStatus
from armservo.laws.trajectory import TrajectoryLaw
from armservo.traces import TraceEstimate

Point = Callable[[float], tuple[np.ndarray, np.ndarray]]


def _point_from(predict: Any, tangent: Any) -> Point:
    """A single-phase evaluator ``τ -> (x̂ (k, 2), dx̂/dτ (k, 2))`` from array callables."""
    def point(tau: float) -> tuple[np.ndarray, np.ndarray]:
        at = np.array([tau])
        return predict(at)[:, 0, :], tangent(at)[:, 0, :]
    return point


def align_phase(predict: Any, tangent: Any, desired: np.ndarray, grid: int = 72,
                iterations: int = 4, point: Point | None = None) -> float:
    """Phase τ* [rad] minimising ``Σ_i ‖x̂_i(τ) - s*_i‖²``.

    Args:
        predict: callable phase (m,) -> (k, m, 2).
        tangent: callable phase (m,) -> (k, m, 2), d x̂/dτ.
        desired: (k, 2).
        grid: grid points over one period.
        iterations: Gauss-Newton refinements.
        point: faster single-phase evaluator ``τ -> (x̂, dx̂/dτ)`` for the refinements
            (default: from ``predict`` and ``tangent``).
    """
    return _align(predict, point or _point_from(predict, tangent), desired, grid, iterations)[0]


def _align(predict: Any, point: Point, desired: np.ndarray, grid: int, iterations: int,
           start: float | None = None) -> tuple[float, np.ndarray, np.ndarray]:
    """τ* and ``x̂(τ*), dx̂/dτ(τ*)`` (k, 2) from the last evaluation; from the grid's best
    phase, or from ``start`` [rad] (a warm start: no grid) when given."""
    if start is None:
        taus = np.arange(grid) * (2 * np.pi / grid)
        cost = np.sum((predict(taus) - desired[:, None, :]) ** 2, axis=(0, 2))
        tau = float(taus[int(np.argmin(cost))])
    else:
        tau = float(start)
    step_max = 2 * np.pi / grid
    x, d = point(tau)
    for _ in range(iterations):
        g, h = float(np.vdot(x - desired, d)), float(np.vdot(d, d))
        if h <= 1e-300:
            break
        tau = (tau - min(max(g / h, -step_max), step_max)) % (2 * np.pi)
        x, d = point(tau)
    return tau, x, d


def phase_task(predict: Any, tangent: Any, desired: np.ndarray, depth: float | np.ndarray,
               grid: int = 72, point: Point | None = None, start: float | None = None
               ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The phase-aligned task of m markers.

    Args:
        predict, tangent: callables phase (p,) -> (m, p, 2), the trajectory models and d/dτ.
        desired: (m, 2) desired normalised points.
        depth: depth estimate(s) [m], scalar or (m,).
        grid: phase grid of the τ* search.
        point: faster single-phase evaluator (see :func:`align_phase`).
        start: warm start of τ* [rad]: refine from there instead of searching the grid (for
            a model that moved little since τ* was last found on the grid).

    Returns:
        ``(τ*, x̂(τ*) (m, 2), e (2m,), L (2m, 6))``.
    """
    tau, x_hat, d = _align(predict, point or _point_from(predict, tangent), desired, grid,
                           4 if start is None else 2, start)
    t_vec = d.ravel()
    e = (x_hat - desired).ravel()
    L = point_interaction(x_hat, depth)
    nt = math.sqrt(float(t_vec.dot(t_vec)))  # (np.linalg.norm's arithmetic, without its checks)
    if nt > 1e-12:
        t_hat = t_vec / nt
        L = L - t_hat[:, None] * (t_hat @ L)[None, :]  # (np.outer's arithmetic)
        # The projection leaves one weak direction, the orbit about the spin axis. It is
        # exactly null only with the true depths; with Ẑ it keeps a tiny singular value that
        # would turn fit noise into large motions along the orbit. Make the symmetry exact:
        # L - σ₆u₆v₆ᵀ = L(I - v₆v₆ᵀ), v₆ the eigenvector of LᵀL of the smallest eigenvalue
        # (a 6x6 eigh: cheaper than the SVD of L).
        v = sym_eig(L.T @ L)[1][:, 0]
        L = L - (L @ v)[:, None] * v[None, :]
    return tau, x_hat, e, L


class PhaseLaw(TrajectoryLaw):
    """Phase-aligned trajectory error (see module docstring).

    τ* is searched on the grid whenever the trajectories were refitted; while the traces
    carry their last fit into the moving camera (``TraceEstimate.refitted`` False), the model
    moves a little per frame and τ* is refined from the previous frame's value.

    Args:
        grid: phase grid size of the τ* search.
        trace_options: see :class:`~armservo.laws.trajectory.TrajectoryLaw`.
    """

    name = "phase"

    def __init__(self, grid: int = 72, **trace_options: Any) -> None:
        super().__init__(**trace_options)
        self.grid = int(grid)
        self._tau: float | None = None

    def reset(self) -> None:
        super().reset()
        self._tau = None

    def _task(self, inp: LawInput, est: TraceEstimate, info: dict[str, Any]) -> LawOutput:
        fit = est.fit
        assert fit is not None
        v = est.valid
        every = bool(v.all())  # the common case: no gathers
        s_star = inp.desired if every else inp.desired[v]
        params = fit.params if every else fit.params[v]

        def predict(tau: np.ndarray) -> np.ndarray:
            return trajectory_points(fit.model, params, tau, tangent=False)[0]

        def tangent(tau: np.ndarray) -> np.ndarray:
            return trajectory_points(fit.model, params, tau)[1]

        def point(tau: float) -> tuple[np.ndarray, np.ndarray]:
            return trajectory_point(fit.model, params, tau)

        start = None if est.refitted else self._tau
        tau, x_hat, e, L = phase_task(predict, tangent, s_star, inp.depth, self.grid,
                                      point=point, start=start)
        self._tau = tau
        if every:
            features = x_hat
        else:
            features = np.full((inp.xy.shape[0], 2), np.nan)
            features[v] = x_hat
        info.update(tau=tau)
        # The desired view has the markers at depth Ẑ at phase τ*: the depth scale for the
        # next frame's ego-motion compensation.
        self._estimator().set_reference_phase(tau)
        return LawOutput(LawStatus.OK, e, L, features, features - inp.desired, info)
