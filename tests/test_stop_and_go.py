"""Stop-and-go (the paper's Algorithm 1): how long each move lasts and what one cycle achieves.

A move holds the task of the fit made at rest. Under the linear model ``ė = -λe`` holding it for
T seconds takes the error to ``(1 - λT) e``: T = 1/λ cancels it, a longer move overshoots. The
cycle is measured with the classic law on a still target from a near start (noiseless), where
the model is nearly exact and every cycle is one observation at rest and one move.
"""

from __future__ import annotations

import numpy as np
import pytest

from armservo import Arm, VisualServo
from armservo.gain import AdaptiveGain
from armservo.scenario import Scenario, make_scenario
from armservo.simulation import SimulationLog, simulate
from armservo.sweep import AXES, OFFSETS, STANDOFF, sweep_target

pytestmark = [
    pytest.mark.filterwarnings('ignore:"polish" is deprecated:DeprecationWarning'),
    pytest.mark.filterwarnings("ignore:The default value of raise_error:PendingDeprecationWarning"),
]


def near_scenario(arm: Arm, seed: int = 0) -> Scenario:
    return make_scenario(arm, seed=seed, offset_m=(0.02, 0.04), offset_deg=(2.0, 5.0))


def moves(log: SimulationLog) -> list[tuple[int, int]]:
    """(first tick, length in ticks) of each move: each run of ``ok`` ticks."""
    st = log.status
    out, i = [], 0
    while i < len(st):
        if st[i] == "ok":
            j = i
            while j < len(st) and st[j] == "ok":
                j += 1
            out.append((i, j - i))
            i = j
        else:
            i += 1
    return out


def run(sc: Scenario, duration: float = 8.0, **kw: object) -> SimulationLog:
    servo = VisualServo(sc.arm, sc.camera, sc.desired_pixels, depth=sc.standoff, law="classic",
                        mode="stop_and_go", **kw)  # type: ignore[arg-type]
    return simulate(servo, sc.world(), sc.q_start, duration)


@pytest.mark.parametrize("gain, frames", [(1.5, 20), (3.0, 10), (0.7, 43)])
def test_a_move_lasts_one_over_the_gain_by_default(panda: Arm, gain: float, frames: int) -> None:
    log = run(near_scenario(panda), duration=12.0, gain=gain)
    lengths = [n for _, n in moves(log)]
    assert len(lengths) >= 2
    assert set(lengths[:-1]) == {frames}  # (the last one may be cut by the end of the run)
    assert "observing" in log.status


def test_observing_ticks_report_no_task_not_the_last_moves(panda: Arm) -> None:
    """After a move the servo observes at rest with no task of its own: its ticks report none
    (no error, no features, an unknown image error), not the spent move's, which they used
    to repeat until the next move."""
    log = run(near_scenario(panda), duration=12.0)
    first, n = moves(log)[0]
    after = [out for out in log.outputs[first + n:] if out.status == "observing"]
    assert len(after) > 30 and all(out.status == "observing" for out in log.outputs[first + n:
                                                                                     first + n + 5])
    for out in after:
        assert out.law_status == "not_run" and out.error.size == 0
        assert np.isnan(out.image_error_px) and np.isnan(out.features_px).all()
        assert np.all(np.isfinite(out.qdot))


def test_an_explicit_move_length_is_kept(panda: Arm) -> None:
    log = run(near_scenario(panda), move_frames=7)
    assert {n for _, n in moves(log)[:-1]} == {7}


def test_with_an_adaptive_gain_the_move_lasts_one_over_the_gain_at_the_fit(panda: Arm) -> None:
    gain = AdaptiveGain()
    log = run(near_scenario(panda), duration=10.0, gain=gain)
    for first, n in moves(log)[:-1]:
        lam = gain(log.outputs[first].error)
        assert n == max(1, round(30.0 / lam))


@pytest.mark.parametrize("robot", ["panda", "ur5"])
@pytest.mark.parametrize("seed", [0, 2])
def test_one_cycle_cancels_most_of_the_error(robot: str, seed: int,
                                             request: pytest.FixtureRequest) -> None:
    """The default move takes the image error to ~2 % of what the fit at rest saw (measured
    1.5-2.4 %); 30 frames at λ = 1.5 (the former default) leave half of it, overshot."""
    sc = near_scenario(request.getfixturevalue(robot), seed)
    for kw, low, high in (({}, 0.0, 0.05), ({"move_frames": 30}, 0.4, 0.6)):
        log = run(sc, **kw)
        firsts = [first for first, _ in moves(log)]
        e0, e1 = log.image_error_px[firsts[0]], log.image_error_px[firsts[1]]
        assert e0 > 10.0  # a start the loop must correct
        assert low <= e1 / e0 <= high, (kw, e0, e1)
        assert np.all(np.isfinite(log.qdot))


def test_move_frames_must_be_positive(panda: Arm) -> None:
    sc = near_scenario(panda)
    with pytest.raises(ValueError, match="move_frames"):
        VisualServo(sc.arm, sc.camera, sc.desired_pixels, law="classic", mode="stop_and_go",
                    move_frames=0)


def test_each_cycle_fits_its_own_observation_uncompensated_on_one_window(panda: Arm) -> None:
    """At rest nothing is compensated, and the settled window of continuous servoing is off:
    a cycle fits the last window_revolutions of what it observed; both can be asked for."""
    sc = near_scenario(panda)
    for mode, compensate, settled in (("stop_and_go", False, 0.0), ("continuous", True, 3.0)):
        servo = VisualServo(panda, sc.camera, sc.desired_pixels, 0.4, "phase", mode=mode)
        traces = servo.law.traces  # type: ignore[attr-defined]
        assert (traces.compensate, traces.settled_window_revolutions) == (compensate, settled)
    servo = VisualServo(panda, sc.camera, sc.desired_pixels, 0.4, "phase", mode="stop_and_go",
                        settled_window_revolutions=2.0)
    assert servo.law.traces.settled_window_revolutions == 2.0  # type: ignore[attr-defined]


def test_the_traces_observe_four_seconds_per_cycle_a_law_without_them_one(panda: Arm) -> None:
    sc = near_scenario(panda)
    for law, dt, frames in (("phase", 1 / 30, 120), ("on_ellipse", 1 / 60, 240), ("classic", 1 / 30, 30)):
        servo = VisualServo(panda, sc.camera, sc.desired_pixels, 0.4, law, dt=dt, mode="stop_and_go")
        assert servo.observe_frames == frames
    with pytest.raises(ValueError, match="observe_frames"):
        VisualServo(panda, sc.camera, sc.desired_pixels, 0.4, "phase", mode="stop_and_go",
                    observe_frames=0)


def test_at_two_rad_per_s_the_cycles_fit_more_than_a_short_arc() -> None:
    """A sweep condition (Panda, spin about x at 2 rad/s, 1 px noise, near start, seed 43): the
    markers are seen a fifth of each turn, so 0.75 rev of observation (2.4 s) gives ~16 samples
    per marker on a short arc, and each move on those noisy fits took the arm 5-35 mm off, from
    the goal too (44 mm off at 30 s). Four seconds per cycle (1.3 rev) converge (9.4 s)."""
    sc = make_scenario("panda", target=sweep_target(4), rate=2.0, axis_camera=AXES["x"],
                       standoff=STANDOFF, seed=43, offset_m=OFFSETS["near"][0],
                       offset_deg=OFFSETS["near"][1])
    results = {}
    for frames in (None, 30):
        _, m = sc.run(30.0, noise_px=1.0, seed=43, law="phase", mode="stop_and_go",
                      observe_frames=frames)
        results[frames] = m
    assert results[None].convergence_time_s < 15.0 and results[None].translation_error_mm < 5.0
    assert results[30].translation_error_mm > 20.0


def test_each_cycle_observes_observe_frames_at_rest_then_moves(panda: Arm) -> None:
    """The servo hands the law frames only once the arm is at rest (the previous command all
    zero), clears the samples when a rest begins, and fits after ``observe_frames`` of them."""
    sc = near_scenario(panda)
    servo = VisualServo(sc.arm, sc.camera, sc.desired_pixels, depth=sc.standoff, law="classic",
                        mode="stop_and_go", observe_frames=12)
    calls: list[tuple[str, bool]] = []
    law = servo.law
    for name in ("observe", "compute", "clear_samples"):
        def spy(*a: object, _name: str = name, _fn: object = getattr(law, name)) -> object:
            calls.append((_name, bool(np.all(servo.last_command == 0.0))))
            return _fn(*a)  # type: ignore[operator]
        setattr(law, name, spy)
    log = simulate(servo, sc.world(), sc.q_start, 8.0)
    assert len(moves(log)) >= 3
    assert all(at_rest for _, at_rest in calls), "the law was given a frame while moving"
    cycles = "".join({"clear_samples": "c", "observe": "o", "compute": "f"}[n] for n, _ in calls)
    # every cycle: clear, 11 observed frames, the fit on the 12th (the run may end mid-cycle)
    full = cycles.split("c")[1:-1]
    assert len(full) >= 2 and set(full) == {"o" * 11 + "f"}, cycles
