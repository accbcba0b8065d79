"""The plant's wall-clock driver (mrhil/rig/plant_clock.py): answers judged by their time on
the bus, late frames held for the next period, the GIL switch interval restored."""

import sys
import time
from types import SimpleNamespace

from mrhil.rig import plant_clock
from mrhil.rig.plant_clock import Arrivals, collect


class FakePort:
    """Frames with receive stamps (wall clock), handed out one per recv."""

    def __init__(self, frames):
        self.frames = list(frames)

    def recv(self, timeout):
        return self.frames.pop(0) if self.frames else None


def msg(corner, age_s):
    """A frame for ``corner`` that reached this host ``age_s`` ago (negative: in the future)."""
    return SimpleNamespace(corner=corner, timestamp=time.time() - age_s)


class FakePlant:
    def __init__(self, corners):
        self.corners = dict.fromkeys(corners)
        self.got = []

    def _on_frame(self, m, waiting, arrival_s):
        self.got.append((m.corner, arrival_s))
        waiting.discard(m.corner)


def test_an_answer_on_the_bus_before_the_deadline_counts_though_taken_after_it():
    """The plant's thread gets to the frames 5 ms after they came: their stamps, not the time
    it read them, decide; both are before the deadline (3 ms ago): on time."""
    port = FakePort([msg(0, 0.006), msg(1, 0.005)])
    plant, waiting = FakePlant((0, 1)), {0, 1}
    deadline = time.perf_counter() - 0.003
    collect(plant, Arrivals(port), waiting, deadline, block=False)
    assert waiting == set() and [c for c, _ in plant.got] == [0, 1]
    assert all(a <= deadline for _, a in plant.got)


def test_a_frame_stamped_after_the_deadline_is_held_for_the_next_period():
    """Corner 1's answer came 1 ms after the deadline: not taken (a miss), held, and handed out
    first in the next period (its order kept); a stamp in the future or over 1 s old is the
    receive time."""
    port = FakePort([msg(0, 0.004), msg(1, 0.001), msg(0, 0.0005)])
    arr = Arrivals(port)
    plant, waiting = FakePlant((0, 1)), {0, 1}
    collect(plant, arr, waiting, time.perf_counter() - 0.002, block=False)
    assert waiting == {1} and [c for c, _ in plant.got] == [0]
    assert arr.held is not None and arr.held[0].corner == 1
    waiting = {0, 1}
    collect(plant, arr, waiting, time.perf_counter(), block=False)
    assert waiting == set() and [c for c, _ in plant.got] == [0, 1, 0]
    # arrivals never go back; untrusted stamps are the receive time
    arrivals = [a for _, a in plant.got]
    assert arrivals == sorted(arrivals)
    for bad in (msg(0, -5.0), msg(0, 3.0), SimpleNamespace(corner=0, timestamp=0.0)):
        t = time.perf_counter()
        assert Arrivals(FakePort([])).arrival_s(bad) >= t


def test_a_blocking_collect_waits_until_the_deadline_and_no_longer():
    port = FakePort([])
    t0 = time.perf_counter()
    waiting = {0}
    collect(FakePlant((0,)), Arrivals(port), waiting, t0 + 0.02, block=True)
    assert waiting == {0} and time.perf_counter() - t0 >= 0.02


def test_switch_interval_is_set_in_the_block_and_restored():
    old = sys.getswitchinterval()
    with plant_clock.switch_interval(1e-4):
        assert abs(sys.getswitchinterval() - 1e-4) < 1e-9
    assert sys.getswitchinterval() == old
    with plant_clock.switch_interval(None):
        assert sys.getswitchinterval() == old
