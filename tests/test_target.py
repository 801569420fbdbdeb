"""Targets and the world simulation: spin kinematics, the satellite mock-up, visibility."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from armservo import Arm, Camera
from armservo.scenario import make_scenario
from armservo.simulation import World
from armservo.target import LAYOUTS, RigidTarget, grid_target, satellite_mockup, square_markers


def test_spin_moves_markers_on_circles_about_the_axis() -> None:
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    tgt = RigidTarget(square_markers(), placement=pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.5])),
                      axis=axis, rate=0.7, phase0=0.3)
    c = tgt.center
    P0 = tgt.markers_world(0.0)
    for t in (0.5, 2.0, 7.3):
        P = tgt.markers_world(t)
        # distance to the axis and the coordinate along it are preserved
        np.testing.assert_allclose((P - c) @ axis, (P0 - c) @ axis, atol=1e-12)
        r0 = np.linalg.norm(np.cross(P0 - c, axis), axis=1)
        np.testing.assert_allclose(np.linalg.norm(np.cross(P - c, axis), axis=1), r0, atol=1e-12)
    # one period brings every marker back
    np.testing.assert_allclose(tgt.markers_world(2 * math.pi / 0.7), P0, atol=1e-12)
    # the rotation angle between t=0 and t=1 is the rate
    R = tgt.pose(1.0).rotation @ tgt.pose(0.0).rotation.T
    assert math.isclose(np.linalg.norm(pin.log3(R)), 0.7, rel_tol=1e-9)


def test_still_target_does_not_move() -> None:
    tgt = RigidTarget(square_markers(), rate=0.0)
    np.testing.assert_array_equal(tgt.markers_world(0.0), tgt.markers_world(12.3))


@pytest.mark.parametrize(
    "kwargs",
    [dict(markers=np.zeros((0, 3))), dict(markers=np.zeros((4, 2))),
     dict(markers=np.full((4, 3), np.nan)), dict(axis=np.zeros(3)),
     dict(normals=np.zeros((4, 3))), dict(rate=math.inf)],
)
def test_bad_targets_raise(kwargs: dict) -> None:
    base = dict(markers=square_markers())
    base.update(kwargs)
    with pytest.raises(ValueError):
        RigidTarget(**base)


def test_satellite_mockup_geometry() -> None:
    sat = satellite_mockup()
    assert sat.k == 4 and len(sat.boxes) >= 3  # bus and two panels at least
    # markers on the front face, normals out of it
    assert np.allclose(sat.markers[:, 2], 0.1) and np.allclose(sat.normals, [0, 0, 1])
    for layout in LAYOUTS:
        assert satellite_mockup(layout).k == len(LAYOUTS[layout])
    with pytest.raises(ValueError, match="square"):
        satellite_mockup("nope")


def test_visibility_follows_the_face_and_the_image() -> None:
    sc = make_scenario("panda", target=satellite_mockup(), rate=0.5, axis_camera=(1, 0, 0))
    world = sc.world()
    q = sc.q_desired
    assert world.visible(0.0, q).all()
    half_turn = math.pi / 0.5
    # the marked face points away after half a turn about an axis in its plane
    assert not world.visible(half_turn, q).any()
    px = world.observe(half_turn, q)
    assert np.isnan(px).all()
    # blackouts hide everything
    w2 = sc.world(blackouts=[(0.2, 0.4)])
    assert w2.visible(0.1, q).all() and not w2.visible(0.3, q).any() and w2.visible(0.4, q).all()
    with pytest.raises(ValueError):
        sc.world(blackouts=[(3.0, 1.0)])


def test_world_noise_is_seeded_and_gaussian() -> None:
    sc = make_scenario("panda")
    a = sc.world(noise_px=0.5, seed=3).observe(0.0, sc.q_desired)
    b = sc.world(noise_px=0.5, seed=3).observe(0.0, sc.q_desired)
    np.testing.assert_array_equal(a, b)
    w = sc.world(noise_px=0.5, seed=4)
    err = np.array([w.observe(0.0, sc.q_desired) - sc.desired_pixels for _ in range(400)])
    assert abs(err.std() - 0.5) < 0.03 and abs(err.mean()) < 0.03
    with pytest.raises(ValueError):
        sc.world(noise_px=-1.0)


def test_desired_pixels_are_the_phase_zero_view() -> None:
    sc = make_scenario("ur5", target=satellite_mockup(), rate=0.5, standoff=0.35)
    w = World(sc.arm, sc.camera, sc.target)
    np.testing.assert_allclose(w.true_pixels(0.0, sc.q_desired), sc.desired_pixels)
    depth = w.markers_camera(0.0, sc.q_desired)[:, 2]
    np.testing.assert_allclose(depth, 0.35, atol=1e-9)


def test_scenario_start_offsets_are_in_range() -> None:
    arm = Arm.from_robot("panda")
    for seed in range(3):
        sc = make_scenario(arm, camera=Camera(), target=satellite_mockup(), rate=0.5, seed=seed,
                           offset_m=(0.15, 0.25), offset_deg=(20, 45))
        d, a = sc.start_offset
        assert 0.15 <= d <= 0.25 and 20 <= a <= 45
        assert sc.world().visible(0.0, sc.q_start).all()


def test_grid_target_puts_k_distinct_markers_on_the_front_face() -> None:
    for k in (3, 4, 16, 64):
        t = grid_target(k)
        assert t.k == k and t.name == f"grid{k}"
        assert np.all(t.markers[:, 2] == 0.1)  # the front face (the bus is 20 cm deep)
        assert np.all(np.abs(t.markers[:, :2]) <= 0.084)  # within the 16 cm pattern + shift
        d = np.linalg.norm(t.markers[:, None] - t.markers[None], axis=2) + np.eye(k)
        assert d.min() > 0.01  # no two markers coincide
    for bad in (0, -3, 2.5, True, "16"):
        with pytest.raises(ValueError, match="k must be an integer >= 1"):
            grid_target(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"bus_size": (0.2, 0.2)}, ValueError, "bus_size"),
    ({"bus_size": (0.2, -0.2, 0.2)}, ValueError, "bus_size must be three edges > 0"),
    ({"panel_size": (0.35, math.nan, 0.01)}, ValueError, "panel_size"),
    ({"marker_span": "a"}, TypeError, "marker_span must be a number, got the string 'a'"),
    ({"marker_span": 0.0}, ValueError, "marker_span"),
])
def test_satellite_mockup_sizes_are_checked(kwargs: dict, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        satellite_mockup(**kwargs)


@pytest.mark.parametrize(("rate", "error"), [("a", TypeError), (np.array([1.0, 2.0]), TypeError),
                                             (None, TypeError), (math.inf, ValueError)])
def test_a_spin_rate_must_be_one_finite_number(rate: object, error: type) -> None:
    with pytest.raises(error, match="rate"):
        RigidTarget(square_markers(), rate=rate)  # type: ignore[arg-type]
    assert RigidTarget(square_markers(), rate=np.float32(0.5)).rate == 0.5


@pytest.fixture(scope="module")
def ur5() -> Arm:
    return Arm.from_robot("ur5")


@pytest.mark.parametrize(("kwargs", "error", "message"), [
    ({"offset_m": (0.2,)}, ValueError, "offset_m"),
    ({"offset_m": (0.3, 0.2)}, ValueError, "offset_m must be a range"),
    ({"offset_deg": (-5.0, 10.0)}, ValueError, "offset_deg must be a range"),
    ({"markers": np.zeros((4, 2))}, ValueError, "markers"),
    ({"axis_camera": (0.0, 1.0)}, ValueError, "axis_camera"),
    ({"camera": "cam"}, TypeError, "camera must be an armservo.Camera, got str"),
    ({"target": "satellite"}, TypeError, "target must be an armservo.target.RigidTarget"),
    ({"standoff": -1.0}, ValueError, "standoff"),
    ({"max_tries": 0}, ValueError, "max_tries"),
])
def test_make_scenario_names_a_bad_argument(ur5: Arm, kwargs: dict, error: type,
                                            message: str) -> None:
    with pytest.raises(error, match=message):
        make_scenario(ur5, **kwargs)


def test_simulate_and_world_name_a_bad_duration_or_noise(ur5: Arm) -> None:
    from armservo.simulation import simulate

    sc = make_scenario(ur5, rate=0.5)
    servo, world = sc.servo(law="classic"), sc.world()
    for duration, message in ((math.nan, "duration must be finite and > 0"),
                              (0.0, "duration must be finite and > 0"),
                              (0.01, r"duration \(0.01 s\) is shorter than one frame")):
        with pytest.raises(ValueError, match=message):
            simulate(servo, world, sc.q_start, duration)
    with pytest.raises(TypeError, match="noise_px must be a number"):
        World(ur5, Camera(), sc.target, noise_px="a")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"arm must be an armservo.Arm or a robot name, got int"):
        make_scenario(3)  # type: ignore[arg-type]
