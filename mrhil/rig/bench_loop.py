"""Benchmark of the CAN loop over python-can's virtual bus; prints JSON (times in microseconds).

    mrhil bench loop [--duration 60] [--lockstep-duration 5] [--strategy fsmc]

Three measurements, one corner at the 1 kHz control rate (configs/hil_virtual.yaml):

* ``lockstep``: plant and controller in one thread (the `mrhil hil --clock lockstep` loop);
* ``realtime_thread``: the controller service in a thread on the wall clock (``serve()``), the
  plant in the main thread with a 1 ms period for ``--duration`` seconds (default 60): deadline
  misses (a command that answers frame k arrives after period k ended), ``skipped_periods``
  (periods the plant thread itself was held up past, so sent no frame) and latency;
  ``os_wakeup_late_us``: a bare 1 ms sleep loop's lateness just before, the machine's own jitter;
  ``sleep_floor_same_run``: the bare sleep loop on the plant thread's footing for half the
  duration just before and just after (the issue's floor); ``sleep_floor_concurrent``: the
  same bare loop as its own process *during* the loop, each lost period matched to its stalls
  (mrhil/rig/bench_floor.py); ``work_floor_same_run``: the same
  loop with the loop's own work per period (a 1 s lockstep run's time per step, as calibrated
  arithmetic) after each wake, a quarter of the duration before and after: the periods in
  which the machine did not give a loop that much CPU in time;
* ``service_1khz`` (mrhil/rig/bench_rt.py): the service alone at 1 kHz for 1 and 4 corners with
  the Python and the C engine: CPU share of a core, handler time, latency, deadline misses, and
  in the same run the floors (a bare python-can echo, a bare 1 ms sleep loop);
* ``profile``: the parts of one loop step timed alone (encode, virtual bus send/receive, E2E
  receive, controller step, the service's whole ``handle``, a thread hand-off), to say where the
  time goes.

Latency is "sensor to command on the bus": the virtual bus stamps every frame with the wall
clock when it is sent; ``latency_us`` = time the command answering sensor frame k was sent minus
the time frame k was sent (what a bus analyser would show), paired by the command's echo
counter. ``plant_roundtrip_us`` adds the plant's receive and decode (PlantSim's own figure).
``controller_step_us`` is the controller's step alone (estimator, strategy, inverse).
"""

from __future__ import annotations

import gc
import os
import platform
import time
from contextlib import contextmanager

import numpy as np

from mrhil.rig.bench_floor import concurrent_floor, with_floor_stall
from mrhil.rig.bench_rt import burn_steps, sleep_lateness_ns, work_lateness_ns
from mrhil.rig.loop import run_loop
from mrhil.service import realtime as srt
from mrhil.service.config import make_codec
from mrhil.service.stats import summarise as pct
from mrhil.service.stats import touched_zeros
from mrhil.sim.campaign import Scenario
from mrhil.wire.codec import Decoded
from mrhil.wire.crc import p02_counter
from mrhil.wire.messages import CurrentCommand, SensorFrame


class Recorder:
    """A CanPort log writer that keeps (timestamp, id, is_rx, data) of every frame (``rows``).

    The first ``capacity`` frames go into arrays allocated and touched before the run, so
    recording allocates nothing in the loop: a list of tuples takes new memory every period,
    and on the rig's VM the page faults of that memory stalled the plant's thread by
    0.5-5 ms and cost it periods (docs/ASSUMPTIONS.md, "Page faults in the loop"). Frames
    past ``capacity`` go to a list."""
    STRIDE = 64                      # bytes kept per frame: a CAN FD frame's payload

    def __init__(self, capacity: int = 0):
        self.capacity = capacity
        self.n = 0
        self.ts = touched_zeros(capacity)
        self.ids = touched_zeros(capacity, np.int64)
        self.rx = touched_zeros(capacity, np.bool_)
        self.size = touched_zeros(capacity, np.int64)
        self.data = touched_zeros(capacity * self.STRIDE, np.uint8)
        self.mem = memoryview(self.data)
        self.more: list[tuple] = []

    def on_message_received(self, msg) -> None:
        i = self.n
        if i < self.capacity:
            d = msg.data
            self.ts[i] = msg.timestamp
            self.ids[i] = msg.arbitration_id
            self.rx[i] = msg.is_rx
            self.size[i] = len(d)
            o = i * self.STRIDE
            self.mem[o:o + len(d)] = d
            self.n = i + 1
        else:
            self.more.append((msg.timestamp, msg.arbitration_id, msg.is_rx, bytes(msg.data)))

    @property
    def rows(self) -> list[tuple]:
        s, raw = self.STRIDE, self.data.tobytes()
        return [(float(self.ts[i]), int(self.ids[i]), bool(self.rx[i]),
                 raw[i * s:i * s + int(self.size[i])]) for i in range(self.n)] + self.more

    def stop(self) -> None:
        pass


class GcWatch:
    """Garbage-collector pauses while active."""

    def __init__(self):
        self.pauses_us: list[float] = []
        self._t = 0.0

    def __call__(self, phase, info) -> None:
        if phase == "start":
            self._t = time.perf_counter()
        else:
            self.pauses_us.append((time.perf_counter() - self._t) * 1e6)

    def __enter__(self):
        gc.callbacks.append(self)
        return self

    def __exit__(self, *exc):
        gc.callbacks.remove(self)


def bus_latency_us(rows, codec) -> tuple[list[float], int]:
    """Command send time - sensor frame send time, paired by the echo counter (plant's view:
    its sensor frames are Tx, the commands Rx)."""
    sensor_id = codec.frame_id(SensorFrame, 0)
    cmd_id = codec.frame_id(CurrentCommand, 0)
    pending: dict[int, float] = {}
    lat = []
    unanswered = 0
    for ts, cid, is_rx, data in rows:
        if not is_rx and cid == sensor_id:
            counter = p02_counter(data)
            if counter in pending:
                unanswered += 1
            pending[counter] = ts
        elif is_rx and cid == cmd_id:
            d = codec.decode(cid, data)
            # the first command sent after frame k that echoes its counter (commands queued
            # before the plant started, e.g. the start-up fail-safe, are older: skipped)
            if isinstance(d, Decoded) and d.message.echo_counter in pending \
                    and ts >= pending[d.message.echo_counter]:
                lat.append((ts - pending.pop(d.message.echo_counter)) * 1e6)
    return lat, unanswered + len(pending)


def _timed_run(hil, strategy, duration_s, clock):
    """One loop run with the plant's frames recorded and the GC watched; -> (run, rows, gc, s)."""
    sc = Scenario(strategy=strategy, road_kind="random", seed=1, duration_s=duration_s)
    periods = round(duration_s / hil.system.control.period_s)
    # each period a sensor frame and a command per corner; status frames and margin besides
    rec = Recorder(periods * (2 * len(hil.plant.corners) + 1) + 10_000)
    gcw = GcWatch()
    wall: list[float] = []

    @contextmanager
    def timed(_pid):
        t0 = time.perf_counter()
        with gcw:
            yield
        wall.append(time.perf_counter() - t0)

    run = run_loop(hil, sc, clock=clock, plant_writer=rec, around=timed)
    return run, bus_latency_us(rec.rows, make_codec(hil.can)), gcw, wall[0]


def run_lockstep(hil, strategy, duration_s) -> dict:
    run, (lat, unanswered), gcw, wall = _timed_run(hil, strategy, duration_s, "lockstep")
    plant, st = run.plant, run.controller
    return {"steps": plant.n_steps, "wall_s": round(wall, 3),
            "steps_per_s": round(plant.n_steps / wall),
            "latency_us": pct(lat), "plant_roundtrip_us": pct(plant.latency_us),
            "controller_step_us": st["step_us"], "unanswered": unanswered,
            "lockstep_timeouts": plant.lockstep_timeouts,
            "gc_pauses_us": pct(gcw.pauses_us)}


def os_jitter(seconds: float = 3.0) -> dict:
    """How late a bare 1 ms sleep-then-spin loop wakes on this machine (no CAN, no Python work)."""
    late = []
    t0 = time.perf_counter()
    for k in range(int(seconds * 1000)):
        t_k = t0 + k * 0.001
        while True:
            rest = t_k - time.perf_counter()
            if rest <= 0:
                break
            if rest > 0.0003:
                time.sleep(rest - 0.0002)
        late.append((time.perf_counter() - t_k) * 1e6)
    a = np.asarray(late)
    return {**pct(a), "over_1ms": int((a > 1000).sum())}


@contextmanager
def plant_footing(hil):
    """Within the block, this thread on the plant thread's footing: SCHED_FIFO at
    ``plant.realtime_priority`` and ``plant.realtime_cpu`` where granted; released after."""
    cpu = hil.plant.realtime_cpu
    g = srt.setup(priority=hil.plant.realtime_priority, lock_memory=False,
                 cpus=None if cpu is None else [cpu])
    try:
        yield
    finally:
        srt.release(g)


def rate(n: int, of: int) -> float:
    """``n`` per period of ``of`` periods."""
    return n / max(of, 1)


def sleep_floor(hil, seconds: float) -> dict:
    """The bare sleep loop on the plant thread's footing: absolute 1-period deadlines by
    clock_nanosleep, SCHED_FIFO at ``plant.realtime_priority`` and ``plant.realtime_cpu``
    where granted; ``late_periods``: periods it woke a whole period late or more;
    ``late_half_periods``: half a period or more (the plant's own skip threshold)."""
    period_ns = round(hil.system.control.period_s * 1e9)
    with plant_footing(hil):
        late = sleep_lateness_ns(seconds, hil.system.control.period_s)
    return {"periods": len(late), "late_periods": int((late >= period_ns).sum()),
            "late_half_periods": int((late >= period_ns // 2).sum()),
            "late_us": pct(late / 1e3)}


def work_floor(hil, seconds: float, steps: int) -> dict:
    """:func:`sleep_floor` with ``burn(steps)`` of work after each wake
    (``bench_rt.work_lateness_ns``); ``late_periods``: periods whose work was not done by the
    period's end."""
    with plant_footing(hil):
        late = work_lateness_ns(seconds, hil.system.control.period_s, steps)
    return {"periods": len(late), "late_periods": int((late >= 0).sum())}


def miss_causes(plant, period_s: float) -> dict:
    """Each missed period to one cause, in this order: ``plant_sent_late`` (the plant sent
    the frames a quarter period or more after t_k: its own wake-up or work), ``held_up`` (its
    wait for the answers came back 0.3 ms or more after the deadline: this process, or the
    thread holding the GIL, did not run), else ``not_answered`` (the plant on time, the
    answers not on the bus by the deadline)."""
    out = {"plant_sent_late": 0, "held_up": 0, "not_answered": 0}
    for _k, _n, sent_late_ns, back_late_ns, _at in plant.misses:
        if sent_late_ns >= period_s * 1e9 / 4:
            out["plant_sent_late"] += 1
        elif back_late_ns >= 300_000:
            out["held_up"] += 1
        else:
            out["not_answered"] += 1
    return out


def cpu_per_period(run, periods: int, lockstep_step_us: float) -> dict:
    """CPU time per period of the plant thread (``PlantSim.realtime_cpu_s``) and of the
    controller thread (its ``realtime_stop`` event), against the lockstep loop's wall time per
    step (both halves of the same work in one thread)."""
    stop = [e for e in run.events if e.get("event") == "realtime_stop"]
    plant_us = 1e6 * (run.plant.realtime_cpu_s or 0.0) / max(periods, 1)
    ctl_us = 1e6 * stop[-1]["cpu_s"] / max(stop[-1]["ticks"], 1) if stop else None
    both = None if ctl_us is None else plant_us + ctl_us
    return {"plant": round(plant_us, 1), "controller": None if ctl_us is None else
            round(ctl_us, 1), "both": None if both is None else round(both, 1),
            "lockstep_step_wall": round(lockstep_step_us, 1),
            "ratio_to_lockstep": None if both is None else round(both / lockstep_step_us, 2)}


def concurrent_summary(during: dict, plant, period_ns: int) -> dict:
    """``sleep_floor_concurrent``: the floor process's figures over the loop's run and how many
    of the loop's lost periods came with one of its stalls (``bench_floor.with_floor_stall``)."""
    if "stalls_ns" not in during:
        return {"refused": during.get("refused", "no floor")}
    losses = [m[4] for m in plant.misses] + [s[4] for s in plant.skips for _ in range(s[1])]
    return {"periods": during["periods"], "late_periods": during["late_periods"],
            "late_half_periods": during["late_half_periods"],
            "lost_with_floor_stall": with_floor_stall(losses, during["stalls_ns"], period_ns)}


def run_realtime(hil, strategy, duration_s) -> dict:
    """The real-time loop, with the bare sleep loop for half its duration just before and
    just after it (the same run's floor, on the plant thread's footing)."""
    jitter = os_jitter()
    ls = run_lockstep(hil, strategy, 1.0)
    work_us = 1e6 * ls["wall_s"] / max(ls["steps"], 1)      # the loop's work per period
    steps = burn_steps(work_us)
    work = [work_floor(hil, duration_s / 4, steps)]
    floor = [sleep_floor(hil, duration_s / 2)]
    with concurrent_floor(hil, duration_s + 1.0) as during:
        run, (lat, unanswered), gcw, wall = _timed_run(hil, strategy, duration_s, "realtime")
    floor.append(sleep_floor(hil, duration_s / 2))
    work.append(work_floor(hil, duration_s / 4, steps))
    work_late = sum(w["late_periods"] for w in work)
    work_n = sum(w["periods"] for w in work)
    plant, st = run.plant, run.controller
    lat_a = np.asarray(lat)
    floor_late = sum(f["late_periods"] for f in floor)
    floor_n = sum(f["periods"] for f in floor)
    lost = plant.deadline_misses + plant.skipped_periods
    period_ns = round(hil.system.control.period_s * 1e9)
    counted = plant.n_steps - plant.run_in_periods
    return {"duration_s": duration_s, "steps": plant.n_steps, "periods_counted": counted,
            "wall_s": round(wall, 3),
            "os_wakeup_late_us": jitter,
            "sleep_floor_same_run": {"before": floor[0], "after": floor[1],
                                     "late_periods": floor_late, "periods": floor_n,
                                     "late_half_periods": sum(f["late_half_periods"]
                                                              for f in floor)},
            "sleep_floor_concurrent": concurrent_summary(during, run.plant, period_ns),
            "work_floor_same_run": {"work_us": round(work_us, 1), "burn_steps": steps,
                                    "before": work[0], "after": work[1],
                                    "late_periods": work_late, "periods": work_n},
            "lost_periods": lost,
            "lost_ratio_to_floor": round(rate(lost, counted) / rate(floor_late, floor_n), 2)
            if floor_late else None,
            "lost_ratio_to_work_floor": round(rate(lost, counted) / rate(work_late, work_n),
                                              2) if work_late else None,
            "cpu_us_per_period": cpu_per_period(run, plant.n_steps, work_us),
            "deadline_misses": plant.deadline_misses,
            "miss_causes": miss_causes(plant, hil.system.control.period_s),
            "guard_early": {c: g.get("early", 0) for c, g in st.get("guards", {}).items()},
            "skipped_periods": plant.skipped_periods,
            # the wakes that skipped periods (a whole period late or more), ms, the longest 20
            "skipped_wakes_late_ms": sorted(round(w / 1e6, 2) for _k, _n, w, _l, _at in plant.skips)[-20:],
            "run_in_lost": plant.run_in_lost,
            "rephased_periods": len(plant.shifts),
            "schedule_shift_ms": round(plant.schedule_shift_ns / 1e6, 3),
            "late_commands_over_1ms": int((lat_a > 1000.0).sum()),
            "latency_us": pct(lat), "plant_roundtrip_us": pct(plant.latency_us),
            "controller_step_us": st["step_us"],
            "controller_reported_latency_us": st["latency_us"],
            "unanswered": unanswered, "gc_pauses_us": pct(gcw.pauses_us),
            "e2e_at_controller": st["e2e"]}


def goals(res: dict) -> dict:
    """The benchmark's goals from its document (``realtime_thread`` missing: those None)."""
    rt = res.get("realtime_thread")
    floor = rt and rt["sleep_floor_same_run"]
    work = rt and rt["work_floor_same_run"]
    counted = rt and rt.get("periods_counted", rt["steps"])
    return {
        "p99_latency_under_300us_lockstep": res["lockstep"]["latency_us"]["p99"] < 300,
        "p99_latency_under_300us_thread": None if rt is None else rt["latency_us"]["p99"] < 300,
        "zero_deadline_misses_1khz": None if rt is None else rt["deadline_misses"] == 0,
        # issue 15: no more periods lost (missed or skipped) than the bare sleep loop's late
        # periods in the same run, per period (the run-in apart: ``periods_counted``)
        "lost_periods_within_sleep_floor": None if rt is None else
        rate(rt["lost_periods"], counted) <= rate(floor["late_periods"], floor["periods"]),
        # the same comparison with the floor that ran during the loop (bench_floor.py)
        "lost_periods_within_concurrent_floor": None if rt is None or
        "late_periods" not in rt.get("sleep_floor_concurrent", {}) else
        rate(rt["lost_periods"], counted) <= rate(rt["sleep_floor_concurrent"]["late_periods"],
                                                  rt["sleep_floor_concurrent"]["periods"]),
        # not the goal, what explains it: the same floor with the loop's own work per
        # period (the lockstep loop's time per step) after each wake
        "lost_periods_within_work_floor": None if rt is None else
        rate(rt["lost_periods"], counted) <= rate(work["late_periods"], work["periods"]),
        # the two parts of the lost periods, each against the floor's periods late by a whole
        # period: deadline misses (the controller's answers), skipped periods (the plant's
        # own wakes a whole period late, the floor's threshold)
        "misses_within_sleep_floor": None if rt is None else
        rate(rt["deadline_misses"], counted) <= rate(floor["late_periods"], floor["periods"]),
        "skipped_within_sleep_floor": None if rt is None else
        rate(rt["skipped_periods"], counted) <= rate(floor["late_periods"], floor["periods"]),
    }


def run_bench_loop(hil, config: str, strategy: str = "fsmc", duration_s: float = 60.0,
                   lockstep_duration_s: float = 5.0, profile_n: int = 5000,
                   skip_realtime: bool = False, service_duration_s: float = 10.0) -> dict:
    """The benchmark's JSON document (see the module docstring)."""
    import can
    res: dict = {"tool": "bench_loop", "config": config, "strategy": strategy,
                 "corners": len(hil.controller.corners),
                 "control_rate_hz": round(1.0 / hil.system.control.period_s),
                 "python": platform.python_version(), "python_can": can.__version__,
                 "cpus": os.cpu_count(),
                 "load_average_before": [round(v, 2) for v in os.getloadavg()]}
    res["lockstep"] = run_lockstep(hil, strategy, lockstep_duration_s)
    if not skip_realtime:
        res["realtime_thread"] = run_realtime(hil, strategy, duration_s)
    from mrhil.rig.bench_profile import note, profile_parts
    res["profile"] = profile_parts(hil, strategy, profile_n)
    if not skip_realtime:
        from mrhil.rig.bench_rt import run_all  # 1 and 4 corners, python and c, the floors
        res["service_1khz"] = run_all(hil, service_duration_s)
    res["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    res["goals"] = goals(res)
    res["note"] = note(res)
    return res
