"""AdaptiveGain: known answers, input checks, and the far start it is for (closed loop)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from armservo import AdaptiveGain, VisualServo
from armservo.scenario import make_scenario
from armservo.target import grid_target


def test_known_answers() -> None:
    g = AdaptiveGain(at_zero=2.0, at_infinity=0.5, slope_at_zero=30.0)
    assert g(np.zeros(8)) == 2.0 and g([]) == 2.0
    assert g([1e3]) == pytest.approx(0.5, abs=1e-12)
    # λ(x) = 0.5 + 1.5 exp(-20 x), of the largest |component|
    assert g([0.01, -0.05, 0.02]) == pytest.approx(0.5 + 1.5 * math.exp(-1.0))
    assert g([0.05, math.nan]) == g([0.05])  # non-finite components are ignored
    assert AdaptiveGain(1.0, 1.0, 5.0)([0.3]) == 1.0  # λ₀ = λ∞: constant


def test_slope_at_zero_by_finite_differences() -> None:
    g = AdaptiveGain(at_zero=1.5, at_infinity=0.3, slope_at_zero=27.0)
    h = 1e-7
    assert (g([h]) - g([0.0])) / h == pytest.approx(-27.0, rel=1e-5)


@given(st.floats(0.0, 10.0), st.floats(0.0, 10.0))
def test_decreasing_and_between_its_limits(a: float, b: float) -> None:
    g = AdaptiveGain()
    lo, hi = sorted((a, b))
    assert g.at_infinity <= g([hi]) <= g([lo]) <= g.at_zero


@pytest.mark.parametrize(("kw", "name"), [
    ({"at_zero": 0.0}, "at_zero"), ({"at_infinity": -1.0}, "at_infinity"),
    ({"slope_at_zero": math.inf}, "slope_at_zero"), ({"at_zero": math.nan}, "at_zero"),
    ({"at_zero": 1.0, "at_infinity": 2.0}, "must not exceed"), ({"at_zero": "1.5"}, "at_zero"),
])
def test_bad_parameters_raise_naming_them(kw: dict[str, Any], name: str) -> None:
    with pytest.raises(ValueError, match=name):
        AdaptiveGain(**kw)


def test_numpy_numbers_are_numbers_and_booleans_are_not() -> None:
    g = AdaptiveGain(at_zero=np.int64(2), at_infinity=np.float32(0.5))
    assert g([0.0]) == 2.0
    with pytest.raises(ValueError, match="at_zero"):
        AdaptiveGain(at_zero=True)


def _classic_from_the_far_ur5_start(gain: float | AdaptiveGain,
                                    max_camera_speed: float | None = None) -> tuple[int, float]:
    """(markers seen, image error [px]) after 30 s of the classic law on a still target, from
    the UR5's seed-1 far start (25 cm and 27° off, next to a wrist singularity), without the
    servo's camera speed limit unless given."""
    sc = make_scenario("ur5", target=grid_target(4), rate=0.0, standoff=0.4, seed=1,
                       offset_m=(0.15, 0.25), offset_deg=(20, 45))
    servo: VisualServo = sc.servo(law="classic", gain=gain, max_camera_speed=max_camera_speed)
    world = sc.world(noise_px=0.5, seed=0)
    q = sc.q_start.copy()
    out = None
    for i in range(900):
        t = i * servo.dt
        out = servo.step(t, q, world.observe(t, q))
        q = sc.arm.integrate(q, out.qdot, servo.dt)
    assert out is not None
    return out.n_visible, out.image_error_px


def test_adaptive_gain_survives_the_far_start_the_constant_one_does_not() -> None:
    seen, _ = _classic_from_the_far_ur5_start(1.5)
    assert seen == 0  # the constant gain's first moves (up to 1 m/s) lost every marker
    seen, err = _classic_from_the_far_ur5_start(AdaptiveGain())
    assert seen == 4 and err < 1.0
    # the servo's default camera speed limit (0.3 m/s) saves the constant gain too
    seen, err = _classic_from_the_far_ur5_start(1.5, max_camera_speed=0.3)
    assert seen == 4 and err < 1.0


def test_servo_rejects_a_bad_gain() -> None:
    sc = make_scenario("panda", target=grid_target(4), rate=0.0, standoff=0.4, seed=1)
    with pytest.raises(ValueError, match="gain"):
        sc.servo(gain=-1.0)
