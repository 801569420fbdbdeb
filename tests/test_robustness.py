"""Robustness of ``VisualServo.step`` (issue: property-based robustness tests).

Two parts:

- open loop, property based (hypothesis): random sequences of timestamps (increasing, repeated,
  backwards, NaN/inf, jumps), pixels (in-image, NaN rows, inf, ±1e300, mixed, float32/int/list)
  and joint positions (integrated from the commands, with a little jitter, sometimes NaN), fed
  to the phase law in both modes and to the paper's law, each cold or warm. Every
  command must be finite, inside the bounds ``servo.bounds(q)`` announced just before the step,
  within the velocity and acceleration limits, and keep the arm inside its position limits once
  held; every status must match the kind of bad data fed. API misuse (wrong shapes, non-numeric
  dtypes) must raise a precise exception naming the argument and leave the servo untouched.
- closed loop (phase law, Panda, 1 rad/s unless stated): markers lost for 1 s and for good, a
  still target, a rate at the aliasing limit, edge-on traces, a start at the joint limits, a start
  at the wrist singularity, an injected QP failure. Each: no NaN, no limit violated, and the
  specific behaviour.
"""

from __future__ import annotations

import copy
import itertools
import math
import re
import warnings
from collections import Counter
from functools import cache
from typing import Any

import numpy as np
import pytest
from conftest import assert_safe
from hypothesis import HealthCheck, Phase, event, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from armservo.laws import LawStatus
from armservo.metrics import Metrics, evaluate
from armservo.qp import QPSolver
from armservo.scenario import Scenario, make_scenario
from armservo.servo import ServoOutput, ServoStatus, VisualServo
from armservo.simulation import SimulationLog, simulate
from armservo.target import RigidTarget, satellite_mockup

FloatArray = NDArray[np.float64]
TOL = 1e-9
RATE = 1.0  # [rad/s]: one revolution in 6.3 s


@cache
def scene(rate: float = RATE, axis: tuple[float, float, float] = (0.0, 0.0, 1.0),
          target: str = "satellite") -> Scenario:
    if target == "satellite":
        tgt: RigidTarget | None = satellite_mockup()
        markers = None
    else:  # four collinear markers on the spin axis' plane through the optical axis
        tgt = None
        markers = np.array([[0.0, 0.06, 0.0], [0.0, -0.06, 0.0], [0.0, 0.0, 0.04], [0.0, 0.03, -0.04]])
    return make_scenario("panda", target=tgt, markers=markers, rate=rate, axis_camera=axis,
                         standoff=0.4, seed=1, offset_m=(0.15, 0.25), offset_deg=(20, 45))


def decelerates_to_rest(qdot: FloatArray, a_dt: FloatArray) -> None:
    """Consecutive commands (N, n) shrink toward 0 by a·dt per tick (hardest allowed braking)."""
    for prev, cur in itertools.pairwise(qdot):
        assert np.all(np.abs(cur) <= np.abs(prev) + 1e-12)
        assert np.all(cur * prev >= 0.0)  # no reversal: straight to rest
        np.testing.assert_allclose(np.abs(cur), np.maximum(np.abs(prev) - a_dt, 0.0), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# Open loop: random frame sequences
# ---------------------------------------------------------------------------------------------

T_KINDS = ["next"] * 8 + ["repeat", "backwards", "nan", "inf", "-inf", "jump"]
ROW_KINDS = ["world"] * 4 + ["nan", "inf", "-inf", "huge", "-huge", "in_image", "far_out", "nan_x"]
PX_KINDS = ["world"] * 3 + ["rows", "all_nan", "all_huge"]
PX_TYPES = ["float64"] * 4 + ["float32", "list", "int"]
Q_KINDS = ["good"] * 12 + ["nan", "inf"]

FRAME = st.tuples(
    st.sampled_from(T_KINDS), st.floats(0.0, 3.0),
    st.sampled_from(PX_KINDS), st.lists(st.sampled_from(ROW_KINDS), min_size=4, max_size=4),
    st.sampled_from(PX_TYPES), st.sampled_from(Q_KINDS), st.integers(0, 2**32 - 1),
)


def make_pixels(kind: str, rows: list[str], world_px: FloatArray, rng: np.random.Generator,
                w: float, h: float) -> FloatArray:
    if kind == "world":
        return world_px.copy()
    if kind == "all_nan":
        return np.full_like(world_px, np.nan)
    if kind == "all_huge":
        return np.full_like(world_px, 1e300)
    px = world_px.copy()
    for i, r in enumerate(rows):
        px[i] = {
            "world": px[i], "nan": (np.nan, np.nan), "inf": (np.inf, 0.0), "-inf": (10.0, -np.inf),
            "huge": (1e300, 1e300), "-huge": (-1e300, 5.0),
            "in_image": (rng.uniform(0, w), rng.uniform(0, h)),
            "far_out": (0.5 * w + 3 * w, 0.5 * h), "nan_x": (np.nan, 100.0),
        }[r]
    return px


def expected_visible(px: FloatArray, w: float, h: float) -> int:
    with np.errstate(invalid="ignore", over="ignore"):
        ok = np.all(np.isfinite(px), axis=1) & (np.abs(px[:, 0] - 0.5 * w) <= 2 * w) & (
            np.abs(px[:, 1] - 0.5 * h) <= 2 * h)
    return int(ok.sum())


def check_output(out: ServoOutput, servo: VisualServo, k: int) -> None:
    nv = servo.arm.nv
    assert out.qdot.shape == (nv,) and out.qdot.dtype == np.float64
    assert np.all(np.isfinite(out.qdot))
    assert out.camera_twist.shape == (6,) and np.all(np.isfinite(out.camera_twist))
    assert out.features_px.shape == (k, 2)
    assert not np.any(np.isinf(out.features_px))
    assert np.all(np.isfinite(out.error))
    assert math.isnan(out.image_error_px) or (math.isfinite(out.image_error_px) and out.image_error_px >= 0)


@cache
def warmed_servo(law: str, mode: str = "continuous", frames: int = 300
                 ) -> tuple[VisualServo, FloatArray, float]:
    """A servo run closed loop on clean frames until its law servoes: (servo, q, last t); in
    stop-and-go, on the last tick but one of its first move (after 0.75 rev observed at rest),
    so that short frame sequences see the move end and the arm brake to observe."""
    sc = scene()
    servo, world = sc.servo(law=law, mode=mode), sc.world(noise_px=0.5, seed=0)
    q, t = sc.q_start.copy(), 0.0
    for i in range(frames):
        t = i * servo.dt
        out = servo.step(t, q, world.observe(t, q))
        q = q + out.qdot * servo.dt
        if out.status is ServoStatus.OK and (servo._move_for - servo._moved == 1 if
                                             mode == "stop_and_go" else i > 150):
            break
    assert out.status is ServoStatus.OK, out.law_status
    return servo, q, t


@pytest.mark.parametrize("law, mode", [("phase", "continuous"), ("paper", "continuous"),
                                       ("phase", "stop_and_go")])
@settings(max_examples=100, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow],
          phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.shrink))
@given(frames=st.lists(FRAME, min_size=1, max_size=60), warm=st.booleans(),
       q_offset=hnp.arrays(np.float64, 7, elements=st.floats(-0.15, 0.15)))
def test_random_frame_sequences_give_statuses_and_admissible_commands(
        law: str, mode: str, frames: list[tuple[Any, ...]], warm: bool, q_offset: FloatArray) -> None:
    """Cold (fresh servo) or warm (servoing on trusted traces when the bad data starts; in
    stop-and-go, moving on its first fit, which it holds whatever the frames show)."""
    sc = scene()
    arm, cam = sc.arm, sc.camera
    world = sc.world(noise_px=0.5, seed=1)
    if warm:
        base, q_true, t_last_drawn = warmed_servo(law, mode)
        base.qp._osqp = None  # the OSQP workspace cannot be copied; it is rebuilt on the next solve
        servo = copy.deepcopy(base)
        t_accepted = t_last_drawn
        q_good = servo._q_prev.copy() if servo._q_prev is not None else None  # last accepted joints
    else:
        servo = sc.servo(law=law, mode=mode)
        q_true = np.clip(sc.q_start + q_offset, arm.q_min + 0.05, arm.q_max - 0.05)
        t_last_drawn, t_accepted, q_good = 0.0, -math.inf, None
    k, dt = servo.k, servo.dt
    a_dt = servo.limits.a_max * dt
    prev = servo.last_command
    statuses: Counter[ServoStatus] = Counter()
    for t_kind, mag, px_kind, rows, px_type, q_kind, seed in frames:
        rng = np.random.default_rng(seed)
        t: float = {
            "next": t_last_drawn + dt, "repeat": t_last_drawn, "backwards": t_last_drawn - mag - 1e-3,
            "nan": math.nan, "inf": math.inf, "-inf": -math.inf, "jump": t_last_drawn + 1.0 + mag,
        }[t_kind]
        if math.isfinite(t):
            t_last_drawn = t
        px = make_pixels(px_kind, rows, world.observe(t_last_drawn, q_true), rng, cam.width, cam.height)
        with np.errstate(over="ignore"):
            px_arg: Any = {"float64": px, "float32": px.astype(np.float32), "list": px.tolist(),
                           "int": np.nan_to_num(px, nan=-10**6, posinf=10**9, neginf=-10**9)
                           .clip(-1e9, 1e9).astype(np.int64)}[px_type]
            px_seen = np.asarray(px_arg, dtype=np.float64)
        q_in = q_true + rng.uniform(-1e-4, 1e-4, arm.nq)  # encoder jitter
        q_in = np.clip(q_in, arm.q_min, arm.q_max)
        if q_kind != "good":
            q_in[rng.integers(arm.nq)] = math.nan if q_kind == "nan" else -math.inf

        # bounds the servo announces for this step
        if q_kind == "good":
            b = servo.bounds(q_in)
            lb, ub = b.lb, b.ub
        elif q_good is not None:
            b = servo.bounds(q_good)
            lb, ub = b.lb, b.ub
        else:  # no posture known yet: acceleration limit only
            lb, ub = prev - a_dt, prev + a_dt
        assert np.all(lb <= ub)

        with np.errstate(over="ignore"):
            out = servo.step(t, q_in, px_arg)
        check_output(out, servo, k)
        assert out.n_visible == expected_visible(px_seen, cam.width, cam.height)
        assert out.t == t or (math.isnan(out.t) and math.isnan(t))
        qd = out.qdot
        assert np.all(qd >= lb - TOL) and np.all(qd <= ub + TOL)
        assert np.all(np.abs(qd) <= servo.limits.v_max + TOL)
        assert np.all(np.abs(qd - prev) <= a_dt + TOL)
        np.testing.assert_array_equal(servo.last_command, qd)

        if q_kind != "good":
            assert out.status is ServoStatus.BAD_JOINTS
            assert out.law_status is LawStatus.NOT_RUN
        elif not math.isfinite(t) or t <= t_accepted:
            assert out.status is ServoStatus.BAD_TIMESTAMP
            assert out.law_status is LawStatus.NOT_RUN
        else:
            t_accepted, q_good = t, q_in.copy()
            allowed = {ServoStatus.OK, ServoStatus.STILL_TARGET, ServoStatus.HOLD}
            if mode == "stop_and_go":
                allowed.add(ServoStatus.OBSERVING)
            assert out.status in allowed, out.qp_detail
            if out.status is ServoStatus.HOLD:
                assert out.law_status not in (LawStatus.OK, LawStatus.STILL_TARGET, LawStatus.NOT_RUN)
                np.testing.assert_array_equal(qd, np.clip(0.0, lb, ub))
            elif out.status is ServoStatus.OBSERVING:  # at rest or braking toward it
                np.testing.assert_array_equal(qd, np.clip(0.0, lb, ub))
            else:
                assert out.error.size > 0
        if out.status in (ServoStatus.BAD_JOINTS, ServoStatus.BAD_TIMESTAMP):
            np.testing.assert_array_equal(qd, np.clip(0.0, lb, ub))  # decelerate toward rest

        # hold the command for dt: the arm stays inside its limits
        q_next = q_true + qd * dt
        assert np.all(q_next >= arm.q_min - TOL) and np.all(q_next <= arm.q_max + TOL)
        q_true, prev = q_next, qd
        statuses[out.status] += 1
    event(f"{'warm' if warm else 'cold'}: " + ",".join(sorted(x.value for x in statuses)))


# ---------------------------------------------------------------------------------------------
# API misuse
# ---------------------------------------------------------------------------------------------

def _names(exc: BaseException, name: str) -> bool:
    return re.search(rf"\b{name}\b", str(exc)) is not None


def _assert_untouched(servo: VisualServo, sc: Scenario) -> None:
    """After a raising call the servo behaves like a fresh one."""
    fresh = sc.servo(law="phase")
    for i in range(3):
        px = sc.world().observe(i * servo.dt, sc.q_start)
        a, b = servo.step(i * servo.dt, sc.q_start, px), fresh.step(i * fresh.dt, sc.q_start, px)
        np.testing.assert_array_equal(a.qdot, b.qdot)
        assert a.status is b.status and a.law_status is b.law_status


@settings(max_examples=40, deadline=None, database=None)
@given(shape=hnp.array_shapes(min_dims=0, max_dims=4, min_side=0, max_side=6).filter(
    lambda s: s != (4, 2)), fill=st.sampled_from([100.0, math.nan, math.inf]))
def test_wrong_pixel_shapes_raise_value_error_naming_pixels(shape: tuple[int, ...], fill: float) -> None:
    sc = scene()
    servo = sc.servo(law="phase")
    with pytest.raises(ValueError) as info:
        servo.step(0.0, sc.q_start, np.full(shape, fill))
    assert _names(info.value, "pixels") and "(4, 2)" in str(info.value)
    _assert_untouched(servo, sc)


@pytest.mark.parametrize("shape", [(3, 2), (5, 2), (4, 3), (8,), (1, 4, 2), (4, 2, 1)])
def test_near_miss_pixel_shapes_raise(shape: tuple[int, ...]) -> None:
    sc = scene()
    with pytest.raises(ValueError, match=r"^pixels must have shape \(4, 2\)"):
        sc.servo(law="paper").step(0.0, sc.q_start, np.zeros(shape))


@pytest.mark.parametrize("pixels", [
    np.array([["a", "b"]] * 4),
    [["x", 1.0]] * 4,
    np.array([[{}, {}]] * 4, dtype=object),
    [[1j, 2.0]] * 4,
    "pixels",
    {"a": 1},
    [[1.0, 2.0], [3.0]],  # ragged
], ids=["str", "mixed-str", "dict-objects", "complex-list", "string", "dict", "ragged"])
def test_non_numeric_pixels_raise_naming_pixels(pixels: Any) -> None:
    sc = scene()
    servo = sc.servo(law="phase")
    with pytest.raises((TypeError, ValueError)) as info:
        servo.step(0.0, sc.q_start, pixels)
    assert _names(info.value, "pixels")
    _assert_untouched(servo, sc)


@settings(max_examples=25, deadline=None, database=None)
@given(shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=9).filter(lambda s: s != (7,)))
def test_wrong_q_shapes_raise_value_error_naming_q(shape: tuple[int, ...]) -> None:
    sc = scene()
    servo = sc.servo(law="phase")
    with pytest.raises(ValueError, match=r"^q must have shape \(7,\)"):
        servo.step(0.0, np.zeros(shape), sc.desired_pixels)
    _assert_untouched(servo, sc)


@pytest.mark.parametrize("t", ["abc", None, np.array([1.0, 2.0]), 1j, [0.0], {}],
                         ids=["str", "None", "array", "complex", "list", "dict"])
def test_non_numeric_timestamp_raises_type_error_naming_t(t: Any) -> None:
    sc = scene()
    servo = sc.servo(law="phase")
    with pytest.raises(TypeError, match=r"^t must be a number"):
        servo.step(t, sc.q_start, sc.desired_pixels)
    _assert_untouched(servo, sc)


@pytest.mark.parametrize("q", [["a"] * 7, [{}] * 7, [1j] * 7, "abcdefg"],
                         ids=["str", "dict", "complex", "string"])
def test_non_numeric_q_raises_naming_q(q: Any) -> None:
    sc = scene()
    with pytest.raises((TypeError, ValueError)) as info:
        sc.servo(law="phase").step(0.0, q, sc.desired_pixels)
    assert _names(info.value, "q")


@pytest.mark.parametrize("arg", ["pixels", "q"])
def test_complex_arrays_raise_type_error(arg: str) -> None:
    sc = scene()
    q, px = sc.q_start.astype(complex) + 1j, sc.desired_pixels.astype(complex) + 1j
    kw = {"q": q if arg == "q" else sc.q_start, "pixels": px if arg == "pixels" else sc.desired_pixels}
    with pytest.raises(TypeError) as info, warnings.catch_warnings():
        warnings.simplefilter("ignore", np.exceptions.ComplexWarning)
        sc.servo(law="phase").step(0.0, **kw)
    assert _names(info.value, arg)


def test_absurd_pixels_are_unseen_markers_without_a_warning() -> None:
    """NaN, ±inf and ±1e300 pixels are treated as unseen markers, silently: the check that
    sorts them out compares without an errstate guard, which must not warn."""
    sc = scene()
    servo = sc.servo(law="phase")
    bad = np.array([[np.nan, 1.0], [np.inf, 2.0], [-1e300, 3.0], [5.0, -np.inf]])
    px = sc.world(noise_px=0.0, seed=0).observe(0.0, sc.q_start)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for i in range(px.shape[0]):
            frame = px.copy()
            frame[: i + 1] = bad[: i + 1]
            out = servo.step(i * servo.dt, sc.q_start, frame)
            assert out.n_visible == px.shape[0] - (i + 1) and np.isfinite(out.qdot).all()


def test_lenient_conversions_are_values_not_errors() -> None:
    """Characterised: anything numpy turns into floats is accepted; None becomes NaN (a value)."""
    sc = scene()
    servo = sc.servo(law="phase")
    px = sc.desired_pixels
    assert servo.step(0.0, [None] * 7, px).status is ServoStatus.BAD_JOINTS
    out = servo.step(0.0, sc.q_start, np.array([[None, None]] * 4, dtype=object))
    assert out.status is ServoStatus.HOLD and out.n_visible == 0
    out = servo.step("0.5", [str(v) for v in sc.q_start], px.astype(str))
    assert out.t == 0.5 and out.n_visible == 4
    out = servo.step(True, sc.q_start, px)  # a bool is a number: t = 1.0, after 0.5
    assert out.t == 1.0 and out.status is not ServoStatus.BAD_TIMESTAMP


# ---------------------------------------------------------------------------------------------
# Closed loop
# ---------------------------------------------------------------------------------------------

@cache
def run(duration: float, rate: float = RATE, axis: tuple[float, float, float] = (0.0, 0.0, 1.0),
        target: str = "satellite", blackouts: tuple[tuple[float, float], ...] = ()
        ) -> tuple[SimulationLog, Metrics]:
    sc = scene(rate, axis, target)
    return sc.run(duration, noise_px=0.5, seed=0, world_options={"blackouts": list(blackouts)}, law="phase")


def test_markers_lost_for_one_second_keep_servoing_on_predictions() -> None:
    log, m = run(20.0, blackouts=((8.0, 9.0),))
    assert_safe(m)
    lost = (log.t >= 8.0) & (log.t < 9.0)
    outs = [o for o, x in zip(log.outputs, lost, strict=True) if x]
    assert all(o.n_visible == 0 for o in outs)
    # the fitted traces carry the task through the gap: OK on predicted points, finite error
    assert all(o.status in (ServoStatus.OK, ServoStatus.HOLD) for o in outs)
    for o in outs:
        if o.status is ServoStatus.OK:
            assert np.all(np.isfinite(o.error)) and np.all(np.isfinite(o.features_px))
    assert log.status[-1] == "ok"
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5


def test_markers_lost_for_good_bring_the_arm_to_rest() -> None:
    log, m = run(16.0, blackouts=((8.0, 1e9),))
    assert_safe(m)
    lost = log.t >= 8.0
    assert all(o.n_visible == 0 for o, x in zip(log.outputs, lost, strict=True) if x)
    st_lost = Counter(s for s, x in zip(log.status, lost, strict=True) if x)
    assert set(st_lost) <= {"ok", "hold"}
    assert st_lost["hold"] > 0  # predictions are not trusted forever
    # once holding it stays holding and decelerates at the acceleration limit
    i0 = int(np.argmax(lost & (np.array(log.status) == "hold")))
    assert all(s == "hold" for s in log.status[i0:])
    a_dt = scene().arm.a_max * log.dt
    decelerates_to_rest(np.vstack([log.qdot[i0 - 1], log.qdot[i0:]]), a_dt)
    assert log.t[i0] > 9.0  # it did go on for a while on its predictions
    # at rest for the last seconds
    np.testing.assert_array_equal(log.qdot[-60:], 0.0)
    assert np.ptp(log.q[-60:], axis=0).max() == 0.0


def test_markers_lost_before_the_traces_are_trusted_never_start_a_task() -> None:
    log, m = run(9.0, blackouts=((4.0, 1e9),))
    assert_safe(m)
    before, after = log.t < 4.0, log.t >= 4.0
    assert not any(s == "ok" for s, x in zip(log.status, before, strict=True) if x)  # never servoed before
    blind = [(round(t, 2), o.law_status.value) for t, o, x in zip(log.t, log.outputs, after, strict=True)
             if x and o.status is not ServoStatus.HOLD]
    assert not blind, f"servoing blind on a never-trusted fit: {blind[:3]}..."


def test_still_target_servoes_as_classic_and_converges() -> None:
    log, m = run(12.0, rate=0.0)
    assert_safe(m)
    st_ = Counter(log.status)
    assert st_["still_target"] > 0.8 * len(log.status)
    assert set(st_) <= {"still_target", "hold"}
    assert all(o.law_status in (LawStatus.STILL_TARGET, LawStatus.WAITING_FOR_TRACES) for o in log.outputs)
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5
    # On the window means, not single noisy frames: with 0.5 px noise the joints keep moving at
    # up to 0.010 rad/s after convergence (0.14 rad/s on single frames).
    assert m.max_qdot_window < 0.03


def test_still_target_under_2px_noise_is_recognised_and_reached() -> None:
    """Still means no motion beyond the frame noise: with 2 px of noise the raw spread of a
    still marker exceeds ``still_tol`` (it used to wait forever), and the noise on the spread
    must not toggle the state once there."""
    sc = scene(0.0)
    log, m = sc.run(14.0, noise_px=2.0, seed=0, law="phase")
    assert_safe(m)
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.7
    late = log.t >= 6.0
    assert all(s == "still_target" for s, x in zip(log.status, late, strict=True) if x)


def test_rate_at_the_aliasing_limit_holds_still() -> None:
    rate = 0.99 * math.pi * 30.0
    log, m = run(5.0, rate=rate)
    assert_safe(m)
    assert all(s == "hold" for s in log.status)
    laws = Counter(o.law_status for o in log.outputs)
    assert laws[LawStatus.ALIASED] > 0.5 * len(log.outputs)
    assert set(laws) <= {LawStatus.ALIASED, LawStatus.WAITING_FOR_TRACES}
    assert np.max(np.abs(log.q - log.q[0])) <= 1e-6
    assert np.max(np.abs(log.qdot)) == 0.0


@pytest.mark.parametrize("target", ["satellite", "collinear"])
def test_edge_on_traces_never_give_nan(target: str) -> None:
    """Spin axis along the camera's x, through the optical axis: traces seen (nearly) edge-on;
    ``collinear`` puts all four markers in the plane of the axis and the optical axis."""
    log, m = run(16.0, axis=(1.0, 0.0, 0.0), target=target)
    assert_safe(m)
    assert set(log.status) <= {"ok", "hold"}
    for o in log.outputs:
        assert np.all(np.isfinite(o.error)) and np.all(np.isfinite(o.camera_twist))
        if o.status is ServoStatus.OK:
            fit = o.info.get("fit")
            assert fit is not None
            pred = fit.predict(np.linspace(0, 2 * np.pi, 16))[o.info["valid"]]
            assert np.all(np.isfinite(pred))
    if target == "satellite":
        assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5
        return
    # Collinear: the markers are seen a part of each turn, their traces edge-on lines, so the
    # servo acts in bursts (139 of these 480 ticks; in 40 s it came from 180 to 38 mm) and
    # holds between them: every hold brakes straight to rest at the acceleration limit.
    ok = np.array(log.status) == "ok"
    assert 0.1 < ok.mean() < 0.6, Counter(log.status)
    a_dt = scene().arm.a_max * log.dt
    starts = np.flatnonzero(~ok[1:] & ok[:-1]) + 1
    for i0 in starts:
        i1 = i0 + int(np.argmax(ok[i0:])) if ok[i0:].any() else len(ok)
        decelerates_to_rest(log.qdot[i0 - 1:i1], a_dt)
    long_holds = [i0 for i0 in starts if not ok[i0:i0 + 40].any() and i0 + 40 <= len(ok)]
    assert long_holds and all(np.all(log.qdot[i0 + 39] == 0.0) for i0 in long_holds)


def _simulate(q0: FloatArray, duration: float, sc: Scenario | None = None, **kw: Any
              ) -> tuple[SimulationLog, Metrics]:
    sc = sc or scene()
    log = simulate(sc.servo(law="phase"), sc.world(0.5, 0), q0, duration, **kw)
    return log, evaluate(log, sc.arm, sc.desired_pose, sc.target)


def test_start_at_and_beyond_the_joint_limits() -> None:
    sc = scene()
    arm = sc.arm
    q0 = sc.q_start.copy()
    q0[3] = arm.q_min[3]  # exactly at the lower limit
    q0[5] = arm.q_max[5]  # exactly at the upper limit
    q0[6] = arm.q_max[6] + 1e-3  # slightly beyond
    log, m = _simulate(q0, 16.0)
    assert_safe(m, violations=1)  # only the start frame is outside
    q_all = np.vstack([log.q, log.final_q])
    # never further out; the joint beyond its limit is moved back on the first tick
    assert np.all(q_all[:, 6] <= q0[6])
    assert log.qdot[0, 6] < 0.0 and q_all[1, 6] <= arm.q_max[6]
    assert np.all(q_all[1:] >= arm.q_min - TOL) and np.all(q_all[1:] <= arm.q_max + TOL)
    assert log.qdot[0, 3] >= 0.0 and log.qdot[0, 5] <= 0.0
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5


def test_bad_joints_brake_within_the_last_good_postures_bounds() -> None:
    """NaN joints after a frame beyond a limit: the hold is the rest command of the last good
    posture's bounds, which bring that joint back, not merely the stop the acceleration
    limit allows (the same far from every limit, which is all the random frames test)."""
    sc = scene()
    arm, servo, world = sc.arm, sc.servo(law="classic"), sc.world()
    q = sc.q_start.copy()
    q[6] = arm.q_max[6] + 1e-3  # beyond: the bounds ask it back
    out = servo.step(0.0, q, world.observe(0.0, q))
    assert out.qdot[6] < 0.0
    expected = servo.bounds(q).rest_command()  # (the bounds after that command)
    held = servo.step(servo.dt, np.full(arm.nq, np.nan), world.observe(servo.dt, q))
    assert held.status is ServoStatus.BAD_JOINTS
    np.testing.assert_array_equal(held.qdot, expected)
    a_dt = arm.a_max * servo.dt
    assert held.qdot[6] < 0.0 and held.qdot[6] < min(0.0, out.qdot[6] + a_dt[6])
    assert np.all(np.abs(held.qdot - out.qdot) <= a_dt + 1e-12)


def test_start_at_the_wrist_singularity() -> None:
    """Panda q6 = π: the axes of joints 5 and 7 are collinear (the wrist loses a direction)."""
    sc = scene()
    q0 = sc.q_start.copy()
    q0[5] = math.pi
    w = sc.arm.camera_jacobian(q0)[3:]
    cos = abs(w[:, 4] @ w[:, 6]) / np.linalg.norm(w[:, 4]) / np.linalg.norm(w[:, 6])
    assert cos > 1 - 1e-9  # really singular
    log, m = _simulate(q0, 16.0)
    assert_safe(m)
    assert all(np.all(np.isfinite(o.camera_twist)) for o in log.outputs)
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5


@pytest.mark.parametrize("failure", ["raise", "out_of_bounds"])
def test_injected_qp_failure_decelerates_to_rest(monkeypatch: pytest.MonkeyPatch, failure: str) -> None:
    sc = scene()
    dt = 1.0 / 30.0
    window = (5.0, 6.5)  # servoing, the arm moving fast
    clock = {"t": 0.0}
    original = QPSolver._solve_box

    def solve(self: QPSolver, H: FloatArray, g: FloatArray, lb: FloatArray, ub: FloatArray,
              unconstrained: FloatArray | None = None) -> tuple[FloatArray | None, str]:
        if window[0] <= clock["t"] < window[1]:
            if failure == "raise":
                raise RuntimeError("injected")
            return ub + 1.0, "injected"
        return original(self, H, g, lb, ub, unconstrained)

    monkeypatch.setattr(QPSolver, "_solve_box", solve)

    def tick(i: int, out: ServoOutput, q: FloatArray) -> None:
        clock["t"] = (i + 1) * dt

    log, m = _simulate(sc.q_start, 16.0, callback=tick)
    assert_safe(m)
    inside = (log.t >= window[0] - 1e-9) & (log.t < window[1] - 1e-9)
    idx = np.flatnonzero(inside)
    assert all(log.status[i] == "qp_failed" for i in idx)
    assert all(log.outputs[i].qp_detail for i in idx)
    i0 = idx[0]
    assert np.max(np.abs(log.qdot[i0 - 1])) > 0.3  # it was moving
    decelerates_to_rest(log.qdot[i0 - 1: idx[-1] + 1], sc.arm.a_max * dt)
    np.testing.assert_array_equal(log.qdot[idx[-1]], 0.0)
    # the servo recovers once the solver does
    assert log.status[idx[-1] + 1] == "ok" and log.status[-1] == "ok"
    assert m.translation_error_mm <= 5.0 and m.rotation_error_deg <= 0.5


def test_non_finite_backend_solution_is_rescued_within_bounds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Characterised: a NaN from OSQP is not a failure; the exact BVLS fallback takes over."""
    sc = scene()
    monkeypatch.setattr(QPSolver, "_solve_box",
                        lambda self, H, g, lb, ub, unconstrained=None: (np.full_like(lb, np.nan),
                                                                        "injected nan"))
    log, m = _simulate(sc.q_start, 8.0)
    assert_safe(m)
    ok = [o for o in log.outputs if o.status is ServoStatus.OK]
    assert ok and all("BVLS" in o.qp_detail for o in ok)
    assert "qp_failed" not in log.status

