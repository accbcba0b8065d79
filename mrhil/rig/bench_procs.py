"""The service at 1 kHz as its own OS process, with its floors (``mrhil bench loop --processes``).

The in-process benchmark (rig/bench_rt.py) runs player, service and collector in one
interpreter: the service's handler times include GIL waits and its CPU share is the serving
thread's. Here, inside one private network namespace (rig/netns.py; the transport is python-can's
``udp_multicast`` on ``lo``), every party is its own process:

* the **service**: ``ControllerApp.serve`` (the real-time loop of service/realtime.py: absolute
  deadlines, timer slack 1 ns, SCHED_FIFO 50 and mlockall when granted, the GC policy) in its own
  process, stopped by SIGTERM as `mrhil controller` is; ``handler_us`` is
  ``ControllerService.handle`` timed inside that process after the warm-up;
* the **player** (this process, main thread, SCHED_FIFO 45 when granted): quarter-car sensor
  frames (rig/bench_player.py: the passive car's accelerations and stroke, computed before the
  clock starts; the coil current follows the latest command the collector saw, through the
  coil lag, encoded at send time), one per corner every 1 ms on absolute deadlines; the
  **collector** (a thread here, its own socket): every frame with the kernel's
  receive time stamp (SO_TIMESTAMPNS), so ``latency_us`` is command minus sensor frame at the
  same socket, paired by corner and echo counter (bench_rt's pairing); ``deadline_misses``:
  commands later than their period, or none; ``miss_causes``: each miss's one cause (player,
  transport, service: bench_procs_report.attribute_misses), from the player's own send record
  and the service process's receive stamp and send time per frame;
* ``cpu_share_of_core``: the service process's CPU time (all its threads, /proc/PID/task/*/
  schedstat, ns) over the steady window (from ``warmup_s`` after the first frame to the last
  frame sent) divided by that window's wall time.

Floors, in the same run and the same transport: ``floor_echo_*`` (a bare python-can process, the
same real-time settings, that sends every frame back: no decode, no control; the same latency
and CPU measures) and ``floor_sleep`` (a fresh process: a bare 1 ms loop on absolute deadlines
with ``time.sleep``, then ``clock_nanosleep`` + timer slack + SCHED_FIFO: bench_rt.floor_sleep).
Optionally (``full_car_s``) the full-car HIL in real time as two processes (`mrhil controller`
for four corners + the 7-DOF plant here, rig/loop.py), its deadline misses beside the sleep
floor measured right before it.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace

from mrhil.errors import ConfigError
from mrhil.rig import bench_rt
from mrhil.rig.bench_player import CommandFollowingPlayer
from mrhil.rig.bench_procs_report import attribution, goals, proc_cpu_ns, sensor_gaps, socket_drops
from mrhil.rig.netns import DEFAULT_GROUP, netns_command, netns_problem
from mrhil.service import realtime as rt
from mrhil.service.bus import open_bus
from mrhil.service.config import load_hil, make_codec
from mrhil.service.stats import summarise, touched_zeros
from mrhil.wire.crc import p02_counter
from mrhil.wire.messages import SensorFrame

ME = [sys.executable, "-m", "mrhil.rig.bench_procs"]
PLAYER_PRIORITY = 45


def mcast_hil(hil, corners=None, engine=None):
    """``hil`` on the namespace's multicast group (and with ``corners`` / ``engine``)."""
    hil = replace(hil, can=replace(hil.can, interface="udp_multicast", channel=DEFAULT_GROUP))
    if corners is not None:
        hil = replace(hil, controller=replace(hil.controller, corners=tuple(corners)))
    if engine is not None:
        hil = replace(hil, system=replace(hil.system, control=replace(hil.system.control,
                                                                       engine=engine)))
    return hil


# ------------------------------------------------------------------------------ the children

def _child_service(config: str, corners: list[int], engine: str, warmup_s: float) -> dict:
    from mrhil.service.app import ControllerApp
    hil = mcast_hil(load_hil(config), corners, engine)
    app = ControllerApp(hil, log=bench_rt._NullLog())
    handle = app.service.handle
    h_us = touched_zeros(2_000_000)
    state = {"n": 0, "first": None, "warm_n": None, "pending": -1}
    clock = time.perf_counter_ns
    warm_ns = round(warmup_s * 1e9)
    # per handled frame: id, counter, kernel receive stamp, wall time its answer was sent
    rec = touched_zeros((len(h_us), 4))
    recv, send, wall, last = app.port.recv, app._send, time.time, [0.0]

    def recv_stamped(timeout):
        m = recv(timeout)
        if m is not None:
            last[0] = m.timestamp
        return m

    def send_stamped(frames, now_s=None):
        i, state["pending"] = state["pending"], -1
        if frames and i >= 0:
            rec[i, 3] = wall()         # the answer's send begins (the rest is transport)
        send(frames, now_s)
    app.port.recv, app._send = recv_stamped, send_stamped     # type: ignore[method-assign]

    def timed(*a):
        t = clock()
        out = handle(*a)
        t1 = clock()
        i = state["n"]
        if i < len(rec):
            rec[i, :3] = (a[0], a[1][1] & 15 if len(a[1]) > 1 else -1, last[0])
        state["pending"] = i if out and i < len(rec) else -1
        if state["first"] is None:
            state["first"] = t
        elif state["warm_n"] is None and t - state["first"] >= warm_ns:
            state["warm_n"] = i
        if i < len(h_us):
            h_us[i] = (t1 - t) / 1e3
        state["n"] = i + 1
        return out
    app.service.handle = timed          # type: ignore[method-assign]
    app.realtime_options = rt.RealtimeOptions(scheduling=True)
    print("ready", flush=True)
    app.serve(duration_s=None)          # until SIGTERM, as `mrhil controller`
    k0, k = state["warm_n"] or 0, min(state["n"], len(h_us))
    r = app.realtime or {}
    faults = [(e["t_s"], e.get("corner"), e.get("code")) for e in app.log.events
              if e.get("event") == "fault_raised" and "t_s" in e]
    st = app.service.stats()
    return {"frames_in": state["n"], "handler_us": summarise(h_us[k0:k]), "faults": faults,
            "forged_frames": st["forged_frames"], "exceptions": st["exceptions"],
            "own_copies": {"dropped": getattr(app.port.bus, "own_dropped", None),
                           "expired": getattr(app.port.bus, "expired", None)},
            "handler_warmup_frames_left_out": k0, "answers": rec[:k].tolist(),
            "tick_missed_periods": r.get("missed_periods"), "tick_late_us": r.get("tick_late_us"),
            "gc_pauses_us": r.get("gc_pauses_us"), "granted": r.get("granted")}


def _child_echo(config: str) -> dict:
    bus = open_bus(mcast_hil(load_hil(config)).can)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    g = rt.setup(priority=50)
    print("ready", flush=True)
    n = 0
    try:
        while not stop.is_set():
            m = bus.recv(0.05)
            while m is not None:
                bus.send(m)
                n += 1
                m = bus.recv(0.0)
    finally:
        bus.shutdown()
        rt.release(g)
    return {"echoed": n, "granted": g.as_dict()}


class _Child:
    """A child process of this module; its first stdout line is ``ready``, its last its JSON."""

    def __init__(self, args: list[str]):
        self.proc = subprocess.Popen(ME + args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     text=True)

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        assert self.proc.stdout is not None
        if select.select([self.proc.stdout], [], [], timeout_s)[0]:
            line = self.proc.stdout.readline().strip()
            if line == "ready":
                return
        self.proc.kill()
        raise RuntimeError(f"benchmark child {self.proc.args[3:5]} did not start "
                           f"(rc {self.proc.wait()})")

    def finish(self, timeout_s: float = 30.0) -> dict:
        if self.proc.poll() is None:
            self.proc.terminate()
        out, _ = self.proc.communicate(timeout=timeout_s)
        lines = [ln for ln in out.splitlines() if ln.strip()]
        if self.proc.returncode != 0 or not lines:
            raise RuntimeError(f"benchmark child {self.proc.args[3:5]} exited with "
                               f"{self.proc.returncode}")
        return json.loads(lines[-1])


# ---------------------------------------------------------------------------- the orchestrator

def _big_receive_buffer(bus, size: int = 8 << 20) -> None:
    """The collector is the instrument: a receive buffer it cannot overflow in a stall of this
    process (python-can's socket; SO_RCVBUFFORCE as root, else up to net.core.rmem_max)."""
    import socket
    sock = getattr(getattr(getattr(bus, "bus", None), "_multicast", None), "_socket", None)
    for opt in (33, socket.SO_RCVBUF):      # 33: SO_RCVBUFFORCE (Linux)
        try:
            sock.setsockopt(socket.SOL_SOCKET, opt, size)       # type: ignore[union-attr]
            return
        except (OSError, AttributeError):
            continue


def _drive(hil, corners, child: _Child, duration_s: float, warmup_s: float,
           wait_frame: bool) -> dict:
    """Play the sensor frames to ``child``; collect; the child's CPU over the steady window."""
    period = hil.system.control.period_s
    echo = CommandFollowingPlayer(hil, corners, int(duration_s / period))
    player, collector = open_bus(hil.can), open_bus(hil.can)
    _big_receive_buffer(collector)
    rows: list = []
    stop = threading.Event()

    def collect():
        while not stop.is_set():
            m = collector.recv(0.05)
            if m is not None:
                rows.append((m.timestamp, m.arbitration_id, bytes(m.data)))
                echo.on_frame(m.arbitration_id, m.data)
    col = threading.Thread(target=collect, daemon=True)
    col.start()
    cpu: dict = {}
    try:
        child.wait_ready()
        t_end = time.monotonic() + 60
        while wait_frame and not rows and time.monotonic() < t_end:   # the service is serving
            time.sleep(0.01)
        time.sleep(0.2)
        pid = child.proc.pid

        def sample_start():
            time.sleep(0.02 + warmup_s)
            cpu["w0"], cpu["c0"] = time.monotonic_ns(), proc_cpu_ns(pid)
        sampler = threading.Thread(target=sample_start, daemon=True)
        g = rt.setup(priority=PLAYER_PRIORITY, lock_memory=False)
        sampler.start()
        play0 = time.monotonic()
        try:
            skipped = echo.play(player, stop)
        finally:
            rt.release(g)
        cpu["w1"], cpu["c1"] = time.monotonic_ns(), proc_cpu_ns(pid)
        play1 = time.monotonic()
        time.sleep(0.1)
        child_drops = socket_drops(pid)
        collector_drops = socket_drops(fd=collector.fileno())
        sampler.join(5)
        res = child.finish()
    finally:
        stop.set()
        col.join(2)
        player.shutdown()
        collector.shutdown()
        if child.proc.poll() is None:
            child.proc.kill()
    share = (cpu["c1"] - cpu["c0"]) / max(cpu["w1"] - cpu["w0"], 1)
    if "faults" in res:      # raised while the sensor frames came (not the start, not the end)
        during: dict[str, int] = {}
        for t, _, code in res.pop("faults"):
            if play0 <= t <= play1:
                during[code] = during.get(code, 0) + 1
        res["faults_during_play"] = during
    return {"corners": len(corners), "sensor_frames_sent": len(echo.records),
            "player": echo.figures(), "player_records": echo.records,
            "player_skipped_periods": skipped, "udp_dropped_at_child": child_drops,
            "udp_dropped_at_collector": collector_drops,
            "player_granted": g.as_dict(), "cpu_share_of_core": round(share, 4),
            "cpu_window_s": round((cpu["w1"] - cpu["w0"]) / 1e9, 3), "rows": rows, **res}


def service_proc(config: str, corners, engine: str, duration_s: float,
                 warmup_s: float = 0.5) -> dict:
    hil = mcast_hil(load_hil(config), corners, engine)
    child = _Child(["service", config, ",".join(map(str, corners)), engine, str(warmup_s)])
    out = _drive(hil, corners, child, duration_s, warmup_s, wait_frame=True)
    codec = make_codec(hil.can)
    sensor = {codec.frame_id(SensorFrame, c) for c in corners}
    rows = out.pop("rows")
    sent = [(ts, cid, p02_counter(d)) for ts, cid, d in rows if cid in sensor]
    period = hil.system.control.period_s
    lat, misses = bench_rt._pair(sent, rows, codec, corners, period)
    timeout_s = hil.can.bus.e2e.timeout_periods * period
    att = attribution(codec, corners, rows, out.pop("player_records"), out.pop("answers"),
                       period)
    return {"engine": engine, "sensor_frames_seen": len(sent), **out,
            "sensor_gaps_over_e2e_timeout": sensor_gaps(sent, timeout_s),
            "latency_us": summarise(lat), "deadline_misses": misses, **att}


def echo_proc(config: str, corners, duration_s: float, warmup_s: float = 0.5) -> dict:
    hil = mcast_hil(load_hil(config), corners)
    out = _drive(hil, corners, _Child(["echo", config]), duration_s, warmup_s, wait_frame=False)
    out.pop("player_records")
    first: dict = {}
    lat = []
    for ts, cid, d in out.pop("rows"):
        key = (cid, d)
        if key in first:
            lat.append((ts - first.pop(key)) * 1e6)
        else:
            first[key] = ts
    period_us = hil.system.control.period_s * 1e6
    return {**out, "latency_us": summarise(lat), "unanswered": len(first),
            "deadline_misses": len(first) + sum(1 for v in lat if v > period_us)}


def sleep_proc(seconds: float) -> dict:
    c = subprocess.run(ME + ["sleep", str(seconds)], capture_output=True, text=True,
                       timeout=seconds * 4 + 60, stdin=subprocess.DEVNULL)
    if c.returncode != 0:
        raise RuntimeError(f"sleep floor exited with {c.returncode}: {c.stderr[-300:]}")
    return json.loads(c.stdout.strip().splitlines()[-1])


def full_car_proc(config: str, duration_s: float) -> dict:
    """The full-car HIL in real time, `mrhil controller` (4 corners) + the 7-DOF plant here."""
    from mrhil.rig.full_plant import full_vehicle_hil
    from mrhil.rig.loop import run_loop
    from mrhil.sim.campaign import Scenario
    hil = load_hil(config)
    hil = mcast_hil(full_vehicle_hil(hil, hil.vehicle_full))
    run = run_loop(hil, Scenario(strategy="fsmc", road_kind="random", seed=5,
                                 duration_s=duration_s), clock="realtime")
    loop = run.loop
    keep = ("deadline_misses", "skipped_periods", "latency_us", "frames_sent", "frames_received",
            "bus_load")
    return {"config": config, "duration_s": duration_s, **{k: loop[k] for k in keep if k in loop},
            "controller_returncode": run.controller.get("returncode")}


def run_inside(config: str, duration_s: float, full_car_config: str | None,
               full_car_s: float) -> dict:
    """Everything, interleaved in one run, in this (private) namespace."""
    import platform

    import can
    res: dict = {"tool": "bench_loop --processes", "config": config, "duration_s": duration_s,
                 "transport": "python-can udp_multicast on lo in a private network namespace",
                 "python": platform.python_version(), "python_can": can.__version__,
                 "cpus": os.cpu_count(),
                 "load_average_before": [round(v, 2) for v in os.getloadavg()]}
    res["floor_sleep"] = sleep_proc(min(duration_s, 5.0))
    bench_rt.run_matrix(res, lambda corners: echo_proc(config, corners, duration_s),
                        lambda corners, engine: service_proc(config, corners, engine,
                                                             duration_s))
    if full_car_config is not None:
        res["full_car_floor_sleep"] = sleep_proc(min(full_car_s, 5.0))
        res["full_car_hil_4_corner"] = full_car_proc(full_car_config, full_car_s)
    res["load_average_after"] = [round(v, 2) for v in os.getloadavg()]
    res["goals"] = goals(res)    # issue 13's goals against this run's floors
    return res


def run_processes(config: str, duration_s: float, full_car_config: str | None = None,
                  full_car_s: float | None = None) -> dict:
    """:func:`run_inside` in a fresh private network namespace (this process stays outside);
    the full car (if a config is given) for ``full_car_s`` (default ``duration_s``)."""
    full_car_s = duration_s if full_car_s is None else full_car_s
    if netns_problem() is None:
        return run_inside(config, duration_s, full_car_config, full_car_s)
    cmd = ME + ["run", config, str(duration_s), full_car_config or "-", str(full_car_s)]
    c = subprocess.run(netns_command(cmd), capture_output=True, text=True,
                       stdin=subprocess.DEVNULL)
    if c.returncode != 0:
        lines = [ln for ln in c.stderr.splitlines() if ln.strip()]
        raise ConfigError(f"bench loop --processes: {lines[-1] if lines else c.returncode}")
    return json.loads(c.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> int:
    """``run CONFIG DURATION FULL_CAR_CONFIG|- FULL_CAR_S``, or one child: ``service CONFIG
    CORNERS ENGINE WARMUP_S``, ``echo CONFIG``, ``sleep SECONDS`` (JSON on stdout)."""
    kind = argv[0]
    if kind == "run":
        out = run_inside(argv[1], float(argv[2]), None if argv[3] == "-" else argv[3],
                         float(argv[4]))
    elif kind == "service":
        out = _child_service(argv[1], [int(c) for c in argv[2].split(",")], argv[3],
                             float(argv[4]))
    elif kind == "echo":
        out = _child_echo(argv[1])
    elif kind == "sleep":
        out = bench_rt.floor_sleep(float(argv[1]))
    else:
        raise SystemExit(f"bench_procs: unknown command {kind}")
    print(json.dumps(out, default=str), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
