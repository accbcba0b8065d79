"""The plant simulator on CAN: the quarter car (or the damper bench) behind the wire contract.

``PlantSim`` is the quarter-car side of the loop, per corner: road -> quarter car with the MR
damper and its coil lag -> sensor node (noise, quantisation to the wire's resolution, range
saturation, optional delay) -> sensor frame with E2E counter and CRC. It applies the latest
accepted current command of each corner. Two clocks:

- lockstep: send frame k, wait for the commands answering k (their echo counter) or a timeout,
  then advance: deterministic and as fast as the loop allows;
- realtime (mrhil/rig/plant_clock.py): one step per wall-clock period; a command that
  answers frame k and is on the bus only after the next period has started is a deadline
  miss (the plant goes on with the last command it had); a period the plant itself starts
  too late to send in (the machine held it up) is skipped: the physics advances on the last
  command, no frame is sent (``skipped_periods``).

The physics step and the sensor node run on ``plant.engine`` (HIL file; ``engine`` argument):
``reference`` the readable models (``QuarterCar.step``, ``SensorModel``, the DBC codec);
``c`` / ``python`` the fast steps of mrhil/sim/plant_step.py, the lean sensor node of
mrhil/rig/lean_node.py and the straight-line codec (encoding sensor frames, decoding commands),
tested equal to the readable node (tests/test_plant_engines.py); ``auto`` (default) is ``c``
where gcc builds it, else ``python`` (the air spring: ``reference``).
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from mrhil.config import SystemConfig
from mrhil.control.types import SensorSample
from mrhil.models.quarter_car import PlantOutputs
from mrhil.models.sensors import SensorModel, quantise
from mrhil.rig import plant_clock
from mrhil.rig.lean_node import LeanSensor
from mrhil.rig.nodes import DamperNode, NodeCrypto, NodeLimits
from mrhil.service import realtime as rt
from mrhil.service.bus import CanPort
from mrhil.service.config import HilConfig, make_codec
from mrhil.service.stats import Samples
from mrhil.sim import plant_step
from mrhil.sim.offline import make_plant
from mrhil.sim.record import RunRecord
from mrhil.wire.codec import Codec
from mrhil.wire.e2e import Channel, Receiver, Sender
from mrhil.wire.fastcodec import FastCodec
from mrhil.wire.messages import CurrentCommand, SensorFrame

SENSOR_FIELDS = ("body_acc_m_s2", "wheel_acc_m_s2", "stroke_m", "current_a")


def wire_sensor_config(system: SystemConfig, codec: Codec):
    """The system's sensor model with its quantisation steps set to the wire's resolution."""
    steps = {f: codec.signal_for(SensorFrame, f).scale for f in SENSOR_FIELDS}
    return replace(system.sensors, acc_step_m_s2=steps["body_acc_m_s2"],
                   stroke_step_m=steps["stroke_m"], current_step_a=steps["current_a"])


class CornerPlant:
    def __init__(self, system: SystemConfig, strategy: str, corner: int, codec: Codec,
                 road_m: np.ndarray, delay: int):
        self.corner = corner
        self.plant = make_plant(system, strategy)
        self.road = [float(v) for v in road_m]
        self.plant.reset(road_m=self.road[0])
        scfg = wire_sensor_config(system, codec)
        if corner:
            scfg = replace(scfg, seed=scfg.seed + 1000 * corner)
        self.sensors = SensorModel(scfg)
        wheel_step = codec.signal_for(SensorFrame, "wheel_acc_m_s2").scale
        self.wheel_step = wheel_step
        self.limits = {f: codec.limits(SensorFrame, f) for f in SENSOR_FIELDS}
        self.out = PlantOutputs(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self.delay = delay
        self.queue: list[SensorSample] = []
        self.command_a = 0.0
        self.rows: list[tuple] = []

    def sample(self) -> SensorFrame:
        s = self.sensors.measure(self.out)
        if self.delay:
            self.queue.append(s)
            s = self.queue.pop(0) if len(self.queue) > self.delay else self.queue[0]
        vals = []
        for f, v in zip(SENSOR_FIELDS, (s.body_acc_m_s2, s.wheel_acc_m_s2, s.stroke_m, s.current_a)):
            if f == "wheel_acc_m_s2":
                v = quantise(v, self.wheel_step)
            lo, hi = self.limits[f]
            vals.append(min(max(v, lo), hi))        # a real sensor saturates at its range
        return SensorFrame(self.corner, *vals)

    def advance(self, k: int) -> None:
        self.out = o = self.plant.step(self.road[k + 1], self.command_a)
        self.rows.append((o.body_acc_m_s2, o.wheel_acc_m_s2, o.stroke_m, o.stroke_velocity_m_s,
                          o.tire_load_n, o.damper_force_n, self.command_a, o.coil_current_a,
                          self.road[k + 1]))

    def record(self, strategy: str, dt: float, info: dict, rows=None) -> RunRecord:
        """``rows`` (n x 9): the record of a fast step (else this corner's own rows)."""
        r = rows if rows is not None else np.array(self.rows) if self.rows else np.zeros((0, 9))
        n = len(r)
        return RunRecord(strategy=strategy, t_s=np.arange(1, n + 1) * dt, road_m=r[:, 8],
                         body_acc_m_s2=r[:, 0], wheel_acc_m_s2=r[:, 1], stroke_m=r[:, 2],
                         stroke_velocity_m_s=r[:, 3], tire_load_n=r[:, 4],
                         damper_force_n=r[:, 5], current_cmd_a=r[:, 6], current_coil_a=r[:, 7],
                         info=dict(info))


class PlantSim:
    """The quarter-car plant of 1..4 corners on a CAN port."""

    engine: str | None = None      # a subclass's fixed engine (None: the HIL file's)

    def __init__(self, hil: HilConfig, strategy: str, roads: dict[int, np.ndarray],
                 port: CanPort, codec: Codec | None = None, mutate=None,
                 engine: str | None = None):
        self.hil = hil
        self.system = hil.system
        self.dt = self.system.control.period_s
        self.codec = codec or make_codec(hil.can)
        self.port = port
        self.strategy = strategy
        self.engine = plant_step.resolve(engine or self.engine or hil.plant.engine,
                                         self.system.vehicle.spring_model == "adiabatic")
        self.lean = self.engine != "reference"
        # the lean node encodes and decodes through the straight-line codec (same frames)
        self.wire = FastCodec(self.codec) if self.lean else self.codec
        self.sender = Sender(self.wire)
        names = [self.codec.spec_for(CurrentCommand, c).name for c in roads]
        self.receiver = Receiver(self.codec, hil.can.e2e, control_period_s=self.dt, names=names)
        self.crypto = NodeCrypto.build(hil, self.codec, list(roads))   # None: plain frames
        self._make_nodes(list(roads))
        self.corners = {c: CornerPlant(self.system, strategy, c, self.codec, road,
                                       hil.plant.sensor_delay_periods)
                        for c, road in roads.items()}
        self.n_steps = min(len(r) for r in roads.values()) - 1
        self.steps: dict = {}
        self.lean_sensors: dict = {}
        if self.lean:
            self._make_lean(roads)
        self.mutate = mutate            # fault injection hook: (k, frame) -> list[Frame]
        self.sent_counter: dict[int, int] = {}
        self.sent_at: dict[int, float] = {}
        self.latency_us = self._latency_store()
        self.deadline_misses = 0
        self.misses: list[tuple[int, int, int, int, int]] = []   # realtime: plant_clock.note_miss
        self.skipped_periods = 0       # realtime: periods this plant itself was too late to send
        self.skips: list[tuple[int, int, int, int, int]] = []   # realtime: plant_clock.note_skip
        self.shifts: list[tuple[int, int, int]] = []      # realtime: plant_clock.note_shift
        self.schedule_shift_ns = 0     # realtime: how far the schedule moved (late sends)
        self.run_in_lost = 0           # realtime: periods lost in the run-in (plant_clock)
        self.run_in_periods = 0        # realtime: the run-in's length, periods
        self.lockstep_timeouts = 0
        self.commands_rejected = 0
        self.frames_sent = 0
        self.t_start = None
        self.progress = None           # optional (step, n_steps) callback, every 100 steps
        self.wall_clock = False        # the damper nodes' clock: simulation time (lockstep) or wall
        self.realtime_granted: dict | None = None   # run_realtime: what the kernel granted
        self.realtime_cpu_s: float | None = None     # run_realtime: this thread's CPU time
        self._k = 0

    # -- the nodes' life cycle (fault runs) ---------------------------------------------
    def reboot_nodes(self, corners=None) -> None:
        """The sensor and damper nodes boot again: fresh alive counters and receive state.
        ``corners``: only those corners' nodes (one node reboots, the others go on)."""
        if corners is not None:
            self._reboot_corners(corners)
            return
        names = [ch.spec.name for ch in self.receiver.channels.values()]
        self.sender = Sender(self.wire)
        self.receiver = Receiver(self.codec, self.hil.can.e2e, control_period_s=self.dt,
                                 names=names)
        self._make_nodes(list(self.nodes))

    def _make_nodes(self, corners) -> None:
        """The damper nodes: own I_max and fail-safe current, E2E + MAC check (mrhil.rig.nodes)."""
        lim = NodeLimits(self.system.damper.current_max_a, self.hil.controller.fail_safe_current_a,
                         timeout_periods=int(self.hil.can.e2e.timeout_periods))
        self.nodes = {c: DamperNode(self.codec, c, lim,
                                    self.receiver.channel_for(CurrentCommand, c),
                                    self.crypto.verifier if self.crypto else None,
                                    self.wire.decode, self.lean) for c in corners}
        self._node_by_id = {n.spec.frame_id: (c, n) for c, n in self.nodes.items()}

    def _reboot_corners(self, corners) -> None:
        for c in corners:
            # that sensor node's alive counter from 0 (wire.e2e.Sender: one per message, corner)
            self.sender._next.pop((SensorFrame, c), None)
            old = self.receiver.channel_for(CurrentCommand, c)
            fresh = Channel(old.spec, old.params, old.period_s)
            self.receiver.channels[old.spec.frame_id] = fresh
            self.receiver._by_name[old.spec.name] = fresh
            node = self.nodes[c]
            self.nodes[c] = DamperNode(self.codec, c, node.limits, fresh,
                                       self.crypto.verifier if self.crypto else None,
                                       self.wire.decode, self.lean)
        self._node_by_id = {n.spec.frame_id: (c, n) for c, n in self.nodes.items()}

    def coil_off(self, corners=None) -> None:
        """The damper nodes (``corners``: only those) are unpowered: no coil current until the
        next command."""
        for c, cp in self.corners.items():
            if corners is not None and c not in corners:
                continue
            cp.command_a = 0.0
            self.nodes[c].off = True

    # -- one step, in parts -------------------------------------------------------------
    def send_sensors(self, k: int) -> None:
        # first take what is already waiting (late answers, status frames, commands queued
        # before this plant started): they answer earlier frames. Without this a backlog of 16
        # or more frames would make a stale command echo frame k's counter (it wraps at 16)
        # and be taken for its answer, so the plant would run on commands 16 periods old.
        # (The wall-clock driver, plant_clock.run, takes them through its Arrivals instead.)
        self._k = k
        self._drain()
        self.transmit(self.prepare_sensors(k))

    def prepare_sensors(self, k: int) -> list:
        """Sample k of every corner, encoded and signed (the frames of :meth:`transmit`)."""
        lean = self.lean_sensors
        out = []
        for c, cp in self.corners.items():
            if lean:
                o = cp.out                         # the fast step's row
                frame = self.sender.encode(lean[c].frame(o[0], o[1], o[2], o[7]))
            else:
                frame = self.sender.encode(cp.sample())
            frame = self.crypto.sign(frame) if self.crypto else frame      # the sensor node signs
            out.append((c, frame.counter, [frame] if self.mutate is None else self.mutate(k, frame)))
        return out

    def transmit(self, prepared: list) -> None:
        now = time.perf_counter()
        for c, counter, frames in prepared:
            self.sent_counter[c] = counter
            self.sent_at[c] = now
            for f in frames:
                if self.port.send(f):
                    self.frames_sent += 1

    def _drain(self) -> None:
        msg = self.port.recv(0.0)
        while msg is not None:
            self._on_frame(msg, None)
            msg = self.port.recv(0.0)

    def _on_frame(self, msg, waiting: set | None, arrival_s: float | None = None) -> None:
        """Apply one received frame: the latest command of its corner; an answer to the frame
        just sent (its echo counter) is taken off ``waiting``. ``arrival_s``: when it reached
        this host on ``time.perf_counter`` (None: now), on the wall clock only."""
        hit = None if msg.is_extended_id else self._node_by_id.get(msg.arbitration_id)
        if hit is None:
            return                      # not a command of this plant's corners
        c, node = hit
        if self.wall_clock:
            t_s = arrival_s if arrival_s is not None else time.perf_counter()
        else:
            t_s = (self._k + 0.25) * self.dt
        decoded = node.feed(msg.data, t_s)
        cp = self.corners[c]
        cp.command_a = node.current_a   # clamped to the node's I_max, or its fail-safe
        if decoded is None:
            self.commands_rejected += 1
            return
        cmd: CurrentCommand = decoded.message
        if waiting is not None and cmd.corner in waiting and \
                cmd.echo_counter == self.sent_counter.get(cmd.corner):
            got_s = arrival_s if arrival_s is not None else time.perf_counter()
            self.latency_us.append((got_s - self.sent_at[cmd.corner]) * 1e6)
            waiting.discard(cmd.corner)

    def take_commands(self, timeout_s: float, k: int) -> bool:
        """Receive commands until every corner's answer to frame k is in, or the timeout."""
        waiting = set(self.corners)
        deadline = time.perf_counter() + timeout_s
        while waiting:
            remaining = deadline - time.perf_counter()
            msg = self.port.recv(max(0.0, remaining))
            if msg is None:
                if remaining <= 0:
                    break
                continue
            self._on_frame(msg, waiting)
        if waiting:
            self.lockstep_timeouts += 1
            return False
        return True

    def _make_lean(self, roads) -> None:
        """The fast steps (one per corner) and the lean sensor nodes."""
        for c, cp in self.corners.items():
            self.steps[c] = plant_step.quarter_step(cp.plant, roads[c], self.engine)
        self._lean_sensors()

    def _lean_sensors(self) -> None:
        for c, cp in self.corners.items():
            cp.out = [0.0] * 9
            self.lean_sensors[c] = LeanSensor(cp, self.n_steps + 1)

    def advance(self, k: int) -> None:
        steps = self.steps
        for c, cp in self.corners.items():
            node = self.nodes[c]
            node.period()
            cp.command_a = node.current_a  # missing commands: the node's fail-safe
            if steps:
                cp.out = steps[c].step(k, cp.command_a)
            else:
                cp.advance(k)

    # -- drivers ------------------------------------------------------------------------
    # lockstep against a controller elsewhere (`mrhil plant`): no answer at all to the first
    # frames means nobody is there; say so instead of timing out every step of the run
    NO_CONTROLLER_STEPS = 20

    def run_lockstep(self, pump=None, expect_controller: bool = False) -> None:
        """``pump(now_s)`` lets an in-process controller answer (the simulation clock);
        ``expect_controller``: raise InputError if the first NO_CONTROLLER_STEPS frames get no
        answer at all (no controller on the bus)."""
        timeout = self.hil.plant.lockstep_timeout_s
        for k in range(self.n_steps):
            if expect_controller and k == self.NO_CONTROLLER_STEPS and \
                    self.lockstep_timeouts == k:
                from mrhil.errors import InputError
                raise InputError(
                    f"no controller answered the first {k} sensor frames on "
                    f"{self.hil.can.interface}:{self.hil.can.channel} (each waited "
                    f"{timeout:g} s); start `mrhil controller` with the same bus first")
            if self.progress is not None and k % 100 == 0:
                self.progress(k, self.n_steps)
            self.send_sensors(k)
            if pump is not None:
                pump(k * self.dt)
                self.take_commands(0.0 if pump else timeout, k)
            else:
                self.take_commands(timeout, k)
            self.advance(k)

    def _latency_store(self):
        """Where the answers' round trips go: one per corner per period, allocated before the
        clock starts (``stats.Samples``; up to 2^20 up front, then doubling)."""
        return Samples(min(self.n_steps * len(self.corners), 1 << 20))

    def run_realtime(self) -> None:
        """The wall-clock driver (mrhil/rig/plant_clock.py: answers judged by their time on
        the bus), with timer slack 1 ns and SCHED_FIFO at ``plant.realtime_priority`` where
        the kernel grants it (the scheduler class is released after the run;
        ``loop_stats()["realtime"]``)."""
        self.wall_clock = True
        cpu = self.hil.plant.realtime_cpu
        g = rt.setup(priority=self.hil.plant.realtime_priority, lock_memory=False,
                     cpus=None if cpu is None else [cpu])
        self.realtime_granted = g.as_dict()
        cpu0 = time.thread_time()
        try:
            plant_clock.run(self)
        finally:
            self.realtime_cpu_s = time.thread_time() - cpu0
            rt.release(g)

    def records(self) -> dict[int, RunRecord]:
        info = {"estimator": self.system.control.estimator.kind, "dt_s": self.dt,
                "sensor_noise": True, "wire": self.codec.kind, "plant_engine": self.engine}
        return {c: cp.record(self.strategy, self.dt, info,
                             self.steps[c].record() if c in self.steps else None)
                for c, cp in self.corners.items()}

    def loop_stats(self) -> dict:
        lat = np.array(self.latency_us) if self.latency_us else np.zeros(1)
        return {"latency_us": {"p50": round(float(np.percentile(lat, 50)), 1),
                               "p99": round(float(np.percentile(lat, 99)), 1),
                               "max": round(float(lat.max()), 1)},
                "deadline_misses": self.deadline_misses,
                "skipped_periods": self.skipped_periods,
                "run_in_lost": self.run_in_lost,
                "rephased_periods": len(self.shifts),
                "schedule_shift_ms": round(self.schedule_shift_ns / 1e6, 3),
                "lockstep_timeouts": self.lockstep_timeouts,
                "frames_sent": self.frames_sent,
                "commands_rejected": self.commands_rejected,
                "realtime": self.realtime_granted,
                "commands_e2e": self.receiver.totals()}
