"""Bounded percentile windows: the one p50/p99/max helper of the package."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


def summarise(values: Iterable[float] | np.ndarray, digits: int = 1) -> dict:
    """p50, p99 and max of ``values`` (rounded), and their count; None for an empty set."""
    if isinstance(values, Samples):
        values = values.values()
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


def touched_zeros(shape, dtype=float) -> np.ndarray:
    """Zeros with every page written now, for storage a real-time loop fills. ``np.zeros``
    takes fresh pages from the kernel that are mapped on their first write: in the loop that
    is a page fault per page, and on a virtual machine a fault the host may take a long time
    to serve (on the rig's VM, bursts of them stalled the loop by 0.5-5 ms:
    docs/ASSUMPTIONS.md, "Page faults in the loop")."""
    a = np.empty(shape, dtype)
    a.fill(0)
    return a


class Samples:
    """A sequence of floats appended in a loop, in an array allocated and touched up front
    (``capacity``; past it the array doubles, with a copy): appending allocates nothing, where
    a list of floats takes new memory all along. ``len``, iteration, ``np.asarray`` and
    :func:`summarise` see the samples appended so far."""

    def __init__(self, capacity: int = 1024):
        self.buf = touched_zeros(max(int(capacity), 1))
        self.n = 0

    def append(self, value: float) -> None:
        if self.n == len(self.buf):
            self.buf = np.concatenate([self.buf, touched_zeros(len(self.buf))])
        self.buf[self.n] = value
        self.n += 1

    def values(self) -> np.ndarray:
        return self.buf[:self.n]

    def __len__(self) -> int:
        return self.n

    def __iter__(self):
        return iter(self.values().tolist())

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        v = self.values()
        return v.astype(dtype) if dtype is not None else v.copy()


class Percentiles:
    """A bounded ring of samples (microseconds) with p50/p99/max; ``n`` counts every sample."""

    def __init__(self, size: int = 20000):
        self.buf = touched_zeros(size)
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
