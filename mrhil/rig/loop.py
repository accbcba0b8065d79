"""The one loop runner: a plant against the controller service over a bus, for one scenario.

``run_loop(hil, scenario, ...)`` is what `mrhil hil`, `mrhil plant`'s fault runs, the soak, the
loop benchmark and the vcan tests all use. Where the controller runs follows the interface:

* ``virtual``: both ends in this process, on a private virtual channel (lockstep: one thread,
  the simulation clock, deterministic; realtime: the controller service's ``serve()`` in a
  thread on the wall clock). The frame log (``log_path``) is the controller's view, stamped
  with the simulation time in lockstep (what `mrhil replay` feeds back).
* any other interface (socketcan): the controller as its own ``mrhil controller`` process; the
  plant runs here and ``log_path`` records the plant's frames (wall clock).

Faults (``faults``: parsed ``--inject`` specs, docs/fault-matrix.md) are injected into the
plant's frames, the controller's bus (send errors) or the orchestration (controller restart),
and judged from what an observer on the plant's port saw; the result's ``faults`` holds one
entry per spec.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field, replace
from typing import Any

from mrhil.models.road import road_profile
from mrhil.rig import plant_clock
from mrhil.rig.faults import (
    EventLog,
    FaultInjector,
    FaultSpec,
    FaultyBus,
    TapPort,
    evaluate,
    parse_specs,
    read_json_lines,
)
from mrhil.rig.plant import PlantSim
from mrhil.service.app import ControllerApp
from mrhil.service.bus import CanPort, open_bus, open_virtual_bus, private_channel
from mrhil.service.config import HilConfig, make_codec
from mrhil.service.realtime import RealtimeOptions
from mrhil.sim.campaign import Scenario

# the GIL switch interval of a real-time run with the controller in a thread (plant_clock)
REALTIME_SWITCH_INTERVAL_S = 1e-4


def scenario_roads(hil: HilConfig, sc: Scenario) -> dict:
    """The road of each plant corner (seeds offset by 1000 per corner)."""
    system = sc.system(hil.system)
    dt = system.control.period_s
    return {c: road_profile(system.road, sc.duration_s, dt, sc.seed + 1000 * i)
            for i, c in enumerate(hil.plant.corners)}


@dataclass
class LoopResult:
    """``records``: RunRecord per plant corner; ``loop``: the plant's loop figures (latency,
    deadline misses, frames; with faults also what the observer saw); ``controller``: the
    service's statistics (in-process) or its last JSON ``stop`` event and exit codes (process);
    ``faults``: one entry per injected fault; ``plant``: the plant simulator itself;
    ``events``: the controller's JSON events (its log file for a process, the in-memory log
    in-process)."""
    records: dict
    loop: dict
    controller: dict
    faults: list[dict] = field(default_factory=list)
    plant: Any = None
    events: list[dict] = field(default_factory=list)


class _InProcess:
    """Controller services in this process on a private virtual channel (one per (re)start)."""

    def __init__(self, hil: HilConfig, strategy: str, log, log_path: str | None,
                 send_windows: list, clock: Callable[[], float | None],
                 channel: str | None = None):
        self.hil, self.strategy, self.log, self.log_path = hil, strategy, log, log_path
        self.channel = channel or private_channel("mrhil")
        self.send_windows, self.clock = send_windows, clock
        self.apps: list[ControllerApp] = []
        self.buses: list[FaultyBus] = []
        self.app: ControllerApp | None = None
        self.thread: threading.Thread | None = None

    def plant_port(self, log_path: str | None) -> CanPort:
        return CanPort(open_virtual_bus(self.channel, fd=False))

    def _new_app(self) -> ControllerApp:
        bus: Any = open_virtual_bus(self.channel, fd=False)
        if self.send_windows:
            bus = FaultyBus(bus, self.send_windows, self.clock)
            self.buses.append(bus)
        app = ControllerApp(self.hil, bus=bus, log=self.log, strategy=self.strategy,
                            can_log_path=self.log_path if not self.apps else None)
        app.port.log_channel = self.hil.can.channel      # not the private channel's name
        prio = self.hil.plant.realtime_priority      # on the plant thread's real-time footing
        cpu = self.hil.plant.realtime_cpu
        if prio is not None or cpu is not None:
            app.realtime_options = RealtimeOptions(
                scheduling=prio is not None, priority=prio or 50, lock_memory=False,
                cpus=None if cpu is None else (cpu,))
        self.apps.append(app)
        return app

    def start(self, realtime: bool) -> None:
        self.app = self._new_app()
        if realtime:
            self.thread = threading.Thread(target=self.app.serve,
                                           kwargs={"install_signals": False}, daemon=True)
            self.thread.start()

    def stop(self) -> None:
        """As if the process died (controller-restart): no last frames."""
        if self.app is not None:
            self.app.kill()
        self.app = None

    def pump(self, now_s: float) -> int:
        if self.app is None:
            return 0
        self.app.port.log_time_s = now_s
        return self.app.pump(now_s)

    def finish(self) -> dict:
        if self.app is not None:
            if self.thread is not None:
                self.app.stop_event.set()
                self.thread.join(5.0)
            else:
                self.app.shutdown()
        stats = self.apps[-1].service.stats()
        stats["restarts"] = len(self.apps) - 1
        stats["send_dropped"] = sum(a.send_dropped for a in self.apps)
        if self.buses:
            stats["send_attempts"] = sum(b.attempts for b in self.buses)
            stats["send_refused"] = sum(b.refused for b in self.buses)
        return stats


class _Processes:
    """The controller as its own ``mrhil controller`` process (killed and started again for a
    controller restart); its JSON log goes to a temporary file, read back at the end."""

    def __init__(self, hil: HilConfig, strategy: str, specs: Sequence[FaultSpec],
                 command: list[str] | None):
        self.hil, self.strategy, self.specs = hil, strategy, specs
        self.command = command
        self.tmp = tempfile.mkdtemp(prefix="mrhil-loop-")
        self.procs: list[subprocess.Popen] = []
        self.logs: list[str] = []
        self.errs: list[Any] = []

    def plant_port(self, log_path: str | None) -> CanPort:
        return CanPort(open_bus(self.hil.can), log_path)

    @property
    def pid(self) -> int | None:
        return self.procs[-1].pid if self.procs else None

    def start(self, realtime: bool) -> None:
        n = len(self.procs)
        lp = os.path.join(self.tmp, f"controller-{n}.jsonl")
        cmd = list(self.command or [sys.executable, "-m", "mrhil.cli", "controller"])
        cmd += ["--config", self.hil.source, "--strategy", self.strategy, "--json-log", lp,
                "--interface", self.hil.can.interface, "--channel", str(self.hil.can.channel)]
        for s in self.specs if not n else ():   # T counts from its first received frame
            if s.kind == "send-error":
                cmd += ["--inject", s.text]
        err = open(os.path.join(self.tmp, f"controller-{n}.stderr"), "w+")
        self.logs.append(lp)
        self.errs.append(err)
        self.procs.append(subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                           stdout=subprocess.DEVNULL, stderr=err))

    def stop(self) -> None:
        self.procs[-1].kill()            # SIGKILL: the process dies, no last frames
        self.procs[-1].wait()

    def wait_on_bus(self, port, timeout_s: float) -> None:
        """Until the controller is on the bus (its first frame: the start-up status)."""
        t_end = time.monotonic() + timeout_s
        proc = self.procs[-1]
        while time.monotonic() < t_end:
            if proc.poll() is not None:
                tail = " ".join(str(e) for e in read_json_lines(self.logs[-1])[-3:])
                raise RuntimeError(f"controller exited with {proc.returncode}: {tail}")
            if port.recv(0.1) is not None:
                return
        raise RuntimeError("controller did not appear on the bus")

    def finish(self) -> dict:
        for p in self.procs:
            if p.poll() is None:
                p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.events = [e for lp in self.logs for e in read_json_lines(lp)]
        stderr_tail: list[str] = []
        for err in self.errs:
            err.seek(0)
            stderr_tail = (stderr_tail + err.read().splitlines())[-5:]
            err.close()
        shutil.rmtree(self.tmp, ignore_errors=True)
        stops = [e for e in self.events if e.get("event") == "stop"]
        stats = dict(stops[-1]) if stops else {}
        stats["returncodes"] = [p.returncode for p in self.procs]
        stats["returncode"] = self.procs[-1].returncode if self.procs else None
        stats["restarts"] = len(self.procs) - 1
        stats["stderr_tail"] = stderr_tail
        stats["log_tail"] = self.events[-5:]
        return stats


class _External:
    """No controller started here: the plant alone on the configured bus (`mrhil plant`),
    against a controller started elsewhere."""
    pid = None

    def __init__(self, hil: HilConfig):
        self.hil = hil
        self.events: list[dict] = []

    def plant_port(self, log_path: str | None) -> CanPort:
        return CanPort(open_bus(self.hil.can), log_path)

    def start(self, realtime: bool) -> None:
        pass

    def stop(self) -> None:
        pass

    def finish(self) -> dict:
        return {}


def run_loop(hil: HilConfig, sc: Scenario, *, clock: str = "lockstep", controller: str = "auto",
             faults: Sequence[FaultSpec] = (), log_path: str | None = None,
             controller_log=None, mutate=None, plant_class: type = PlantSim,
             plant_writer=None, around: Callable[[int | None], AbstractContextManager] | None = None,
             controller_command: list[str] | None = None,
             startup_timeout_s: float = 120.0, channel: str | None = None,
             progress: Callable[[int, int], None] | None = None) -> LoopResult:
    """One scenario through the loop (see the module docstring).

    ``controller_log``: where an in-process controller writes its JSON events (default: kept
    in memory); ``mutate``: a plant hook ``(k, frame) -> frames`` (faults bring their own);
    ``plant_class``: a PlantSim subclass (the soak's plant keeps no records); ``plant_writer``:
    a python-can listener given every frame the plant sends and receives; ``around(pid)``: a
    context manager around the plant's run (pid: the controller process, None in-process).
    ``controller``: ``auto`` (as the interface says) or ``external`` (start none: the plant
    alone on the configured bus, `mrhil plant`).
    ``channel``: in-process only, the virtual channel both ends use (default: a fresh private
    one); a bus opened on it beforehand (``open_virtual_bus(channel)``: a monitor, a test)
    receives every frame of the loop (a lockstep run queues them until it is read).
    ``progress(step, n_steps)``: called by the plant every 100 steps (a progress bar).
    """
    if clock not in ("lockstep", "realtime"):
        raise ValueError(f"clock {clock!r}: lockstep or realtime")
    system = sc.system(hil.system)
    hil = replace(hil, system=system)
    specs = parse_specs([s.text for s in faults], sc.duration_s) if faults else []
    if specs and mutate is not None:
        raise ValueError("faults bring their own plant hook; pass faults or mutate, not both")
    codec = make_codec(hil.can)
    inj = FaultInjector(hil, codec, specs, clock) if specs else None
    events = controller_log if controller_log is not None else EventLog()
    realtime = clock == "realtime"
    in_process = hil.can.interface == "virtual" and controller != "external"
    if controller == "external":
        ctl: Any = _External(hil)
    elif in_process:
        ctl = _InProcess(hil, sc.strategy, events, log_path,
                              inj.windows("send-error") if inj else [],
                              inj.run_time if inj else (lambda: None), channel)
    else:
        ctl = _Processes(hil, sc.strategy, specs, controller_command)
    port: Any = ctl.plant_port(None if in_process else log_path)
    if plant_writer is not None:
        port.writer = plant_writer
    if inj is not None:
        port = TapPort(port, inj)
    # the plant exists before the controller starts, so that its first frame follows the
    # controller's start at once (a corner silent for the E2E timeout is a fault)
    roads = scenario_roads(hil, sc)
    if hil.vehicle_full is not None:          # the plant factory: the 7-DOF car on 4 corners
        from mrhil.rig import full_plant
        roads = full_plant.scenario_roads(hil, sc)
        plant_class = full_plant.FullPlantSim if plant_class is PlantSim else plant_class
    plant = plant_class(hil, sc.strategy, roads, port, mutate=inj.mutate if inj else mutate)
    plant.progress = progress
    if inj is not None:
        inj.bind(plant)
        inj.on_controller_stop = ctl.stop
        inj.on_controller_start = lambda: ctl.start(realtime)
    # on the wall clock with the controller in a thread: the GIL changes hands within 0.1 ms
    # (Python's 5 ms default would hold a thread whose deadline came behind the other's work)
    gil = plant_clock.switch_interval(REALTIME_SWITCH_INTERVAL_S if realtime and in_process
                                      else None)
    with gil:
        try:
            ctl.start(realtime)
            if in_process:
                if realtime:
                    time.sleep(0.05)
            elif controller != "external":
                ctl.wait_on_bus(port.port if inj else port, startup_timeout_s)
            with (around(None if in_process else ctl.pid) if around else nullcontext()):
                if realtime:
                    plant.run_realtime()
                else:
                    plant.run_lockstep(pump=ctl.pump if in_process else None,
                                       expect_controller=controller == "external")
        finally:
            controller = ctl.finish()
            plant.port.close()
    loop = plant.loop_stats()
    ev = getattr(events, "events", []) if in_process else ctl.events
    fault_list: list[dict] = []
    if inj is not None:
        loop["observed"] = inj.summary()
        ev_clock = "run" if in_process and not realtime or controller == "external" else "wall"
        fault_list = evaluate(inj, specs, ev, ev_clock, sc.duration_s)
    return LoopResult(plant.records(), loop, controller, fault_list, plant, list(ev))
