"""The plant's real-time schedule (mrhil/rig/plant_clock.run) with a fake plant and injected
wake-up lateness, on 10 ms periods (wide margins for a loaded test machine): a period sent
less than a whole period late moves the schedule and loses nothing; a wake a whole period late
skips; an unanswered period is a miss; the run-in's losses are counted apart."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from mrhil.rig import plant_clock

PERIOD_S = 0.01


class AnsweringPort:
    """The controller: every frame the plant sends is answered at once (stamped now), except
    in the periods listed as silent."""

    def __init__(self):
        self.queue: list = []

    def recv(self, timeout):
        if self.queue:
            return self.queue.pop(0)
        if timeout > 0:
            time.sleep(min(timeout, 0.001))
        return None


class FakePlant:
    def __init__(self, n_steps: int, silent: set[int], stall_in_send_s: dict | None = None):
        self.stall_in_send_s = stall_in_send_s or {}
        self.dt = PERIOD_S
        self.port = AnsweringPort()
        self.n_steps = n_steps
        self.progress = None
        self.corners = {0: None, 1: None}
        self.silent = silent
        self.deadline_misses = self.skipped_periods = self.run_in_lost = 0
        self.run_in_periods = 0
        self.misses: list = []
        self.skips: list = []
        self.shifts: list = []
        self.schedule_shift_ns = 0
        self.advanced: list[int] = []
        self.sent: list[int] = []
        self._k = 0

    def prepare_sensors(self, k):
        return k

    def transmit(self, k):
        self.sent.append(k)
        time.sleep(self.stall_in_send_s.get(k, 0.0))     # held up between two corners' frames
        if k not in self.silent:
            self.port.queue += [SimpleNamespace(corner=c, timestamp=time.time())
                                for c in self.corners]

    def _on_frame(self, m, waiting, arrival_s):
        waiting.discard(m.corner)

    def advance(self, k):
        self.advanced.append(k)


def run(monkeypatch, n_steps, late_s: dict[int, float], silent=(), run_in_s=0.05, stall=None):
    """``late_s``: the i-th wake-up comes that much after its deadline (i counts the wakes)."""
    calls = []
    deadlines = []
    real_sleep = plant_clock.rt.sleep_until

    def sleep_until(t_ns):
        i = len(calls)
        calls.append(t_ns)
        deadlines.append(t_ns)
        real_sleep(t_ns + round(late_s.get(i, 0.0) * 1e9))

    monkeypatch.setattr(plant_clock.rt, "sleep_until", sleep_until)
    monkeypatch.setattr(plant_clock, "RUN_IN_S", run_in_s)
    plant = FakePlant(n_steps, set(silent), stall)
    plant_clock.run(plant)
    return plant, deadlines


def test_a_period_sent_late_but_within_the_period_moves_the_schedule_and_loses_nothing(
        monkeypatch):
    plant, deadlines = run(monkeypatch, 20, {10: 0.6 * PERIOD_S})
    assert plant.deadline_misses == 0 and plant.skipped_periods == 0
    assert plant.sent == list(range(20))                 # every period's frame went out
    assert plant.advanced == list(range(20))
    (k, wake_ns, shift_ns), = [s for s in plant.shifts if s[0] == 10]
    assert wake_ns >= 0.6 * PERIOD_S * 1e9 and shift_ns >= wake_ns
    # the later deadlines moved by the shift: a period after the late send, not before
    assert deadlines[11] - deadlines[10] == pytest.approx(PERIOD_S * 1e9 + shift_ns, abs=1e3)
    assert plant.schedule_shift_ns >= shift_ns


def test_a_plant_held_up_while_it_sends_moves_the_schedule_to_its_last_frame(monkeypatch):
    plant, deadlines = run(monkeypatch, 20, {}, stall={8: 0.6 * PERIOD_S})
    assert plant.deadline_misses == 0 and plant.skipped_periods == 0
    (k, _wake_ns, shift_ns), = [s for s in plant.shifts if s[0] == 8]
    assert shift_ns >= 0.6 * PERIOD_S * 1e9
    assert deadlines[9] - deadlines[8] == pytest.approx(PERIOD_S * 1e9 + shift_ns, abs=1e3)


def test_a_wake_a_whole_period_late_skips_the_periods_slept_through(monkeypatch):
    plant, _ = run(monkeypatch, 20, {12: 1.3 * PERIOD_S})
    assert plant.skipped_periods == 1 and plant.deadline_misses == 0
    assert 12 not in plant.sent and 13 in plant.sent
    assert plant.advanced == list(range(20))             # the physics kept real time
    assert [s[:2] for s in plant.skips] == [(12, 1)]


def test_an_unanswered_period_is_a_miss_and_the_run_ins_are_counted_apart(monkeypatch):
    # run-in 0.05 s = 5 periods: period 2 unanswered and a whole-period wake at 3 are set-up
    plant, _ = run(monkeypatch, 20, {3: 1.2 * PERIOD_S}, silent={2, 14})
    assert plant.run_in_lost == 2 and plant.run_in_periods == 5
    assert plant.deadline_misses == 1 and plant.skipped_periods == 0
    assert [m[0] for m in plant.misses] == [14]
    assert plant.advanced == list(range(20))


def test_the_rephase_threshold_sits_below_the_guards_slot_slack():
    from mrhil.service.guards import GuardConfig
    assert 0 < plant_clock.REPHASE_PERIODS < GuardConfig().slack_periods
