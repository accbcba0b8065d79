"""The benchmark's work floor (mrhil/rig/bench_rt.work_lateness_ns) on a fake clock: a period
whose work ends after the period is late, one whose wake came whole periods late skips to the
current period with each period slept through counted late (as the plant does)."""

from __future__ import annotations

import numpy as np

from mrhil.rig import bench_rt


class FakeClock:
    """monotonic_ns that moves only when the loop sleeps (to the deadline plus that wake's
    lateness) or works (``burn(steps)``: ``steps`` ns, plus that period's extra)."""

    def __init__(self, wake_late_ns: dict[int, int], extra_work_ns: dict[int, int]):
        self.now = 0
        self.wake_late = wake_late_ns
        self.extra = extra_work_ns
        self.period_k = 0
        self.t0: int | None = None

    def monotonic_ns(self) -> int:
        return self.now

    def sleep_until(self, t: int) -> None:
        if self.t0 is None:
            self.t0 = t
        self.period_k = (t - self.t0) // 1_000_000
        self.now = max(self.now, t + self.wake_late.get(self.period_k, 0))

    def burn(self, steps: int) -> int:
        self.now += steps + self.extra.get(self.period_k, 0)
        return 0


def run(monkeypatch, wake_late, extra, work_ns=300_000, seconds=0.01):
    clock = FakeClock(wake_late, extra)
    monkeypatch.setattr(bench_rt.time, "monotonic_ns", clock.monotonic_ns)
    monkeypatch.setattr(bench_rt.rt, "sleep_until", clock.sleep_until)
    monkeypatch.setattr(bench_rt, "burn", clock.burn)
    return bench_rt.work_lateness_ns(seconds, 0.001, work_ns)


def test_work_that_fits_is_never_late(monkeypatch):
    late = run(monkeypatch, {}, {})
    assert len(late) == 10 and (late < 0).all()
    assert np.allclose(late, -700_000)             # done 0.3 ms into each 1 ms period


def test_work_overrunning_the_period_or_a_late_wake_makes_that_period_late(monkeypatch):
    # period 2: 0.8 ms more work; period 5: woken 0.75 ms late (0.75 + 0.3 > 1 ms)
    late = run(monkeypatch, {5: 750_000}, {2: 800_000})
    assert list(np.flatnonzero(late >= 0)) == [2, 5]
    assert late[2] == 100_000 and late[5] == 50_000


def test_a_wake_whole_periods_late_skips_them_each_counted_late(monkeypatch):
    late = run(monkeypatch, {3: 2_400_000}, {})      # woken in period 5
    assert list(np.flatnonzero(late >= 0)) == [3, 4]
    assert (late[5:] < 0).all()                    # period 5 on: back on schedule
