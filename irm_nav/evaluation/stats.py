"""Confidence intervals and the tests of a comparison that decides.

Intervals: Wilson score intervals for rates, Student t intervals for means. Comparisons of
arms over seeds (`paired_t`), the family-wise correction of several of them (`holm`),
equivalence within a margin (`tost`), exact tests for all-or-nothing outcomes
(`fisher_exact`, `mcnemar_exact`), and the power of a paired t test (`power_of`,
`seeds_for_power`, `detectable_difference`).

Wilson rather than the normal approximation because test rates sit near 0 and 1, where
the normal interval leaves [0, 1] and collapses to a point at 0 or n successes. The t
interval covers means over episodes (hundreds: close to normal) and over seeds (a few:
the t quantile widens the interval for the small sample). Undefined figures are NaN.
"""

from __future__ import annotations

import math
from typing import NamedTuple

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


# -- comparisons of arms over seeds -----------------------------------------------------------


class Paired(NamedTuple):
    """A paired comparison over seeds: d_s = a_s - b_s."""

    n: int  # seeds both arms have a value for
    mean: float  # mean difference
    sd: float  # sample standard deviation of the differences
    ci: tuple[float, float]  # 95 % t interval of the mean difference (not clipped)
    p: float  # two-sided p of the paired t test of mean 0
    correlation: float  # Pearson correlation of a and b over the seeds (what pairing buys)


def paired_t(a, b, level: float = 0.95) -> Paired:
    """The paired t comparison of two arms' per-seed values (NaNs dropped pairwise)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    d = a - b
    n = len(d)
    if n < 2:
        return Paired(n, mean_or_nan(d), math.nan, (math.nan, math.nan), math.nan, math.nan)
    sd = float(np.std(d, ddof=1))
    mean = float(np.mean(d))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    p = 1.0 if sd == 0 and mean == 0 else 0.0 if sd == 0 else float(2 * stats.t.sf(abs(mean) / (sd / math.sqrt(n)), n - 1))
    r = float(np.corrcoef(a, b)[0, 1]) if np.std(a) > 0 and np.std(b) > 0 else math.nan
    return Paired(n, mean, sd, (mean - half, mean + half), p, r)


def holm(pvalues: dict[str, float], alpha: float = 0.05) -> dict[str, dict]:
    """Holm-Bonferroni over a family: sort p ascending, compare p_(i) with alpha / (m - i + 1),
    reject up to the first failure. Per name: the adjusted p (the smallest family-wise level at
    which it is rejected, monotone) and whether it is rejected at `alpha`."""
    names = sorted(pvalues, key=lambda k: (pvalues[k], k))
    m = len(names)
    out, running, stopped = {}, 0.0, False
    for i, name in enumerate(names):
        adjusted = min(1.0, (m - i) * pvalues[name])
        running = max(running, adjusted)
        stopped = stopped or pvalues[name] > alpha / (m - i)
        out[name] = {"p": pvalues[name], "p_holm": running, "rejected": not stopped, "threshold": alpha / (m - i)}
    return out


class Equivalence(NamedTuple):
    """TOST: two one-sided tests that the mean difference lies inside (-margin, +margin)."""

    margin: float
    p: float  # the larger of the two one-sided p values; equivalent at level alpha if p < alpha
    ci: tuple[float, float]  # the (1 - 2 alpha) t interval: inside the margins iff p < alpha


def tost(a, b, margin: float, alpha: float = 0.05) -> Equivalence:
    """Paired TOST of |mean(a - b)| < margin over the seeds (Schuirmann 1987)."""
    c = paired_t(a, b, level=1 - 2 * alpha)
    if c.n < 2 or not math.isfinite(c.sd):
        return Equivalence(margin, math.nan, (math.nan, math.nan))
    se = c.sd / math.sqrt(c.n)
    if se == 0:
        return Equivalence(margin, 0.0 if abs(c.mean) < margin else 1.0, c.ci)
    p_low = float(stats.t.sf((c.mean + margin) / se, c.n - 1))  # H0: mean <= -margin
    p_high = float(stats.t.cdf((c.mean - margin) / se, c.n - 1))  # H0: mean >= +margin
    return Equivalence(margin, max(p_low, p_high), c.ci)


def fisher_exact(successes_a: int, n_a: int, successes_b: int, n_b: int) -> float:
    """Two-sided Fisher exact p of two binomial proportions (independent arms)."""
    table = [[successes_a, n_a - successes_a], [successes_b, n_b - successes_b]]
    return float(stats.fisher_exact(table, alternative="two-sided")[1])


def mcnemar_exact(a, b) -> float:
    """Two-sided exact McNemar p of paired binary outcomes (seed s: a_s, b_s in {0, 1}):
    the binomial test of the discordant pairs; 1.0 with none."""
    a, b = np.asarray(a, bool), np.asarray(b, bool)
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    if only_a + only_b == 0:
        return 1.0
    return float(stats.binomtest(only_a, only_a + only_b, 0.5).pvalue)


def power_of(sd: float, delta: float, n: int, alpha: float = 0.05) -> float:
    """The probability that a two-sided paired t test at level alpha over `n` seeds rejects
    a zero mean when the true mean difference is `delta` and the per-seed differences have
    standard deviation `sd` (the noncentral t distribution)."""
    if n < 2 or not sd > 0:
        return math.nan
    df = n - 1
    critical = stats.t.ppf(1 - alpha / 2, df)
    noncentrality = abs(delta) / (sd / math.sqrt(n))
    upper, lower = stats.nct.sf(critical, df, noncentrality), stats.nct.cdf(-critical, df, noncentrality)
    # far in the tail scipy's noncentral t returns NaN where the probability is 1 (upper) or 0 (lower)
    return float(np.nan_to_num(upper, nan=1.0) + np.nan_to_num(lower, nan=0.0))


def seeds_for_power(sd: float, delta: float, alpha: float = 0.05, power: float = 0.8, max_seeds: int = 10_000) -> int:
    """The smallest number of seeds whose paired t test detects `delta` with `power`."""
    for n in range(2, max_seeds + 1):
        if power_of(sd, delta, n, alpha) >= power:
            return n
    raise ValueError(f"more than {max_seeds} seeds are needed to detect {delta} at sd {sd}")


def detectable_difference(sd: float, n: int, alpha: float = 0.05, power: float = 0.8) -> float:
    """The smallest mean difference a paired t test over `n` seeds detects with `power`."""
    low, high = 0.0, 100.0 * sd
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (low, mid) if power_of(sd, mid, n, alpha) >= power else (mid, high)
    return high
