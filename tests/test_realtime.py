"""mrhil.service.realtime: what is granted is reported, absolute sleeps, the serve loop."""

from __future__ import annotations

import gc
import io
import json
import time

from mrhil.service import realtime as rt
from mrhil.service.app import ControllerApp, JsonLog
from mrhil.service.bus import open_virtual_bus, private_channel
from mrhil.service.config import load_hil


def test_setup_reports_granted_or_refused_and_never_raises():
    g = rt.setup(priority=None, lock_memory=False)
    assert g.timer_slack_ns == 1 or "timer_slack" in g.refused
    assert g.sched_fifo_priority is None and not g.mlockall
    assert set(g.as_dict()) >= {"clock_nanosleep_abstime", "refused", "cpus", "thp_disabled"}
    rt.release(g)


def test_setup_turns_transparent_huge_pages_off_for_the_process_and_keeps_them_off():
    """khugepaged's collapses and huge-page faults stall every thread of a process: the
    real-time set-up turns THP off for it (the kernel's own flag, read back), release keeps it."""
    g = rt.setup(priority=None, lock_memory=False)
    if rt._LIBC is None:
        assert not g.thp_disabled
        return
    assert g.thp_disabled == ("thp_disable" not in g.refused)
    assert rt._LIBC.prctl(rt.PR_GET_THP_DISABLE, 0, 0, 0, 0) == int(g.thp_disabled)
    rt.release(g)
    assert rt._LIBC.prctl(rt.PR_GET_THP_DISABLE, 0, 0, 0, 0) == int(g.thp_disabled)


def test_sleep_until_is_absolute():
    t0 = time.monotonic_ns()
    deadlines = [t0 + k * 1_000_000 for k in range(1, 21)]
    late = []
    for d in deadlines:
        rt.sleep_until(d)
        late.append(time.monotonic_ns() - d)
    assert min(late) >= 0                                # never early
    assert time.monotonic_ns() - t0 < 20_000_000 + 200_000_000   # no accumulated lateness


def test_serve_loop_logs_what_was_granted_and_restores_gc():
    hil = load_hil("configs/hil_virtual.yaml")
    out = io.StringIO()
    app = ControllerApp(hil, bus=open_virtual_bus(private_channel("rt")), log=JsonLog(out))
    was = gc.isenabled()
    assert app.serve(duration_s=0.3, install_signals=False) == 0
    assert gc.isenabled() == was and gc.get_freeze_count() == 0
    events = {e["event"]: e for e in map(json.loads, out.getvalue().splitlines())}
    assert "realtime" in events and "status_frame" in events["realtime"]
    assert app.service.realtime_bits == rt.Granted(**{
        k: v for k, v in events["realtime"].items()
        if k in rt.Granted.__dataclass_fields__}).wire_bits
    stop = events["realtime_stop"]
    assert stop["ticks"] >= 100      # 0.3 s at 1 kHz, whatever the load (missed ones counted)
    assert stop["ticks"] + stop["missed_periods"] >= 250


def test_the_stats_frame_reports_what_the_loop_was_granted():
    from mrhil.service.config import make_codec
    from mrhil.service.core import ControllerService
    from mrhil.service.realtime import Granted
    from mrhil.wire.messages import ControllerStats
    g = Granted(timer_slack_ns=1, sched_fifo_priority=50, mlockall=True, cpus=[1])
    assert g.wire_bits == 0b1111
    assert Granted(timer_slack_ns=1).wire_bits == 0b1000
    assert Granted(mlockall=True).wire_bits == 0b0010
    hil = load_hil("configs/hil_virtual.yaml")
    svc = ControllerService(hil)
    codec = make_codec(hil.can)

    def sent_bits():
        stats = [codec.decode(f.can_id, f.data).message for f in svc.status_frames()]
        return [m.realtime_granted for m in stats if isinstance(m, ControllerStats)]
    assert sent_bits() == [0]
    svc.realtime_bits = g.wire_bits
    assert sent_bits() == [15]


def _serve_beside_a_node(stall: bool, forge: bool):
    """``app.serve`` for 0.8 s beside a sensor node thread (a frame every 2 ms, its coil following
    the commands; E2E timeout 30 periods). ``stall``: at 0.3 s one tick holds the service thread
    up 40 ms. ``forge``: from 0.3 s a second sender that knows the CRC sends, right after each
    genuine frame, one with the next counter (a resynchronising forger) and another stroke.
    Returns the service and the faults raised (code, detail)."""
    import threading
    from dataclasses import replace

    import can

    from mrhil.service.config import make_codec
    from mrhil.wire.crc import p02_counter
    from mrhil.wire.e2e import Sender
    from mrhil.wire.messages import SensorFrame
    hil = load_hil("configs/hil_virtual.yaml")
    bus = replace(hil.can.bus, e2e=replace(hil.can.e2e, timeout_periods=30.0))
    hil = replace(hil, can=replace(hil.can, bus=bus))
    channel = private_channel("rt-node")
    out = io.StringIO()
    app = ControllerApp(hil, bus=open_virtual_bus(channel), log=JsonLog(out))
    node = open_virtual_bus(channel)
    codec = make_codec(hil.can)
    snd = Sender(codec)
    svc = app.service
    real_tick = svc.tick
    ticks = [0]
    stalled = threading.Event()

    def tick(now_s):
        ticks[0] += 1
        if stall and ticks[0] == 300:     # 0.3 s in: the service thread is held up 40 ms
            time.sleep(0.04)
            stalled.set()
        return real_tick(now_s)
    svc.tick = tick
    stop = threading.Event()

    def send(f):
        node.send(can.Message(arbitration_id=f.can_id, data=f.data, is_fd=f.is_fd,
                              is_extended_id=False))

    def sensor_node():
        k = 0
        current_a = 0.0
        while ticks[0] < 1 and not stop.is_set():    # the service's loop is running
            time.sleep(0.001)
        while not stop.is_set():
            cmd = node.recv(0.0)
            while cmd is not None:    # the coil follows its command
                d = codec.decode(cmd.arbitration_id, bytes(cmd.data))
                current_a = getattr(d.message, "current_a", current_a)
                cmd = node.recv(0.0)
            f = snd.encode(SensorFrame(0, 0.1 * (k % 7), -0.5 + 0.1 * (k % 5),
                                       0.002 + 0.0005 * (k % 3), current_a))
            send(f)
            if forge and ticks[0] >= 300:
                counter = p02_counter(f.data) + 1
                send(codec.encode(SensorFrame(0, 0.1, -0.5, 0.05, current_a), counter % 16))
            k += 1
            time.sleep(0.002)
    th = threading.Thread(target=sensor_node, daemon=True)
    th.start()
    try:
        assert app.serve(duration_s=0.8, install_signals=False) == 0
    finally:
        stop.set()
        th.join()
        node.shutdown()
    assert stalled.is_set() == stall
    events = [json.loads(line) for line in out.getvalue().splitlines()]
    return svc, [(e["code"], e["detail"]) for e in events if e["event"] == "fault_raised"]


def test_after_a_stall_the_frames_waiting_are_handled_in_their_order_and_time():
    """The service thread held up 40 ms while the sensor node kept sending: on waking past its
    deadline the loop first handles the 20 frames that arrived, each at its receive time
    (ArrivalClock), then ticks. So its own stall is taken neither for a silence of the sensors
    (before, the tick ran first: SENSOR_TIMEOUT on a corner whose frames were all there) nor
    for a flood (before, the backlog handled at one instant was more frames than periods:
    FORGED_FRAME)."""
    svc, raised = _serve_beside_a_node(stall=True, forge=False)
    assert svc.slots[0].steps > 100                   # the corner was controlled throughout
    assert not raised, raised


def test_a_resynchronising_second_sender_is_still_caught_by_the_serve_loop():
    """The receive-time clock does not hide a second sender: frames with the right CRC and the
    next counter, sent right after the genuine ones, arrive close together in receive time and
    the corner latches (the guard's repeat / early checks, E2E) and goes fail-safe."""
    svc, raised = _serve_beside_a_node(stall=False, forge=True)
    codes = {code for code, _ in raised}
    assert codes & {"FORGED_FRAME", "E2E_INVALID"}, raised
    clean, none = _serve_beside_a_node(stall=False, forge=False)
    assert not none, none
    # (both send the fail-safe current at start-up; the forged run also while latched)
    assert svc.slots[0].fail_safe_cmds > clean.slots[0].fail_safe_cmds + 100


def test_arrival_clock_takes_the_receive_stamp_within_bounds():
    """ArrivalClock: a frame's time is its receive stamp moved onto time.monotonic (a frame
    that waited 30 ms is 30 ms earlier than now), never before the last frame or tick handled,
    and the handling time for a stamp missing, in the future or more than max_age_s old."""
    clock = rt.ArrivalClock(max_age_s=1.0)
    t = clock.arrival_s(time.time() - 0.03)
    assert abs((time.monotonic() - t) - 0.03) < 0.01
    for stamp in (None, 0.0, time.time() + 5.0, time.time() - 3.0):
        assert abs(clock.arrival_s(stamp) - time.monotonic()) < 0.01, stamp
    clock.last_s = time.monotonic()
    assert clock.arrival_s(time.time() - 0.5) == clock.last_s    # not before the last one
