"""``mrhil bench loop``'s ``profile``: the parts of one loop step, each timed alone, and the
note that says where the time goes (mrhil/rig/bench_loop.py's module docstring)."""

from __future__ import annotations

import queue
import threading
import time

import numpy as np

from mrhil.service.bus import CanPort, open_virtual_bus, private_channel
from mrhil.service.config import make_codec
from mrhil.service.core import ControllerService
from mrhil.service.stats import summarise as pct
from mrhil.wire.e2e import Receiver, Sender
from mrhil.wire.messages import ControllerMode, CurrentCommand, SensorFrame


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
            f"{one_way_bus:.1f} us per frame (the rig's lean virtual bus: one "
            f"Message copy and a SimpleQueue per receiver), the service's handle "
            f"{get('service_handle')} us of which "
            f"the controller step is {p['controller_step_inside_handle']['p50']} us and E2E "
            f"receive+decode {get('e2e_receive_decode')} us; command encode "
            f"{get('command_encode')} us. With the controller in a thread each frame also costs "
            f"a thread hand-off ({p['thread_handoff']['p50']} us p50, "
            f"{p['thread_handoff']['p99']} us p99: GIL and scheduler); the tail (p99, max) is "
            f"scheduling on a shared 2-core machine and garbage collection "
            f"(pauses p50 {res['lockstep']['gc_pauses_us']['p50']} us, max "
            f"{res['lockstep']['gc_pauses_us']['max']} us).")
