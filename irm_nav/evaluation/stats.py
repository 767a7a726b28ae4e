"""95 % confidence intervals: Wilson score intervals for rates, Student t intervals for means.

Wilson rather than the normal approximation because test rates sit near 0 and 1, where
the normal interval leaves [0, 1] and collapses to a point at 0 or n successes. The t
interval covers means over episodes (hundreds: close to normal) and over seeds (a few:
the t quantile widens the interval for the small sample). Undefined figures are NaN.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats

Z95 = 1.959963984540054  # the two-sided 95 % standard normal quantile


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of the rate successes / n; (NaN, NaN) when n = 0."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denominator
    # exactly 0 and 1 at the extremes, where centre -/+ half cancels up to rounding
    return 0.0 if successes == 0 else centre - half, 1.0 if successes == n else centre + half


def mean_or_nan(values) -> float:
    """Mean of the finite values; NaN when there are none."""
    x = _finite(values)
    return float(np.mean(x)) if len(x) else math.nan


def t_interval(values, level: float = 0.95, bounds: tuple[float, float] = (-math.inf, math.inf)) -> tuple[float, float]:
    """Student t interval of the mean of the finite values, clipped to `bounds` (a rate's
    [0, 1]: with few, spread values the interval would reach past them); (NaN, NaN) with
    fewer than two values."""
    x = _finite(values)
    if len(x) < 2:
        return math.nan, math.nan
    half = float(stats.t.ppf(0.5 + level / 2, len(x) - 1) * np.std(x, ddof=1) / math.sqrt(len(x)))
    mean = float(np.mean(x))
    return max(bounds[0], mean - half), min(bounds[1], mean + half)


def _finite(values) -> np.ndarray:
    x = np.asarray(values, dtype=float).ravel()
    return x[np.isfinite(x)]
