"""Where along a patrol the delivered rate fell short (paper section 5, Fig. 2).

Computed from the same columns of the run log as :mod:`commsnav.core.metrics` (time, the task
robot's position, the delivered rate), with the same warm-up and left Riemann sum, so the
split adds up to the flow's ``time_below``.
"""

from __future__ import annotations

import numpy as np

from commsnav.core.arrays import FloatArray
from commsnav.core.metrics import RATE_TOLERANCE


def time_below_near(
    t: FloatArray, rate: FloatArray, a_min: float, warmup: float, xy: FloatArray,
    points: FloatArray, names: tuple[str, ...] | list[str],
) -> dict[str, float]:
    """Seconds below a_min, split by the named point nearest to the task robot.

    The same samples and left Riemann sum as ``metrics.flow_statistics`` (so the values add up
    to its ``time_below``); each interval is attributed to the point of ``points`` (P, 2)
    nearest to the robot's position ``xy`` (M, 2) at its start. Repeated names (a patrol
    location visited twice per lap) are one entry. Names with no time below are left out.
    """
    t = np.asarray(t, dtype=np.float64)
    keep = t >= warmup
    t, r = t[keep], np.asarray(rate, dtype=np.float64)[keep]
    pos = np.asarray(xy, dtype=np.float64).reshape(-1, 2)[keep]
    out: dict[str, float] = {}
    if len(t) < 2:
        return out
    below = r[:-1] < a_min - RATE_TOLERANCE  # as flow_statistics: within rounding meets a_min
    dt = np.diff(t)[below]
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    nearest = np.argmin(np.linalg.norm(pos[:-1][below][:, None] - pts[None], axis=2), axis=1)
    for k, d in zip(nearest.tolist(), dt.tolist(), strict=True):
        out[names[k]] = out.get(names[k], 0.0) + float(d)
    return out


def below_summary(seconds: dict[str, float], fraction_below: float) -> str:
    """``"below a_min 3.1% of the time: 70% near A, 30% near E"`` (largest share first)."""
    total = sum(seconds.values())
    if total <= 0.0 or not np.isfinite(fraction_below):
        return "never below a_min" if np.isfinite(fraction_below) else "no rate samples"
    parts = [f"{100.0 * s / total:.0f}% near {name}"
             for name, s in sorted(seconds.items(), key=lambda kv: -kv[1])]
    pct = 100.0 * fraction_below
    share = f"{pct:.1f}%" if pct >= 0.1 else f"{pct:.2g}%"  # a few tenths of a second show
    return f"below a_min {share} of the time: {', '.join(parts)}"
