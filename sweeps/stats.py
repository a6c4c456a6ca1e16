"""The statistics of the reports: Student-t intervals over seeds, the paired t-test's p and
Holm's step-down adjustment over a family of comparisons."""

from __future__ import annotations

import math

import numpy as np

CONFIDENCE = 0.95


def t_interval(
    scores: list[float], confidence: float = CONFIDENCE, bounds: tuple[float, float] = (0.0, 1.0)
) -> tuple[float, float]:
    """Student-t interval of the mean over seeds, mean +- t_{n-1} * s / sqrt(n), clipped to
    `bounds` ([0, 1] for success rates; (-1, 1) for paired differences of them). NaN for one
    seed: one number has no spread to estimate."""
    from scipy.stats import t  # deferred: scipy loads only when a report is computed

    x = np.asarray(scores, dtype=np.float64)
    if len(x) < 2:
        return math.nan, math.nan
    half = float(t.ppf(0.5 + confidence / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    mean = float(x.mean())
    return max(bounds[0], mean - half), min(bounds[1], mean + half)


def paired_t_p(differences: list[float]) -> float:
    """Two-sided p of the paired t-test that the mean difference is 0 (df = n - 1). NaN for
    fewer than two pairs, and for differences with no spread (the same at every seed): the
    t statistic is then 0/0 or infinite, and a p of 0 from two equal differences (success
    rates move in steps of 0.01) would claim what two seeds cannot show."""
    from scipy.stats import t  # deferred: scipy loads only when a report is computed

    d = np.asarray(differences, dtype=np.float64)
    if len(d) < 2:
        return math.nan
    if np.ptp(d) == 0:  # no spread (std would be rounding noise, not 0): no test
        return math.nan
    stat = d.mean() / (d.std(ddof=1) / math.sqrt(len(d)))
    return float(2 * t.sf(abs(stat), len(d) - 1))


def holm(pvalues: list[float]) -> list[float]:
    """Holm's step-down adjustment of a family of p-values (NaNs stay NaN and are not in
    the family): the k-th smallest of m is scaled by m - k + 1, made monotone, capped at 1."""
    finite = sorted((p, i) for i, p in enumerate(pvalues) if not math.isnan(p))
    out = [math.nan] * len(pvalues)
    running = 0.0
    for k, (p, i) in enumerate(finite):
        running = max(running, min(1.0, (len(finite) - k) * p))
        out[i] = running
    return out
