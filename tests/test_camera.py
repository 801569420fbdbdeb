"""armservo.Camera: pinhole projection, pixel <-> normalised conversion, image bounds, checks.

Known answers are computed by hand from DESIGN §1: ``x = X/Z, y = Y/Z, u = fx*x + cx,
v = fy*y + cy`` (z forward, x right, y down).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from armservo import Camera

# A camera with distinct fx/fy/cx/cy, so that a swapped pair shows in the known answers.
CAM = Camera(fx=500.0, fy=400.0, cx=300.0, cy=200.0, width=640, height=480)


# --------------------------------------------------------------------------------------------------
# projection
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("point", "pixel"),
    [
        # on the optical axis: the principal point, whatever the depth
        ((0.0, 0.0, 5.0), (300.0, 200.0)),
        # x = 0.2/2 = 0.1 -> u = 500*0.1 + 300; y = -0.1/2 = -0.05 -> v = 400*(-0.05) + 200
        ((0.2, -0.1, 2.0), (350.0, 180.0)),
        # x = -2, y = 1: far outside the image, still projected
        ((-1.0, 0.5, 0.5), (-700.0, 600.0)),
        # right and down in the camera frame is right and down in the image
        ((0.05, 0.03, 0.25), (400.0, 248.0)),
    ],
)
def test_project_known_answer(point: tuple[float, float, float],
                              pixel: tuple[float, float]) -> None:
    out = CAM.project([point])
    assert out.shape == (1, 2)
    np.testing.assert_allclose(out[0], pixel, rtol=0, atol=1e-12)


def test_project_many_points_matches_intrinsic_matrix() -> None:
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-1, 1, 20), rng.uniform(-1, 1, 20), rng.uniform(0.1, 3, 20)])
    homogeneous = P @ CAM.K.T
    expected = homogeneous[:, :2] / homogeneous[:, 2:]
    np.testing.assert_allclose(CAM.project(P), expected, rtol=1e-13, atol=1e-10)
    np.testing.assert_array_equal(CAM.K, [[500, 0, 300], [0, 400, 200], [0, 0, 1]])


def test_points_behind_or_at_the_camera_are_nan_and_others_untouched() -> None:
    cam = Camera(min_depth=0.01)
    P = np.array([
        [0.1, 0.1, 1.0],     # ahead
        [0.1, 0.1, -1.0],    # behind
        [0.0, 0.0, 0.0],     # at the optical centre
        [0.1, 0.0, 0.009],   # closer than min_depth
        [0.0, 0.1, 0.01],    # exactly min_depth: imaged
        [0.3, -0.2, 2.0],    # ahead
    ])
    out = cam.project(P)
    behind = [1, 2, 3]
    assert np.all(np.isnan(out[behind]))
    ahead = [0, 4, 5]
    assert np.all(np.isfinite(out[ahead]))
    np.testing.assert_allclose(out[0], [380.0, 300.0])
    np.testing.assert_allclose(out[4], [320.0, 240.0 + 600.0 * 10.0])
    np.testing.assert_allclose(out[5], [320.0 + 90.0, 240.0 - 60.0])


def test_project_empty_input_gives_empty_output() -> None:
    assert CAM.project(np.zeros((0, 3))).shape == (0, 2)


# --------------------------------------------------------------------------------------------------
# pixel <-> normalised
# --------------------------------------------------------------------------------------------------
def test_to_normalized_known_answer() -> None:
    px = [[300.0, 200.0], [800.0, -200.0], [50.0, 300.0]]
    np.testing.assert_allclose(CAM.to_normalized(px), [[0.0, 0.0], [1.0, -1.0], [-0.5, 0.25]])
    np.testing.assert_allclose(CAM.to_pixels([[1.0, -1.0], [-0.5, 0.25]]),
                               [[800.0, -200.0], [50.0, 300.0]])


finite = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=8),
       st.floats(50, 2000), st.floats(50, 2000), st.floats(-500, 1500), st.floats(-500, 1500))
def test_pixels_normalized_round_trip(pixels: list[tuple[float, float]], fx: float, fy: float,
                                      cx: float, cy: float) -> None:
    cam = Camera(fx=fx, fy=fy, cx=cx, cy=cy)
    p = np.array(pixels)
    np.testing.assert_allclose(cam.to_pixels(cam.to_normalized(p)), p, rtol=1e-12, atol=1e-9)
    x = p / 1e3
    np.testing.assert_allclose(cam.to_normalized(cam.to_pixels(x)), x, rtol=1e-12, atol=1e-12)


def test_nan_rows_stay_nan_and_do_not_spread() -> None:
    p = np.array([[10.0, 20.0], [np.nan, np.nan], [30.0, 40.0]])
    x = CAM.to_normalized(p)
    assert np.all(np.isnan(x[1]))
    assert np.all(np.isfinite(x[[0, 2]]))
    back = CAM.to_pixels(x)
    assert np.all(np.isnan(back[1]))
    np.testing.assert_allclose(back[[0, 2]], p[[0, 2]])


def test_project_agrees_with_to_pixels_of_normalised_coordinates() -> None:
    P = np.array([[0.1, -0.2, 0.7], [-0.3, 0.05, 1.9]])
    np.testing.assert_allclose(CAM.project(P), CAM.to_pixels(P[:, :2] / P[:, 2:]), atol=1e-12)


def test_pixel_scale_is_mean_focal_length() -> None:
    assert CAM.pixel_scale == pytest.approx(450.0)


# --------------------------------------------------------------------------------------------------
# image bounds
# --------------------------------------------------------------------------------------------------
def test_in_image_borders() -> None:
    cam = Camera(width=640, height=480)
    px = np.array([
        [0.0, 0.0],              # top-left pixel corner: inside
        [639.999, 479.999],      # just inside bottom-right
        [640.0, 100.0],          # u == width: outside
        [100.0, 480.0],          # v == height: outside
        [-1e-9, 100.0],          # just left
        [100.0, -1e-9],          # just above
        [np.nan, 100.0],         # unseen
        [320.0, 240.0],          # centre
        [np.inf, 10.0],          # infinite
    ])
    expected = [True, True, False, False, False, False, False, True, False]
    np.testing.assert_array_equal(cam.in_image(px), expected)


def test_in_image_margin() -> None:
    cam = Camera(width=640, height=480)
    px = np.array([[5.0, 5.0], [4.99, 100.0], [100.0, 4.99], [634.99, 100.0], [635.0, 100.0],
                   [100.0, 474.99], [100.0, 475.0]])
    np.testing.assert_array_equal(cam.in_image(px, margin=5.0),
                                  [True, False, False, True, False, True, False])


# --------------------------------------------------------------------------------------------------
# argument checks
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs",
    [
        {"fx": 0.0}, {"fx": -600.0}, {"fy": 0.0}, {"fy": -1.0},
        {"fx": math.nan}, {"fy": math.inf}, {"cx": math.nan}, {"cy": -math.inf},
        {"fx": "600"}, {"cx": None},
        {"width": 0}, {"height": 0}, {"width": -640}, {"height": -1},
        {"width": 640.5}, {"height": 479.2}, {"width": math.nan},
        {"min_depth": 0.0}, {"min_depth": -1e-3}, {"min_depth": math.nan},
    ],
    ids=lambda kw: ",".join(f"{k}={v!r}" for k, v in kw.items()),
)
def test_bad_constructor_arguments_raise_value_error(kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        Camera(**kwargs)


def test_infinite_image_size_raises_value_error() -> None:
    with pytest.raises(ValueError):
        Camera(width=math.inf)


def test_good_constructor_arguments() -> None:
    cam = Camera(fx=1.0, fy=2.0, cx=-5.0, cy=0.0, width=1, height=1, min_depth=1e-9)
    assert cam.width == 1 and cam.fy == 2.0
    assert Camera(width=640.0, height=480.0).in_image([[639.0, 479.0]])[0]


@pytest.mark.parametrize(
    ("method", "arg", "name"),
    [
        ("project", np.zeros(3), "points_camera"),
        ("project", np.zeros((2, 2)), "points_camera"),
        ("project", np.zeros((2, 4)), "points_camera"),
        ("project", np.zeros((1, 2, 3)), "points_camera"),
        ("to_normalized", np.zeros(2), "pixels"),
        ("to_normalized", np.zeros((3, 3)), "pixels"),
        ("to_pixels", np.zeros((2, 3)), "normalized"),
        ("to_pixels", np.zeros(4), "normalized"),
        ("in_image", np.zeros((2, 1)), "pixels"),
        ("in_image", np.zeros(2), "pixels"),
    ],
)
def test_wrong_shapes_raise_value_error_naming_the_argument(method: str, arg: np.ndarray,
                                                            name: str) -> None:
    with pytest.raises(ValueError, match=name):
        getattr(CAM, method)(arg)
