"""The experiments' bootstrap intervals over seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hjspar.experiments.statistics import bootstrap_difference_interval, bootstrap_mean_interval


def test_the_mean_interval_brackets_the_mean_within_the_range_of_the_seeds() -> None:
    values = [10.0, 40.0, 95.0]
    low, high = bootstrap_mean_interval(values)
    assert min(values) <= low < np.mean(values) < high <= max(values)
    assert bootstrap_mean_interval(values) == (low, high)  # a fixed generator: reproducible
    assert bootstrap_mean_interval([7.0, 7.0, 7.0]) == (7.0, 7.0)
    assert bootstrap_mean_interval([5.0, math.nan, 5.0]) == (5.0, 5.0)  # NaN seeds are dropped
    assert all(math.isnan(x) for x in bootstrap_mean_interval([math.nan]))


def test_the_interval_covers_the_true_mean_about_as_often_as_it_says() -> None:
    rng = np.random.default_rng(3)
    covered = 0
    for k in range(200):
        low, high = bootstrap_mean_interval(rng.normal(1.0, 1.0, 30), resamples=2000, seed=k)
        covered += low <= 1.0 <= high
    assert 0.88 <= covered / 200 <= 0.99  # percentile bootstrap at n = 30: close to 95%


def test_a_difference_interval_excludes_zero_only_for_a_clear_difference() -> None:
    difference, low, high = bootstrap_difference_interval([80.0, 85.0, 90.0], [20.0, 30.0, 25.0])
    assert difference == pytest.approx(60.0) and 0 < low <= difference <= high
    difference, low, high = bootstrap_difference_interval([10.0, 60.0, 30.0], [20.0, 50.0, 35.0])
    assert low < 0 < high
    assert all(math.isnan(x) for x in bootstrap_difference_interval([1.0], []))
