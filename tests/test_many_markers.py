"""Closed loop with 64 markers: a marker's wrong fit is distrusted, not carried (traces'
outlier rule, active with 8 or more trusted markers).

The case is the bench's UR5 goal case (`armservo bench --robots ur5 --markers 64`): far start
(15-25 cm, 20-45°), 1 rad/s, 0.5 px noise. Before the rule, two markers with 30 px traces near
the spin axis kept fits 40-1200 px off their own samples, trusted, from 5 s to 17.5 s: the view
was held only from 13.4 s, and 159 of the next 300 ticks could carry their fit (the others failed
the carried fit's innovation check).
"""

from __future__ import annotations

from armservo.bench import BenchCase, run_case


def test_the_ur5_with_64_markers_holds_the_view_early_and_carries_its_fits() -> None:
    res = run_case(BenchCase("ur5", markers=64, regime="goal"), ticks=300)
    print(f"\nur5 64 markers: view held from {res.start_s:.1f} s, {res.carried}/{res.ticks} carried, "
          f"{res.qp_failed} QP failures")
    assert res.held
    assert res.start_s < 12.0  # measured 9.8 s (13.4 s before the rule)
    assert res.ticks == 300 and res.carried >= 240  # measured 250 (159 before)
    assert res.qp_failed == 0
