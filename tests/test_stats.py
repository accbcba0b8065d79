"""The package's p50/p99/max helper (mrhil/service/stats.py) against numpy's percentile."""

import numpy as np
import pytest

from mrhil.service.stats import Percentiles, Samples, sorted_percentile, summarise, touched_zeros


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


def _minor_faults_writing(a: np.ndarray) -> int:
    import resource
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    a.reshape(-1)[::512] = 1.0          # one write per 4 KiB page
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


def test_touched_zeros_takes_its_pages_up_front_where_np_zeros_faults_them_in_the_loop():
    # 64 MiB: above glibc's largest dynamic mmap threshold (32 MiB), so np.zeros (calloc) gets
    # fresh pages from the kernel however warm the process's heap is; at least 32 faults
    # (one per 2 MiB huge page, where huge pages are on), 16384 with 4 KiB pages
    n = 64 << 20 >> 3
    lazy = np.zeros(n)
    assert _minor_faults_writing(lazy) >= 32       # calloc: mapped on first write
    del lazy
    ready = touched_zeros(n)
    assert ready.shape == (n,) and not ready.any()
    assert _minor_faults_writing(ready) <= 4
    assert touched_zeros((3, 4), np.int64).dtype == np.int64


def test_samples_grow_past_their_capacity_and_read_like_a_list():
    s = Samples(4)
    ref = []
    for v in np.linspace(0.0, 50.0, 11):
        s.append(float(v))
        ref.append(float(v))
    assert len(s) == 11 and list(s) == ref and bool(s)
    assert np.array_equal(np.asarray(s), ref) and np.array_equal(s.values(), ref)
    assert summarise(s) == summarise(ref)
    assert not Samples(8) and summarise(Samples(8))["n"] == 0
