"""Percentile-bootstrap intervals over seeds, for the experiments' tables.

A table entry is a mean over a handful of seeds (3 to 5): its spread says little, so each mean
gets a 95% percentile-bootstrap interval (seeds resampled with replacement), and each difference
the text claims (SPAR against SafeSAC, against SAC) an interval of the difference of means, the
two agents' seeds resampled independently (different seeds are independent runs). With n seeds
there are only C(2n - 1, n) distinct resamples, so the interval is coarse; it is still more
honest than a mean +- std, and it is reproducible (a fixed generator seed).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["bootstrap_mean_interval", "bootstrap_difference_interval"]

RESAMPLES = 10_000


def _finite(values: Sequence[float]) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64)
    return array[np.isfinite(array)]


def _resampled_means(values: np.ndarray, rng: np.random.Generator, resamples: int) -> np.ndarray:
    picks = rng.integers(0, values.size, size=(resamples, values.size))
    return values[picks].mean(axis=1)


def bootstrap_mean_interval(
    values: Sequence[float], level: float = 0.95, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[float, float]:
    """The percentile-bootstrap interval of the mean of ``values`` (NaNs dropped); (nan, nan)
    without a finite value."""
    finite = _finite(values)
    if finite.size == 0:
        return (np.nan, np.nan)
    means = _resampled_means(finite, np.random.default_rng(seed), resamples)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(means, [tail, 100 - tail])
    return float(low), float(high)


def bootstrap_difference_interval(
    a: Sequence[float], b: Sequence[float], level: float = 0.95, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[float, float, float]:
    """(mean(a) - mean(b), and its percentile-bootstrap interval), each sample resampled on its
    own; nans where either has no finite value."""
    fa, fb = _finite(a), _finite(b)
    if fa.size == 0 or fb.size == 0:
        return (np.nan, np.nan, np.nan)
    rng = np.random.default_rng(seed)
    differences = _resampled_means(fa, rng, resamples) - _resampled_means(fb, rng, resamples)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(differences, [tail, 100 - tail])
    return float(fa.mean() - fb.mean()), float(low), float(high)
