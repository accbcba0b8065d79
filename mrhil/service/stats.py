"""Bounded percentile windows: the one p50/p99/max helper of the package."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def summarise(values: Iterable[float] | np.ndarray, digits: int = 1) -> dict:
    """p50, p99 and max of ``values`` (rounded), and their count; None for an empty set."""
    x = np.asarray(values if isinstance(values, np.ndarray) else list(values), dtype=float)
    if x.size == 0:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    s = np.sort(x)          # one sort for both (np.percentile costs ~70 us a call here)
    return {"p50": round(sorted_percentile(s, 0.5), digits),
            "p99": round(sorted_percentile(s, 0.99), digits),
            "max": round(float(s[-1]), digits), "n": int(x.size)}


def sorted_percentile(s: np.ndarray, q: float) -> float:
    """The ``q`` quantile (0..1) of the sorted, NaN-free ``s``, as ``np.percentile``'s default
    (linear) method computes it: virtual index (n - 1) q, numpy's two-sided lerp
    (tests/test_stats.py checks them equal)."""
    pos = (s.size - 1) * q
    lo = int(np.floor(pos))
    hi = min(lo + 1, s.size - 1)
    t = pos - lo
    a, b = float(s[lo]), float(s[hi])
    d = b - a
    return b - d * (1.0 - t) if t >= 0.5 else a + d * t


class Percentiles:
    """A bounded ring of samples (microseconds) with p50/p99/max; ``n`` counts every sample."""

    def __init__(self, size: int = 20000):
        self.buf = np.zeros(size)
        self.n = 0
        self.size = size

    def add(self, value_us: float) -> None:
        self.buf[self.n % self.size] = value_us
        self.n += 1

    def summary(self) -> dict:
        k = min(self.n, self.size)
        out = summarise(self.buf[:k])
        out["n"] = self.n
        return out

    def reset(self) -> None:
        self.n = 0
