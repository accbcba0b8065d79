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
  duration just before and just after (the issue's floor); ``work_floor_same_run``: the same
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
import queue
import threading
import time
from contextlib import contextmanager

import numpy as np

from mrhil.rig.bench_rt import burn_steps, sleep_lateness_ns, work_lateness_ns
from mrhil.rig.loop import run_loop
from mrhil.service import realtime as srt
from mrhil.service.bus import CanPort, open_virtual_bus, private_channel
from mrhil.service.config import make_codec
from mrhil.service.core import ControllerService
from mrhil.service.stats import summarise as pct
from mrhil.sim.campaign import Scenario
from mrhil.wire.codec import Decoded
from mrhil.wire.crc import p02_counter
from mrhil.wire.e2e import Receiver, Sender
from mrhil.wire.messages import ControllerMode, CurrentCommand, SensorFrame


class Recorder:
    """A CanPort log writer that keeps (timestamp, id, is_rx, data) in memory."""

    def __init__(self):
        self.rows: list[tuple] = []

    def on_message_received(self, msg) -> None:
        self.rows.append((msg.timestamp, msg.arbitration_id, msg.is_rx, bytes(msg.data)))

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
    rec = Recorder()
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
    for _k, _n, sent_late_ns, back_late_ns in plant.misses:
        if sent_late_ns >= period_s * 1e9 / 4:
            out["plant_sent_late"] += 1
        elif back_late_ns >= 300_000:
            out["held_up"] += 1
        else:
            out["not_answered"] += 1
    return out


def run_realtime(hil, strategy, duration_s) -> dict:
    """The real-time loop, with the bare sleep loop for half its duration just before and
    just after it (the same run's floor, on the plant thread's footing)."""
    jitter = os_jitter()
    ls = run_lockstep(hil, strategy, 1.0)
    work_us = 1e6 * ls["wall_s"] / max(ls["steps"], 1)      # the loop's work per period
    steps = burn_steps(work_us)
    work = [work_floor(hil, duration_s / 4, steps)]
    floor = [sleep_floor(hil, duration_s / 2)]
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
    return {"duration_s": duration_s, "steps": plant.n_steps, "wall_s": round(wall, 3),
            "os_wakeup_late_us": jitter,
            "sleep_floor_same_run": {"before": floor[0], "after": floor[1],
                                     "late_periods": floor_late, "periods": floor_n,
                                     "late_half_periods": sum(f["late_half_periods"]
                                                              for f in floor)},
            "work_floor_same_run": {"work_us": round(work_us, 1), "burn_steps": steps,
                                    "before": work[0], "after": work[1],
                                    "late_periods": work_late, "periods": work_n},
            "lost_periods": lost,
            "lost_ratio_to_floor": round(rate(lost, plant.n_steps) / rate(floor_late, floor_n), 2)
            if floor_late else None,
            "lost_ratio_to_work_floor": round(rate(lost, plant.n_steps) / rate(work_late, work_n),
                                              2) if work_late else None,
            "deadline_misses": plant.deadline_misses,
            "miss_causes": miss_causes(plant, hil.system.control.period_s),
            "guard_early": {c: g.get("early", 0) for c, g in st.get("guards", {}).items()},
            "skipped_periods": plant.skipped_periods,
            "late_commands_over_1ms": int((lat_a > 1000.0).sum()),
            "latency_us": pct(lat), "plant_roundtrip_us": pct(plant.latency_us),
            "controller_step_us": st["step_us"],
            "controller_reported_latency_us": st["latency_us"],
            "unanswered": unanswered, "gc_pauses_us": pct(gcw.pauses_us),
            "e2e_at_controller": st["e2e"]}


def _time(fn, n):
    out = np.empty(n)
    for i in range(n):
        t = time.perf_counter_ns()
        fn(i)
        out[i] = (time.perf_counter_ns() - t) / 1e3
    return pct(out)


def profile_parts(hil, strategy, n) -> dict:
    """The parts of one step, each timed alone (microseconds)."""
    codec = make_codec(hil.can)
    sender = Sender(codec)
    frames = [sender.encode(SensorFrame(0, 0.1 * np.sin(i / 50), 1.0 * np.cos(i / 30),
                                        0.001 * np.sin(i / 70), 0.5)) for i in range(n)]
    out = {}
    s2 = Sender(codec)
    out["sensor_encode"] = _time(lambda i: s2.encode(SensorFrame(0, 0.1, 1.0, 0.001, 0.5)), n)
    cmd = CurrentCommand(0, 0.5, ControllerMode.FSMC, 3)
    out["command_encode"] = _time(lambda i: s2.encode(cmd), n)
    rx = Receiver(codec, hil.can.e2e, control_period_s=hil.system.control.period_s,
                  names=[codec.spec_for(SensorFrame, 0).name])
    out["e2e_receive_decode"] = _time(lambda i: rx.feed(frames[i].can_id, frames[i].data,
                                                        i * 0.001), n)
    ch = private_channel("prof")
    pa, pb = CanPort(open_virtual_bus(ch)), CanPort(open_virtual_bus(ch))
    out["python_can_message_build"] = _time(lambda i: pa.to_message(frames[i]), n)
    out["virtual_bus_send"] = _time(lambda i: pa.send(frames[i]), n)
    out["virtual_bus_recv"] = _time(lambda i: pb.recv(0.0), n)
    svc = ControllerService(hil, codec=codec, strategy=strategy)
    # the service's whole handle (decode, E2E, plausibility, controller step, limits, encode)
    out["service_handle"] = _time(lambda i: svc.handle(frames[i].can_id, frames[i].data,
                                                       i * 0.001), n)
    out["controller_step_inside_handle"] = svc.step_us.summary()
    out["service_tick"] = _time(lambda i: svc.tick(n * 0.001 + i * 0.001), n)
    pa.close()
    pb.close()
    # a thread hand-off: the time from put() in one thread to get() returning in another
    q1: queue.Queue = queue.Queue()
    q2: queue.Queue = queue.Queue()
    hand = []

    def echo():
        while True:
            item = q1.get()
            if item is None:
                return
            q2.put(time.perf_counter())

    th = threading.Thread(target=echo, daemon=True)
    th.start()
    for _ in range(min(n, 2000)):
        t = time.perf_counter()
        q1.put(t)
        t_back = q2.get()
        hand.append((t_back - t) * 1e6)
        time.sleep(0.0002)
    q1.put(None)
    th.join(2)
    out["thread_handoff"] = pct(hand)
    return out


def note(res: dict) -> str:
    p = res.get("profile", {})
    if not p:
        return ""
    get = lambda k: p[k]["p50"]  # noqa: E731
    one_way_bus = get("virtual_bus_send") + get("virtual_bus_recv")
    return (f"per step (p50): sensor encode {get('sensor_encode')} us, virtual bus send+recv "
            f"{one_way_bus:.1f} us per frame (python-can deep-copies every message and passes it "
            f"through a queue.Queue), the service's handle {get('service_handle')} us of which "
            f"the controller step is {p['controller_step_inside_handle']['p50']} us and E2E "
            f"receive+decode {get('e2e_receive_decode')} us; command encode "
            f"{get('command_encode')} us. With the controller in a thread each frame also costs "
            f"a thread hand-off ({p['thread_handoff']['p50']} us p50, "
            f"{p['thread_handoff']['p99']} us p99: GIL and scheduler); the tail (p99, max) is "
            f"scheduling on a shared 2-core machine and garbage collection "
            f"(pauses p50 {res['lockstep']['gc_pauses_us']['p50']} us, max "
            f"{res['lockstep']['gc_pauses_us']['max']} us).")


def goals(res: dict) -> dict:
    """The benchmark's goals from its document (``realtime_thread`` missing: those None)."""
    rt = res.get("realtime_thread")
    floor = rt and rt["sleep_floor_same_run"]
    work = rt and rt["work_floor_same_run"]
    return {
        "p99_latency_under_300us_lockstep": res["lockstep"]["latency_us"]["p99"] < 300,
        "p99_latency_under_300us_thread": None if rt is None else rt["latency_us"]["p99"] < 300,
        "zero_deadline_misses_1khz": None if rt is None else rt["deadline_misses"] == 0,
        # issue 15: no more periods lost (missed or skipped) than the bare sleep loop's late
        # periods in the same run, per period
        "lost_periods_within_sleep_floor": None if rt is None else
        rate(rt["lost_periods"], rt["steps"]) <= rate(floor["late_periods"], floor["periods"]),
        # not the goal, what explains it: the same floor with the loop's own work per
        # period (the lockstep loop's time per step) after each wake
        "lost_periods_within_work_floor": None if rt is None else
        rate(rt["lost_periods"], rt["steps"]) <= rate(work["late_periods"], work["periods"]),
        # the two parts of the lost periods, each against the floor at its own threshold: a
        # deadline miss against the floor's periods late by a whole period, a period the plant
        # skipped (it could send only half a period late or more) against its periods late by
        # half a period
        "misses_within_sleep_floor": None if rt is None else
        rate(rt["deadline_misses"], rt["steps"])
        <= rate(floor["late_periods"], floor["periods"]),
        "skipped_within_half_period_floor": None if rt is None else
        rate(rt["skipped_periods"], rt["steps"])
        <= rate(floor["late_half_periods"], floor["periods"]),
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
    res["profile"] = profile_parts(hil, strategy, profile_n)
    if not skip_realtime:
        from mrhil.rig.bench_rt import run_all  # 1 and 4 corners, python and c, the floors
        res["service_1khz"] = run_all(hil, service_duration_s)
    res["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    res["goals"] = goals(res)
    res["note"] = note(res)
    return res
