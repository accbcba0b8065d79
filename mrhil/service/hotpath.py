"""The frame handler's fast twin: the nominal sensor frame in one straight function.

:meth:`ControllerService.handle` first offers each frame to :class:`HotPath`. It takes only
the nominal case, and it decides that *before it changes anything*: a sensor frame of one of
the controller's corners, as bytes, plain or authenticated, with

* no missed-period check and no timeout due on its channel, the channel VALID, a right CRC and
  every value in its DBC range (``FastCodec.sensor_values``), the E2E profile 2 counter one up
  from the last (status OK, no SYNC pending) and the state machine staying VALID;
* the second-sender guard's verdict OK (no repeat, regression, jump, rate or early frame);
* no fault bit, no value beyond its plausible limit or at the end of its range, no stuck
  accelerometer;
* with frame authentication on (``can.frame_auth``), the MAC right for the next freshness value
  and nothing else for the verifier to do: ``FrameVerifier.match``, the pure half of the
  reference's ``verify`` (no back-off pending or ending). It is checked last (the costly one).

Anything else returns None and the readable path (``ControllerService._handle``, the
reference) handles the frame from the start, so every fault path is the reference's own. When
it takes a frame, it makes the same state changes the reference makes, in the same order,
written out with the objects' attributes bound once at start-up: the E2E channel's profile 2
state and window (``mrhil.wire.e2e_fast``'s ``nominal`` and ``commit``, which the rig's damper
nodes use too), guard, stuck counters, the control step, the consistency monitor
(``ConsistencyMonitor.check``, which stays the one implementation), the limiter, the mode, the
command (``FastCodec.command_bytes``) and its alive counter; with authentication, first the
verifier's ``commit`` (verify's own state change) and the freshness file's ``maybe_save``, and
last the command signed by the service's one ``FrameSigner``. The MAC arithmetic is the one
of the wire layer (``mrhil.wire.secoc.truncated_mac``; keyed CMAC objects made at start-up). The
frames, the faults, the events and the state equal the reference's
(tests/test_service_hotpath.py, recorded streams with every fault kind, plain and
authenticated). One difference: the service's channels do not keep ``Channel.last`` (the
last accepted ``Decoded``) for frames taken here; the service reads ``slot.last_data``.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from mrhil.service.codes import FaultCode
from mrhil.service.config import CORNERS
from mrhil.service.consistency_fast import EstimatorTraits, check_and_watch
from mrhil.service.frameauth import ServiceFrameAuth
from mrhil.service.guards import RefFrame, next_slot
from mrhil.wire.codec import Frame
from mrhil.wire.e2e_fast import commit, nominal
from mrhil.wire.fastcodec import FastCodec
from mrhil.wire.messages import ControllerMode, CurrentCommand, RequestedMode, SensorFrame

if TYPE_CHECKING:
    from mrhil.service.core import ControllerService

_FAIL_SAFE = ControllerMode.FAIL_SAFE
_PASSIVE = ControllerMode.PASSIVE
_SAFE = RequestedMode.SAFE
_STANDBY = RequestedMode.STANDBY
_EXC = FaultCode.CONTROLLER_EXCEPTION
_perf = time.perf_counter


class _Corner:
    """What the hot path needs of one corner, bound once."""
    __slots__ = ("slot", "ch", "guard", "gcfg",
                 "monitor", "values", "command", "cmd_key", "cmd_id", "cmd_name", "corner",
                 "traits", "match")

    def __init__(self, svc: ControllerService, corner: int, fast: FastCodec):
        codec = svc.codec
        sid = codec.frame_id(SensorFrame, corner)
        self.corner = corner
        self.slot = svc.slots[corner]
        self.ch = svc.receiver.channels[sid]
        self.guard = svc.guards[corner]
        self.gcfg = self.guard.cfg
        self.monitor = svc.monitors[corner]
        self.traits: EstimatorTraits | None = None
        self.values = fast.sensor_values[sid]
        self.command = fast.command_bytes[corner]
        self.cmd_key = (CurrentCommand, corner)
        spec = codec.spec_for(CurrentCommand, corner)
        self.cmd_id, self.cmd_name = spec.frame_id, spec.name
        fa = svc.frameauth
        self.match = fa.verifier.match if isinstance(fa, ServiceFrameAuth) and \
            fa.verifier.covers(sid) else None


def hot_path(svc: ControllerService):
    """The fast twin of ``svc._handle`` for nominal sensor frames, or None where it does not
    apply (a state machine whose windows differ in size, a sensor id among the own ids)."""
    fast = FastCodec(svc.codec)
    corners = {}
    for c in svc.cfg.corners:
        k = _Corner(svc, c, fast)
        cfg = k.ch.sm_config
        if not (cfg.window_size_valid == len(k.ch.sm.profile_status_window)
                and k.ch.spec.frame_id not in svc.tx_ids):
            return None
        corners[k.ch.spec.frame_id] = k
    return HotPath(svc, corners).handle


def hot_taken(svc: ControllerService) -> int:
    """How many frames ``svc``'s hot path took (0 without one)."""
    return getattr(getattr(svc._hot, "__self__", None), "taken", 0)


class HotPath:
    def __init__(self, svc: ControllerService, corners: dict[int, _Corner]):
        self.svc = svc
        self.corners = corners
        self.get = corners.get
        self.taken = 0
        fa = svc.frameauth       # with authentication: the reference's verifier, state, signer
        self.auth = isinstance(fa, ServiceFrameAuth)
        if isinstance(fa, ServiceFrameAuth):
            self.commit, self.save, self.sign = fa.verifier.commit, fa.state.maybe_save, fa.signer.sign

    def handle(self, can_id, data, now_s: float) -> list[Frame] | None:
        """The frames to send for a nominal sensor frame; None (nothing changed) otherwise."""
        k = self.get(can_id)
        if k is None or (type(data) is not bytes and type(data) is not bytearray):
            return None
        svc = self.svc
        ch = k.ch
        v = k.values(data)
        if v is None:
            return None
        counter, body, wheel, stroke, coil, fault_bits = v
        # --- E2E channel (Channel.feed): no missed check, no timeout due, VALID, counter + 1
        e2e = nominal(ch, counter, now_s)
        if e2e is None:
            return None
        # --- second-sender guard (SecondSenderGuard._verdict): OK only
        g, gc = k.guard, k.gcfg
        period = g.period_s
        tokens = g.tokens if g.tokens_s is None else min(
            gc.burst_periods, g.tokens + (now_s - g.tokens_s) / period)
        ref = g.ref
        d = 0
        if ref is not None:
            if (now_s - ref.t_s) / period < gc.horizon_periods:
                d = (counter - ref.counter) % 16
                if d == 0 or d - 1 > (now_s - ref.t_s) / period + gc.slack_periods:
                    return None
            if now_s - ref.slot_s < gc.early_periods * period:
                return None
        if tokens < 1.0:
            return None
        # --- plausibility (PlausibilityCheck.check): the values come from wire integers,
        # always finite; limits, saturation, stuck accelerometers
        pl = svc.plausibility
        p = pl.cfg
        if fault_bits or abs(body) > p.body_acc_limit_m_s2 \
                or abs(wheel) > p.wheel_acc_limit_m_s2 or abs(stroke) > p.stroke_limit_m:
            return None
        (_n0, lo0, hi0), (_n1, lo1, hi1), (_n2, lo2, hi2) = pl.saturation
        if body <= lo0 or body >= hi0 or wheel <= lo1 or wheel >= hi1 \
                or stroke <= lo2 or stroke >= hi2:
            return None
        slot = k.slot
        stuck = slot.stuck
        sv, sc = stuck.values, stuck.counts
        same0, same1 = body == sv[0], wheel == sv[1]
        if (same0 and sc[0] + 1 >= p.stuck_frames) or (same1 and sc[1] + 1 >= p.stuck_frames):
            return None
        data = bytes(data)
        fv = None
        if k.match is not None:            # MAC and freshness (FrameVerifier.match: pure)
            try:
                fv = k.match(can_id, data, now_s)
            except Exception:              # the reference's verify meets it and counts it
                return None
            if fv is None:
                return None
        # ================= from here on: the reference's state changes, in its order
        self.taken += 1
        svc.frames_in += 1
        if svc.started_s is None:
            svc.started_s = now_s
        if self.auth:                      # ServiceFrameAuth.feed: verify's change, the file
            if fv is not None:
                self.commit(can_id, fv)
            self.save(now_s)
        commit(ch, counter, now_s, *e2e)
        g.tokens = tokens - 1.0
        g.tokens_s = now_s
        g.ref = RefFrame(counter, now_s, data,
                         next_slot(ref if d else None, now_s, period, gc.slack_periods))
        slot.last_counter = counter
        slot.last_data = data
        if same0:
            sc[0] += 1
        else:
            sv[0] = body
            sc[0] = 0
        if same1:
            sc[1] += 1
        else:
            sv[1] = wheel
            sc[1] = 0
        slot.ever_valid = True
        # --- the control step, the stream monitor, the mode (ControllerService._on_sensor)
        target = svc.fail_safe_a
        ctl = slot.controller
        t0 = _perf()
        try:
            current = ctl.target(body, wheel, stroke)
        except Exception as exc:
            svc._exceptions += 1
            slot.latch(_EXC, now_s, repr(exc), svc.events)
            ctl.reset(current_a=slot.last_cmd_a)
        else:
            svc.step_us.add((_perf() - t0) * 1e6)
            slot.steps += 1
            traits = k.traits
            if traits is None or traits.est is not ctl.estimator:
                traits = k.traits = EstimatorTraits(ctl.estimator)
            if not check_and_watch(svc, slot, k.monitor, traits, body, wheel, stroke, coil,
                                   now_s) and slot.latched:
                slot.good_input(now_s, svc.cfg.recovery_debounce_s, svc.events)
            if not (slot.latched or svc.modes.requested is _SAFE):
                target = svc.passive_a if svc.modes.requested is _STANDBY else current
        # --- the output stage (ControllerService._command)
        # limit_current (mrhil.control.controller), inline: clip (NaN -> I_min), then slew
        prev, step = slot.last_cmd_a, svc.max_step_a
        if not target >= svc.i_min:
            target = svc.i_min
        elif target > svc.i_max:
            target = svc.i_max
        if target > prev + step:
            current = prev + step
        elif target < prev - step:
            current = prev - step
        else:
            current = target
        slot.last_cmd_a = current
        ctl.commanded(current)
        slot.last_cmd_s = now_s
        requested = svc.modes.requested
        if slot.latched or requested is _SAFE:
            mode = _FAIL_SAFE
            slot.fail_safe_cmds += 1
        elif requested is _STANDBY:
            mode = _PASSIVE
        else:
            mode = svc.strategy_mode[svc.strategy]
        nxt = svc.sender._next
        seq = nxt.get(k.cmd_key, 0)
        out = k.command(seq, current, mode, counter)
        if out is None:         # the reference's encoder, its refusal an event, never a crash
            frame = svc._encode_command(slot, current, mode)
            return [frame] if frame is not None else []
        nxt[k.cmd_key] = (seq + 1) % 16
        frame = Frame(k.cmd_id, out, svc.codec.fd, k.cmd_name, seq)
        if self.auth:
            try:
                frame = self.sign(frame)   # the service's one signer (freshness, MAC, CRC)
            except Exception as exc:       # as ControllerService._encode_command
                svc._exceptions += 1
                svc._event("encode_error", corner=CORNERS[k.corner], error=str(exc))
                return []
        svc.frames_out += 1
        return [frame]
