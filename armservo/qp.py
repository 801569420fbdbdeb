"""Joint-velocity resolution as a box-constrained QP, one per camera frame (DESIGN §5).

Problem: ``min_q̇ ½ q̇ᵀ H q̇ + gᵀ q̇  s.t.  lb <= q̇ <= ub``. The servo builds ``H, g`` from the task
``J q̇ ≈ -λ e`` (see :func:`task_cost`). When the unconstrained minimiser ``-H⁻¹g`` lies inside
the box it is an exact solution (the optimality conditions hold with no bound active) and one
Cholesky solve gives it; only a box with active bounds goes to the backend. The default
backend is OSQP in a persistent, warm-started workspace (set up once, ``update`` each tick); any
installed ``qpsolvers`` backend can be selected by name (daqp is called directly, with the
arguments qpsolvers' interface passes it). A failed or non-finite solution never becomes the
command.
"""

from __future__ import annotations

import ctypes
import enum
from typing import Any

import numba
import numpy as np
import osqp
import qpsolvers
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import lsq_linear

from armservo._frozen import frozen
from armservo._linalg import cholesky_lower, gram, spd_solve, symmetric_eigh
from armservo._validate import all_finite, check_shape, count, positive
from armservo.limits import VelocityBounds, is_box, within_bounds

FloatArray = NDArray[np.float64]


class QPStatus(str, enum.Enum):
    """Outcome of one solve."""

    SOLVED = "solved"
    #: The backend failed or returned a non-finite or out-of-bounds vector; the command is the
    #: bound-respecting velocity closest to zero (decelerate).
    FAILED = "failed"


@frozen
class QPResult:
    """One solve: the command and what happened.

    Attributes:
        qdot: joint velocity (n,) [rad/s], always finite and within the bounds.
        status: :class:`QPStatus`.
        detail: the backend's own status text.
    """

    qdot: FloatArray
    status: QPStatus
    detail: str


#: ``QPResult.detail`` of a solve whose unconstrained minimiser lay within the bounds.
INTERIOR = "interior (unconstrained minimiser within the bounds)"


def task_cost(
    J: FloatArray,
    e: FloatArray,
    gain: float,
    damping: float,
    posture_weight: float = 0.0,
    qdot_posture: FloatArray | None = None,
    nullspace: FloatArray | None = None,
    weights: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """``H, g`` of ``½‖W(J q̇ + λe)‖² + ½μ‖q̇‖² + ½ε‖N(q̇ - q̇_posture)‖²``.

    The posture term acts only through ``N``, an orthonormal basis (r, n) of the task's null
    space: it steers the redundant motion without slowing (damping) or biasing the task.

    Args:
        J: (m, n) task Jacobian ``L J_c`` [1/rad].
        e: (m,) task error [-].
        gain: λ [1/s].
        damping: μ (Levenberg-Marquardt damping) [-].
        posture_weight: ε [-].
        qdot_posture: (n,) posture velocity [rad/s].
        nullspace: (r, n) basis N; None means the identity (plain posture regularisation).
        weights: (m,) diagonal of W, default ones.
    """
    J = np.asarray(J, dtype=float)
    e = np.asarray(e, dtype=float)
    check_shape(J, (None, None), "J")
    m, n = J.shape
    check_shape(e, (m,), "e")
    if weights is not None:
        J, e = J * weights[:, None], e * weights
    N = np.eye(n) if nullspace is None else np.asarray(nullspace, dtype=float)
    check_shape(N, (None, n), "nullspace")
    H, g = np.empty((n, n)), np.empty(n)
    qp = np.zeros(n) if qdot_posture is None else np.asarray(qdot_posture, dtype=float)
    check_shape(qp, (n,), "qdot_posture")
    _cost(J, e, float(gain), float(damping), float(posture_weight), qp, N, H, g)
    return H, g


def interaction_cost(L: FloatArray, Jc: FloatArray, e: FloatArray, gain: float, damping: float,
                     posture_weight: float, posture_gain: float, q_home: FloatArray,
                     q: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``H, g`` of :func:`task_cost` for the task Jacobian ``J = L J_c`` and the posture
    velocity ``k_p (q_home - q)`` steering J's null space (:func:`nullspace`): the servo's QP
    cost, in one compiled call (five numpy and compiled calls before).

    Args:
        L: (m, 6) interaction matrix [1/m, 1/rad].
        Jc: (6, n) camera Jacobian [m/rad, rad/rad].
        e: (m,) task error [-].
        gain, damping, posture_weight: λ [1/s], μ and ε [-] of :func:`task_cost`.
        posture_gain: k_p [1/s].
        q_home, q: (n,) home and current joint positions [rad].
    """
    check_cost_shapes(L, Jc, e, q_home, q)
    n = Jc.shape[1]
    H, g = np.empty((n, n)), np.empty(n)
    interaction_cost_into(L, Jc, e, float(gain), float(damping), float(posture_weight),
                          float(posture_gain), q_home, q, H, g)
    return H, g


def check_cost_shapes(L: FloatArray, Jc: FloatArray, e: FloatArray, q_home: FloatArray,
                      q: FloatArray) -> None:
    """ValueError naming the array of :func:`interaction_cost` of the wrong shape."""
    if not (L.ndim == 2 and Jc.ndim == 2 and L.shape[1] == 6 and Jc.shape[0] == 6
            and e.shape == L.shape[:1] and q_home.shape == q.shape == Jc.shape[1:]):
        # (one test on the way, five that name the culprit when it fails: 3 µs a tick)
        check_shape(L, (None, 6), "L")
        m, n = L.shape[0], Jc.shape[-1]
        check_shape(Jc, (6, n), "Jc")
        check_shape(e, (m,), "e")
        check_shape(q_home, (n,), "q_home")
        check_shape(q, (n,), "q")


@numba.njit(cache=True, error_model="numpy")
def interaction_cost_into(L: FloatArray, Jc: FloatArray, e: FloatArray, gain: float,
                          damping: float, posture_weight: float, posture_gain: float,
                          q_home: FloatArray, q: FloatArray, H: FloatArray, g: FloatArray
                          ) -> None:
    """:func:`interaction_cost` into ``H`` (n, n) and ``g`` (n,), compiled; shapes unchecked
    (:func:`check_cost_shapes`). ``JᵀJ = J_cᵀ (LᵀL) J_c`` and ``Jᵀe = J_cᵀ (Lᵀe)``: the rows
    of L are summed once, into 6x6 (not into n x n through the (m, n) J), in loops (at these
    sizes BLAS's per-call cost was most of the time)."""
    n = Jc.shape[1]
    G, b = gram(L, L, e)
    GJ = np.zeros((6, n))
    for a in range(6):
        for c in range(6):
            gac = G[a, c]
            for j in range(n):
                GJ[a, j] += gac * Jc[c, j]
    JtJ, Jte = gram(Jc, GJ, b)  # (once: the null space's and the cost's)
    _gram_cost(JtJ, Jte, gain, damping, posture_weight, posture_gain * (q_home - q),
               _gram_nullspace(JtJ), H, g)


def nullspace(J: ArrayLike) -> FloatArray:
    """Orthonormal basis (r, n) of the null space of J (m, n) [rows], as the posture term of
    :func:`interaction_cost` uses it (see :func:`_nullspace`)."""
    J = np.asarray(J, dtype=float)
    check_shape(J, (None, None), "J")
    return _nullspace(J)


@numba.njit(cache=True, error_model="numpy")
def _nullspace(J: FloatArray) -> FloatArray:
    """Orthonormal basis (r, n) of the null space of J (m, n), compiled (see
    :func:`_gram_nullspace`)."""
    return _gram_nullspace(gram(J, J, np.zeros(J.shape[0]))[0])


@numba.njit(cache=True, error_model="numpy")
def _gram_nullspace(JtJ: FloatArray) -> FloatArray:
    """Orthonormal basis (r, n) of the null space of J (m, n) from ``JᵀJ`` (n, n), compiled.

    The right singular vectors of J are the eigenvectors of JᵀJ (n x n, eigenvalues σ²,
    ascending): one small eigh (:func:`~armservo._linalg.symmetric_eigh`) instead of an SVD.
    Rank: σ > 1e-6 σ_max, i.e. σ² > 1e-12 σ²_max, well above the eigenvalues' round-off
    (~1e-16 σ²_max).

    The eigh is skipped when J has full column rank by a margin (the UR5's, away from its
    singularities): if ``JᵀJ - 2e-12 tr(JᵀJ) I`` has a Cholesky factor, every σ² exceeds
    2e-12 tr ≥ 2e-12 σ²_max (the factor's round-off, ~1e-15 tr, is well inside that margin),
    so the null space is empty, as eigh would find (0.16 µs against the eigh's 2.2 µs)."""
    n = JtJ.shape[0]
    if n == 0:
        return np.empty((0, 0))
    if all_finite(JtJ):
        trace = 0.0
        for i in range(n):
            trace += JtJ[i, i]
        if cholesky_lower(JtJ, -2e-12 * max(trace, 1e-24), np.empty((n, n))):
            return np.empty((0, n))
    lam, V = symmetric_eigh(JtJ)
    tol = 1e-12 * max(lam[-1], 1e-24)
    null = 0
    for i in range(n):
        if lam[i] <= tol:
            null += 1
    return np.ascontiguousarray(V[:, :null].T)


@numba.njit(cache=True, error_model="numpy")
def _cost(J: FloatArray, e: FloatArray, gain: float, damping: float, posture_weight: float,
          qdot_posture: FloatArray, N: FloatArray, H: FloatArray, g: FloatArray) -> None:
    """``H = JᵀJ + μI + εNᵀN``, ``g = λJᵀe - εNᵀN q̇_posture`` written into ``H, g``; compiled
    (ten small numpy calls before)."""
    JtJ, Jte = gram(J, J, e)
    _gram_cost(JtJ, Jte, gain, damping, posture_weight, qdot_posture, N, H, g)


@numba.njit(cache=True, error_model="numpy")
def _gram_cost(JtJ: FloatArray, Jte: FloatArray, gain: float, damping: float,
               posture_weight: float, qdot_posture: FloatArray, N: FloatArray, H: FloatArray,
               g: FloatArray) -> None:
    """:func:`_cost` from ``JᵀJ`` (n, n) and ``Jᵀe`` (n,)."""
    n = H.shape[0]
    for a in range(n):
        g[a] = gain * Jte[a]
        for b in range(n):
            H[a, b] = JtJ[a, b]
        H[a, a] += damping
    if posture_weight > 0 and N.shape[0] > 0:
        for a in range(n):
            for b in range(n):
                ntn = 0.0  # (NᵀN)[a, b]
                for r in range(N.shape[0]):
                    ntn += N[r, a] * N[r, b]
                H[a, b] += posture_weight * ntn
                g[a] -= posture_weight * ntn * qdot_posture[b]


def available_solvers() -> list[str]:
    """The QP backends installed now: ``qpsolvers.available_solvers`` plus our own OSQP."""
    return sorted(set(qpsolvers.available_solvers) | {"osqp"})


class QPSolver:
    """Box-constrained QP solver with a uniform interface over backends.

    Args:
        n: number of variables.
        solver: ``"osqp"`` (persistent warm-started workspace) or any name in
            ``qpsolvers.available_solvers`` (``"daqp"`` called directly: the same solution,
            without qpsolvers' per-call problem checks).
        eps: absolute and relative tolerance of OSQP; ProxQP gets an absolute tolerance of
            ``eps / 100`` (at qpsolvers' defaults its answers left the bounds by up to ~1e-5,
            more than the 1e-6 a solution may violate them by).
        interior: first try the unconstrained minimiser ``-H⁻¹g`` (Cholesky) and return it
            when it lies within the bounds: the exact optimum, for a fraction of the
            backend's cost (with the servo at its goal the bounds are rarely active). False
            sends every problem to the backend.

    Raises:
        ValueError: unknown or uninstalled solver (the message lists the available ones).
    """

    def __init__(self, n: int, solver: str = "osqp", eps: float = 1e-8, *,
                 interior: bool = True) -> None:
        if not isinstance(solver, str):
            raise TypeError(f"solver must be a string, got {type(solver).__name__}")
        available = available_solvers()
        if solver not in available:
            raise ValueError(f"unknown QP solver {solver!r}; available: {', '.join(available)}")
        self.n = count(n, "n")
        self.solver = solver
        self.eps = positive(eps, "eps")
        self.interior = bool(interior)
        self._osqp: osqp.OSQP | None = None
        rows, cols = np.triu_indices(self.n)
        order = np.lexsort((rows, cols))  # CSC data order: by column, then row
        self._rows, self._cols = rows[order], cols[order]
        # bound-violation tolerance before a solution counts as failed
        self._tol = 1e-6
        # ProxQP's tolerance is on the residuals: with a small H (a weak task) x itself is off
        # by eps / |H|, so it gets 100x tighter than eps (1e-8 left x 1e-6 from an active bound)
        self._options: dict[str, Any] = (
            {"eps_abs": 1e-2 * self.eps, "eps_rel": 0.0} if solver == "proxqp" else {})
        # daqp's constraint rows (none: the box is its simple bounds) and their types (0:
        # inequality), as qpsolvers builds them; daqp reads them and writes neither
        self._no_rows = np.zeros((0, self.n))
        self._sense = np.zeros(self.n, dtype=ctypes.c_int)

    def reset(self) -> None:
        """Forget the warm start: the next solve sets OSQP's workspace up afresh, as a new
        solver's first does (so a reset servo repeats a new one's run bit for bit)."""
        self._osqp = None

    def _solve_osqp(self, H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray
                    ) -> tuple[FloatArray | None, str]:
        Px = H[self._rows, self._cols]
        if self._osqp is None:
            # Dense upper-triangular pattern, built explicitly so that zeros stay in the pattern
            # and later updates of Px keep the same layout.
            P = sp.csc_matrix((Px, (self._rows, self._cols)), shape=(self.n, self.n))
            self._osqp = osqp.OSQP()
            self._osqp.setup(P, g, sp.identity(self.n, format="csc"), lb, ub,
                             eps_abs=self.eps, eps_rel=self.eps, polishing=False, verbose=False,
                             warm_starting=True, max_iter=4000)
        else:
            self._osqp.update(Px=Px, q=g, l=lb, u=ub)
        res = self._osqp.solve(raise_error=False)
        status = str(res.info.status)
        if res.info.status_val not in (osqp.SolverStatus.OSQP_SOLVED,
                                       osqp.SolverStatus.OSQP_SOLVED_INACCURATE):
            return None, status
        return np.asarray(res.x, dtype=float), status

    def _solve_box(self, H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray,
                   unconstrained: FloatArray | None = None) -> tuple[FloatArray | None, str]:
        """The box QP's solution (None if the backend found none) and a status text."""
        if self.interior:
            x = spd_solve(H, -g) if unconstrained is None else unconstrained
            # (NaN fails the comparisons: such an x goes to the backend)
            if x is not None and within_bounds(x, lb, ub):
                return x, INTERIOR
        if self.solver == "osqp":
            return self._solve_osqp(H, g, lb, ub)
        # Scaled to max |H| = 1 (same minimiser): the backends' absolute tolerances then mean
        # the same for a weak task as for a strong one (ProxQP left x 5e-6 off an active bound
        # with H = 6e-6).
        Hs, gs = np.empty((self.n, self.n)), np.empty(self.n)  # (C order, whatever H's)
        _scaled(H, g, Hs, gs)
        if self.solver == "daqp":
            return self._solve_daqp(Hs, gs, lb, ub)
        x = qpsolvers.solve_qp(Hs, gs, lb=lb, ub=ub, solver=self.solver, **self._options)
        return x, "solved" if x is not None else "no solution"

    def _solve_daqp(self, H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray
                    ) -> tuple[FloatArray | None, str]:
        """daqp called directly, with the arguments qpsolvers' daqp interface passes it for a
        box (no constraint rows; the box as daqp's simple bounds, all inequalities): the same
        solution, without the problem object and checks that cost 12 of qpsolvers' 19 µs per
        call with six joints."""
        import daqp  # (optional: in the daqp, test and bench extras)

        x, _, exitflag, _ = daqp.solve(H, g, self._no_rows, ub, lb, self._sense)
        if exitflag <= 0:
            return None, f"no solution (daqp exit flag {exitflag})"
        return x, "solved"

    @staticmethod
    def _bounded_least_squares(H: FloatArray, g: FloatArray, bounds: VelocityBounds
                               ) -> FloatArray | None:
        """Exact solution of the box QP via ``H = RᵀR``: ``min ½‖R x + R⁻ᵀ g‖²`` by BVLS."""
        try:
            R = np.linalg.cholesky(0.5 * (H + H.T)).T
            b = -np.linalg.solve(R.T, g)
            lb, ub = bounds.lb, bounds.ub
            fixed = lb >= ub  # BVLS wants lb < ub: pin those variables
            if np.all(fixed):
                return bounds.clip(lb)
            x = lb.copy()
            free = ~fixed
            res = lsq_linear(R[:, free], b - R[:, fixed] @ lb[fixed], bounds=(lb[free], ub[free]),
                             method="bvls", tol=1e-12)
            x[free] = res.x
        except Exception:  # the last resort must never raise into the control loop
            return None
        return bounds.clip(x) if np.all(np.isfinite(x)) else None

    def solve(self, H: ArrayLike, g: ArrayLike, bounds: VelocityBounds, *,
              unconstrained: FloatArray | None = None) -> QPResult:
        """Solve ``min ½xᵀHx + gᵀx, lb <= x <= ub``; never returns NaN or an out-of-bound x.

        ``unconstrained``: the minimiser ``-H⁻¹g`` if the caller has computed it already (the
        interior test then skips its Cholesky solve); None: computed here when needed.

        Raises:
            ValueError: H, g or the bounds not of the solver's size, or bounds that are not
                finite with ``lb <= ub`` (API misuse: no command is admissible then; bad values
                of H or g, NaN included, give a FAILED result and the rest command instead)."""
        H = np.asarray(H, dtype=float)
        g = np.asarray(g, dtype=float)
        if not isinstance(bounds, VelocityBounds):
            raise TypeError(f"bounds must be a VelocityBounds, got {type(bounds).__name__}")
        lb, ub = bounds.lb, bounds.ub
        if not (type(lb) is np.ndarray and lb.dtype == np.float64 and type(ub) is np.ndarray
                and ub.dtype == np.float64):  # (integer bounds made an integer command)
            bounds = VelocityBounds(np.asarray(lb, dtype=float), np.asarray(ub, dtype=float))
            lb, ub = bounds.lb, bounds.ub
        n = self.n
        # (the Cholesky and the backends' compiled pre- and post-processing do not check
        # their indices)
        if H.shape != (n, n) or g.shape != (n,) or lb.shape != (n,) or ub.shape != (n,):
            raise ValueError(f"H, g and the bounds must have shapes ({n}, {n}), ({n},) and "
                             f"({n},) for this {n}-variable solver, got {H.shape}, {g.shape} "
                             f"and {lb.shape} / {ub.shape}")
        if not is_box(lb, ub):
            raise ValueError(f"the bounds must be finite with lb <= ub, got lb={lb} and ub={ub}")
        # (the fallback, bounds.rest_command(), is only built when a solve fails)
        if not (all_finite(H) and all_finite(g)):
            return QPResult(bounds.rest_command(), QPStatus.FAILED, "non-finite cost")
        try:
            x, detail = self._solve_box(H, g, lb, ub, unconstrained)
        except Exception as exc:  # a backend error must not crash the control loop
            self._osqp = None  # rebuild the workspace next tick
            return QPResult(bounds.rest_command(), QPStatus.FAILED, f"{type(exc).__name__}: {exc}")
        if detail is INTERIOR and x is not None:
            return QPResult(x, QPStatus.SOLVED, detail)  # within the bounds already
        out = np.empty_like(lb)
        # (OSQP's answers are not polished: every closed-loop figure published was run on them)
        verdict = _NON_FINITE if x is None or x.shape != lb.shape else _accept(
            H, g, np.asarray(x, dtype=float), lb, ub, self._tol, self.solver != "osqp", out)
        if verdict == _NON_FINITE:
            # An iterative backend may stall on an ill-conditioned H: solve the same box QP
            # exactly as a bounded least-squares problem before giving up.
            return self._exact_fallback(H, g, bounds, detail)
        if verdict == _OUT_OF_BOUNDS:
            return QPResult(bounds.rest_command(), QPStatus.FAILED,
                            f"{detail}: solution out of bounds")
        return QPResult(out, QPStatus.SOLVED, detail)

    def _exact_fallback(self, H: FloatArray, g: FloatArray, bounds: VelocityBounds,
                        detail: str) -> QPResult:
        """The bounded least-squares solution if it is optimal, else a failure (rest command).

        BVLS stops on the relative change of its cost: where the unconstrained minimiser is
        far outside tiny bounds (|g| ~ 1e11, bounds ~ 1e-5 rad/s) the cost is all constant and
        it stopped with a coordinate at the wrong bound (a gradient of 6e10 pushing it out)."""
        x = self._bounded_least_squares(H, g, bounds)
        if x is None:
            return QPResult(bounds.rest_command(), QPStatus.FAILED, detail)
        if not _is_optimal(H, g, x, bounds, self._tol):
            return QPResult(bounds.rest_command(), QPStatus.FAILED,
                            f"{detail}; exact BVLS fallback not optimal")
        return QPResult(x, QPStatus.SOLVED, f"{detail}; exact BVLS fallback")


#: :func:`_accept`'s verdicts on a backend's solution.
_ACCEPTED, _NON_FINITE, _OUT_OF_BOUNDS = range(3)


@numba.njit(cache=True, error_model="numpy")
def _accept(H: FloatArray, g: FloatArray, x: FloatArray, lb: FloatArray, ub: FloatArray,
            tol: float, polish: bool, out: FloatArray) -> int:
    """A backend's solution x (n,) of the box QP ``H, g, lb, ub`` judged and finished in one
    compiled call (eight numpy calls before): :data:`_NON_FINITE` if it is not finite,
    :data:`_OUT_OF_BOUNDS` if it leaves the box by more than ``tol`` [rad/s], else
    :data:`_ACCEPTED` with ``out`` the solution projected onto the box, after (``polish``) one
    projected-gradient step of ``1/trace(H) <= 1/λmax`` (H positive semi-definite, as
    :func:`task_cost` makes it): it cannot raise the cost, and it puts a coordinate that an
    iterative backend left just off an active bound onto it (ProxQP: 1.04e-6 rad/s off, with
    g/H ~ 2e9)."""
    n = x.shape[0]
    for j in range(n):
        if not np.isfinite(x[j]):
            return _NON_FINITE
    for j in range(n):
        if x[j] < lb[j] - tol or x[j] > ub[j] + tol:
            return _OUT_OF_BOUNDS
    trace = 0.0
    for j in range(n):
        trace += H[j, j]
    for i in range(n):
        v = x[i]
        if polish and trace > 0:
            acc = 0.0  # (H x)_i
            for j in range(n):
                acc += H[i, j] * x[j]
            v -= (acc + g[i]) / trace
        out[i] = min(max(v, lb[i]), ub[i])
    return _ACCEPTED


@numba.njit(cache=True, error_model="numpy")
def _scaled(H: FloatArray, g: FloatArray, Hs: FloatArray, gs: FloatArray) -> None:
    """``Hs = s (H + Hᵀ) / 2`` and ``gs = s g`` with ``s = 1 / max |H|``: the same minimiser,
    with max |Hs| = 1; compiled (the numpy expression's bits)."""
    big = 0.0
    for a in range(H.shape[0]):
        for b in range(H.shape[1]):
            big = max(big, abs(H[a, b]))
    scale = 1.0 / max(big, 1e-300)
    half = 0.5 * scale
    for a in range(H.shape[0]):
        gs[a] = scale * g[a]
        for b in range(H.shape[1]):
            Hs[a, b] = half * (H[a, b] + H[b, a])


def _is_optimal(H: FloatArray, g: FloatArray, x: FloatArray, bounds: VelocityBounds,
                tol: float) -> bool:
    """Whether ``x`` (within the bounds) solves the box QP up to ``tol`` [rad/s]: a projected
    gradient step ``x - (Hx + g) / λmax(H)`` moves it by at most ``tol``, or the KKT conditions
    hold in gradient units (``Hx + g`` pushes only into bounds that x touches within ``tol``,
    up to ``tol · max(1, |g|∞)``)."""
    grad = H @ x + g
    lam = float(np.linalg.eigvalsh(0.5 * (H + H.T))[-1])
    if lam > 0 and float(np.max(np.abs(x - bounds.clip(x - grad / lam)))) <= tol:
        return True
    gtol = tol * max(1.0, float(np.max(np.abs(g))))
    return bool(np.all(grad[x > bounds.lb + tol] <= gtol)
                and np.all(grad[x < bounds.ub - tol] >= -gtol))
