"""Classic point IBVS (DESIGN §4.1): ``e = s(t) - s*``. Exact for a static target; on a tumbling
one it chases the moving points and never settles (paper Fig. 2g)."""

from __future__ import annotations

import numpy as np

from armservo._validate import count
from armservo.interaction import point_interaction
from armservo.laws.base import ErrorLaw, LawInput, LawOutput, LawStatus, inactive

INTERACTIONS = ("current", "desired", "mean")


def classic_task(xy: np.ndarray, desired: np.ndarray, depth: float, interaction: str = "current"
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Error (2m,) and interaction matrix (2m, 6) of points ``xy`` (m, 2) toward ``desired``."""
    if interaction == "current":
        L = point_interaction(xy, depth)
    elif interaction == "desired":
        L = point_interaction(desired, depth)
    else:  # Malis' mean of both
        L = 0.5 * (point_interaction(xy, depth) + point_interaction(desired, depth))
    return (xy - desired).ravel(), L


class ClassicLaw(ErrorLaw):
    """Classic point IBVS over the markers visible in the current frame.

    Args:
        min_markers: fewer visible markers than this -> no task (3 points fix 6 DoF); at most
            the number of markers (ValueError at ``setup`` otherwise).
        interaction: ``"current"`` (L at s(t), Ẑ), ``"desired"`` (L at s*, Ẑ) or ``"mean"``.
    """

    name = "classic"

    def __init__(self, min_markers: int = 3, interaction: str = "current") -> None:
        if interaction not in INTERACTIONS:
            raise ValueError(f"interaction must be one of {INTERACTIONS}, got {interaction!r}")
        self.min_markers = count(min_markers, "min_markers")
        self.interaction = interaction

    def setup(self, k: int, fps: float) -> None:
        if self.min_markers > k:
            raise ValueError(f"min_markers ({self.min_markers}) exceeds the {k} markers: the law "
                             "would never have a task")

    def compute(self, inp: LawInput) -> LawOutput:
        seen = np.all(np.isfinite(inp.xy), axis=1)
        k = inp.xy.shape[0]
        if int(seen.sum()) < self.min_markers:
            return inactive(LawStatus.TOO_FEW_MARKERS, k, visible=int(seen.sum()))
        e, L = classic_task(inp.xy[seen], inp.desired[seen], inp.depth, self.interaction)
        return LawOutput(LawStatus.OK, e, L, inp.xy.copy(), inp.xy - inp.desired,
                         {"visible": int(seen.sum())})
