"""The benchmark's work floor (mrhil/rig/bench_rt.work_lateness_ns) on a fake clock: a period
whose work ends after the period is late, one whose wake came whole periods late skips to the
current period with each period slept through counted late (as the plant does). Also the
benchmark's goals and its frame recorder."""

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


def realtime(misses, skipped, floor_late, floor_half, work_late, steps=10000):
    return {"lockstep": {"latency_us": {"p99": 100.0}},
            "realtime_thread": {
                "steps": steps, "deadline_misses": misses, "skipped_periods": skipped,
                "lost_periods": misses + skipped, "latency_us": {"p99": 250.0},
                "sleep_floor_same_run": {"late_periods": floor_late, "periods": 10000,
                                         "late_half_periods": floor_half},
                "work_floor_same_run": {"late_periods": work_late, "periods": 5000}}}


def test_the_goals_compare_rates_per_period_with_each_floor():
    from mrhil.rig.bench_loop import goals
    g = goals(realtime(misses=12, skipped=24, floor_late=16, floor_half=35, work_late=4))
    assert g["lost_periods_within_sleep_floor"] is False         # 36 > 16 of 10000
    assert g["lost_periods_within_work_floor"] is False          # 0.0036 > 4 / 5000
    assert g["misses_within_sleep_floor"] is True                # 12 <= 16
    assert g["skipped_within_sleep_floor"] is False              # 24 > 16
    assert g["zero_deadline_misses_1khz"] is False
    assert g["p99_latency_under_300us_thread"] is True
    g = goals(realtime(misses=0, skipped=5, floor_late=5, floor_half=5, work_late=3))
    assert g["lost_periods_within_sleep_floor"] and g["lost_periods_within_work_floor"]
    # a work floor of 5000 periods: by its rate, not its count (5 lost of 10000 > 3 late, but
    # 0.0005 <= 3 / 5000), and a rate above it fails
    assert goals(realtime(0, 5, 9, 9, 3))["lost_periods_within_work_floor"] is True
    assert goals(realtime(0, 7, 9, 9, 3))["lost_periods_within_work_floor"] is False


def test_without_the_real_time_run_its_goals_are_none():
    from mrhil.rig.bench_loop import goals
    g = goals({"lockstep": {"latency_us": {"p99": 350.0}}})
    assert g["p99_latency_under_300us_lockstep"] is False
    assert {k for k, v in g.items() if v is None} == set(g) - {"p99_latency_under_300us_lockstep"}


def test_the_recorder_keeps_every_frame_in_order_in_its_arrays_and_past_them():
    """The benchmark's frame recorder: the first ``capacity`` frames in arrays touched before
    the run (no allocation in the loop), the rest in a list; ``rows`` gives them all back."""
    from types import SimpleNamespace

    from mrhil.rig.bench_loop import Recorder
    frames = [SimpleNamespace(timestamp=1000.0 + i * 1e-3, arbitration_id=0x100 + i % 3,
                              is_rx=bool(i % 2), data=bytearray(range(i % 9 * 7 % 64)))
              for i in range(12)]
    want = [(m.timestamp, m.arbitration_id, m.is_rx, bytes(m.data)) for m in frames]
    for capacity in (0, 5, 12, 50):
        rec = Recorder(capacity)
        for m in frames:
            rec.on_message_received(m)
        assert rec.rows == want
        assert rec.n == min(capacity, 12) and len(rec.more) == 12 - rec.n


def test_the_concurrent_floor_runs_beside_the_block_and_matches_losses_to_its_stalls():
    """bench_floor: the bare sleep loop as its own process during the block (0.3 s here), its
    periods and late wakes read back after; a loss counts as the machine's when it came during
    one of the floor's stalls or within two periods after it."""
    import time

    from mrhil.rig.bench_floor import concurrent_floor, with_floor_stall
    from mrhil.service.config import load_hil
    from tests.conftest import CONFIGS
    hil = load_hil(CONFIGS / "hil_full.yaml")
    with concurrent_floor(hil, 0.3) as during:
        time.sleep(0.1)
    assert "refused" not in during
    assert during["periods"] == 300
    assert 0 <= during["late_periods"] <= during["late_half_periods"] <= 300
    assert len(during["stalls_ns"]) == during["late_half_periods"]
    p = 1_000_000
    stalls = [(10 * p, 12 * p), (50 * p, 51 * p)]
    assert with_floor_stall([9 * p, 11 * p, 14 * p, 14 * p + 1, 30 * p, 53 * p], stalls, p) == 4
    assert with_floor_stall([], stalls, p) == 0 and with_floor_stall([5 * p], [], p) == 0
