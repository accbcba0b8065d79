"""Real-time scheduling for the controller process: what the Linux kernel grants, and the loop.

:func:`setup` asks for, in order, and records what was granted (nothing here is fatal: a
service without privileges still runs, and says so in its start-up log):

* timer slack 1 ns (``prctl(PR_SET_TIMERSLACK)``): the kernel's default 50 us slack is added
  to every timed wait of a normal thread;
* ``SCHED_FIFO`` at ``priority`` (needs CAP_SYS_NICE or an rtprio limit);
* ``mlockall(MCL_CURRENT | MCL_FUTURE)`` (no page faults in the loop; needs CAP_IPC_LOCK or a
  memlock limit);
* CPU affinity (``cpus``), if asked for;
* transparent huge pages off for the process (``prctl(PR_SET_THP_DISABLE)``, kept after
  :func:`release`): with THP, khugepaged collapses a process's pages into huge pages in the
  background, holding its memory map's lock while it copies, and a fault in a huge-page region
  may compact memory first; either stalls every thread of the process that touches its memory
  map (numpy asks for huge pages on arrays of 4 MiB and more). On the rig's VM 25 huge-page
  faults and 2 collapses came in one 20 s loop; none with it off.

:func:`sleep_until` waits for an ABSOLUTE deadline on CLOCK_MONOTONIC: ``clock_nanosleep``
with ``TIMER_ABSTIME`` through ctypes (Python has no binding), else ``time.sleep`` of the rest
(the closest equivalent). Absolute deadlines do not accumulate the lateness of each wake-up.

:class:`GcPolicy`: ``gc.freeze()`` after start-up (everything built so far is never scanned
again), automatic collection off while serving, a young-generation collection only in idle
time right after a tick (timed: ``gc_pauses_us``), never inside a frame's handling.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any

PR_SET_TIMERSLACK = 29
PR_SET_THP_DISABLE, PR_GET_THP_DISABLE = 41, 42
MCL_CURRENT, MCL_FUTURE = 1, 2
CLOCK_MONOTONIC, TIMER_ABSTIME = 1, 1


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _libc() -> Any:
    try:
        return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    except OSError:
        return None


_LIBC = _libc()
_NANOSLEEP = getattr(_LIBC, "clock_nanosleep", None) if _LIBC is not None else None


@dataclass
class Granted:
    """What the process asked for and got (the start-up log's ``realtime`` object)."""
    clock_nanosleep_abstime: bool = False
    timer_slack_ns: int | None = None
    sched_fifo_priority: int | None = None
    mlockall: bool = False
    cpus: list[int] | None = None
    refused: dict[str, str] = field(default_factory=dict)
    cpus_before: list[int] | None = None     # the affinity before ``cpus`` (release: back)
    thp_disabled: bool = False               # transparent huge pages off for the process

    @property
    def wire_bits(self) -> int:
        """ControllerStats.RealtimeGranted: bit 0 SCHED_FIFO, bit 1 mlockall, bit 2 CPU
        affinity set, bit 3 timer slack 1 ns (firmware_protocol/mrhil.dbc)."""
        return ((self.sched_fifo_priority is not None) | (self.mlockall << 1)
                | ((self.cpus is not None) << 2) | ((self.timer_slack_ns == 1) << 3))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def bits(self) -> int:
        """bit 0 SCHED_FIFO, bit 1 mlockall, bit 2 timer slack 1 ns, bit 3 absolute sleeps."""
        return ((self.sched_fifo_priority is not None) | (self.mlockall << 1)
                | ((self.timer_slack_ns == 1) << 2) | (self.clock_nanosleep_abstime << 3))


def setup(priority: int | None = 50, cpus: list[int] | None = None,
          lock_memory: bool = True) -> Granted:
    """Ask for the real-time settings (see the module docstring); never raises."""
    g = Granted(clock_nanosleep_abstime=_NANOSLEEP is not None)
    if _LIBC is not None:
        if _LIBC.prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(1), 0, 0, 0) == 0:
            g.timer_slack_ns = 1
        else:
            g.refused["timer_slack"] = os.strerror(ctypes.get_errno())
        if _LIBC.prctl(PR_SET_THP_DISABLE, ctypes.c_ulong(1), 0, 0, 0) == 0:
            g.thp_disabled = True
        else:
            g.refused["thp_disable"] = os.strerror(ctypes.get_errno())
    if cpus:
        try:
            before = sorted(os.sched_getaffinity(0))
            os.sched_setaffinity(0, cpus)
            g.cpus_before = before
            g.cpus = sorted(os.sched_getaffinity(0))
        except (OSError, ValueError) as exc:
            g.refused["affinity"] = str(exc)
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            g.sched_fifo_priority = priority
        except (OSError, AttributeError) as exc:
            g.refused["sched_fifo"] = str(exc)
    if lock_memory and _LIBC is not None:
        if _LIBC.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            g.mlockall = True
        else:
            g.refused["mlockall"] = os.strerror(ctypes.get_errno())
    return g


def release(g: Granted) -> None:
    """Undo what :func:`setup` got that would outlive a loop run in a thread of a bigger
    process (the rig, the tests): the scheduler class, the memory lock and the CPU affinity."""
    if g.cpus_before is not None:
        try:
            os.sched_setaffinity(0, g.cpus_before)
        except (OSError, ValueError):
            pass
    if g.sched_fifo_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    if g.mlockall and _LIBC is not None:
        _LIBC.munlockall()


def sleep_until(deadline_ns: int) -> None:
    """Sleep until ``deadline_ns`` on CLOCK_MONOTONIC (``time.monotonic_ns``), absolute."""
    if _NANOSLEEP is not None:
        ts = _Timespec(deadline_ns // 1_000_000_000, deadline_ns % 1_000_000_000)
        while _NANOSLEEP(CLOCK_MONOTONIC, TIMER_ABSTIME, ctypes.byref(ts), None) == 4:  # EINTR
            pass
        return
    rest = deadline_ns - time.monotonic_ns()
    if rest > 0:
        time.sleep(rest / 1e9)


class GcPolicy:
    """gc.freeze() at start, no automatic collection while serving, young collections only in
    idle time (:meth:`idle`, at most once per ``period_s``), their pauses kept."""

    def __init__(self, period_s: float = 0.1):
        self.period_s = period_s
        self.pauses_us: list[float] = []
        self._was_enabled = gc.isenabled()
        self._next_s = 0.0

    def start(self) -> None:
        gc.collect()
        gc.freeze()
        gc.disable()

    def idle(self, now_s: float) -> None:
        if now_s < self._next_s:
            return
        self._next_s = now_s + self.period_s
        t = time.perf_counter()
        gc.collect(0)
        self.pauses_us.append((time.perf_counter() - t) * 1e6)
        if len(self.pauses_us) > 10000:
            del self.pauses_us[:5000]

    def stop(self) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()


@dataclass(frozen=True)
class RealtimeOptions:
    """What :func:`serve_loop` asks for. ``scheduling``: SCHED_FIFO at ``priority`` and
    mlockall (None: only when serving in the main thread, i.e. as its own process; the rig's
    in-process threads do not lock the memory of the whole test process); timer slack and the
    absolute deadlines always; ``cpus``: CPU affinity (None: leave it)."""
    scheduling: bool | None = None
    priority: int = 50
    lock_memory: bool = True
    cpus: tuple[int, ...] | None = None
    gc_idle_period_s: float = 0.1


# what was granted goes out in every ControllerStats frame (ControllerStatus has 2 free bits,
# too few for the four; the two status frames are sent together) and in the start-up log
STATUS_FRAME_NOTE = ("ControllerStats.RealtimeGranted: bit 0 SCHED_FIFO, 1 mlockall, "
                     "2 CPU affinity, 3 timer slack 1 ns")


class ArrivalClock:
    """A received frame's time on the service's clock (``time.monotonic``): when it reached
    this host, from its receive time stamp (python-can's ``Message.timestamp``, wall-clock
    seconds: the kernel's on SocketCAN; no sender sets it), not when this thread got to it.

    After a stall of the service's own thread the frames that waited keep their spacing, so
    the E2E deadline check and the second-sender guard judge the sender's timing, not this
    loop's: a backlog is not a flood (FORGED_FRAME) and not a silence (SENSOR_TIMEOUT). Never
    before the last frame or tick handled (``last_s``), never after now; a stamp more than
    ``max_age_s`` old, in the future or missing gives the handling time."""

    def __init__(self, max_age_s: float = 1.0):
        self.max_age_s = max_age_s
        self.last_s = 0.0

    def arrival_s(self, stamp_s: float | None) -> float:
        """The frame's time; it becomes ``last_s``."""
        now_s = time.monotonic()
        if stamp_s:
            age_s = time.time() - stamp_s
            if 0.0 <= age_s <= self.max_age_s:
                now_s -= age_s
        self.last_s = max(now_s, self.last_s)
        return self.last_s


def serve_loop(app: Any, duration_s: float | None, opts: RealtimeOptions | None = None) -> dict:
    """The wall-clock loop of ``ControllerApp.serve``: one thread; the watchdog tick on
    absolute deadlines every control period; between ticks the thread waits on the bus (the
    receive's timeout is the time left to the next deadline), and every frame waiting is
    handled per wake-up; the frames waiting when a deadline comes are handled before its
    tick. Returns the loop's figures (also logged as ``realtime_stop``)."""
    import threading

    from mrhil.service.stats import Percentiles, summarise
    opts = opts or RealtimeOptions()
    main = threading.current_thread() is threading.main_thread()
    sched = opts.scheduling if opts.scheduling is not None else main
    g = setup(priority=opts.priority if sched else None,
              cpus=list(opts.cpus) if opts.cpus else None,
              lock_memory=opts.lock_memory and sched)
    app.log.write({"event": "realtime", **g.as_dict(), "granted_bits": g.bits,
                   "status_frame": STATUS_FRAME_NOTE, "gc": "frozen after start-up; "
                   f"young collections only in idle time, every {opts.gc_idle_period_s} s"})
    gcp = GcPolicy(opts.gc_idle_period_s)
    gcp.start()
    svc = app.service
    svc.realtime_bits = g.wire_bits      # reported in every ControllerStats frame
    period_ns = round(app.hil.system.control.period_s * 1e9)
    mono = time.monotonic_ns
    recv = app.port.recv
    on_message = app._on_message
    clock = ArrivalClock()

    def handle_waiting(msg: Any) -> None:      # ``msg`` and every frame waiting after it
        while msg is not None:
            on_message(msg, clock.arrival_s(msg.timestamp), True)
            msg = recv(0.0)
    stop = app.stop_event
    t_end = None if duration_s is None else mono() + round(duration_s * 1e9)
    next_ns = t_start = mono()
    cpu0 = time.thread_time()
    ticks = missed = 0
    late_us = Percentiles(200_000)     # the last 200 000 ticks' lateness, allocated up front
    try:
        while not stop.is_set():
            now = mono()
            if t_end is not None and now >= t_end:
                break
            if now >= next_ns:
                late_us.add((now - next_ns) / 1e3)
                # the frames that arrived before the tick first, at their receive stamps: so
                # the watchdog does not take this loop's stall for the sensors', and a frame
                # is not handled after the tick at the tick's time (the arrival clock never
                # goes back), which would make the next frame look early to the guard
                handle_waiting(recv(0.0))
                now = mono()
                now_s = now / 1e9
                clock.last_s = now_s
                app._send(svc.tick(now_s), now_s)
                if svc.events or app.log_errors_changed():
                    app._write_events()
                ticks += 1
                next_ns += period_ns
                if next_ns <= now:           # whole periods slept through: count, skip
                    n = (now - next_ns) // period_ns + 1
                    missed += n
                    next_ns += n * period_ns
                gcp.idle(now_s)
                continue
            handle_waiting(recv((next_ns - now) / 1e9))
    finally:
        cpu_s = time.thread_time() - cpu0
        wall_s = (mono() - t_start) / 1e9
        gcp.stop()
        release(g)
    res = {"event": "realtime_stop", "ticks": ticks, "missed_periods": missed,
           "cpu_s": round(cpu_s, 4), "wall_s": round(wall_s, 4), "granted": g.as_dict(),
           "tick_late_us": late_us.summary(), "gc_pauses_us": summarise(gcp.pauses_us)}
    app.log.write(res)
    return res
