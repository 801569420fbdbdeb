"""The visual servo with the classic law: closed loop on a static target, errors, bad data.

Closed loop (DESIGN §6): the world renders the pixels and integrates ``q += q̇·dt``; the servo
only gets ``(t, q, pixels)``. Convergence is judged on the truth (noiseless projections of the
markers), not on what the servo reports about itself. Run with ``-s`` to see the convergence
times.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray

import armservo
from armservo import Arm, Camera, LawStatus, ServoStatus, VisualServo
from armservo.qp import nullspace
from armservo.scenario import Scenario, make_scenario
from armservo.simulation import SimulationLog, simulate

FloatArray = NDArray[np.float64]

# OSQP >= 1.0 warns on every solve about options armservo.qp still passes ("polish", the default
# raise_error): reported to the developers, silenced here.
pytestmark = [
    pytest.mark.filterwarnings('ignore:"polish" is deprecated:DeprecationWarning'),
    pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning"),
]

SEEDS = (0, 1, 2)
DURATION = 15.0  # [s] simulated
CONVERGE_BY = 10.0  # [s]
IMAGE_TOL_PX = 0.5
QDOT_TOL = 1e-3  # [rad/s]


# --------------------------------------------------------------------------------------------------
# closed loop
# --------------------------------------------------------------------------------------------------
def true_image_error(log: SimulationLog, desired_px: FloatArray) -> FloatArray:
    """(N,) RMS over markers of the true (noiseless) pixel error [px]; NaN if one is not imaged."""
    d2 = np.sum((log.true_pixels - desired_px[None]) ** 2, axis=2)
    return np.sqrt(np.mean(d2, axis=1))


def settle_time(log: SimulationLog, desired_px: FloatArray) -> float:
    """First time after which the true RMS image error stays < 0.5 px and max |q̇| < 1e-3 rad/s;
    NaN if that never holds until the end."""
    ok = (true_image_error(log, desired_px) < IMAGE_TOL_PX) & (
        np.max(np.abs(log.qdot), axis=1) < QDOT_TOL)
    if not ok[-1]:
        return math.nan
    bad = np.flatnonzero(~ok)
    return float(log.t[0] if bad.size == 0 else log.t[bad[-1] + 1])


def test_settle_time_helper() -> None:
    """Control for the helper: it finds the start of the final good streak, or NaN."""
    n = 10
    desired = np.zeros((1, 2))
    err = np.array([5, 0.1, 0.1, 3, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1])
    log = SimulationLog(np.arange(n) * 0.5, np.zeros((n, 1)), np.zeros((n, 1)),
                        np.zeros((n, 4, 4)), np.zeros((n, 1, 2)),
                        np.column_stack([err, np.zeros(n)])[:, None, :], ("ok",) * n,
                        np.zeros(n), (), 0.5)
    assert settle_time(log, desired) == 2.0
    log2 = SimulationLog(log.t, log.q, log.qdot, log.camera_poses, log.pixels,
                         np.full((n, 1, 2), 1.0), log.status, log.image_error_px, (), 0.5)
    assert math.isnan(settle_time(log2, desired))


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("robot", ["panda", "ur5"])
def test_classic_servo_converges_safely_on_a_static_target(
        robot: str, seed: int, request: pytest.FixtureRequest) -> None:
    arm: Arm = request.getfixturevalue(robot)
    sc = make_scenario(arm, seed=seed)
    dist, angle = sc.start_offset
    assert 0.10 <= dist <= 0.20 and 10.0 <= angle <= 30.0, sc.start_offset
    assert sc.target.rate == 0.0 and sc.target.k == 4

    log, metrics = sc.run(DURATION, law="classic")
    T = settle_time(log, sc.desired_pixels)
    print(f"\n[classic] {robot} seed={seed}: start offset {100 * dist:.1f} cm / {angle:.1f} deg, "
          f"settled (RMS < {IMAGE_TOL_PX} px, |qdot| < {QDOT_TOL} rad/s) at T = {T:.2f} s")

    # converged, and stays converged, by 10 s
    assert T <= CONVERGE_BY, f"T = {T}"
    # the camera truly reached the desired pose (4 coplanar points fix it)
    final = sc.arm.camera_pose(log.final_q)
    err = sc.desired_pose.actInv(final)
    assert np.linalg.norm(err.translation) < 1e-3
    assert np.degrees(np.linalg.norm(pin.log3(err.rotation))) < 0.1

    # safety, on every tick
    q_all = np.vstack([log.q, log.final_q])
    assert np.all(q_all >= arm.q_min) and np.all(q_all <= arm.q_max)
    assert np.all(np.isfinite(log.qdot))
    assert np.all(np.abs(log.qdot) <= arm.v_max)
    qddot = np.diff(np.vstack([np.zeros(arm.nv), log.qdot]), axis=0) / log.dt
    assert np.all(np.abs(qddot) <= arm.a_max + 1e-9), np.max(np.abs(qddot) / arm.a_max)
    assert set(log.status) == {ServoStatus.OK.value}
    assert metrics.position_limit_violations == 0 and metrics.nonfinite_commands == 0

    # the servo's own image error agrees with the truth (noiseless, every marker seen)
    np.testing.assert_allclose(log.image_error_px, true_image_error(log, sc.desired_pixels),
                               rtol=1e-9, atol=1e-9)
    # the reported camera twist is J_c(q)·q̇
    for i in (0, len(log.t) // 3):
        np.testing.assert_allclose(log.outputs[i].camera_twist,
                                   arm.camera_jacobian(log.q[i]) @ log.qdot[i], atol=1e-12)


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_a_reset_servo_repeats_a_new_ones_run_bit_for_bit(panda: Arm, solver: str) -> None:
    """``reset`` forgets the backend's warm start too: OSQP's workspace kept from the run
    before moved a rerun's joints by up to 2.4e-4 rad."""
    sc = make_scenario(panda, seed=1)
    servo = classic_servo(sc, solver=solver)
    first = simulate(servo, sc.world(), sc.q_start, 4.0)
    again = simulate(servo, sc.world(), sc.q_start, 4.0)  # (simulate resets the servo)
    fresh = simulate(classic_servo(sc, solver=solver), sc.world(), sc.q_start, 4.0)
    assert np.count_nonzero(np.abs(first.qdot).max(axis=1) > 0) > 30  # (it did move)
    np.testing.assert_array_equal(again.qdot, fresh.qdot)
    np.testing.assert_array_equal(first.qdot, fresh.qdot)


def test_simulate_directly_with_another_solver(ur5: Arm, camera: Camera) -> None:
    """The same loop through armservo.simulation.simulate, with the daqp backend."""
    sc = make_scenario(ur5, seed=3, camera=camera)
    servo = VisualServo(ur5, camera, sc.desired_pixels, depth=sc.standoff, law="classic",
                        solver="daqp")
    log = simulate(servo, sc.world(), sc.q_start, DURATION)
    T = settle_time(log, sc.desired_pixels)
    print(f"\n[classic/daqp] ur5 seed=3: start offset {100 * sc.start_offset[0]:.1f} cm / "
          f"{sc.start_offset[1]:.1f} deg, settled at T = {T:.2f} s")
    assert T <= CONVERGE_BY


# --------------------------------------------------------------------------------------------------
# API errors
# --------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def scene(panda: Arm) -> Scenario:
    return make_scenario(panda, seed=0)


def classic_servo(sc: Scenario, **kw: object) -> VisualServo:
    kw.setdefault("depth", sc.standoff)
    return VisualServo(sc.arm, sc.camera, sc.desired_pixels, law="classic",
                       **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("shape", [(3, 2), (5, 2), (4, 3), (8,), (4,), (0, 2), (4, 2, 1)])
def test_wrong_pixel_shape_raises(scene: Scenario, shape: tuple[int, ...]) -> None:
    servo = classic_servo(scene)
    with pytest.raises(ValueError, match="pixels"):
        servo.step(0.0, scene.q_start, np.zeros(shape))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_desired_pixels_raise(scene: Scenario, bad: float) -> None:
    desired = scene.desired_pixels.copy()
    desired[2, 1] = bad
    with pytest.raises(ValueError, match="desired_pixels"):
        VisualServo(scene.arm, scene.camera, desired, law="classic")


@pytest.mark.parametrize("shape", [(4,), (4, 3), (0, 2)])
def test_wrong_desired_shape_raises(scene: Scenario, shape: tuple[int, ...]) -> None:
    with pytest.raises(ValueError, match="desired_pixels"):
        VisualServo(scene.arm, scene.camera, np.ones(shape), law="classic")


def test_wrong_q_shape_raises(scene: Scenario) -> None:
    servo = classic_servo(scene)
    nq = scene.arm.nq
    for q in (np.zeros(nq - 1), np.zeros(nq + 1), np.zeros((1, nq)), 0.0):
        with pytest.raises(ValueError, match="q"):
            servo.step(0.0, q, scene.desired_pixels)


def test_unknown_law_lists_the_laws(scene: Scenario) -> None:
    with pytest.raises(ValueError, match="no_such_law") as exc:
        VisualServo(scene.arm, scene.camera, scene.desired_pixels, law="no_such_law")
    assert "classic" in str(exc.value)
    for name in armservo.LAWS:
        assert name in str(exc.value)
    with pytest.raises(ValueError, match="classic"):
        armservo.make_law("no_such_law")


def test_unknown_solver_raises(scene: Scenario) -> None:
    with pytest.raises(ValueError, match="osqp"):
        classic_servo(scene, solver="no_such_solver")


@pytest.mark.parametrize("kw", [{"depth": 0.0}, {"depth": -0.4}, {"dt": 0.0}, {"gain": -1.0},
                                {"depth": math.nan}, {"damping": -1.0}])
def test_bad_numbers_raise(scene: Scenario, kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        classic_servo(scene, **kw)


@pytest.mark.parametrize("name", ["damping", "posture_weight", "posture_gain", "position_margin"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -0.1])
def test_non_finite_or_negative_weights_and_margin_raise_naming_them(
        scene: Scenario, name: str, value: float) -> None:
    """A NaN margin made every bound NaN and the command NaN (reported "ok"); a negative one
    let the arm past its limits; a NaN weight failed every QP: each is refused at once."""
    with pytest.raises(ValueError, match=name):
        classic_servo(scene, **{name: value})


@pytest.mark.parametrize(("kw", "error", "name"), [
    ({"damping": "abc"}, TypeError, "damping"),
    ({"velocity_scale": 0.0}, ValueError, "velocity_scale"),
    ({"velocity_scale": -1.0}, ValueError, "velocity_scale"),
    ({"velocity_scale": 1.5}, ValueError, "velocity_scale"),
    ({"velocity_scale": math.nan}, ValueError, "velocity_scale"),
    ({"observe_frames": "x"}, TypeError, "observe_frames"),
    ({"observe_frames": 0}, ValueError, "observe_frames"),
    ({"observe_frames": 2.5}, TypeError, "observe_frames"),
    ({"move_frames": -3}, ValueError, "move_frames"),
    ({"min_markers": 5}, ValueError, "min_markers"),
    ({"min_markers": 0}, ValueError, "min_markers"),
])
def test_bad_options_raise_naming_them(scene: Scenario, kw: dict[str, object], error: type,
                                       name: str) -> None:
    with pytest.raises(error, match=name):
        classic_servo(scene, **kw)


def test_a_law_must_be_a_name_or_an_error_law(scene: Scenario) -> None:
    with pytest.raises(TypeError, match="law must be a law name or an ErrorLaw"):
        VisualServo(scene.arm, scene.camera, scene.desired_pixels, law=["classic"])  # type: ignore[arg-type]


def test_options_with_a_built_law_raise_instead_of_being_dropped(scene: Scenario) -> None:
    """Options meant for the law's constructor cannot reach a law already built: they used
    to be ignored without a word."""
    with pytest.raises(TypeError, match=r"law options \(grid\) .*\(PhaseLaw\)"):
        VisualServo(scene.arm, scene.camera, scene.desired_pixels, law=armservo.laws.PhaseLaw(),
                    grid=5)
    with pytest.raises(TypeError, match="min_markers"):
        armservo.make_law(armservo.laws.ClassicLaw(), min_markers=4)


@pytest.mark.parametrize("law", ["classic", "phase"])
def test_a_misspelt_keyword_is_named_as_the_servos_not_an_internal_class(scene: Scenario,
                                                                          law: str) -> None:
    """Unknown keywords go on to the law: they used to be reported by ``TraceEstimator`` or
    ``ClassicLaw``'s constructor, which the caller never called."""
    with pytest.raises(TypeError, match=r"VisualServo got unexpected keyword arguments "
                                        r"\['max_camera_sped'\]: .* the " + law + " law"):
        VisualServo(scene.arm, scene.camera, scene.desired_pixels, law=law, max_camera_sped=1.0)
    with pytest.raises(TypeError, match=r"unknown option 'gird' of the phase law; its options: "
                                        r"carry, .*, grid, "):
        armservo.make_law("phase", gird=3)
    assert {"grid", "window_revolutions"} <= armservo.laws.law_option_names("phase")
    assert armservo.laws.law_option_names("classic") == {"min_markers", "interaction"}


@pytest.mark.parametrize("pixel", [(-1.0, 200.0), (300.0, -0.5), (640.0, 200.0), (300.0, 480.0),
                                   (2300.0, 2200.0)])
def test_desired_pixels_outside_the_image_raise(scene: Scenario, pixel: tuple[float, float]) -> None:
    """They used to be accepted: far outside, every frame's pixels near them were thrown out
    as absurd and the servo held for ever; just outside, it servoed the markers out of view."""
    desired = scene.desired_pixels.copy()
    desired[1] = pixel
    with pytest.raises(ValueError, match=r"desired_pixels of markers \[1\] lie outside the "
                                         r"640x480 px image"):
        VisualServo(scene.arm, scene.camera, desired, law="classic")


@pytest.mark.parametrize("dt", [1e-9, 5e-4, 1.5, 100.0])
def test_a_frame_period_outside_1hz_to_1khz_raises(scene: Scenario, dt: float) -> None:
    """1 ns used to ask for a 900 GiB trace buffer (MemoryError), 100 s for no frame observed
    per stop-and-go cycle."""
    with pytest.raises(ValueError, match=r"dt must lie in \[0.001, 1\] s"):
        VisualServo(scene.arm, scene.camera, scene.desired_pixels, dt=dt)
    VisualServo(scene.arm, scene.camera, scene.desired_pixels, dt=1e-3, law="classic")


@pytest.mark.parametrize(("law", "kw", "error"), [
    ("phase", {"grid": 0}, ValueError), ("phase", {"grid": -3}, ValueError),
    ("phase", {"grid": 7.5}, TypeError), ("phase", {"min_markers": 5}, ValueError),
    ("on_ellipse", {"min_markers": 5}, ValueError)])
def test_trace_law_options_out_of_range_raise_at_construction(
        scene: Scenario, law: str, kw: dict[str, object], error: type) -> None:
    """``grid=0`` used to be accepted and to raise ZeroDivisionError at the first fit, 144
    ticks in; ``min_markers`` over the marker count held the arm forever."""
    with pytest.raises(error, match=next(iter(kw))):
        VisualServo(scene.arm, scene.camera, scene.desired_pixels, law=law, **kw)


# --------------------------------------------------------------------------------------------------
# run-time behaviour on bad data
# --------------------------------------------------------------------------------------------------
def drive(servo: VisualServo, sc: Scenario, ticks: int) -> tuple[float, FloatArray]:
    """Run a few good frames from the start posture; returns (next t, q)."""
    world = sc.world()
    q, t = sc.q_start.copy(), 0.0
    for _ in range(ticks):
        out = servo.step(t, q, world.observe(t, q))
        assert out.status is ServoStatus.OK
        q = sc.arm.integrate(q, out.qdot, servo.dt)
        t += servo.dt
    return t, q


def assert_admissible(servo: VisualServo, prev: FloatArray, qdot: FloatArray) -> None:
    """Finite, within the velocity limits and a·dt of the previous command."""
    arm, dt = servo.arm, servo.dt
    assert np.all(np.isfinite(qdot))
    assert np.all(np.abs(qdot) <= arm.v_max + 1e-12)
    assert np.all(np.abs(qdot - prev) <= arm.a_max * dt + 1e-12)


def test_all_markers_lost_holds_and_decelerates_to_rest(scene: Scenario) -> None:
    servo = classic_servo(scene)
    arm, dt = scene.arm, servo.dt
    t, q = drive(servo, scene, 15)
    prev = servo.last_command
    assert np.max(np.abs(prev)) > 0.05  # really moving
    expected_ticks = int(np.max(np.ceil(np.abs(prev) / (arm.a_max * dt)))) + 1
    lost = np.full((servo.k, 2), np.nan)
    tick = 0
    while tick < 200:
        tick += 1
        out = servo.step(t, q, lost)
        assert out.status is ServoStatus.HOLD
        assert out.law_status is LawStatus.TOO_FEW_MARKERS
        assert out.n_visible == 0 and out.error.size == 0
        assert math.isnan(out.image_error_px)
        assert_admissible(servo, prev, out.qdot)
        # decelerating: never faster, never reversing
        assert np.all(np.abs(out.qdot) <= np.abs(prev))
        assert np.all(out.qdot * prev >= 0)
        # as hard as the acceleration limit allows
        np.testing.assert_allclose(np.abs(out.qdot),
                                   np.maximum(np.abs(prev) - arm.a_max * dt, 0.0), atol=1e-12)
        prev = out.qdot
        q = arm.integrate(q, out.qdot, dt)
        t += dt
        if not np.any(out.qdot):
            break
    assert not np.any(prev), "did not come to rest"
    assert tick <= expected_ticks
    assert arm.within_limits(q)


def test_fewer_than_three_markers_hold_and_three_servo(scene: Scenario) -> None:
    servo = classic_servo(scene)
    px = scene.world().observe(0.0, scene.q_start)
    two = px.copy()
    two[[0, 3]] = np.nan
    out = servo.step(0.0, scene.q_start, two)
    assert out.status is ServoStatus.HOLD and out.law_status is LawStatus.TOO_FEW_MARKERS
    assert out.n_visible == 2
    three = px.copy()
    three[1] = np.nan
    out = servo.step(servo.dt, scene.q_start, three)
    assert out.status is ServoStatus.OK and out.n_visible == 3
    assert out.error.shape == (6,) and np.any(out.qdot)


@pytest.mark.parametrize(
    "rows",
    [
        {0: (np.inf, 100.0)},
        {1: (-np.inf, np.inf)},
        {2: (1e12, 200.0)},
        {3: (100.0, -1e300)},
        {0: (np.nan, 5.0), 1: (1e308, 1e308)},
        {0: (np.inf, 1.0), 1: (1e9, 1.0), 2: (np.nan, np.inf), 3: (-1e30, 0.0)},
    ],
)
def test_infinite_or_absurd_pixels_are_unseen_markers(scene: Scenario,
                                                      rows: dict[int, tuple[float, float]]) -> None:
    servo = classic_servo(scene)
    px = scene.world().observe(0.0, scene.q_start)
    for i, value in rows.items():
        px[i] = value
    b = servo.bounds(scene.q_start)
    out = servo.step(0.0, scene.q_start, px)
    assert out.n_visible == servo.k - len(rows)
    assert np.all(np.isfinite(out.qdot))
    assert np.all((b.lb <= out.qdot) & (out.qdot <= b.ub))
    if servo.k - len(rows) >= 3:
        assert out.status is ServoStatus.OK
        assert np.isfinite(out.image_error_px)
        assert np.all(np.isfinite(out.error)) and out.error.shape == (2 * (servo.k - len(rows)),)
    else:
        assert out.status is ServoStatus.HOLD


def test_bad_timestamps(scene: Scenario) -> None:
    servo = classic_servo(scene)
    t, q = drive(servo, scene, 10)
    px = scene.world().observe(t, q)
    out = servo.step(t, q, px)
    assert out.status is ServoStatus.OK
    good_t = t
    prev = out.qdot
    for bad_t in (good_t - 0.5, good_t, good_t - 1e-12, math.nan, math.inf, -math.inf):
        out = servo.step(bad_t, q, px)
        assert out.status is ServoStatus.BAD_TIMESTAMP, bad_t
        assert_admissible(servo, prev, out.qdot)
        assert np.all(np.abs(out.qdot) <= np.abs(prev))  # decelerating, frame ignored
        prev = out.qdot
    # the next real frame is accepted again
    out = servo.step(good_t + servo.dt, q, px)
    assert out.status is ServoStatus.OK
    assert_admissible(servo, prev, out.qdot)
    with pytest.raises(TypeError):
        servo.step("soon", q, px)  # type: ignore[arg-type]


def test_reset_forgets_the_previous_timestamp_and_command(scene: Scenario) -> None:
    servo = classic_servo(scene)
    drive(servo, scene, 5)
    assert np.any(servo.last_command)
    servo.reset()
    assert not np.any(servo.last_command)
    out = servo.step(0.0, scene.q_start, scene.world().observe(0.0, scene.q_start))
    assert out.status is ServoStatus.OK


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_joints(scene: Scenario, bad: float) -> None:
    servo = classic_servo(scene)
    px = scene.world().observe(0.0, scene.q_start)
    q_bad = scene.q_start.copy()
    q_bad[2] = bad
    # before any good frame: no posture known, the arm is at rest and stays so
    out = servo.step(0.0, q_bad, px)
    assert out.status is ServoStatus.BAD_JOINTS
    assert np.all(np.isfinite(out.qdot)) and not np.any(out.qdot)
    assert np.all(np.isfinite(out.camera_twist))
    # after good frames: decelerate from the last good posture
    t, q = drive(servo, scene, 10)
    assert servo.step(t, q, scene.world().observe(t, q)).status is ServoStatus.OK
    prev = servo.last_command
    b = servo.bounds(q)  # at the last good posture
    out = servo.step(t + servo.dt, q_bad, px)
    assert out.status is ServoStatus.BAD_JOINTS
    assert_admissible(servo, prev, out.qdot)
    assert np.all((b.lb <= out.qdot) & (out.qdot <= b.ub))
    np.testing.assert_array_equal(out.qdot, b.rest_command())
    assert np.all(np.abs(out.qdot) <= np.abs(prev))
    assert np.all(np.isfinite(out.camera_twist))


# --------------------------------------------------------------------------------------------------
# fuzzing: random pixels, random postures
# --------------------------------------------------------------------------------------------------
coordinate = st.one_of(
    st.floats(-50.0, 700.0),                            # in or near the image
    st.floats(allow_nan=False, allow_infinity=False),   # anything finite, incl. huge
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e12, 2000.0]),
)
pixel_frames = st.lists(
    st.tuples(st.lists(st.tuples(coordinate, coordinate), min_size=4, max_size=4),
              st.integers(0, 2**32 - 1), st.booleans()),
    min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(frames=pixel_frames)
def test_random_pixels_never_raise_and_commands_stay_admissible(
        arm: Arm, camera: Camera,
        frames: list[tuple[list[tuple[float, float]], int, bool]]) -> None:
    desired = np.array([[260.0, 180.0], [380.0, 180.0], [380.0, 300.0], [260.0, 300.0]])
    servo = VisualServo(arm, camera, desired, depth=0.4, law="classic")
    span = arm.q_max - arm.q_min
    q = arm.q_home.copy()
    t = 0.0
    for pixels, seed, jump in frames:
        rng = np.random.default_rng(seed)
        if jump:  # anywhere inside the limits
            q = rng.uniform(arm.q_min, arm.q_max)
        else:  # follow the last command, then clip into the limits
            q = np.clip(q + servo.last_command * servo.dt + rng.normal(0, 0.01, arm.nq) * span,
                        arm.q_min, arm.q_max)
        prev = servo.last_command
        b = servo.bounds(q)
        out = servo.step(t, q, np.array(pixels))
        assert out.qdot.shape == (arm.nv,)
        assert np.all(np.isfinite(out.qdot))
        assert np.all((b.lb <= out.qdot) & (out.qdot <= b.ub))
        assert_admissible(servo, prev, out.qdot)
        assert out.status in (ServoStatus.OK, ServoStatus.HOLD, ServoStatus.QP_FAILED)
        assert np.all(np.isfinite(out.camera_twist))
        assert 0 <= out.n_visible <= 4
        t += servo.dt


@pytest.mark.parametrize(("rows", "rank"), [(8, 5), (8, 7), (6, 6), (3, 2), (0, 0)])
def test_posture_nullspace_is_an_orthonormal_basis_of_the_task_null_space(
        scene: Scenario, rows: int, rank: int) -> None:
    rng = np.random.default_rng(rows + rank)
    n = scene.arm.nv
    J = rng.normal(size=(rows, rank)) @ rng.normal(size=(rank, n)) * 10.0 ** rng.uniform(-3, 3)
    N = nullspace(J)
    assert N.shape == (n - rank, n)
    np.testing.assert_allclose(N @ N.T, np.eye(n - rank), atol=1e-10)
    if rows and rank < n:
        assert np.max(np.abs(J @ N.T)) < 1e-9 * np.max(np.abs(J))
