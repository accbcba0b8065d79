"""The service at 1 kHz for 1 and 4 corners, Python and C engine, with its floors (one run).

Part of ``mrhil bench loop`` (``service_1khz`` in its JSON). A sender thread plays the sensor
nodes (rig/bench_player.py: the passive quarter car's accelerations and stroke, a coil current
that follows the service's commands through the coil lag, encoded at send time): every 1 ms, on
absolute deadlines, one E2E-protected sensor frame per corner on a private python-can virtual
bus; the service runs ``ControllerApp.serve`` (the real-time loop of
mrhil.service.realtime) in its own thread. Measured per run:

* ``cpu_share_of_core``: the serving thread's CPU time / wall time (``time.thread_time``);
* ``handler_us``: ``ControllerService.handle`` alone per frame (decode, E2E, plausibility,
  control step, limiter, encode);
* ``latency_us``: command on the bus minus its sensor frame on the bus (virtual bus
  timestamps, paired by corner and echo counter), p50/p99/max;
* ``deadline_misses``: commands that came after the end of their sensor frame's period, or
  never; ``tick_missed_periods``: watchdog ticks the loop slept through.

Floors, in the same run and the same thread layout: ``floor_echo`` (a bare python-can thread
that answers every frame by sending it back: no decode, no control; its thread's CPU share is
the floor of the service's), ``floor_sleep`` (a bare
1 ms loop on absolute deadlines: ``time.sleep`` of the rest, and ``clock_nanosleep`` with
timer slack 1 ns and SCHED_FIFO/mlockall when granted; lateness p50/p99/max and periods late
by more than one period).
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace

import numpy as np

from mrhil.rig.bench_player import CommandFollowingPlayer
from mrhil.service import realtime as rt
from mrhil.service.app import ControllerApp, JsonLog
from mrhil.service.bus import open_virtual_bus, private_channel
from mrhil.service.config import make_codec
from mrhil.service.stats import summarise, touched_zeros
from mrhil.wire.crc import p02_counter
from mrhil.wire.e2e import Sender
from mrhil.wire.messages import CurrentCommand, SensorFrame


class _NullLog(JsonLog):
    def __init__(self):
        self.events: list[dict] = []

    def write(self, event: dict) -> None:
        self.events.append(event)


def _sensor_frames(hil, corners, n):
    """Frames a quarter car sends: the passive car on an ISO class C road at 20 m/s, one road
    seed per corner (offline, before the clock starts). A physically consistent stream keeps
    the service on its nominal path: a synthetic one trips the stream plausibility checks
    (service/consistency.py) and then measures the fail-safe path."""
    from mrhil.models.road import road_profile
    from mrhil.sim.offline import run

    codec = make_codec(hil.can)
    snd = Sender(codec)
    system, period = hil.system, hil.system.control.period_s
    rc = replace(system.road, kind="random", road_class="C", speed_m_s=20.0)
    recs = {c: run(system, "passive", road_profile(rc, (n + 1) * period, period, seed=c + 1))
            for c in corners}
    return [[snd.encode(SensorFrame(c, float(recs[c].body_acc_m_s2[k]),
                                    float(recs[c].wheel_acc_m_s2[k]),
                                    float(recs[c].stroke_m[k]), float(recs[c].current_coil_a[k])))
             for c in corners] for k in range(n)]


def _play(bus, frames, period_s, stop, sent):
    """Send frames[k] at t0 + k period (absolute deadlines); record the send times. A period
    the player woke after is skipped, as a sensor node sends its current sample and never a
    backlog (a burst of old frames is what a second sender looks like: the service's guard
    would latch the corner and the benchmark would time the fail-safe path). Returns the
    number of skipped periods."""
    import can
    msgs = [[can.Message(arbitration_id=f.can_id, data=f.data, is_extended_id=False,
                         is_fd=f.is_fd, bitrate_switch=f.is_fd) for f in row] for row in frames]
    t0 = time.monotonic_ns() + 20_000_000
    p = round(period_s * 1e9)
    skipped = 0
    for k, row in enumerate(msgs):
        if stop.is_set():
            break
        if time.monotonic_ns() > t0 + (k + 1) * p:
            skipped += 1
            continue
        rt.sleep_until(t0 + k * p)
        for m in row:
            bus.send(m)
            sent.append((time.time(), m.arbitration_id, p02_counter(m.data)))
    return skipped


def _collect(bus, rows, stop, on_frame=None):
    while not stop.is_set():
        m = bus.recv(0.05)
        if m is not None:
            rows.append((m.timestamp, m.arbitration_id, bytes(m.data)))
            if on_frame is not None:         # the player's coil follows the commands
                on_frame(m.arbitration_id, m.data)


def _pair(sent, rows, codec, corners, period_s):
    sensor = {codec.frame_id(SensorFrame, c): c for c in corners}
    cmd = {codec.frame_id(CurrentCommand, c): c for c in corners}
    answer: dict[tuple[int, int], float] = {}
    sent_at: dict[tuple[int, int], list[float]] = {}
    for ts, cid, counter in sent:
        sent_at.setdefault((sensor[cid], counter), []).append(ts)
    lat, misses = [], 0
    for ts, cid, data in rows:
        if cid in cmd:
            d = codec.decode(cid, data)
            msg = getattr(d, "message", None)
            if msg is None:
                continue
            key = (cmd[cid], msg.echo_counter)
            times = sent_at.get(key)
            while times and times[0] <= ts:
                t = times.pop(0)
                if times and times[0] <= ts:
                    misses += 1        # a later frame with the same counter came before: unanswered
                    continue
                lat.append((ts - t) * 1e6)
                break
    misses += sum(len(v) for v in sent_at.values())
    misses += sum(1 for v in lat if v > period_s * 1e6)
    answer.clear()
    return lat, misses


def service_run(hil, corners, engine, duration_s) -> dict:
    """One run of the service (see the module docstring)."""
    hil = replace(hil, controller=replace(hil.controller, corners=tuple(corners)),
                  system=replace(hil.system, control=replace(hil.system.control, engine=engine)))
    period = hil.system.control.period_s
    n = int(duration_s / period)
    player = CommandFollowingPlayer(hil, corners, n)
    ch = private_channel("rtb")
    svc_bus = open_virtual_bus(ch, fd=hil.can.kind == "fd")
    node = open_virtual_bus(ch, fd=hil.can.kind == "fd")
    app = ControllerApp(hil, bus=svc_bus, log=_NullLog())
    handle = app.service.handle
    h_us = touched_zeros(n * len(corners) + 100)
    count = [0]
    clock = time.perf_counter_ns

    def timed(*a):
        t = clock()
        out = handle(*a)
        i = count[0]
        if i < len(h_us):
            h_us[i] = (clock() - t) / 1e3
        count[0] = i + 1
        return out
    app.service.handle = timed          # type: ignore[method-assign]
    app.realtime_options = rt.RealtimeOptions(scheduling=True)
    stop = threading.Event()
    sent: list = []
    rows: list = []
    col = threading.Thread(target=_collect, args=(node, rows, stop, player.on_frame),
                           daemon=True)
    srv = threading.Thread(target=app.serve, kwargs={"duration_s": duration_s + 0.2,
                                                     "install_signals": False}, daemon=True)
    col.start()
    srv.start()
    # play once the service is serving: its real-time set-up (mlockall of this whole process:
    # tens of ms in a big one, a test run's) comes first, and frames sent meanwhile would be
    # answered late, a backlog (the coil would not follow the first commands)
    t_wait = time.monotonic() + 5.0
    while not any(e.get("event") == "realtime" for e in app.log.events) \
            and time.monotonic() < t_wait:
        time.sleep(0.002)
    time.sleep(0.02)
    skipped = player.play(node, stop, sent)
    srv.join(duration_s + 10)
    time.sleep(0.05)
    stop.set()
    col.join(2)
    node.shutdown()
    lat, misses = _pair(sent, rows, make_codec(hil.can), corners, period)
    r = app.realtime or {}
    k = min(count[0], len(h_us))
    faults: dict[str, int] = {}
    for e in app.log.events:
        if e.get("event") == "fault_raised":
            faults[str(e.get("code"))] = faults.get(str(e.get("code")), 0) + 1
    return {"corners": len(corners), "engine": engine, "frames_in": count[0],
            "player_skipped_periods": skipped, "player": player.figures(), "faults": faults,
            "cpu_share_of_core": round(r.get("cpu_s", 0.0) / max(r.get("wall_s", 1.0), 1e-9), 4),
            "handler_us": summarise(h_us[:k]), "latency_us": summarise(lat),
            "deadline_misses": misses, "tick_missed_periods": r.get("missed_periods"),
            "tick_late_us": r.get("tick_late_us"), "gc_pauses_us": r.get("gc_pauses_us"),
            "granted": r.get("granted")}


def floor_echo(hil, corners, duration_s) -> dict:
    """The bare python-can echo: the same sender, a thread that sends each frame back."""
    period = hil.system.control.period_s
    frames = _sensor_frames(hil, corners, int(duration_s / period))
    ch = private_channel("echo")
    a, b = open_virtual_bus(ch), open_virtual_bus(ch)
    stop = threading.Event()
    lat: list[float] = []

    cpu: list[float] = []

    def echo():
        c0, w0 = time.thread_time(), time.perf_counter()
        while not stop.is_set():
            m = b.recv(0.05)
            while m is not None:
                b.send(m)
                m = b.recv(0.0)
        cpu.append((time.thread_time() - c0) / max(time.perf_counter() - w0, 1e-9))

    def coll():
        while not stop.is_set():
            m = a.recv(0.05)
            if m is not None:
                lat.append(m.timestamp)

    sent: list = []
    th = [threading.Thread(target=echo, daemon=True), threading.Thread(target=coll, daemon=True)]
    for t in th:
        t.start()
    skipped = _play(a, frames, period, stop, sent)
    time.sleep(0.1)
    stop.set()
    for t in th:
        t.join(2)
    a.shutdown()
    b.shutdown()
    pairs = [(r - s[0]) * 1e6 for s, r in zip(sent, lat)]
    return {"corners": len(corners), "latency_us": summarise(pairs),
            "player_skipped_periods": skipped,
            "cpu_share_of_core": round(cpu[0], 4) if cpu else None,
            "unanswered": len(sent) - len(lat),
            "deadline_misses": sum(1 for v in pairs if v > period * 1e6) + len(sent) - len(lat)}


def sleep_lateness_ns(seconds: float, period_s: float, sleep=rt.sleep_until,
                      t0_ns: int | None = None) -> np.ndarray:
    """The bare loop: ``sleep(t0 + k period)`` (an absolute CLOCK_MONOTONIC deadline in ns)
    for ``seconds``; how late each wake-up came, ns. The floor of every real-time figure.
    ``t0_ns``: the first deadline (default 1 ms from now)."""
    p = round(period_s * 1e9)
    late = np.empty(int(seconds * 1e9 / p))
    t0 = time.monotonic_ns() + 1_000_000 if t0_ns is None else t0_ns
    for k in range(len(late)):
        sleep(t0 + k * p)
        late[k] = time.monotonic_ns() - t0 - k * p
    return late


def burn(n: int) -> int:
    """``n`` steps of plain Python arithmetic: CPU work, no memory traffic, no system call."""
    x = 0
    for i in range(n):
        x += i
    return x


def burn_steps(work_us: float) -> int:
    """How many :func:`burn` steps take ``work_us`` on this machine at its quickest (the
    fastest of 20 timed calls: a calibration slowed down by the machine would shorten the
    work)."""
    n = 20_000
    best = min(_timed_ns(burn, n) for _ in range(20))
    return max(1, round(work_us * 1e3 * n / best))


def _timed_ns(fn, *args) -> int:
    t = time.perf_counter_ns()
    fn(*args)
    return time.perf_counter_ns() - t


def work_lateness_ns(seconds: float, period_s: float, steps: int) -> np.ndarray:
    """The bare loop with work: ``sleep(t0 + k period)``, then ``burn(steps)``; for each period,
    how late after the period's end its work was done, ns (>= 0: the machine did not give the
    loop that much CPU within the period). A wake a whole period late or more skips to the
    current period, as the plant does, each period slept through counted late. The floor of a
    loop that needs that much work per period, as :func:`sleep_lateness_ns` is of one that
    needs none."""
    p = round(period_s * 1e9)
    late = np.empty(int(seconds * 1e9 / p))
    t0 = time.monotonic_ns() + 1_000_000
    k = 0
    while k < len(late):
        rt.sleep_until(t0 + k * p)
        woke = time.monotonic_ns() - t0 - k * p
        if woke >= p:
            n = min(woke // p, len(late) - k)
            late[k:k + n] = woke - p
            k += n
            continue
        burn(steps)
        late[k] = time.monotonic_ns() - t0 - (k + 1) * p
        k += 1
    return late


def floor_sleep(seconds: float, period_s: float = 0.001) -> dict:
    """A bare loop on absolute deadlines: time.sleep, then clock_nanosleep with RT settings."""
    def loop(sleep):
        late = sleep_lateness_ns(seconds, period_s, sleep) / 1e3
        return {**summarise(late), "late_over_1_period": int((late > period_s * 1e6).sum())}

    def plain(d):
        rest = d - time.monotonic_ns()
        if rest > 0:
            time.sleep(rest / 1e9)
    out = {"time_sleep": loop(plain)}
    g = rt.setup(priority=50)
    try:
        out["clock_nanosleep_rt"] = loop(rt.sleep_until)
    finally:
        rt.release(g)
    out["granted"] = g.as_dict()
    return out


def run_matrix(res: dict, echo, service) -> None:
    """The runs of one benchmark, interleaved: for 1 and 4 corners the echo floor
    (``echo(corners)``) and the service with each engine (``service(corners, engine)``), into
    ``res`` under ``floor_echo_<n>_corner`` and ``service_<n>_corner_<engine>``."""
    for corners in ((0,), (0, 1, 2, 3)):
        key = f"{len(corners)}_corner"
        res[f"floor_echo_{key}"] = echo(corners)
        for engine in ("python", "c"):
            res[f"service_{key}_{engine}"] = service(corners, engine)


def run_all(hil, duration_s: float = 10.0) -> dict:
    """Floors and services, interleaved in one run: 1 and 4 corners, python and c."""
    res: dict = {"duration_s": duration_s}
    res["floor_sleep"] = floor_sleep(min(duration_s, 5.0))
    run_matrix(res, lambda corners: floor_echo(hil, corners, duration_s),
               lambda corners, engine: service_run(hil, corners, engine, duration_s))
    return res
