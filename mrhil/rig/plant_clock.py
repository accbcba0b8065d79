"""The plant's wall-clock driver (``PlantSim.run_realtime``): one step per control period.

A period k starts on its absolute deadline t_k (``mrhil.service.realtime.sleep_until``:
clock_nanosleep, no spinning, so a controller thread in this process never waits for this
thread's GIL while it waits). At t_k the plant sends sample k's sensor frames, encoded at the
end of the period before (a sensor node sends on its timer; encoding them after waking would
put the plant's own work between t_k and the frame). Then it receives until every corner's
answer to frame k (its echo counter) is in, advances the physics k -> k+1 on each corner's
latest command (the damper node's rule) and encodes sample k+1; or the deadline t_{k+1} comes.

An answer counts if it was **on the bus before t_{k+1}**: its receive time stamp
(python-can's ``Message.timestamp``: the kernel's on SocketCAN, the send time on the virtual
bus; what a bus analyser shows), not the time this thread got to it. So at t_{k+1}, before
the next frame, the frames that waited are taken too (a thread that woke late for them still
judges them by their stamps); a corner still without an answer is a deadline miss of period k
(``deadline_misses`` counts periods), and a frame stamped after the deadline is held for the
next period, so the physics never uses a command that came late. A period the plant itself
woke a whole period late or more (the machine held it up) is skipped: the physics advances on
the last command, no frame is sent (``skipped_periods``); the bare sleep loop, the floor of
mrhil/rig/bench_loop.py, counts the same wakes as late. A period it could send in only
``REPHASE_PERIODS`` late or more, but less than a whole period, is sent late and the schedule
moves with it (``schedule_shift_ns``; so does one whose sending was held up that long): the
service's second-sender guard takes a frame more than half a period late as the sensor's new
slot, so the next frame a period after it is used, where on the old schedule it would come
"early" and go unanswered. The plant's time then runs behind the wall clock by the total shift
(milliseconds in a minute on the rig's VM). The first ``RUN_IN_S`` of a run are its run-in,
counted apart (``run_in_lost``). Each miss, skip and shift is noted (:func:`note_miss`,
:func:`note_skip`, :func:`note_shift`) for mrhil/rig/bench_loop.py.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

from mrhil.service import realtime as rt


class Arrivals:
    """Received frames with their arrival on ``time.perf_counter`` (the plant's clock), one
    frame of look-ahead: :meth:`take` returns the next frame that arrived by a deadline. The
    arrival is the service's rule (``mrhil.service.realtime.ArrivalClock``: the receive stamp
    moved onto the monotonic clock, never going back, the receive time for a stamp missing,
    in the future or over 1 s old), moved onto ``perf_counter`` (``to_perf``)."""

    def __init__(self, port):
        self.port = port
        self.held = None           # (msg, arrival_s): received, but after the last deadline
        self.clock = rt.ArrivalClock()
        self.to_perf = time.perf_counter() - time.monotonic()  # both CLOCK_MONOTONIC on Linux

    def arrival_s(self, msg) -> float:
        return self.clock.arrival_s(msg.timestamp) + self.to_perf

    def take(self, deadline_s: float, block: bool):
        """The next (msg, arrival_s) that arrived by ``deadline_s`` (``time.perf_counter``),
        else None; ``block``: wait for it until the deadline."""
        while self.held is None:
            wait_s = deadline_s - time.perf_counter() if block else 0.0
            msg = self.port.recv(max(0.0, wait_s))
            if msg is not None:
                self.held = (msg, self.arrival_s(msg))
            elif wait_s <= 0.0:
                return None
        if self.held[1] > deadline_s:
            return None
        got, self.held = self.held, None
        return got


def collect(plant, arrivals: Arrivals, waiting: set, deadline_s: float, block: bool) -> None:
    """Frames that arrived by ``deadline_s`` to the plant until ``waiting`` (the corners whose
    answer to the last frame is due) is empty; ``block``: waiting for them until then."""
    while waiting:
        got = arrivals.take(deadline_s, block)
        if got is None:
            return
        plant._on_frame(got[0], waiting, got[1])


def run(plant) -> None:
    """The driver (see the module docstring)."""
    period = round(plant.dt * 1e9)
    mono = time.monotonic_ns
    arrivals = Arrivals(plant.port)
    to_perf = arrivals.to_perf
    n_steps = plant.n_steps
    t0 = mono()
    k = 0
    shown = -100
    waiting: set | None = None      # the last frame's answers still due (None: advanced)
    prepared = None                 # sample k, encoded
    sent_late = back_late = 0
    rephase = round(REPHASE_PERIODS * period)
    run_in = plant.run_in_periods = min(round(RUN_IN_S / plant.dt), n_steps)
    counting = run_in == 0
    while k < n_steps:
        if plant.progress is not None and k - shown >= 100:
            plant.progress(k, n_steps)
            shown = k
        t_k = t0 + k * period
        rt.sleep_until(t_k)
        late = mono() - t_k
        if waiting is not None:             # frame k-1's deadline was t_k
            collect(plant, arrivals, waiting, t_k / 1e9 + to_perf, block=False)
            if waiting:
                plant.deadline_misses += 1
                note_miss(plant, k - 1, len(waiting), sent_late, back_late)
            plant.advance(k - 1)
            waiting = prepared = None
        if not counting and k >= run_in:    # the run-in's losses apart (set-up, not the loop)
            counting = True
            plant.run_in_lost = plant.deadline_misses + plant.skipped_periods
            plant.deadline_misses = plant.skipped_periods = 0
            plant.misses.clear()
            plant.skips.clear()
        if late >= period:
            # this thread was held up past whole periods (the machine, not the controller):
            # the sensor node missed those samples; the physics keeps real time on the last
            # command. Sending them now, back to back, would flood the controller and never
            # catch up.
            n = min(late // period, n_steps - k)
            note_skip(plant, k, n, late, late)
            for j in range(n):
                plant.advance(k + j)
            plant.skipped_periods += n
            k += n
            prepared = None
            continue
        plant._k = k
        plant.transmit(prepared if prepared is not None else plant.prepare_sensors(k))
        sent_late = mono() - t_k
        if sent_late >= rephase:
            # the frames went out REPHASE_PERIODS late or more (the wake, the last period's
            # work after a miss, or a hold-up between two corners' frames): the service's guard
            # takes a frame more than half a period late as the sensor's new slot
            # (service/guards.py next_slot), so the schedule moves to the last frame sent, t_k
            # and every later slot; kept, the next frame would come less than 3/4 period after
            # this one and go unused
            note_shift(plant, k, late, sent_late)
            t0 += sent_late
            t_k += sent_late
        waiting = set(plant.corners)
        collect(plant, arrivals, waiting, (t_k + period) / 1e9 + to_perf, block=True)
        back_late = mono() - t_k - period       # > 0: the wait came back after the deadline
        if not waiting:
            plant.advance(k)
            waiting = None
            prepared = plant.prepare_sensors(k + 1) if k + 1 < n_steps else None
        k += 1
    if waiting is not None:                 # the last frame, not answered in time
        rt.sleep_until(t0 + k * period)
        collect(plant, arrivals, waiting, (t0 + k * period) / 1e9 + to_perf, block=False)
        if waiting:
            plant.deadline_misses += 1
            note_miss(plant, k - 1, len(waiting), sent_late, back_late)
        plant.advance(k - 1)


MAX_MISSES_NOTED = 100_000
# a frame this many periods late moves the plant's schedule: below the guard's slack (half a
# period: a frame later than that is the sensor's new slot), less the send's own jitter
REPHASE_PERIODS = 0.4
# the first periods of a run: the controller's E2E state machines start up on the readable
# path and the interpreter's paths are cold (the first period's frames took the service
# ~1 ms); their lost periods are ``run_in_lost``, not ``deadline_misses``/``skipped_periods``
RUN_IN_S = 0.1


def note_miss(plant, k: int, unanswered: int, sent_late_ns: int, back_late_ns: int) -> None:
    """One missed period in ``plant.misses``: (period, corners unanswered, how late after t_k
    the frames were sent, how late after the deadline the wait for the answers came back, when
    it was noted on the monotonic clock; ns).
    mrhil/rig/bench_loop.py attributes them (``miss_causes``)."""
    if len(plant.misses) < MAX_MISSES_NOTED:
        plant.misses.append((k, unanswered, sent_late_ns, back_late_ns, time.monotonic_ns()))


def note_shift(plant, k: int, wake_late_ns: int, late_ns: int) -> None:
    """Period ``k`` sent late and the schedule moved by ``late_ns`` (``plant.shifts``:
    (period, how late the plant woke, the shift; ns); ``plant.schedule_shift_ns``, the
    total: how far the plant's time fell behind the wall clock)."""
    plant.schedule_shift_ns += late_ns
    if len(plant.shifts) < MAX_MISSES_NOTED:
        plant.shifts.append((k, wake_late_ns, late_ns))


def note_skip(plant, k: int, n: int, wake_late_ns: int, late_ns: int) -> None:
    """``n`` skipped periods from ``k`` in ``plant.skips``: (period, periods, how late after
    t_k the plant woke, how late it was when it decided, when it was noted; ns).
    mrhil/rig/bench_loop.py reports the wakes (``skipped_wakes_late_ms``) and matches them to
    its concurrent floor's stalls."""
    if len(plant.skips) < MAX_MISSES_NOTED:
        plant.skips.append((k, n, wake_late_ns, late_ns, time.monotonic_ns()))


@contextmanager
def switch_interval(seconds: float | None) -> Iterator[None]:
    """Within the block, Python's GIL switch interval is ``seconds`` (None: unchanged); the
    old one after. A thread that wants the GIL asks the holder to drop it after this long;
    with the default 5 ms the plant thread, woken at t_k while the controller thread works,
    would wait for all of that work before it sends."""
    old = sys.getswitchinterval()
    if seconds is not None:
        sys.setswitchinterval(seconds)
    try:
        yield
    finally:
        sys.setswitchinterval(old)
