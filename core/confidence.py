"""95% confidence intervals for a sweep's outcomes: Wilson for proportions, Student's t for means.

Wilson's score interval for k successes in n trials (Wilson 1927) stays inside [0, 1] and
keeps its coverage near 0 and 1 and for small n, where the normal ("Wald") interval fails;
a sweep's success rates sit exactly there. Means (time below a_min, delivered rates) get the
t interval mean ± t_{n-1, 0.975} s / sqrt(n), with s the sample standard deviation (n - 1);
it needs n >= 2, and its lower end is cut at the quantity's floor (0 for seconds and rates).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from scipy.stats import norm, t

LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A value with its confidence interval.

    Attributes:
        value: the proportion or mean (NaN without data).
        low: the interval's lower end (NaN when it cannot be computed).
        high: its upper end.
        n: how many trials it rests on.
    """

    value: float
    low: float
    high: float
    n: int


def wilson(successes: int, n: int, level: float = LEVEL) -> Estimate:
    """The proportion successes / n with Wilson's score interval.

    (p + z^2 / 2n ± z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n), z the normal quantile.
    """
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    if not 0 <= successes <= n:
        raise ValueError(f"successes {successes} not in [0, {n}]")
    z = float(norm.ppf(0.5 + level / 2))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # the ends hold p exactly at 0 and 1, where rounding could leave it a hair outside
    return Estimate(p, min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half)), n)


def t_mean(values: Sequence[float], level: float = LEVEL, floor: float = -math.inf) -> Estimate:
    """The mean of the finite values with Student's t interval (NaN ends for fewer than 2).

    ``floor``: the smallest value the quantity can take (0 for seconds and rates); the
    interval's lower end is cut there (the t interval is symmetric and would go below).
    """
    vals = [float(v) for v in values if v is not None and math.isfinite(v)]
    n = len(vals)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    mean = math.fsum(vals) / n
    if n == 1:
        return Estimate(mean, math.nan, math.nan, 1)
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in vals) / (n - 1))
    half = float(t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    return Estimate(mean, max(floor, mean - half), mean + half, n)
