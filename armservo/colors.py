"""Marker colours shared by the viewer and the plots: marker i has one colour everywhere."""

from __future__ import annotations

RGB = tuple[float, float, float]

#: Marker colours: marker i gets ``marker_colors(k)[i]`` everywhere (target, orbit, panel).
PALETTE: tuple[RGB, ...] = (
    (0.90, 0.12, 0.12),  # red
    (0.10, 0.75, 0.20),  # green
    (0.15, 0.40, 1.00),  # blue
    (1.00, 0.62, 0.00),  # orange
    (0.70, 0.25, 0.90),  # purple
    (0.00, 0.80, 0.85),  # cyan
    (1.00, 0.40, 0.75),  # pink
    (0.85, 0.85, 0.10),  # yellow
)

def marker_colors(k: int) -> list[RGB]:
    """k distinct RGB colours in [0, 1]: the palette, then golden-ratio hues."""
    out = list(PALETTE[:k])
    for i in range(len(out), k):
        h = (0.13 + 0.618034 * i) % 1.0
        out.append(_hsv(h, 0.8, 0.95))
    return out


def _hsv(h: float, s: float, v: float) -> RGB:
    i = int(h * 6.0) % 6
    f = h * 6.0 - int(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    return [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]


__all__ = ["PALETTE", "RGB", "marker_colors"]
