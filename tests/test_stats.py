"""The package's p50/p99/max helper (mrhil/service/stats.py) against numpy's percentile."""

import numpy as np
import pytest

from mrhil.service.stats import Percentiles, sorted_percentile, summarise


@pytest.mark.parametrize("n", [1, 2, 3, 7, 100, 101, 2048, 20000])
def test_sorted_percentile_equals_numpy(n):
    rng = np.random.default_rng(n)
    for x in (rng.exponential(30.0, n), rng.integers(0, 5, n).astype(float),
              np.round(rng.normal(20.0, 5.0, n), 1)):
        s = np.sort(x)
        for q in (0.0, 0.01, 0.25, 0.5, 0.9, 0.99, 0.999, 1.0):
            assert sorted_percentile(s, q) == np.quantile(x, q)
        # what summarise reports: np.percentile's p50 / p99, exactly
        assert sorted_percentile(s, 0.5) == np.percentile(x, 50)
        assert sorted_percentile(s, 0.99) == np.percentile(x, 99)


def test_summarise_and_the_ring():
    x = np.arange(1.0, 101.0)
    assert summarise(x) == {"p50": 50.5, "p99": 99.0, "max": 100.0, "n": 100}
    assert summarise([]) == {"p50": None, "p99": None, "max": None, "n": 0}
    ring = Percentiles(10)
    for v in range(1, 26):
        ring.add(float(v))
    # the last 10 samples (16..25), every sample counted
    assert ring.summary() == {"p50": 20.5, "p99": 24.9, "max": 25.0, "n": 25}
