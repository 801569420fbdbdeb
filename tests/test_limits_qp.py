"""Joint limits as velocity bounds, and the box-constrained QP (DESIGN §5).

Random problems are seeded (hypothesis draws the seeds and the scalar parameters) and include
joints outside their position limits, previous commands at the velocity limits, infeasible
velocity demands (huge gradients) and tiny or large tick lengths.
"""

from __future__ import annotations

import functools
import math
import re
import types
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
import qpsolvers
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

import armservo.qp
from armservo import Arm, JointLimits, QPSolver, QPStatus, VelocityBounds
from armservo.qp import INTERIOR, interaction_cost, nullspace, task_cost

FloatArray = NDArray[np.float64]

# OSQP >= 1.0 warns on every solve about options armservo.qp still passes ("polish", the default
# raise_error): reported to the developers, silenced here.
pytestmark = [
    pytest.mark.filterwarnings('ignore:"polish" is deprecated:DeprecationWarning'),
    pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning"),
]

SOLVERS = sorted(set(qpsolvers.available_solvers) | {"osqp", "daqp"})
TOL = 1e-12


# --------------------------------------------------------------------------------------------------
# random limit problems
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LimitProblem:
    """One call of JointLimits.bounds: limits, state and tick."""

    q_min: FloatArray
    q_max: FloatArray
    v_max: FloatArray
    a_max: FloatArray
    margin: float
    gain: float
    q: FloatArray
    qdot_prev: FloatArray
    dt: float

    def limits(self) -> JointLimits:
        return JointLimits(self.q_min, self.q_max, self.v_max, self.a_max,
                           position_margin=self.margin, position_gain=self.gain)


dts = st.sampled_from([1e-7, 1e-5, 1e-3, 1 / 30, 0.1, 1.0, 10.0]) | st.floats(1e-6, 10.0)


def _positions(rng: np.random.Generator, mode: str, q_min: FloatArray, q_max: FloatArray,
               margin: float) -> FloatArray:
    n = len(q_min)
    span = q_max - q_min
    choices = {
        "inside": lambda: rng.uniform(q_min, q_max),
        "margin": lambda: np.where(rng.random(n) < 0.5,
                                   q_max - rng.uniform(0, 1, n) * min(margin, 0.25) * span,
                                   q_min + rng.uniform(0, 1, n) * min(margin, 0.25) * span),
        "at_limit": lambda: np.where(rng.random(n) < 0.5, q_max, q_min),
        "above": lambda: q_max + 10 ** rng.uniform(-9, 0.5, n),
        "below": lambda: q_min - 10 ** rng.uniform(-9, 0.5, n),
    }
    if mode == "mixed":
        per_joint = rng.choice(list(choices), n)
        all_modes = {m: f() for m, f in choices.items()}
        return np.array([all_modes[m][i] for i, m in enumerate(per_joint)])
    return choices[mode]()


def _velocities(rng: np.random.Generator, mode: str, v_max: FloatArray, a_max: FloatArray,
                dt: float) -> FloatArray:
    n = len(v_max)
    small = np.minimum(v_max, a_max * dt)
    choices = {
        "zero": lambda: np.zeros(n),
        "random": lambda: rng.uniform(-v_max, v_max),
        "+vmax": lambda: v_max.copy(),
        "-vmax": lambda: -v_max,
        "at_vmax": lambda: rng.choice([-1.0, 1.0], n) * v_max,
        "consistent": lambda: rng.uniform(-small, small),
    }
    if mode == "mixed":
        per_joint = rng.choice(list(choices), n)
        all_modes = {m: f() for m, f in choices.items()}
        return np.array([all_modes[m][i] for i, m in enumerate(per_joint)])
    return choices[mode]()


@st.composite
def limit_problems(draw: st.DrawFn, q_modes: tuple[str, ...] = (
        "inside", "margin", "at_limit", "above", "below", "mixed"),
        qd_modes: tuple[str, ...] = ("zero", "random", "+vmax", "-vmax", "at_vmax",
                                     "consistent", "mixed")) -> LimitProblem:
    n = draw(st.integers(1, 7))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    q_min = rng.uniform(-3.0, 1.0, n)
    q_max = q_min + 10 ** rng.uniform(-3, 0.8, n)
    v_max = 10 ** rng.uniform(-1.5, 1, n)
    a_max = 10 ** rng.uniform(-1, 2.5, n)
    dt = draw(dts)
    margin = draw(st.sampled_from([0.0, 0.02]) | st.floats(0.0, 0.3))
    gain = draw(st.sampled_from([0.5, 1.0]) | st.floats(0.01, 1.0))
    q = _positions(rng, draw(st.sampled_from(q_modes)), q_min, q_max, margin)
    qd = _velocities(rng, draw(st.sampled_from(qd_modes)), v_max, a_max, dt)
    return LimitProblem(q_min, q_max, v_max, a_max, margin, gain, q, qd, dt)


# --------------------------------------------------------------------------------------------------
# JointLimits.bounds: one tick
# --------------------------------------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(limit_problems())
def test_bounds_are_ordered_finite_and_within_velocity_and_acceleration_limits(
        p: LimitProblem) -> None:
    b = p.limits().bounds(p.q, p.qdot_prev, p.dt)
    assert b.lb.shape == b.ub.shape == p.q.shape
    assert np.all(np.isfinite(b.lb)) and np.all(np.isfinite(b.ub))
    assert np.all(b.lb <= b.ub)
    # |q̇| <= v_max (the previous command is within v_max in every problem)
    assert np.all(np.abs(b.lb) <= p.v_max + TOL) and np.all(np.abs(b.ub) <= p.v_max + TOL)
    # |q̇ - q̇_prev| <= a_max·dt
    adt = p.a_max * p.dt
    assert np.all(b.lb >= p.qdot_prev - adt - TOL)
    assert np.all(b.ub <= p.qdot_prev + adt + TOL)
    # the rest command lies inside and is the admissible value closest to zero
    rest = b.rest_command()
    assert np.all((b.lb <= rest) & (rest <= b.ub))
    assert np.all(np.where((b.lb <= 0) & (b.ub >= 0), rest == 0, np.abs(rest) == np.minimum(
        np.abs(b.lb), np.abs(b.ub))))


def _hardest_deceleration(p: LimitProblem, b: VelocityBounds) -> NDArray[np.bool_]:
    """Joints whose interval is the single acceleration-limited command q̇_prev ∓ a·dt."""
    adt = p.a_max * p.dt
    return (b.lb == b.ub) & ((b.ub == p.qdot_prev - adt) | (b.ub == p.qdot_prev + adt))


@settings(max_examples=100, deadline=None)
@given(limit_problems(q_modes=("above", "below", "mixed")))
def test_joint_outside_its_limits_may_only_move_back(p: LimitProblem) -> None:
    b = p.limits().bounds(p.q, p.qdot_prev, p.dt)
    adt = p.a_max * p.dt
    above, below = p.q > p.q_max, p.q < p.q_min
    # The acceleration limit wins over the position limit: a joint moving outward faster than
    # a·dt can only brake as hard as allowed, and then only that one command is admissible.
    can_stop_up = p.qdot_prev <= adt
    can_stop_down = p.qdot_prev >= -adt
    assert np.all(b.ub[above & can_stop_up] <= TOL)
    assert np.all(b.lb[below & can_stop_down] >= -TOL)
    braking_up = above & ~can_stop_up
    np.testing.assert_array_equal(b.ub[braking_up], (p.qdot_prev - adt)[braking_up])
    np.testing.assert_array_equal(b.lb[braking_up], (p.qdot_prev - adt)[braking_up])
    braking_down = below & ~can_stop_down
    np.testing.assert_array_equal(b.lb[braking_down], (p.qdot_prev + adt)[braking_down])
    np.testing.assert_array_equal(b.ub[braking_down], (p.qdot_prev + adt)[braking_down])


def test_joint_outside_its_limits_known_case() -> None:
    lim = JointLimits([-1.0, -1.0], [1.0, 1.0], [2.0, 2.0], [10.0, 10.0])
    b = lim.bounds([1.3, -1.2], [0.0, 0.0], 0.1)
    assert b.ub[0] < 0 and b.lb[1] > 0  # both must move back ...
    np.testing.assert_allclose([b.lb[0], b.ub[1]], [-1.0, 1.0])  # ... as fast as a·dt allows
    np.testing.assert_allclose([b.ub[0], b.lb[1]], [-1.0, 1.0])


@settings(max_examples=100, deadline=None)
@given(limit_problems(q_modes=("inside", "margin", "at_limit", "mixed")))
def test_one_tick_keeps_an_inside_joint_inside(p: LimitProblem) -> None:
    q = np.clip(p.q, p.q_min, p.q_max)  # start inside
    b = p.limits().bounds(q, p.qdot_prev, p.dt)
    tol = TOL * (1 + np.abs(q))
    keeps = (q + b.lb * p.dt >= p.q_min - tol) & (q + b.ub * p.dt <= p.q_max + tol)
    # q̇ in [lb, ub] keeps q + q̇·dt inside, except for a joint arriving faster than it can
    # stop, whose only admissible command is the hardest deceleration.
    assert np.all(keeps | _hardest_deceleration(p, b))
    # a joint that can stop within one tick always stays inside
    consistent = np.abs(p.qdot_prev) <= p.a_max * p.dt
    assert np.all(keeps[consistent])


@pytest.mark.parametrize("dt", [1e-9, 1e-6, 1e-3, 1.0, 100.0, 1e4])
def test_bounds_tiny_and_large_ticks(dt: float) -> None:
    lim = JointLimits([-2.0, 0.0, -1.0], [2.0, 1.0, -0.5], [1.0, 3.0, 0.5], [5.0, 0.1, 100.0])
    for q, qd in [([0.0, 0.5, -0.75], [0.0, 0.0, 0.0]), ([1.99, 0.001, -0.4], [1.0, -3.0, 0.5]),
                  ([2.5, -1.0, -0.75], [-1.0, 3.0, -0.5])]:
        b = lim.bounds(np.array(q), np.array(qd), dt)
        assert np.all(np.isfinite(b.lb)) and np.all(np.isfinite(b.ub))
        assert np.all(b.lb <= b.ub)
        assert np.all(np.abs(b.ub) <= lim.v_max + TOL) and np.all(np.abs(b.lb) <= lim.v_max + TOL)
        assert np.all(b.ub - np.asarray(qd) <= lim.a_max * dt + TOL)
        assert np.all(np.asarray(qd) - b.lb <= lim.a_max * dt + TOL)


def test_bounds_at_rest_in_the_middle_are_the_acceleration_box() -> None:
    lim = JointLimits([-3.0], [3.0], [2.0], [6.0])
    b = lim.bounds([0.0], [0.0], 0.1)
    np.testing.assert_allclose([b.lb[0], b.ub[0]], [-0.6, 0.6])
    b = lim.bounds([0.0], [1.9], 0.1)
    np.testing.assert_allclose([b.lb[0], b.ub[0]], [1.3, 2.0])  # clipped at v_max


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"q_min": [0.0, 0.0]}, "same shape"),
        ({"v_max": [1.0, 1.0, 1.0]}, "same shape"),
        ({"q_max": [-2.0]}, "q_max must be >= q_min"),
        ({"v_max": [0.0]}, "velocity and acceleration limits"),
        ({"a_max": [-1.0]}, "velocity and acceleration limits"),
        ({"position_gain": 0.0}, "position_gain"),
        ({"position_gain": 1.5}, "position_gain"),
        ({"velocity_scale": 0.0}, "velocity_scale"),
        ({"velocity_scale": 2.0}, "velocity_scale"),
        ({"velocity_scale": math.nan}, "velocity_scale"),
        ({"position_margin": math.nan}, "position_margin"),
        ({"position_margin": -0.3}, "position_margin"),
        ({"position_margin": math.inf}, "position_margin"),
        ({"q_min": [-math.inf]}, "finite"),
        ({"q_max": [math.nan]}, "finite"),
        ({"v_max": [math.nan]}, "velocity and acceleration limits"),
        ({"a_max": [math.nan]}, "velocity and acceleration limits"),
    ],
)
def test_joint_limits_constructor_errors(kwargs: dict[str, Any], word: str) -> None:
    """Each bad limit or parameter is refused, named (a NaN margin made every bound NaN, a
    negative one widened the limits)."""
    args: dict[str, Any] = {"q_min": [-1.0], "q_max": [1.0], "v_max": [1.0], "a_max": [1.0]}
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        JointLimits(**args)


def test_joint_limits_name_a_non_numeric_parameter() -> None:
    with pytest.raises(TypeError, match="position_margin"):
        JointLimits([-1.0], [1.0], [1.0], [1.0], position_margin="wide")  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------------
# JointLimits.bounds: closed loop (the braking bound)
# --------------------------------------------------------------------------------------------------
@functools.cache
def robot_arm(name: str) -> Arm:
    return Arm.from_robot(name)


def closed_loop(lim: JointLimits, q0: FloatArray, dt: float, ticks: int,
                rng: np.random.Generator,
                first_push: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
    """Random velocity demands (bounded by 3·v_max, mostly pushing into a limit at full speed,
    first in the direction ``first_push`` (signs), then alternating), clipped by the bounds each
    tick; returns the positions (ticks+1, n) and commands (ticks, n)."""
    n = len(q0)
    q, qd = q0.copy(), np.zeros(n)
    qs, qds = [q.copy()], []
    phase = max(ticks // 4, 1)
    sign = rng.choice([-1.0, 1.0], n) if first_push is None else np.sign(first_push)
    push = -3.0 * sign * lim.v_max  # negated at the first tick
    for k in range(ticks):
        if k % phase == 0:  # a new phase: push each joint the other way, or wander randomly
            push = -push
            wander = rng.random(n) < 0.3
        demand = np.where(wander, rng.uniform(-3, 3, n) * lim.v_max, push)
        qd = lim.bounds(q, qd, dt).clip(demand)
        q = q + qd * dt
        qs.append(q.copy())
        qds.append(qd.copy())
    return np.array(qs), np.array(qds)


def assert_safe(lim: JointLimits, qs: FloatArray, qds: FloatArray, dt: float) -> None:
    assert np.all(np.isfinite(qds))
    tol = 1e-12 * (1 + np.abs(qs))
    assert np.all(qs >= lim.q_min - tol), np.min(qs - lim.q_min)
    assert np.all(qs <= lim.q_max + tol), np.max(qs - lim.q_max)
    assert np.all(np.abs(qds) <= lim.v_max + TOL)
    accel = np.abs(np.diff(np.vstack([np.zeros(qds.shape[1]), qds]), axis=0))
    assert np.all(accel <= lim.a_max * dt + TOL), np.max(accel - lim.a_max * dt)


@settings(max_examples=25, deadline=None)
@given(robot=st.sampled_from(["panda", "ur5", "ur10"]), seed=st.integers(0, 2**32 - 1),
       dt=st.sampled_from([1 / 30, 1 / 60, 1 / 100, 1 / 250]),
       gain=st.sampled_from([0.5, 0.2, 1.0]), velocity_scale=st.sampled_from([1.0, 0.5]))
def test_closed_loop_robot_limits_are_never_violated(robot: str, seed: int, dt: float,
                                                     gain: float, velocity_scale: float) -> None:
    """With the robots' own limits and the default margin, hammering the limits at full speed
    never leaves the position limits and never exceeds the acceleration limit."""
    arm = robot_arm(robot)
    lim = JointLimits(arm.q_min, arm.q_max, arm.v_max, arm.a_max, position_gain=gain,
                      velocity_scale=velocity_scale)
    rng = np.random.default_rng(seed)
    # start in the outer 30 % of the range, first pushed toward the near limit
    up = rng.random(arm.nq) < 0.5
    inner = rng.uniform(0.0, 0.3, arm.nq) * (arm.q_max - arm.q_min)
    q0 = np.where(up, arm.q_max - lim.margin - inner, arm.q_min + lim.margin + inner)
    qs, qds = closed_loop(lim, q0, dt, round(10.0 / dt), rng, np.where(up, 1.0, -1.0))
    assert_safe(lim, qs, qds, dt)
    # the demands did drive joints into their limits' neighbourhood
    assert np.min(np.minimum(qs - lim.q_min, lim.q_max - qs)) < 0.1


@settings(max_examples=60, deadline=None)
@given(p=limit_problems(q_modes=("inside",), qd_modes=("zero",)), seed=st.integers(0, 2**32 - 1))
def test_closed_loop_random_limits(p: LimitProblem, seed: int) -> None:
    """Any limits, gain and tick: velocity and acceleration limits always hold; positions stay
    inside (the braking bound keeps the zero-order-hold slack a·dt²/8 in reserve)."""
    lim = p.limits()
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(p.q_min + lim.margin, p.q_max - lim.margin)
    qs, qds = closed_loop(lim, q0, p.dt, 200, rng)
    assert np.all(np.isfinite(qds))
    assert np.all(np.abs(qds) <= lim.v_max + TOL)
    accel = np.abs(np.diff(np.vstack([np.zeros(qds.shape[1]), qds]), axis=0))
    assert np.all(accel <= lim.a_max * p.dt + TOL)
    tol = 1e-12 * (1 + np.abs(qs))
    inside = (qs >= lim.q_min - tol) & (qs <= lim.q_max + tol)
    assert np.all(inside)


def test_closed_loop_without_margin_stays_inside() -> None:
    overshoot = 0.0
    # 1 joint, q in [0, q_max], pushed up at full speed from rest
    for q_max in np.linspace(1.0, 30.0, 117):
        lim = JointLimits([0.0], [q_max], [100.0], [1.0], position_margin=0.0, position_gain=1.0)
        q, qd = np.zeros(1), np.zeros(1)
        for _ in range(40):
            qd = lim.bounds(q, qd, 1.0).clip([100.0])
            q = q + qd * 1.0
            overshoot = max(overshoot, float(q[0] - q_max))
    # a Panda-like joint at 30 fps, no margin
    for q_max in np.linspace(0.5, 1.5, 101):
        lim = JointLimits([0.0], [q_max], [2.175], [15.0], position_margin=0.0)
        q, qd = np.zeros(1), np.zeros(1)
        for _ in range(200):
            qd = lim.bounds(q, qd, 1 / 30).clip([10.0])
            q = q + qd / 30
            overshoot = max(overshoot, float(q[0] - q_max))
    assert overshoot <= 1e-12, f"overshoot {overshoot:.3e} past q_max"


# --------------------------------------------------------------------------------------------------
# QPSolver
# --------------------------------------------------------------------------------------------------
_SOLVER_CACHE: dict[tuple[str, int, bool], QPSolver] = {}


def persistent_solver(name: str, n: int, interior: bool = True) -> QPSolver:
    """One solver per (backend, size, interior shortcut), reused across examples: exercises
    the warm start."""
    key = (name, n, interior)
    if key not in _SOLVER_CACHE:
        _SOLVER_CACHE[key] = QPSolver(n, name, interior=interior)
    return _SOLVER_CACHE[key]


@dataclass(frozen=True)
class QPProblem:
    H: FloatArray
    g: FloatArray
    bounds: VelocityBounds


@st.composite
def qp_problems(draw: st.DrawFn) -> QPProblem:
    p = draw(limit_problems())
    n = len(p.q)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    m = draw(st.integers(1, 2 * n + 2))  # m < n: rank-deficient task
    J = rng.normal(size=(m, n)) * 10 ** rng.uniform(-2, 2)
    e = rng.normal(size=m) * draw(st.sampled_from([1e-6, 1e-2, 1.0, 1e3, 1e6, 1e9]))
    damping = draw(st.sampled_from([1e-6, 1e-3, 1.0]))
    posture = draw(st.sampled_from([0.0, 1.0]))
    H, g = task_cost(J, e, gain=1.5, damping=damping, posture_weight=posture,
                     qdot_posture=rng.normal(size=n))
    bounds = p.limits().bounds(p.q, p.qdot_prev, p.dt)
    return QPProblem(H, g, bounds)


def assert_optimal(prob: QPProblem, x: FloatArray) -> None:
    """x is a box-QP optimum up to the backends' absolute tolerances: either a projected
    gradient step moves it by at most 1e-6 rad/s, or the KKT conditions hold in gradient units
    (``Hx + g`` pushes only into bounds that x touches within 1e-6 rad/s)."""
    grad = prob.H @ x + prob.g
    lam = float(np.max(np.linalg.eigvalsh(prob.H)))
    moved = float(np.max(np.abs(x - prob.bounds.clip(x - grad / lam))))
    if moved <= 1e-6:
        return
    tol = 1e-6 * max(1.0, float(np.max(np.abs(prob.g))))
    off_lb = x > prob.bounds.lb + 1e-6
    off_ub = x < prob.bounds.ub - 1e-6
    assert np.all(grad[off_lb] <= tol), (moved, grad, x, prob.bounds)
    assert np.all(grad[off_ub] >= -tol), (moved, grad, x, prob.bounds)


@pytest.mark.parametrize("interior", [True, False])
@pytest.mark.parametrize("solver", SOLVERS)
@settings(max_examples=60, deadline=None)
@given(prob=qp_problems())
def test_qp_command_respects_every_bound_and_is_finite(solver: str, interior: bool,
                                                       prob: QPProblem) -> None:
    n = len(prob.g)
    res = persistent_solver(solver, n, interior).solve(prob.H, prob.g, prob.bounds)
    assert res.qdot.shape == (n,)
    assert np.all(np.isfinite(res.qdot))
    assert np.all(prob.bounds.lb <= res.qdot) and np.all(res.qdot <= prob.bounds.ub)
    assert res.status in (QPStatus.SOLVED, QPStatus.FAILED)
    if res.status is QPStatus.FAILED:
        np.testing.assert_array_equal(res.qdot, prob.bounds.rest_command())
    else:
        assert_optimal(prob, res.qdot)


@settings(max_examples=100, deadline=None)
@given(prob=qp_problems())
def test_daqp_called_directly_answers_as_through_qpsolvers(prob: QPProblem) -> None:
    """armservo.qp calls daqp itself, with the arguments qpsolvers' daqp interface would pass:
    the same solution to the bit, and the same finishing (the bound check, one projected-
    gradient step and the clip, compiled) as the numpy expressions it replaced."""
    pytest.importorskip("daqp")
    H, g, lb, ub = prob.H, prob.g, prob.bounds.lb, prob.bounds.ub
    res = persistent_solver("daqp", len(g), interior=False).solve(H, g, prob.bounds)
    scale = 1.0 / max(float(np.max(np.abs(H))), 1e-300)
    x = qpsolvers.solve_qp((0.5 * scale) * (H + H.T), scale * g, lb=lb, ub=ub, solver="daqp")
    raw, _ = persistent_solver("daqp", len(g), interior=False)._solve_box(H, g, lb, ub)
    assert (raw is None) is (x is None)
    if x is not None:
        np.testing.assert_array_equal(raw, x)
    if x is None or not np.all(np.isfinite(x)):
        assert res.detail != "solved"  # (the exact fallback's, or a failure)
        return
    if (x < lb - 1e-6).any() or (x > ub + 1e-6).any():
        assert res.status is QPStatus.FAILED and "out of bounds" in res.detail
        return
    trace = float(np.trace(H))
    expected = prob.bounds.clip(x - (H @ x + g) / trace if trace > 0 else x)
    assert res.status is QPStatus.SOLVED and res.detail == "solved"
    # (H @ x: BLAS's order of the sums against the kernel's loops)
    np.testing.assert_allclose(res.qdot, expected, rtol=1e-14, atol=1e-14 * float(np.max(np.abs(x))))


def test_daqp_without_a_solution_says_its_exit_flag() -> None:
    """A cost that is not convex (only ever a caller's: the servo's H is positive definite) is
    no solution from daqp: its exit flag is in the detail, and the command is the rest
    command."""
    pytest.importorskip("daqp")
    H, g = np.diag([1.0, -1.0]), np.array([1.0, -1.0])
    bounds = VelocityBounds(np.array([-1.0, 0.5]), np.array([1.0, 1.0]))
    res = QPSolver(2, "daqp", interior=False).solve(H, g, bounds)
    assert res.status is QPStatus.FAILED
    assert re.search(r"daqp exit flag -\d+", res.detail)
    np.testing.assert_array_equal(res.qdot, bounds.rest_command())


@pytest.mark.parametrize(("lb", "ub"), [([0.5, 0.0], [0.2, 1.0]), ([np.nan, 0.0], [1.0, 1.0]),
                                        ([-1.0, -np.inf], [1.0, 1.0]), ([-1.0, 0.0], [1.0, np.inf])])
def test_qp_refuses_bounds_no_command_can_lie_in(lb: list[float], ub: list[float]) -> None:
    """Bounds that are not finite with lb <= ub (a caller's mistake: the servo's always are)
    admit no command, not even the rest command: a ValueError, whatever the backend."""
    for solver in ("osqp", "daqp"):
        with pytest.raises(ValueError, match="bounds must be finite with lb <= ub"):
            QPSolver(2, solver).solve(np.eye(2), np.zeros(2),
                                      VelocityBounds(np.array(lb), np.array(ub)))


@pytest.mark.parametrize("interior", [True, False])
@pytest.mark.parametrize("solver", SOLVERS)
@settings(max_examples=60, deadline=None)
@given(n=st.integers(1, 7), seed=st.integers(0, 2**32 - 1),
       scale=st.sampled_from([1e-3, 1.0, 1e3]))
def test_qp_matches_unconstrained_solution_strictly_inside(solver: str, interior: bool, n: int,
                                                           seed: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n + 2, n))
    H = A.T @ A + 0.1 * np.eye(n)
    g = rng.normal(size=n) * scale
    x_star = np.linalg.solve(H, -g)
    pad = rng.uniform(0.01, 1.0, size=(2, n)) * (1 + np.abs(x_star))
    bounds = VelocityBounds(x_star - pad[0], x_star + pad[1])
    res = persistent_solver(solver, n, interior).solve(H, g, bounds)
    assert res.status is QPStatus.SOLVED, res.detail
    assert (res.detail == INTERIOR) is interior
    np.testing.assert_allclose(res.qdot, x_star, rtol=1e-6,
                               atol=1e-6 * (1 + np.max(np.abs(x_star))))


@pytest.mark.parametrize("solver", SOLVERS)
def test_interior_minimiser_skips_the_backend(solver: str, monkeypatch: pytest.MonkeyPatch
                                              ) -> None:
    """Bounds inactive: the exact unconstrained minimiser, the backend never called; one bound
    active: the backend's answer, which differs from the (infeasible) minimiser."""
    import osqp

    monkeypatch.setattr(osqp.OSQP, "solve", _raise)
    for backend in SOLVERS:
        if backend != "osqp":
            inject_backend(monkeypatch, backend, _raise)
    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]])
    g = np.array([1.0, -2.0, 0.5])
    x_star = np.linalg.solve(H, -g)
    s = QPSolver(3, solver)
    res = s.solve(H, g, VelocityBounds(x_star - 0.1, x_star + 0.1))
    assert res.status is QPStatus.SOLVED and res.detail == INTERIOR
    np.testing.assert_allclose(res.qdot, x_star, rtol=1e-14)
    # on the bound exactly is still the optimum
    res = s.solve(H, g, VelocityBounds(x_star - 0.1, x_star + 1e-12))
    assert res.detail == INTERIOR
    monkeypatch.undo()
    tight = VelocityBounds(x_star - np.array([0.1, 1.0, 0.1]), x_star + np.array([0.1, -0.5, 0.1]))
    res = s.solve(H, g, tight)
    assert res.status is QPStatus.SOLVED and res.detail != INTERIOR
    assert res.qdot[1] == pytest.approx(tight.ub[1], abs=1e-7)  # the bound binds


@pytest.mark.parametrize("solver", [s for s in SOLVERS if s != "osqp"])
def test_a_backend_answer_just_off_an_active_bound_is_put_on_it(
        solver: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Found by hypothesis (on OpenBLAS's SkylakeX kernels): ProxQP answered x 1.04e-6 rad/s
    above a lower bound that a gradient of 2.5e6 pushes it onto, more than the 1e-6 an optimum
    may be off. One projected-gradient step on the backends' answers puts it there; an answer
    that is optimal already stays as it is."""
    H, g = np.array([[0.00110948]]), np.array([2490950.40377219])
    box = VelocityBounds(np.array([-0.11666844]), np.array([0.0]))
    inject_backend(monkeypatch, solver, lambda *a, **k: box.lb + 1.04e-6)
    res = QPSolver(1, solver, interior=False).solve(H, g, box)
    assert res.status is QPStatus.SOLVED and res.qdot[0] == box.lb[0]
    H2 = np.array([[2.0, 0.5], [0.5, 1.0]])
    x_star = np.linalg.solve(H2, -np.array([1.0, -2.0]))
    inject_backend(monkeypatch, solver, lambda *a, **k: x_star.copy())
    res = QPSolver(2, solver, interior=False).solve(H2, np.array([1.0, -2.0]),
                                                    VelocityBounds(x_star - 1, x_star + 1))
    np.testing.assert_allclose(res.qdot, x_star, rtol=1e-15, atol=1e-15)


def test_a_given_unconstrained_minimiser_skips_the_cholesky(monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """``solve(..., unconstrained=x)`` uses the caller's ``-H⁻¹g`` for the interior test (the
    servo has it from its speed check) and gives what computing it gives, inside the box and
    out of it."""
    H = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 3.0]])
    g = np.array([1.0, -2.0, 0.5])
    x_star = np.linalg.solve(H, -g)
    wide = VelocityBounds(x_star - 0.1, x_star + 0.1)
    tight = VelocityBounds(x_star - np.array([0.1, 1.0, 0.1]), x_star + np.array([0.1, -0.5, 0.1]))
    expected = [QPSolver(3).solve(H, g, b) for b in (wide, tight)]
    monkeypatch.setattr(armservo.qp, "spd_solve", _raise)
    s = QPSolver(3)
    for b, exp in zip((wide, tight), expected, strict=True):
        res = s.solve(H, g, b, unconstrained=x_star)
        assert res.status is exp.status is QPStatus.SOLVED and res.detail == exp.detail
        np.testing.assert_allclose(res.qdot, exp.qdot, atol=1e-6)
    with pytest.raises(RuntimeError):  # (without it, the Cholesky runs: here, patched to raise)
        s._solve_box(H, g, wide.lb, wide.ub)


def test_interior_shortcut_leaves_non_convex_problems_to_the_backend() -> None:
    """A singular or indefinite H has no unique unconstrained minimiser: never 'interior'."""
    box = VelocityBounds(-np.ones(2), np.ones(2))
    res = QPSolver(2).solve(np.diag([1.0, 0.0]), np.array([0.5, 0.0]), box)
    assert res.detail != INTERIOR
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.qdot, [-0.5, 0.0], atol=1e-6)
    # indefinite: no minimum at all; the backend refuses it and the command is the rest one
    rest_box = VelocityBounds(np.array([0.2, -1.0]), np.ones(2))
    res = QPSolver(2).solve(-np.eye(2), np.zeros(2), rest_box)
    assert res.detail != INTERIOR and res.status is QPStatus.FAILED
    np.testing.assert_array_equal(res.qdot, rest_box.rest_command())


@pytest.mark.parametrize("solver", SOLVERS)
def test_qp_active_bounds_known_answer(solver: str) -> None:
    """min ½|x - c|² over a box: the projection of c."""
    c = np.array([2.0, -3.0, 0.25, 0.0])
    bounds = VelocityBounds(np.array([-1.0, -1.0, -1.0, 0.5]), np.array([1.0, 1.0, 1.0, 0.5]))
    res = QPSolver(4, solver).solve(np.eye(4), -c, bounds)
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.qdot, [1.0, -1.0, 0.25, 0.5], atol=1e-7)


def test_osqp_workspace_survives_a_change_of_sparsity() -> None:
    """The persistent OSQP workspace is set up on a diagonal H, then updated with a dense one."""
    s = QPSolver(3, "osqp")
    box = VelocityBounds(-10 * np.ones(3), 10 * np.ones(3))
    g = np.array([1.0, -2.0, 0.5])
    r1 = s.solve(np.diag([1.0, 2.0, 4.0]), g, box)
    np.testing.assert_allclose(r1.qdot, [-1.0, 1.0, -0.125], atol=1e-7)
    H = np.array([[2.0, 0.5, 0.1], [0.5, 1.0, 0.3], [0.1, 0.3, 3.0]])
    r2 = s.solve(H, g, box)
    assert r2.status is QPStatus.SOLVED
    np.testing.assert_allclose(r2.qdot, np.linalg.solve(H, -g), atol=1e-7)


def test_unknown_solver_lists_the_available_ones() -> None:
    with pytest.raises(ValueError, match="no_such_solver") as exc:
        QPSolver(3, "no_such_solver")
    for name in SOLVERS:
        assert name in str(exc.value)
    with pytest.raises(TypeError):
        QPSolver(3, None)  # type: ignore[arg-type]


def test_non_finite_cost_fails_safely() -> None:
    bounds = VelocityBounds(np.array([0.2, -1.0]), np.array([1.0, 1.0]))
    for H, g in [(np.full((2, 2), np.nan), np.zeros(2)), (np.eye(2), np.array([np.inf, 0.0]))]:
        res = QPSolver(2).solve(H, g, bounds)
        assert res.status is QPStatus.FAILED and res.detail == "non-finite cost"
        np.testing.assert_array_equal(res.qdot, [0.2, 0.0])


# --------------------------------------------------------------------------------------------------
# injected backend failures
# --------------------------------------------------------------------------------------------------
BOUNDS = VelocityBounds(np.array([0.3, -1.0, -1.0, -0.6]), np.array([1.0, 1.0, 1.0, -0.2]))
REST = np.array([0.3, 0.0, 0.0, -0.2])  # the bound-respecting command closest to zero
H4, G4 = np.eye(4), np.array([1.0, -1.0, 0.5, 0.0])


def _raise(*args: Any, **kwargs: Any) -> Any:
    raise RuntimeError("injected backend failure")


def _fake_osqp_result(x: FloatArray) -> Any:
    import osqp

    info = types.SimpleNamespace(status="solved", status_val=osqp.SolverStatus.OSQP_SOLVED)
    return types.SimpleNamespace(x=x, info=info)


OSQP_INJECTIONS = {
    "raises": _raise,
    "nan": lambda self: _fake_osqp_result(np.full(4, np.nan)),
    "inf": lambda self: _fake_osqp_result(np.array([0.5, np.inf, 0.0, -0.3])),
    "none": lambda self: _fake_osqp_result(None),  # type: ignore[arg-type]
    "wrong-size": lambda self: _fake_osqp_result(np.zeros(3)),
    "out-of-bounds": lambda self: _fake_osqp_result(np.array([0.5, 0.0, 0.0, 5.0])),
    "not-solved": lambda self: types.SimpleNamespace(
        x=np.zeros(4), info=types.SimpleNamespace(status="primal infeasible", status_val=-3)),
}


OPTIMUM = np.array([0.3, 1.0, -0.5, -0.2])  # argmin of ½|x|² + G4·x over BOUNDS


def inject_backend(monkeypatch: pytest.MonkeyPatch, solver: str, answer: Any) -> None:
    """Make the backend ``solver`` (not OSQP) answer ``answer(*args)`` (a vector, None for no
    solution, or an exception raised): daqp, which armservo.qp calls directly, in daqp's
    convention; the others through qpsolvers."""
    if solver != "daqp":
        monkeypatch.setattr(armservo.qp.qpsolvers, "solve_qp", answer)
        return
    import daqp

    def solve(*args: Any, **kwargs: Any) -> Any:
        x = answer(*args)
        return (np.zeros(0), 0.0, -1, {}) if x is None else (x, 0.0, 1, {})

    monkeypatch.setattr(daqp, "solve", solve)


def break_exact_fallback(monkeypatch: pytest.MonkeyPatch,
                         error: type[Exception] = ValueError) -> None:
    """Make armservo.qp's exact fallback (scipy's lsq_linear) fail too, if it has one."""
    def broken(*args: Any, **kwargs: Any) -> Any:
        raise error("injected fallback failure")

    monkeypatch.setattr(armservo.qp, "lsq_linear", broken, raising=False)


def assert_never_the_bad_answer(res: armservo.QPResult) -> None:
    """A failed backend's output never becomes the command: the command is either the true
    optimum (solved some other way) or, with status FAILED, the rest command."""
    assert np.all(np.isfinite(res.qdot))
    assert np.all((BOUNDS.lb <= res.qdot) & (res.qdot <= BOUNDS.ub))
    assert res.detail
    if res.status is QPStatus.SOLVED:
        np.testing.assert_allclose(res.qdot, OPTIMUM, atol=1e-9)
    else:
        assert res.status is QPStatus.FAILED
        np.testing.assert_array_equal(res.qdot, REST)


@pytest.mark.parametrize("injection", list(OSQP_INJECTIONS))
def test_osqp_failure_never_becomes_the_command(injection: str,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import osqp

    s = QPSolver(4, "osqp")
    assert s.solve(H4, G4, BOUNDS).status is QPStatus.SOLVED  # workspace exists
    monkeypatch.setattr(osqp.OSQP, "solve", OSQP_INJECTIONS[injection])
    assert_never_the_bad_answer(s.solve(H4, G4, BOUNDS))
    monkeypatch.undo()
    # and the solver recovers on the next tick
    res = s.solve(H4, G4, BOUNDS)
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.qdot, OPTIMUM, atol=1e-7)


@pytest.mark.parametrize("injection", list(OSQP_INJECTIONS))
def test_osqp_failure_gives_the_rest_command(injection: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    import osqp

    s = QPSolver(4, "osqp")
    assert s.solve(H4, G4, BOUNDS).status is QPStatus.SOLVED
    monkeypatch.setattr(osqp.OSQP, "solve", OSQP_INJECTIONS[injection])
    break_exact_fallback(monkeypatch)
    res = s.solve(H4, G4, BOUNDS)
    assert res.status is QPStatus.FAILED
    np.testing.assert_array_equal(res.qdot, REST)
    assert res.detail


def test_osqp_failure_at_setup_gives_the_rest_command(monkeypatch: pytest.MonkeyPatch) -> None:
    import osqp

    monkeypatch.setattr(osqp.OSQP, "setup", _raise)
    break_exact_fallback(monkeypatch)
    res = QPSolver(4, "osqp").solve(H4, G4, BOUNDS)
    assert res.status is QPStatus.FAILED and "injected" in res.detail
    np.testing.assert_array_equal(res.qdot, REST)


def test_fallback_error_does_not_escape(monkeypatch: pytest.MonkeyPatch) -> None:
    import osqp

    monkeypatch.setattr(osqp.OSQP, "solve", OSQP_INJECTIONS["nan"])
    break_exact_fallback(monkeypatch, RuntimeError)
    s = QPSolver(4, "osqp")
    res = s.solve(H4, G4, BOUNDS)
    assert res.status is QPStatus.FAILED
    np.testing.assert_array_equal(res.qdot, REST)


QPSOLVERS_INJECTIONS = {
    "raises": _raise,
    "nan": lambda *a, **k: np.full(4, np.nan),
    "none": lambda *a, **k: None,
    "out-of-bounds": lambda *a, **k: np.array([0.5, 0.0, 0.0, 5.0]),
    "wrong-size": lambda *a, **k: np.zeros(2),
}
QPSOLVERS_BACKENDS = [s for s in SOLVERS if s != "osqp"]


@pytest.mark.parametrize("solver", QPSOLVERS_BACKENDS)
@pytest.mark.parametrize("injection", list(QPSOLVERS_INJECTIONS))
def test_qpsolvers_backend_failure_never_becomes_the_command(
        solver: str, injection: str, monkeypatch: pytest.MonkeyPatch) -> None:
    s = QPSolver(4, solver)
    inject_backend(monkeypatch, solver, QPSOLVERS_INJECTIONS[injection])
    assert_never_the_bad_answer(s.solve(H4, G4, BOUNDS))
    monkeypatch.undo()
    res = s.solve(H4, G4, BOUNDS)
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.qdot, OPTIMUM, atol=1e-7)


@pytest.mark.parametrize("solver", QPSOLVERS_BACKENDS)
@pytest.mark.parametrize("injection", list(QPSOLVERS_INJECTIONS))
def test_qpsolvers_backend_failure_gives_the_rest_command(
        solver: str, injection: str, monkeypatch: pytest.MonkeyPatch) -> None:
    s = QPSolver(4, solver)
    inject_backend(monkeypatch, solver, QPSOLVERS_INJECTIONS[injection])
    break_exact_fallback(monkeypatch)
    res = s.solve(H4, G4, BOUNDS)
    assert res.status is QPStatus.FAILED
    np.testing.assert_array_equal(res.qdot, REST)


def test_task_cost_is_the_documented_quadratic() -> None:
    rng = np.random.default_rng(4)
    J, e, qp_ = rng.normal(size=(5, 3)), rng.normal(size=5), rng.normal(size=3)
    lam, mu, eps = 1.5, 0.01, 0.3
    H, g = task_cost(J, e, lam, mu, eps, qp_)
    for _ in range(5):
        x = rng.normal(size=3)
        cost = (0.5 * np.sum((J @ x + lam * e) ** 2) + 0.5 * mu * x @ x
                + 0.5 * eps * np.sum((x - qp_) ** 2))
        const = 0.5 * np.sum((lam * e) ** 2) + 0.5 * eps * qp_ @ qp_
        assert 0.5 * x @ H @ x + g @ x + const == pytest.approx(cost, rel=1e-12)
    assert math.isclose(float(np.max(np.abs(H - H.T))), 0.0)


def test_a_fallback_that_is_not_optimal_fails_to_the_rest_command() -> None:
    """Found by hypothesis (ProxQP found no solution): with |g| ~ 1e11 and bounds ~ 1e-5 rad/s
    the bounded least-squares fallback stopped with a coordinate at the wrong bound (its
    gradient of -5.6e10 pushing it up); that result fails the optimality check and the solve
    fails to the rest command instead of returning it. The true optimum passes the check."""
    H = np.array([[4289.08, 24.11, 2619.37, 597.37, -1698.66, -1826.61],
                  [24.11, 691.08, -907.56, 789.02, 771.17, -42.53],
                  [2619.37, -907.56, 4004.37, -2005.23, -16.68, -528.65],
                  [597.37, 789.02, -2005.23, 4596.65, 62.68, -234.46],
                  [-1698.66, 771.17, -16.68, 62.68, 7359.27, 2368.82],
                  [-1826.61, -42.53, -528.65, -234.46, 2368.82, 1325.19]])
    g = np.array([-2.105e11, -5.607e10, -3.402e10, -2.175e11, -4.763e10, 7.772e10])
    ub = np.array([1.119e-5, 3.016e-5, 1.256e-6, 2.723e-6, 2.224e-4, 1.841e-4])
    bounds = VelocityBounds(-ub, ub)
    optimum = np.where(g < 0, ub, -ub)  # |Hx| <= 2 here: g alone decides every coordinate
    assert armservo.qp._is_optimal(H, g, optimum, bounds, 1e-6)
    bvls = QPSolver._bounded_least_squares(H, g, bounds)
    assert bvls is not None and not armservo.qp._is_optimal(H, g, bvls, bounds, 1e-6)
    res = QPSolver(6)._exact_fallback(H, g, bounds, "backend: no solution")
    assert res.status is QPStatus.FAILED and "not optimal" in res.detail
    np.testing.assert_array_equal(res.qdot, bounds.rest_command())
    # a backend that solves it returns the optimum
    np.testing.assert_allclose(QPSolver(6, "osqp").solve(H, g, bounds).qdot, optimum, atol=1e-9)


def test_task_cost_with_a_null_space_and_weights_is_the_documented_quadratic() -> None:
    """``½‖W(J q̇ + λe)‖² + ½μ‖q̇‖² + ½ε‖N(q̇ - q̇_posture)‖²`` up to a constant."""
    rng = np.random.default_rng(6)
    J, e, qp_ = rng.normal(size=(5, 4)), rng.normal(size=5), rng.normal(size=4)
    N, w = np.linalg.qr(rng.normal(size=(4, 2)))[0].T, rng.uniform(0.5, 2.0, size=5)
    lam, mu, eps = 0.7, 0.02, 0.4
    H, g = task_cost(J, e, lam, mu, eps, qp_, N, w)
    const = 0.5 * np.sum((w * lam * e) ** 2) + 0.5 * eps * np.sum((N @ qp_) ** 2)
    for _ in range(5):
        x = rng.normal(size=4)
        cost = (0.5 * np.sum((w * (J @ x + lam * e)) ** 2) + 0.5 * mu * x @ x
                + 0.5 * eps * np.sum((N @ (x - qp_)) ** 2))
        assert 0.5 * x @ H @ x + g @ x + const == pytest.approx(cost, rel=1e-12)


@pytest.mark.parametrize(("m", "rank"), [(8, 6), (32, 6), (4, 4), (2, 2)])
def test_interaction_cost_is_the_task_cost_of_the_composed_task(m: int, rank: int) -> None:
    """The servo's one-call cost: task_cost of J = L Jc, posture k_p (q_home - q) in J's null
    space (to round-off: it forms L Jc in its own loops, numpy with BLAS)."""
    rng = np.random.default_rng(m + rank)
    L = rng.normal(size=(m, rank)) @ rng.normal(size=(rank, 6))
    Jc, e = rng.normal(size=(6, 7)), rng.normal(size=m)
    q_home, q = rng.normal(size=7), rng.normal(size=7)
    H, g = interaction_cost(L, Jc, e, 0.8, 1e-3, 0.05, 1.5, q_home, q)
    J = L @ Jc
    H0, g0 = task_cost(J, e, 0.8, 1e-3, 0.05, 1.5 * (q_home - q), nullspace(J))
    np.testing.assert_allclose(H, H0, rtol=1e-12, atol=1e-12 * np.abs(H0).max())
    np.testing.assert_allclose(g, g0, rtol=1e-12, atol=1e-12 * np.abs(g0).max())
    assert nullspace(J).shape == (7 - rank, 7)


@pytest.mark.parametrize(("q", "qdot", "dt", "message"), [
    ([np.nan, 0.0, 0.0], [0.0] * 3, 1 / 30, "q must be finite"),
    ([0.0] * 3, [np.nan, 0.0, 0.0], 1 / 30, "qdot_prev must be finite"),
    ([0.0] * 3, [0.0] * 3, math.nan, "dt must be finite and > 0"),
    ([0.0] * 3, [0.0] * 3, -1 / 30, "dt must be finite and > 0"),
])
def test_bounds_of_non_finite_inputs_or_a_bad_tick_raise(q: list[float], qdot: list[float],
                                                          dt: float, message: str) -> None:
    """They gave NaN bounds, or dropped the acceleration limit (a NaN previous command), or
    forced motion (a negative tick)."""
    limits = JointLimits(-np.ones(3), np.ones(3), np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match=message):
        limits.bounds(q, qdot, dt)


@pytest.mark.parametrize("shape", [(), (2, 3), (0,)])
def test_joint_limits_must_be_vectors(shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="q_min must be a vector"):
        JointLimits(-np.ones(shape), np.ones(shape), np.ones(shape), np.ones(shape))


@pytest.mark.parametrize("solver", SOLVERS)
def test_integer_bounds_give_the_float_answer(solver: str) -> None:
    """Integer bounds made an integer command: [0, 0, 0] marked solved for [-1, 0.5, -0.2]."""
    res = QPSolver(3, solver).solve(np.eye(3), np.array([5.0, -0.5, 0.2]),
                                    VelocityBounds(np.array([-1, -1, -1]), np.array([1, 1, 1])))
    assert res.status is QPStatus.SOLVED
    np.testing.assert_allclose(res.qdot, [-1.0, 0.5, -0.2], atol=1e-6)
    with pytest.raises(TypeError, match="bounds must be a VelocityBounds, got tuple"):
        QPSolver(3, solver).solve(np.eye(3), np.zeros(3), (-np.ones(3), np.ones(3)))  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "error"), [({"eps": 0.0}, ValueError), ({"eps": -1.0}, ValueError),
                                               ({"eps": math.nan}, ValueError), ({"n": 2.7}, TypeError),
                                               ({"n": 0}, ValueError)])
def test_qp_solver_settings_are_checked(kwargs: dict[str, float], error: type) -> None:
    """eps <= 0 failed every solve (the arm only ever decelerated), NaN ran OSQP to its
    iteration limit every tick; n = 2.7 became 2."""
    with pytest.raises(error, match=next(iter(kwargs))):
        QPSolver(**{"n": 3, **kwargs})  # type: ignore[arg-type]


def test_wrong_shapes_raise_naming_the_argument() -> None:
    """Bounds and cost are compiled loops that do not check their indices: shapes are checked
    first."""
    limits = JointLimits(-np.ones(3), np.ones(3), np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match=r"q must have shape \(3,\)"):
        limits.bounds(np.zeros(2), np.zeros(3), 0.01)
    with pytest.raises(ValueError, match=r"qdot_prev must have shape \(3,\)"):
        limits.bounds(np.zeros(3), np.zeros(4), 0.01)
    J, e = np.ones((4, 3)), np.ones(4)
    with pytest.raises(ValueError, match="e must"):
        task_cost(J, e[:3], 1.0, 0.0)
    with pytest.raises(ValueError, match="J must"):
        task_cost(np.ones(4), e, 1.0, 0.0)
    with pytest.raises(ValueError, match="nullspace"):
        task_cost(J, e, 1.0, 0.0, 0.1, np.zeros(3), np.ones((1, 2)))
    with pytest.raises(ValueError, match="qdot_posture"):
        task_cost(J, e, 1.0, 0.0, 0.1, np.zeros(2))
    L, Jc, q = np.ones((4, 6)), np.ones((6, 3)), np.zeros(3)
    for args, name in [((np.ones((4, 5)), Jc, e, q, q), "L must"),
                       ((L, np.ones((5, 3)), e, q, q), "Jc must"),
                       ((L, Jc, e[:3], q, q), "e must"),
                       ((L, Jc, e, np.zeros(2), q), "q_home must"),
                       ((L, Jc, e, q, np.zeros(4)), "q must")]:
        L_, Jc_, e_, qh_, q_ = args
        with pytest.raises(ValueError, match=name):
            interaction_cost(L_, Jc_, e_, 1.0, 0.0, 0.1, 1.0, qh_, q_)
    with pytest.raises(ValueError, match="J must"):
        nullspace(np.ones(3))
    # the QP's Cholesky and its backends' compiled pre- and post-processing neither
    box = VelocityBounds(-np.ones(3), np.ones(3))
    for solver in SOLVERS:
        qp = QPSolver(3, solver)
        for H, g, b in [(np.eye(4), np.ones(3), box), (np.eye(3), np.ones(4), box),
                        (np.ones(3), np.ones(3), box),
                        (np.eye(3), np.ones(3), VelocityBounds(-np.ones(2), np.ones(2)))]:
            with pytest.raises(ValueError, match=r"H, g and the bounds must have shapes \(3, 3\)"):
                qp.solve(H, g, b)
