"""The bare sleep loop as its own process, *during* the loop under test (``mrhil bench loop``'s
``sleep_floor_concurrent``).

The issue's floor (``sleep_floor_same_run``) runs just before and just after the loop; the
machine's stalls come and go (on the rig's VM one 1 ms stall in tens of seconds, in bursts), so
the loop and a floor beside it in time can see different weather. This floor runs at the same
time, on the plant thread's CPU (``plant.realtime_cpu``), one SCHED_FIFO priority above the
plant thread where granted (so the loop does not hold it up: it sees the machine, not the
loop), in a process of its own (no GIL shared with the loop). It costs the loop a few
microseconds a period. Every lost period of the loop is then matched to the floor's wakes: a
loss within two periods after a floor wake half a period late or more came with a stall of the
machine that a loop doing nothing also saw (``lost_with_floor_stall``).

    python -m mrhil.rig.bench_floor SECONDS PERIOD_S PRIORITY CPU OUT.npz
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager

import numpy as np

from mrhil.rig.bench_rt import sleep_lateness_ns
from mrhil.service import realtime as rt


def _child(seconds: float, period_s: float, priority: int, cpu: int, out: str) -> None:
    rt.setup(priority=priority if priority >= 0 else None, lock_memory=True,
             cpus=[cpu] if cpu >= 0 else None)
    print("ready", flush=True)
    t0 = time.monotonic_ns() + 1_000_000
    late = sleep_lateness_ns(seconds, period_s, t0_ns=t0)     # the same bare loop as the floors
    np.savez(out, t0=t0, period=round(period_s * 1e9), late=late)


@contextmanager
def concurrent_floor(hil, seconds: float):
    """Within the block, the floor process runs (started and ready before the block's body);
    the dict yielded is filled after it: ``periods``, ``late_periods`` (a whole period late or
    more), ``late_half_periods``, ``stalls_ns`` (monotonic (start, end) of each wake half a
    period late or more) and ``refused`` (why there is no floor)."""
    period_s = hil.system.control.period_s
    prio = hil.plant.realtime_priority
    cpu = hil.plant.realtime_cpu
    res: dict = {}
    fd, out = tempfile.mkstemp(prefix="mrhil-floor-", suffix=".npz")
    os.close(fd)
    cmd = [sys.executable, "-m", "mrhil.rig.bench_floor", str(seconds), str(period_s),
           str(-1 if prio is None else min(prio + 1, 99)), str(-1 if cpu is None else cpu), out]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        ready = proc.stdout.readline().strip() == "ready" if proc.stdout else False
        yield res
        proc.wait(timeout=seconds + 30)
        if not ready or proc.returncode != 0:
            res["refused"] = f"the floor process exited with {proc.returncode}"
            return
        with np.load(out) as z:
            t0, p, late = int(z["t0"]), int(z["period"]), z["late"].astype(np.int64)
        k = np.flatnonzero(late >= p // 2)
        res.update(periods=len(late), late_periods=int((late >= p).sum()),
                   late_half_periods=len(k),
                   stalls_ns=[(t0 + int(i) * p, t0 + int(i) * p + int(late[i])) for i in k])
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.unlink(out)


def with_floor_stall(loss_times_ns, stalls_ns, period_ns: int) -> int:
    """How many of the loop's losses (each noted at ``loss_times_ns``, monotonic) came within
    two periods after the end of a floor stall, or during one."""
    n = 0
    for t in loss_times_ns:
        if any(a - period_ns <= t <= b + 2 * period_ns for a, b in stalls_ns):
            n += 1
    return n


if __name__ == "__main__":
    a = sys.argv[1:]
    _child(float(a[0]), float(a[1]), int(a[2]), int(a[3]), a[4])
