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
from typing import Any

import numba
import numpy as np

from armservo._linalg import gram, smallest_eigenvector
from armservo._validate import check_shape, count
from armservo.fits import AnyModel, as_params, point_at, trajectory_points
from armservo.interaction import point_rows
from armservo.laws.base import LawInput, LawOutput, LawStatus
from armservo.laws.trajectory import TrajectoryLaw
from armservo.traces import TraceEstimate


def align_phase(model: AnyModel, params: np.ndarray, desired: np.ndarray, grid: int = 72,
                iterations: int = 4) -> float:
    """Phase τ* [rad] minimising ``Σ_i ‖x̂_i(τ) - s*_i‖²`` over the trajectories
    ``params`` (k, ·, 3) of ``model`` (:func:`~armservo.fits.trajectory_points`): the best of
    ``grid`` phases over one period, refined by ``iterations`` Gauss-Newton steps.

    Args:
        model: the trajectory model of ``params``.
        params: (k, ·, 3) trajectory parameters.
        desired: (k, 2) desired normalised points.
        grid: grid points over one period.
        iterations: Gauss-Newton refinements.
    """
    return _align(model, params, desired, grid, iterations, None)[0]


def _align(model: AnyModel, params: np.ndarray, desired: np.ndarray, grid: int,
           iterations: int, start: float | None
           ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """τ*, ``x̂(τ*), dx̂/dτ(τ*)`` (k, 2) and ``desired`` as a float array: refined from the
    grid's best phase, or from ``start`` [rad] (a warm start: no grid) when given. ValueError
    for ``params`` not (k, ·, 3) or ``desired`` not (k, 2)."""
    params, desired = _checked(model, params, desired)
    if start is None:
        start = _grid_start(model, params, desired, grid)
    x, d = np.empty_like(desired), np.empty_like(desired)
    tau = _refine(params, model == "projective", desired, float(start), iterations,
                  2 * np.pi / grid, x, d)
    return tau, x, d, desired


def _checked(model: AnyModel, params: np.ndarray, desired: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
    """``params`` (m, ·, 3) and ``desired`` (m, 2) as the compiled loops take them (C-ordered
    floats); ValueError naming the one of another shape."""
    params = as_params(model, params)
    desired = np.ascontiguousarray(desired, dtype=float)
    check_shape(desired, (params.shape[0], 2), "desired")
    return params, desired


def _grid_start(model: AnyModel, params: np.ndarray, desired: np.ndarray, grid: int) -> float:
    """The best of ``grid`` phases over one period [rad] (τ*'s start without a warm one)."""
    taus = np.arange(grid) * (2 * np.pi / grid)
    x = trajectory_points(model, params, taus, tangent=False)[0]
    return float(taus[int(np.argmin(np.sum((x - desired[:, None, :]) ** 2, axis=(0, 2))))])


@numba.njit(cache=True, error_model="numpy")
def _refine(params: np.ndarray, projective: bool, desired: np.ndarray, tau: float,
            iterations: int, step_max: float, x: np.ndarray, d: np.ndarray) -> float:
    """Gauss-Newton steps on τ from ``tau`` (each at most ``step_max``), compiled; returns τ*
    [rad] and leaves ``x̂(τ*), dx̂/dτ(τ*)`` (k, 2) in ``x, d``."""
    point_at(params, math.cos(tau), math.sin(tau), projective, x, d)
    for _ in range(iterations):
        g, h = 0.0, 0.0
        for m in range(x.shape[0]):
            for i in range(2):
                g += (x[m, i] - desired[m, i]) * d[m, i]
                h += d[m, i] * d[m, i]
        if h <= 1e-300:
            break
        tau = (tau - min(max(g / h, -step_max), step_max)) % (2 * np.pi)
        point_at(params, math.cos(tau), math.sin(tau), projective, x, d)
    return tau


def phase_task(model: AnyModel, params: np.ndarray, desired: np.ndarray,
               depth: float | np.ndarray, grid: int = 72, start: float | None = None
               ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The phase-aligned task of m markers.

    Args:
        model: the trajectory model of ``params``.
        params: (m, ·, 3) trajectory parameters (:func:`~armservo.fits.trajectory_points`).
        desired: (m, 2) desired normalised points.
        depth: depth estimate(s) [m], scalar or (m,).
        grid: phase grid of the τ* search.
        start: warm start of τ* [rad]: two refinements from there instead of a search of the
            grid and four (for a model that moved little since τ* was last found on the grid).

    Returns:
        ``(τ*, x̂(τ*) (m, 2), e (2m,), L (2m, 6))``.
    """
    params, desired = _checked(model, params, desired)
    m = params.shape[0]
    z = np.asarray(depth, dtype=float)
    inv_z = 1.0 / np.broadcast_to(z, (m,)) if z.ndim else np.full(m, 1.0 / float(z))
    return _phase_task(model, params, desired, inv_z, grid, start)


def _phase_task(model: AnyModel, params: np.ndarray, desired: np.ndarray, inv_z: np.ndarray,
                grid: int, start: float | None) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`phase_task` on arrays already checked: float ``params`` (m, ·, 3) of ``model``,
    ``desired`` (m, 2) and ``1/Ẑ`` (m,) [1/m] (the law's own, every frame)."""
    iterations = 4 if start is None else 2
    if start is None:
        start = _grid_start(model, params, desired, grid)
    m = params.shape[0]
    x_hat, e, L = np.empty((m, 2)), np.empty(2 * m), np.empty((2 * m, 6))
    tau = _task_loops(params, model == "projective", desired, float(start), iterations,
                      2 * np.pi / grid, inv_z, x_hat, e, L)
    return tau, x_hat, e, L


@numba.njit(cache=True, error_model="numpy")
def _task_loops(params: np.ndarray, projective: bool, desired: np.ndarray, tau: float,
                iterations: int, step_max: float, inv_z: np.ndarray, x_hat: np.ndarray,
                e: np.ndarray, L: np.ndarray) -> float:
    """The loops of :func:`phase_task` (τ*'s refinement, e, L), compiled in one call; returns
    τ* and writes ``x̂(τ*)`` (m, 2), e (2m,) and L (2m, 6)."""
    d = np.empty_like(x_hat)
    tau = _refine(params, projective, desired, tau, iterations, step_max, x_hat, d)
    for m in range(x_hat.shape[0]):
        for i in range(2):
            e[2 * m + i] = x_hat[m, i] - desired[m, i]
    _aligned_interaction(x_hat, d, inv_z, L)
    return tau


@numba.njit(cache=True, error_model="numpy")
def _aligned_interaction(x_hat: np.ndarray, d: np.ndarray, inv_z: np.ndarray, L: np.ndarray
                         ) -> None:
    """``L = (I - t̂ t̂ᵀ) L_points(x̂, Ẑ)`` (2m, 6) with the orbit's weak direction removed,
    written into ``L``; compiled (a dozen small numpy and LAPACK calls before).

    The projection leaves one weak direction, the orbit about the spin axis. It is exactly null
    only with the true depths; with Ẑ it keeps a tiny singular value that would turn fit noise
    into large motions along the orbit. The symmetry is made exact: ``L - σ₆u₆v₆ᵀ = L(I -
    v₆v₆ᵀ)``, v₆ the eigenvector of LᵀL of the smallest eigenvalue
    (:func:`~armservo._linalg.smallest_eigenvector`). Loops throughout: at these sizes BLAS's
    per-call cost was most of the time."""
    point_rows(x_hat, inv_z, L)
    rows = L.shape[0]
    nt = 0.0
    for m in range(x_hat.shape[0]):
        nt += d[m, 0] * d[m, 0] + d[m, 1] * d[m, 1]
    nt = math.sqrt(nt)
    if nt <= 1e-12:
        return
    tL = np.zeros(6)  # t̂ᵀL
    for r in range(rows):
        tr = d[r // 2, r % 2] / nt
        for j in range(6):
            tL[j] += tr * L[r, j]
    for r in range(rows):
        tr = d[r // 2, r % 2] / nt
        for j in range(6):
            L[r, j] -= tr * tL[j]
    v = smallest_eigenvector(gram(L, L, np.zeros(rows))[0])  # (LᵀL of the projected L)
    for r in range(rows):
        Lv = 0.0
        for j in range(6):
            Lv += L[r, j] * v[j]
        for j in range(6):
            L[r, j] -= Lv * v[j]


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
        self.grid = count(grid, "grid")
        self._tau: float | None = None

    def reset(self) -> None:
        super().reset()
        self._tau = None

    def _task(self, inp: LawInput, est: TraceEstimate, info: dict[str, Any]) -> LawOutput:
        fit = est.fit
        assert fit is not None
        params, desired = fit.params, inp.desired
        # (the fit's arrays and the input's: phase_task's conversions skipped, not its check)
        if desired.shape != (params.shape[0], 2):
            raise ValueError(f"desired must have shape ({params.shape[0]}, 2), got "
                             f"{desired.shape}")
        if est.refitted or self._tau is None:
            kept = params if bool(est.valid.all()) else params[est.valid]
            start = _grid_start(fit.model, kept, desired[est.valid], self.grid)
            iterations = 4
        else:
            start, iterations = self._tau, 2
        tau, e, L, features, residual = _trusted_task(
            params, est.valid, fit.model == "projective", desired, start, iterations,
            2 * np.pi / self.grid, 1.0 / float(inp.depth))
        self._tau = tau
        info.update(tau=tau)
        # The desired view has the markers at depth Ẑ at phase τ*: the depth scale for the
        # next frame's ego-motion compensation.
        self._estimator().set_reference_phase(tau)
        return LawOutput(LawStatus.OK, e, L, features, residual, info)


@numba.njit(cache=True, error_model="numpy")
def _trusted_task(params: np.ndarray, trusted: np.ndarray, projective: bool, desired: np.ndarray,
                  tau: float, iterations: int, step_max: float, inv_depth: float
                  ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The phase task of the ``trusted`` (k,) markers of trajectories ``params`` (k, ·, 3) with
    desired points ``desired`` (k, 2) at depth ``1/inv_depth`` [m], from τ = ``tau`` [rad]
    (:func:`_task_loops`); compiled in one call with its gathers. Returns τ*, e (2m,), L
    (2m, 6) and the features and residuals (k, 2) of the law's output (NaN rows for the
    markers not trusted)."""
    k = params.shape[0]
    m = 0
    for i in range(k):
        m += trusted[i]
    p, d = np.empty((m, params.shape[1], 3)), np.empty((m, 2))
    j = 0
    for i in range(k):
        if trusted[i]:
            p[j], d[j] = params[i], desired[i]
            j += 1
    x_hat, e, L = np.empty((m, 2)), np.empty(2 * m), np.empty((2 * m, 6))
    tau = _task_loops(p, projective, d, tau, iterations, step_max, np.full(m, inv_depth), x_hat,
                      e, L)
    features = np.full((k, 2), np.nan)
    j = 0
    for i in range(k):
        if trusted[i]:
            features[i] = x_hat[j]
            j += 1
    return tau, e, L, features, features - desired
