"""Soak test: the real-time loop for a long time; prints JSON.

    mrhil soak                                   # 10 minutes, virtual bus, controller thread
    mrhil soak --duration 180 --json out/soak.json
    mrhil soak --interface socketcan --channel vcan1   # controller process

The plant runs on the 1 ms wall clock (`PlantSim.run_realtime`) and the controller service
answers on the same virtual bus from a thread (or, on SocketCAN, as its own `mrhil controller`
process). Figures:

- ``deadline_misses``: periods whose command came after the next period had started (the plant
  counts them; ``skipped_periods``: periods the plant itself was too late to even send);
- ``latency_us``: sensor frame sent -> the command answering it received, at the plant
  (p50/p99/max, 1 us bins);
- ``memory_rss_mb``: the resident memory of the controller's process (this one for a thread)
  sampled through the run: ``start`` (after the first 5 % of the run), ``end``, ``growth``;
  the plant keeps no per-step records here (the soak plant only steps the physics) so that the
  figure is the loop's own;
- ``frames``: sensor frames sent, commands received, frames lost by the E2E counters on both
  sides, frames rejected;
- the controller's fault events by code (a healthy run has none after start-up).
"""

from __future__ import annotations

import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from mrhil.rig.loop import run_loop
from mrhil.rig.plant import PlantSim
from mrhil.service.config import HilConfig
from mrhil.sim.campaign import Scenario


class Histogram:
    """Latency in 1 us bins up to 1 s (bounded memory whatever the run length)."""

    def __init__(self, max_us: int = 1_000_000):
        self.bins = np.zeros(max_us + 1, dtype=np.int64)
        self.n = 0
        self.max = 0.0

    def append(self, value_us: float) -> None:
        self.bins[min(int(value_us), len(self.bins) - 1)] += 1
        self.n += 1
        if value_us > self.max:
            self.max = value_us

    def __len__(self) -> int:
        return self.n

    def summary(self) -> dict:
        if self.n == 0:
            return {"p50": None, "p99": None, "max": None, "n": 0}
        c = np.cumsum(self.bins)
        return {"p50": float(np.searchsorted(c, 0.50 * self.n)),
                "p99": float(np.searchsorted(c, 0.99 * self.n)),
                "p999": float(np.searchsorted(c, 0.999 * self.n)),
                "max": round(self.max, 1), "n": self.n}


class SoakPlant(PlantSim):
    """The plant without per-step records (memory must show the loop, not the recording)."""
    engine = "reference"    # its own record-free step (the fast steps keep a record)

    def _latency_store(self):
        return Histogram()

    def advance(self, k: int) -> None:
        for cp in self.corners.values():
            cp.out = cp.plant.step(cp.road[k + 1], cp.command_a)

    def loop_stats(self) -> dict:
        hist, self.latency_us = self.latency_us, []
        try:
            out = super().loop_stats()
        finally:
            self.latency_us = hist
        out["latency_us"] = hist.summary()
        return out


class EventCounter:
    """A JsonLog stand-in: counts events, keeps the fault events (bounded)."""

    def __init__(self):
        self.counts: dict[str, int] = {}
        self.faults: list[dict] = []

    def write(self, event: dict) -> None:
        key = event.get("event", "?")
        if key in ("fault_raised", "fault_cleared"):
            key = f"{key}:{event.get('code') or event.get('codes')}"
            if len(self.faults) < 200:
                self.faults.append(event)
        self.counts[key] = self.counts.get(key, 0) + 1

    def close(self) -> None:
        pass


def rss_mb(pid: int | None = None) -> float | None:
    try:
        text = Path(f"/proc/{pid or 'self'}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return round(int(line.split()[1]) / 1024.0, 2)
    return None


def run_soak(hil: HilConfig, duration_s: float = 600.0, strategy: str = "fsmc", seed: int = 1,
             samples: int = 20) -> dict:
    """The soak run; returns the JSON document (see the module docstring)."""
    sc = Scenario(strategy=strategy, road_kind="random", seed=seed, duration_s=duration_s)
    events = EventCounter()
    mem: list[tuple[float, float | None]] = []
    wall: list[float] = []

    @contextmanager
    def sampling(pid: int | None):
        stop = threading.Event()

        def sampler():
            t0 = time.monotonic()
            period = duration_s / max(samples, 1)
            first = min(0.05 * duration_s, 30.0)
            mem.append((0.0, rss_mb(pid)))
            if stop.wait(first):
                return
            mem.append((round(time.monotonic() - t0, 1), rss_mb(pid)))
            while not stop.wait(period):
                mem.append((round(time.monotonic() - t0, 1), rss_mb(pid)))

        mon = threading.Thread(target=sampler, daemon=True)
        mon.start()
        t_start = time.monotonic()
        try:
            yield
        finally:
            wall.append(time.monotonic() - t_start)
            stop.set()
            mon.join(2.0)
            mem.append((round(wall[0], 1), rss_mb(pid)))

    run = run_loop(hil, sc, clock="realtime", controller_log=events, plant_class=SoakPlant,
                   around=sampling)
    plant, ctl = run.plant, run.controller
    in_process = hil.can.interface == "virtual"
    if not in_process:
        for e in run.events:
            events.write(e)
    steps = plant.n_steps
    loop = run.loop
    start_mb = mem[1][1] if len(mem) > 2 else mem[0][1]
    end_mb = mem[-1][1]
    return {
        "duration_s": duration_s, "wall_s": round(wall[0], 1) if wall else None,
        "interface": hil.can.interface,
        "controller": "thread" if in_process else "process",
        "control_rate_hz": round(1.0 / hil.system.control.period_s), "steps": steps,
        "deadline_misses": plant.deadline_misses,
        "deadline_miss_percent": round(100.0 * plant.deadline_misses / max(steps, 1), 4),
        "skipped_periods": plant.skipped_periods,
        "latency_us": plant.latency_us.summary(),
        "controller_step_us": ctl.get("step_us"),
        "controller_latency_us": ctl.get("latency_us"),
        "memory_rss_mb": {"start": start_mb, "end": end_mb,
                          "growth": None if start_mb is None or end_mb is None
                          else round(end_mb - start_mb, 2),
                          "samples_t_s_mb": mem},
        "frames": {"sensor_sent": plant.frames_sent,
                   "commands_received": loop["commands_e2e"]["accepted"],
                   "commands_lost_by_counter": loop["commands_e2e"]["lost"],
                   "commands_rejected": loop["commands_rejected"],
                   "sensor_lost_by_counter": (ctl.get("e2e") or {}).get("lost"),
                   "sensor_rejected": (ctl.get("e2e") or {}).get("rejected"),
                   "controller_frames_in": ctl.get("frames_in"),
                   "controller_frames_out": ctl.get("frames_out")},
        "controller_events": events.counts,
        "controller_fault_events": events.faults[:20],
        "exceptions": ctl.get("exceptions"),
        "python": sys.version.split()[0], "cpus": os.cpu_count(),
        "load_average_end": os.getloadavg(),
    }
