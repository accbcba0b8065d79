"""The controller service's functional core: bus frames in, frames out, no I/O.

``handle(can_id, data, timestamp_s)``: one received frame -> the frames to send (the command
answering a sensor frame); ``tick(now_s)``: the watchdog and the periodic frames. The shell
(:mod:`mrhil.service.app`) owns the bus, the clock and the logs.

Safety promises (docs/fault-matrix.md, tests/test_hil_service.py):
- a frame the E2E check rejects never changes any state but the statistics;
- a corner whose inputs are missing (timeout), rejected (channel invalid), implausible (range,
  non-finite, sensor fault bits, stuck), or whose controller raised, is latched into fail-safe:
  it is commanded ``fail_safe_current_a`` with mode FAIL_SAFE, and the fault is reported;
- it recovers only after its inputs have been good for ``recovery_debounce_s``;
- every command is within [I_min, I_max] and slew-limited, whatever happened;
- while a corner is latched it is commanded fail-safe at least once per control period, whether
  or not its frames arrive (``tick`` fills the periods that ``handle`` did not answer);
- a frame with one of the controller's own transmit ids comes from another node: FORGED_FRAME;
- a second sender on a sensor id (counter regression, a jump the elapsed time does not explain,
  a repeat with other data: E2E_INVALID; more frames than periods: FORGED_FRAME) is caught by
  service/guards.py independently of E2E; one frame is used and answered per corner per period;
- with authentication on, a mode request is acted on only if its SecOC MAC and freshness are
  good (mrhil.wire.secoc); a failure is counted, reported (AUTH_FAILED) and ignored;
- the service transmits only the ids in ``tx_ids`` and acts only on the ids it listens to;
- nothing raised inside ``handle`` or ``tick`` escapes: it becomes a CONTROLLER_EXCEPTION fault.
"""

from __future__ import annotations

import time

from mrhil.config import SystemConfig
from mrhil.control.controller import CornerController, build_controller, limit_current
from mrhil.control.fast import lean_controller
from mrhil.control.modal import modal_corner_controller
from mrhil.control.registry import SERVICE_STRATEGIES
from mrhil.service.codes import SELF_CLEARING, STRATEGY_MODE, WIRE_STRATEGY, FaultCode  # noqa: F401
from mrhil.service.config import CORNERS, ControllerServiceConfig, HilConfig, corner_vehicle, make_codec
from mrhil.service.consistency import ConsistencyMonitor, watch
from mrhil.service.faults import ServiceFaults
from mrhil.service.frameauth import frame_auth
from mrhil.service.guards import SecondSenderGuard, own_id_frame, screen
from mrhil.service.hotpath import hot_path
from mrhil.service.modal import modal_layer
from mrhil.service.modes import ModeRequests
from mrhil.service.plausibility import PlausibilityCheck
from mrhil.service.report import service_stats, status_messages
from mrhil.service.selection import ModeSelection
from mrhil.service.slots import CornerSlot
from mrhil.service.stats import Percentiles
from mrhil.service.switching import StrategySwitch
from mrhil.wire.codec import Codec, Frame, Reason
from mrhil.wire.e2e import FrameStatus, Receiver, Sender
from mrhil.wire.messages import (
    ControllerMode,
    ControllerStats,
    ControllerStatus,
    CurrentCommand,
    ModeRequest,
    RequestedMode,
    SensorFrame,
)

__all__ = ["ControllerService", "CornerSlot", "FaultCode", "SELF_CLEARING", "STRATEGY_MODE",
           "WIRE_STRATEGY"]


class ControllerService(ModeSelection):
    """The controller process's logic for 1..4 corners (I/O-free: frames in, frames out).

    ``handle(can_id, data, timestamp_s)`` and ``tick(now_s)`` are the public API (stable: outside
    scripts drive the service through them); both return the frames to send and never raise.
    """

    def __init__(self, hil: HilConfig, codec: Codec | None = None, inverse_factory=None,
                 strategy: str | None = None):
        self.hil = hil
        self.cfg: ControllerServiceConfig = hil.controller
        self.system: SystemConfig = hil.system
        self.codec = codec or make_codec(hil.can)
        self.sender = Sender(self.codec)
        self.dt = self.system.control.period_s
        d = self.system.damper
        self.i_min, self.i_max = d.current_min_a, d.current_max_a
        self.max_step_a = self.system.control.slew_rate_a_per_s * self.dt
        self.fail_safe_a = min(max(self.cfg.fail_safe_current_a, self.i_min), self.i_max)
        self.passive_a = min(max(self.system.control.baselines.passive_current_a, self.i_min),
                             self.i_max)
        self.inverse_factory = inverse_factory
        self.events: list[dict] = []
        self.faults = ServiceFaults(self.events, self.cfg.recovery_debounce_s)
        names = [self.codec.spec_for(SensorFrame, c).name for c in self.cfg.corners]
        names.append(self.codec.spec_for(ModeRequest).name)
        self.receiver = Receiver(self.codec, hil.can.e2e, control_period_s=self.dt, names=names)
        self._slot_by_id = {self.codec.frame_id(SensorFrame, c): c for c in self.cfg.corners}
        self._sensor_channels = {c: self.receiver.channel_for(SensorFrame, c)
                                 for c in self.cfg.corners}
        # transmit whitelist: the commands of this controller's corners, its status and stats
        self._own_cmd_ids = {self.codec.frame_id(CurrentCommand, c): c for c in self.cfg.corners}
        own_service_ids = {self.codec.frame_id(ControllerStatus),
                           self.codec.frame_id(ControllerStats)}
        self.tx_ids = frozenset(self._own_cmd_ids) | frozenset(own_service_ids)
        self._tx_names = {sp.frame_id: sp.name for sp in self.codec.specs if sp.frame_id in self.tx_ids}
        self.rx_ids = frozenset(self.receiver.channels)
        self.plausibility = PlausibilityCheck(self.cfg.plausibility, self.codec)
        self.forged_frames = 0
        self.modes = ModeRequests(self.cfg, self.codec, self.faults, self.events, hil.source)
        self.frameauth = frame_auth(hil, self.codec, self.events, self.receiver)  # MAC or plain
        self.strategy = strategy or self.cfg.strategy
        # every strategy pre-built per corner, switches debounced (service/switching.py)
        self.switch = StrategySwitch()
        self.modal = modal_layer(hil)      # controller.modal_layer (service/modal.py) or None
        self._lean = {c: {n: self._new_controller(n, c) for n in SERVICE_STRATEGIES}
                      for c in self.cfg.corners}
        self.slots = {c: CornerSlot(c, self._lean[c][self.strategy], last_cmd_a=self.fail_safe_a)
                      for c in self.cfg.corners}
        for slot in self.slots.values():
            slot.controller.commanded(slot.last_cmd_a)
        # per corner: second-sender detection (guards.py), stream plausibility (consistency.py)
        self.guards = {c: SecondSenderGuard(self.dt) for c in self.cfg.corners}
        tau = self.system.damper.coil_time_constant_s
        self.monitors = {c: ConsistencyMonitor(self.dt, tau) for c in self.cfg.corners}
        # the last 2048 samples: the once-a-second stats event sorts them inside the loop
        self.step_us, self.latency_us = Percentiles(2048), Percentiles(2048)
        self.frames_in = 0
        self.frames_out = 0
        self.send_errors = 0
        self.log_errors = 0        # JSON-log and frame-log write errors (the shell sets it)
        self.realtime_bits = 0     # what the real-time loop was granted (ControllerStats)
        self._exceptions = 0
        self.status_period = self.codec.cycle_time_s(ControllerStatus)
        self.next_status_s: float | None = None
        self.next_log_s: float | None = None
        self.loop_times: list[float] = []
        self.started_s: float | None = None
        # the handler's fast twin for nominal sensor frames (None: the reference for all)
        self._hot = hot_path(self)

    @property
    def service_faults(self) -> FaultCode:
        return self.faults.flags

    @property
    def exceptions(self) -> int:
        return self._exceptions + self.modes.exceptions

    auth = property(lambda self: self.modes.auth)

    def _new_controller(self, strategy: str, corner: int) -> CornerController:
        """The corner's controller (with its own corner's quarter car on a full car), run by
        the engine the system file names (``control.engine``: the flat Python step or the C
        core, both tested equal to the reference; ``.reference`` is the readable one)."""
        inverse = self.inverse_factory() if self.inverse_factory else None
        s, vehicle = self.system, corner_vehicle(self.hil, corner)
        ctl = build_controller(strategy, vehicle, s.control, s.damper, inverse=inverse,
                               estimator_kind="kalman")   # the frames are all it has
        if self.modal is not None:         # the modal layer: reference engine throughout
            return (modal_corner_controller(ctl, self.modal, corner)
                    if strategy == self.cfg.modal_layer else ctl)
        return lean_controller(ctl, s.control.engine)

    def _event(self, kind: str, **fields) -> None:
        self.events.append({"event": kind, **fields})

    def drain_events(self) -> list[dict]:
        ev, self.events[:] = list(self.events), []
        return ev

    # ------------------------------------------------------------------ modes
    # ------------------------------------------------------------------ faults
    def _raise(self, slot: CornerSlot, code: FaultCode, now_s: float, detail: str = "") -> None:
        slot.latch(code, now_s, detail, self.events)

    def send_failed(self, now_s: float, detail: str | None) -> None:
        """The shell could not send (bus-off, queue full): SEND_ERROR while it lasts."""
        self.send_errors += 1
        self.faults.raise_(FaultCode.SEND_ERROR, now_s, detail or "")

    def send_recovered(self, now_s: float, dropped: int) -> None:
        self.faults.clear(FaultCode.SEND_ERROR, now_s, dropped=dropped)

    # ------------------------------------------------------------------ output
    def _command(self, slot: CornerSlot, target: float, now_s: float | None = None) -> Frame | None:
        """The one output stage: every current command passes the limiter here, once."""
        current = limit_current(target, slot.last_cmd_a, self.i_min, self.i_max, self.max_step_a)
        slot.last_cmd_a = current
        slot.controller.commanded(current)
        if now_s is not None:
            slot.last_cmd_s = now_s
        mode = self.mode_for(slot)
        if mode is ControllerMode.FAIL_SAFE:
            slot.fail_safe_cmds += 1
        return self._encode_command(slot, current, mode)

    def _encode_command(self, slot: CornerSlot, current: float, mode: ControllerMode
                        ) -> Frame | None:
        try:
            frame = self.frameauth.sign(self.sender.encode(
                CurrentCommand(slot.corner, current, mode, slot.last_counter)))
        except Exception as exc:   # an encoder refusal is a bug, never a crash of the service
            self._exceptions += 1
            self._event("encode_error", corner=CORNERS[slot.corner], error=str(exc))
            return None
        self.frames_out += 1
        return frame

    # ------------------------------------------------------------------ frames in
    def handle(self, can_id: int, data, timestamp_s: float, is_extended: bool = False,
               is_remote: bool = False) -> list[Frame]:
        """One received frame -> the frames to send now. Never raises."""
        try:
            if self._hot is not None and not is_extended and not is_remote:
                out = self._hot(can_id, data, timestamp_s)   # nominal frames (hotpath.py)
                if out is not None:
                    return out
            return self._handle(can_id, data, timestamp_s, is_extended, is_remote)
        except Exception as exc:   # last line of defence: fail-safe every corner
            self._exceptions += 1
            self._event("exception", t_s=round(timestamp_s, 6), where="handle", error=repr(exc))
            out = []
            for slot in self.slots.values():
                self._raise(slot, FaultCode.CONTROLLER_EXCEPTION, timestamp_s, repr(exc))
                f = self._command(slot, self.fail_safe_a, timestamp_s)
                if f is not None:
                    out.append(f)
            return out

    def _handle(self, can_id, data, now_s, is_extended, is_remote) -> list[Frame]:
        self.frames_in += 1
        if self.started_s is None:
            self.started_s = now_s
        if is_remote:
            self.receiver.ignored += 1
            return []
        if not is_extended and can_id in self.tx_ids:
            own_id_frame(self, can_id, now_s)
            return []
        if can_id == self.modes.frame_id and not is_extended:
            if self.modes.auth is not None:
                res = self.modes.authenticate(self.receiver.channels[can_id], can_id, data, now_s)
            else:
                res = self.receiver.feed(can_id, data, now_s, is_extended)
            wanted = self.modes.on_result(res, now_s)
            if wanted is not None:
                self.set_strategy(wanted, now_s)
            return []
        ch = None if is_extended else self.receiver.channels.get(can_id)
        timeouts = ch.timeouts if ch is not None else 0
        res = self.frameauth.feed(ch, can_id, data, now_s, is_extended)   # CRC, MAC, E2E
        if res.status is FrameStatus.UNKNOWN:
            return []
        slot = self.slots[self._slot_by_id[can_id]]
        assert ch is not None      # a sensor channel (UNKNOWN otherwise)
        if ch.timeouts != timeouts and slot.ever_valid:
            # the gap was noticed at this frame, before the watchdog's tick saw it
            self._raise(slot, FaultCode.SENSOR_TIMEOUT, now_s,
                        f"no good {ch.spec.name} for {ch.timeout_s * 1e3:.1f} ms "
                        f"(seen when the next frame came)")
        if not screen(self, slot, res, can_id, data, now_s):
            return []            # a second sender's frame, or a second one this period: unused
        if not res.accepted:
            self._on_rejected(slot, res, data, now_s)
            return []            # a rejected frame is not answered and changes nothing
        return self._on_sensor(slot, res, data, now_s)

    def _on_rejected(self, slot: CornerSlot, res, data, now_s: float) -> None:
        rej = res.rejection
        if self.frameauth.is_auth_failure(rej):
            self._raise(slot, FaultCode.AUTH_FAILED, now_s, f"{rej.reason.value}: {rej.detail}")
        elif (rej.reason is Reason.COUNTER_REPEATED and slot.ever_valid
                and bytes(data) != slot.last_data):
            # same counter, other data: two senders on this id, or a stuck counter
            self._raise(slot, FaultCode.E2E_INVALID, now_s,
                        "alive counter repeated with different data: a second sender on "
                        "this id or a node whose counter is stuck")
        elif not res.valid and slot.ever_valid:
            self._raise(slot, FaultCode.E2E_INVALID, now_s, f"{rej.reason.value}: {rej.detail}")

    def _on_sensor(self, slot: CornerSlot, res, data, now_s: float) -> list[Frame]:
        msg: SensorFrame = res.decoded.message
        slot.last_counter = res.decoded.counter
        slot.last_data = bytes(data)
        code, why = self.plausibility.check(slot.stuck, msg)
        if code:
            self._raise(slot, code, now_s, why)
        elif not res.valid and slot.ever_valid and not slot.latched:
            # (a latched corner whose channel is re-validating after a timeout or bad frames
            # stays latched, and its debounce starts only once the channel is VALID again)
            self._raise(slot, FaultCode.E2E_INVALID, now_s, "channel not valid")
        # before its channel is first VALID (start-up) a corner gets the fail-safe current
        # without a latched fault; from then on a channel that is not VALID is a fault
        slot.ever_valid = slot.ever_valid or res.valid
        target = self.fail_safe_a
        if not code:
            t0 = time.perf_counter()
            try:
                current = slot.controller.target(msg.body_acc_m_s2, msg.wheel_acc_m_s2,
                                                 msg.stroke_m)
            except Exception as exc:
                self._exceptions += 1
                self._raise(slot, FaultCode.CONTROLLER_EXCEPTION, now_s, repr(exc))
                slot.controller.reset(current_a=slot.last_cmd_a)
            else:
                self.step_us.add((time.perf_counter() - t0) * 1e6)
                slot.steps += 1
                # (watch: implausible as a stream -> latched, fail-safe: service/consistency.py)
                if not watch(self, slot, msg, now_s) and res.valid:
                    slot.good_input(now_s, self.cfg.recovery_debounce_s, self.events)
                mode = self.mode_for(slot)
                if not res.valid:
                    pass                       # start-up: fail-safe until the channel is VALID
                elif mode is ControllerMode.PASSIVE:
                    target = self.passive_a
                elif mode is not ControllerMode.FAIL_SAFE:
                    target = current
        frame = self._command(slot, target, now_s)
        return [frame] if frame is not None else []

    # ------------------------------------------------------------------ periodic
    def tick(self, now_s: float) -> list[Frame]:
        """Watchdog and periodic frames; call at least once per control period. Never raises."""
        try:
            return self._tick(now_s)
        except Exception as exc:
            self._exceptions += 1
            self._event("exception", t_s=round(now_s, 6), where="tick", error=repr(exc))
            return []

    def _tick(self, now_s: float) -> list[Frame]:
        out: list[Frame] = []
        if self.started_s is None:
            self.started_s = now_s
        for ch in self.receiver.check_timeouts(now_s):
            if ch.spec.frame_id in self._slot_by_id:
                slot = self.slots[self._slot_by_id[ch.spec.frame_id]]
                self._raise(slot, FaultCode.SENSOR_TIMEOUT, now_s,
                            f"no good {ch.spec.name} for {ch.timeout_s * 1e3:.1f} ms")
        # a corner with no data since start is timed out too (the channel never saw a frame)
        for slot in self.slots.values():
            ch = self._sensor_channels[slot.corner]
            if ch.last_good_s is None and now_s - self.started_s > ch.timeout_s:
                self._raise(slot, FaultCode.SENSOR_TIMEOUT, now_s, "no sensor frame since start")
        self.modes.check_timeout(now_s, self.started_s)
        if (due := self.switch.due(self.strategy, now_s)) is not None:
            self._apply_strategy(due, now_s)
        # a latched corner gets its fail-safe current every period, also when its frames are
        # missing (timeout) or rejected (nothing to answer)
        for slot in self.slots.values():
            if slot.latched and (slot.last_cmd_s is None
                                 or now_s - slot.last_cmd_s >= 0.95 * self.dt):
                f = self._command(slot, self.fail_safe_a, now_s)
                if f is not None:
                    out.append(f)
        self.faults.expire(now_s)
        if self.next_status_s is None or now_s >= self.next_status_s:
            self.next_status_s = now_s + self.status_period
            out.extend(self.status_frames())
        if self.next_log_s is None:
            self.next_log_s = now_s + self.cfg.stats_log_period_s
        elif now_s >= self.next_log_s:
            self.next_log_s = now_s + self.cfg.stats_log_period_s
            self._event("stats", t_s=round(now_s, 6), **self.stats())
        return out

    def status_frames(self) -> list[Frame]:
        """The ControllerStatus and ControllerStats frames (also sent on every status period)."""
        out = []
        for m in status_messages(self):
            try:
                out.append(self.sender.encode(m))
                self.frames_out += 1
            except Exception as exc:
                self._event("encode_error", message=type(m).__name__, error=str(exc))
        self.loop_times = self.loop_times[-1000:]
        return out

    def shutdown_frames(self) -> list[Frame]:
        """On SIGTERM/SIGINT: the fail-safe current for every corner (not one slew step
        towards it: the last command must leave the damper safe), a last status."""
        self.modes.requested = RequestedMode.SAFE
        self.modes.flush()
        out = []
        for slot in self.slots.values():
            slot.last_cmd_a = self.fail_safe_a   # the last command is the fail-safe current
            f = self._command(slot, self.fail_safe_a)
            if f is not None:
                out.append(f)
        self.frameauth.flush()      # after the last signed command
        return out + self.status_frames()

    def record_loop_time(self, seconds: float) -> None:
        self.loop_times.append(seconds)

    def record_latency(self, seconds: float) -> None:
        self.latency_us.add(seconds * 1e6)

    def stats(self) -> dict:
        return service_stats(self)
