"""The service's hot path (mrhil/service/hotpath.py) equals the reference handler.

Two services from one configuration, one with the hot path and one without (the reference
``_handle`` for every frame), get the same recorded stream: nominal frames with jitter, and
every fault kind (lost frames, timeouts, repeats, jumps, regressions, a second sender, bad
CRCs, wrong lengths, fault bits, values beyond their limits or at the end of their range,
stuck accelerometers, a coil that does not follow, a raising controller, mode requests, own
ids, extended and remote frames). Every output frame and, at the end, the whole state (slots,
E2E channels, guards, monitors, controllers, counters, events, statistics) must be equal.
With frame authentication on, the same faults on signed frames and the attacks on the MAC: a
keyless forger (CRC right, no key), bursts of it (the verifier's back-off, its end and its
level reset), replays (at once and of old frames), a corrupted MAC with the CRC fixed, a keyed
forger (a compromised node's key, its freshness far ahead), a freshness file that cannot be
written and a signer whose counter is exhausted; the verifier's and signer's state must be
equal too.
"""

import math
import random
from dataclasses import asdict, replace

import pytest

from mrhil.rig.fuzz_oracle import own_freshness_file
from mrhil.service.config import load_hil, make_codec
from mrhil.service.core import ControllerService
from mrhil.service.hotpath import hot_taken
from mrhil.wire.e2e import Sender
from mrhil.wire.messages import CurrentCommand, ModeRequest, RequestedMode, SensorFrame, Strategy
from tests.conftest import CONFIGS

DT = 0.001


def _hil(corners, engine="python", kind=None):
    hil = load_hil(CONFIGS / "hil_virtual.yaml")
    hil = replace(hil, controller=replace(hil.controller, corners=tuple(corners)),
                  system=replace(hil.system, control=replace(hil.system.control, engine=engine)))
    if kind is not None:
        hil = replace(hil, can=replace(hil.can, bus=replace(hil.can.bus, kind=kind)))
    return hil


def _stream(hil, seed: int, periods: int, auth=None, span: int = 150):
    """(t, event) pairs: ("rx", can_id, data, is_extended, is_remote) or ("tick",). ``auth``
    (an ``_Auth``): the sensor frames signed, and four phases of attacks on the MAC."""
    rng = random.Random(seed)
    codec = make_codec(hil.can)
    corners = hil.controller.corners
    counters = {c: 0 for c in corners}
    gw = Sender(codec)
    sat = codec.signal_for(SensorFrame, "body_acc_m_s2").maximum
    out = []
    stuck_from = {c: rng.randrange(300, periods) for c in corners}
    sign = auth.sign if auth is not None else (lambda f: f)
    sent: dict = {c: [] for c in corners}
    for k in range(periods):
        t0 = k * DT
        phase = (k // span) % (12 if auth is None else 16)   # a fault kind per span periods
        for c in corners:
            t = t0 + rng.uniform(0.0, 0.3) * DT
            vals = dict(corner=c, body_acc_m_s2=0.3 * math.sin(k / 37 + c),
                        wheel_acc_m_s2=3.0 * math.sin(k / 9 + c),
                        stroke_m=0.004 * math.sin(k / 51 + c), current_a=0.5)
            if stuck_from[c] <= k < stuck_from[c] + 230:
                vals["body_acc_m_s2"] = 0.125
            r = rng.random()
            if phase == 3 and r < 0.05:
                vals["fault_stroke"] = True
            elif phase == 5 and r < 0.03:
                vals["body_acc_m_s2"] = sat
            elif phase == 7:
                vals["current_a"] = 0.05            # the coil does not follow
            elif phase == 9 and r < 0.02:
                vals["stroke_m"] = 0.2              # a stroke rate no damper has
            cnt = counters[c]
            if phase == 1 and r < 0.05:
                continue                            # lost frame (counter still advances)
            counters[c] = (cnt + 1) % 16
            f = sign(codec.encode(SensorFrame(**vals), cnt))
            sent[c].append(f)
            if phase == 2 and r < 0.01:
                counters[c] = (cnt + 1) % 16 if rng.random() < 0.5 else (cnt + 9) % 16
            data = f.data
            if phase == 14 and r < 0.05:
                data = auth.corrupt_mac(data)                      # MAC wrong, CRC right
            if phase == 4 and r < 0.03:
                data = bytes([data[0] ^ 0x10]) + data[1:]         # bad CRC
            if phase == 6 and r < 0.02:
                data = data[:-1]                                   # wrong length
            out.append((t, ("rx", f.can_id, data, False, False)))
            if phase == 8 and r < 0.05:                            # a second sender
                fake = codec.encode(SensorFrame(**{**vals, "body_acc_m_s2": 1.0}),
                                    rng.choice([cnt, (cnt + 2) % 16, (cnt - 3) % 16]))
                out.append((t + 0.1 * DT, ("rx", fake.can_id, fake.data, False, False)))
            if phase == 10 and r < 0.02:
                out.append((t + 0.05 * DT, ("rx", f.can_id, f.data, False, False)))  # repeat
            if phase == 11 and 60 <= k % span < 75:
                out.pop()                              # a gap: timeout, then re-validation
            if phase == 12 and r < (0.3 if k % span < span // 2 else 0.04):   # keyless forger
                for j in range(1 if r > 0.01 else 12):                 # bursts: the back-off
                    fake = codec.encode(SensorFrame(**{**vals, "body_acc_m_s2": 9.0}),
                                        (cnt + 1 + j) % 16)
                    out.append((t + 0.1 * DT, ("rx", fake.can_id, fake.data, False, False)))
            if phase == 13 and r < 0.1:                                # replays
                old = sent[c][-1 if r < 0.05 else -rng.randrange(2, min(len(sent[c]), 120) + 1)]
                out.append((t + 0.05 * DT, ("rx", old.can_id, old.data, False, False)))
            if phase == 15 and r < 0.03:          # a keyed forger, its freshness far ahead
                fake = auth.forger(c).sign(codec.encode(
                    SensorFrame(**{**vals, "body_acc_m_s2": 2.0}), (cnt + 1) % 16))
                out.append((t + 0.1 * DT, ("rx", fake.can_id, fake.data, False, False)))
        if k % 10 == 0:
            out.append((t0 + 0.5 * DT, ("tick",)))
        if k % 100 == 50:                              # the gateway
            mode = rng.choice([RequestedMode.ACTIVE] * 4 + [RequestedMode.STANDBY,
                                                             RequestedMode.SAFE])
            strat = rng.choice([Strategy.FSMC, Strategy.SMC, Strategy.SKYHOOK])
            m = gw.encode(ModeRequest(mode, strat))
            out.append((t0 + 0.6 * DT, ("rx", m.can_id, m.data, False, False)))
        if k % 397 == 200:
            own = codec.encode(CurrentCommand(corners[0], 0.5, 4, 0), 0)
            out.append((t0 + 0.7 * DT, ("rx", own.can_id, own.data, False, False)))
        if k % 211 == 100:
            out.append((t0 + 0.8 * DT, ("rx", 0x110, b"\x00" * 8, True, False)))
            out.append((t0 + 0.8 * DT, ("rx", 0x110, b"", False, True)))
    out.sort(key=lambda e: e[0])
    return out


class _Auth:
    """The genuine damper nodes' signers, a keyed forger per node, a MAC corrupter."""

    def __init__(self, hil):
        from mrhil.wire.frameauth import FrameSigner, FreshnessState, load_node_keys
        codec = make_codec(hil.can)
        corners = hil.controller.corners
        keys = load_node_keys(codec, hil.can.frame_auth.key_dir, corners)
        names = [codec.spec_for(SensorFrame, c).name for c in corners]
        self.signer = FrameSigner(codec, keys, names, FreshnessState(None))
        self.sign = self.signer.sign
        self.forgers = {c: FrameSigner(codec, keys, [names[i]], FreshnessState(None),
                                       start=1 << 40) for i, c in enumerate(corners)}
        self.forger = self.forgers.__getitem__
        self.lay = next(iter(self.signer.layouts.values()))

    def corrupt_mac(self, data: bytes) -> bytes:
        from mrhil.wire.crc import p02_crc
        lay = self.lay
        body = (int.from_bytes(data, "little") ^ (1 << lay.mac_shift)).to_bytes(lay.length, "little")
        crc = p02_crc(body, lay.length - 1, lay.spec.data_id_list[body[1] & 0x0F])
        return bytes([crc]) + body[1:]


def _auth_state(svc):
    fa = svc.frameauth
    if not fa.enabled:
        return None
    v, st, sg = fa.verifier, fa.state, fa.signer
    return {"latest": dict(v.latest), "guards": {i: (g.failures, g.level, g.until_s, g.last_fail_s)
                                                  for i, g in v.guards.items()},
            "accepted": v.accepted, "rejected": dict(v.rejected), "backoffs": v.backoffs,
            "values": dict(st.values), "dirty": st.dirty, "saved_at_s": st.saved_at_s,
            "saves": st.saves, "save_errors": st.save_errors, "next": dict(sg.next),
            "reserved": dict(sg.reserved), "signed": sg.signed, "exceptions": fa.exceptions}


def _state(svc):
    def plain(obj):
        d = {}
        for k, v in vars(obj).items():
            if k in ("cfg", "reference", "spec", "params", "p02_config", "sm_config"):
                continue
            d[k] = list(v) if hasattr(v, "maxlen") else v
        return d
    st = svc.stats()
    st.pop("step_us")
    st.pop("latency_us")
    events = [{k: v for k, v in e.items() if k != "step_us"} for e in svc.events]
    slots = {}
    for c, s in svc.slots.items():
        slots[c] = {k: v for k, v in vars(s).items() if k not in ("controller", "stuck")}
        slots[c]["stuck"] = asdict(s.stuck)
        ctl = s.controller
        slots[c]["controller"] = ctl.state() if hasattr(ctl, "state") else None
        slots[c]["strategy"] = ctl.strategy.name
    chans = {}
    for cid, ch in svc.receiver.channels.items():
        d = {k: v for k, v in plain(ch).items() if k not in ("p02", "sm", "last")}
        d["p02"] = asdict(ch.p02)
        d["sm"] = asdict(ch.sm)
        chans[cid] = d
    return {"stats": st, "events": events, "slots": slots, "channels": chans,
            "guards": {c: plain(g) for c, g in svc.guards.items()},
            "monitors": {c: plain(m) for c, m in svc.monitors.items()},
            "sender": dict(svc.sender._next), "faults": int(svc.service_faults),
            "strategy": svc.strategy, "mode": svc.mode, "frames": (svc.frames_in, svc.frames_out),
            "auth": _auth_state(svc)}


def _run_both(hil, stream, raise_at=None, at=None):
    """``at``: {event index: fn(svc)} applied to both services before that event."""
    ref, fast = ControllerService(hil), ControllerService(own_freshness_file(hil))
    ref._hot = None
    assert fast._hot is not None
    for i, (t, ev) in enumerate(stream):
        if raise_at is not None and i == raise_at:
            for svc in (ref, fast):            # the control step raises for a while
                ctl = svc.slots[hil.controller.corners[0]].controller
                ctl.target = _raising(ctl.target, 30)
        if at and i in at:
            for svc in (ref, fast):
                at[i](svc)
        if ev[0] == "tick":
            a, b = ref.tick(t), fast.tick(t)
        else:
            a = ref.handle(ev[1], ev[2], t, ev[3], ev[4])
            b = fast.handle(ev[1], ev[2], t, ev[3], ev[4])
        assert a == b, (i, t, ev)
    assert _state(ref) == _state(fast)
    taken = hot_taken(fast)          # the frames the hot path took (not all frames in)
    assert hot_taken(ref) == 0 and 0 < taken < fast.frames_in
    return ref, fast, taken


def _raising(target, n):
    left = [n]

    def wrapped(a, b, s):
        if left[0] > 0:
            left[0] -= 1
            raise ZeroDivisionError("injected")
        return target(a, b, s)
    return wrapped


@pytest.mark.slow
@pytest.mark.parametrize("corners,engine,kind,seed", [
    ((0,), "python", None, 1),
    ((0, 1, 2, 3), "python", None, 2),
    ((0, 3), "python", "classic", 3),
])
def test_hot_path_equals_the_reference_on_a_stream_with_every_fault(corners, engine, kind, seed):
    hil = _hil(corners, engine, kind)
    stream = _stream(hil, seed, 1800 if len(corners) == 1 else 900)
    ref, fast, _ = _run_both(hil, stream, raise_at=len(stream) // 3)
    # the stream did exercise the fault paths and the nominal path
    codes = {e.get("code") for e in ref.events if e["event"] == "fault_raised"}
    assert {"E2E_INVALID", "SENSOR_FAULT", "IMPLAUSIBLE", "SENSOR_TIMEOUT",
            "CONTROLLER_EXCEPTION", "FORGED_FRAME"} <= codes, codes
    assert any(e["event"] == "fault_cleared" for e in ref.events)
    assert all(s.steps > 500 for s in fast.slots.values())


def test_hot_path_takes_the_nominal_frames_and_the_c_engine_too():
    hil = _hil((0, 1), "c")
    stream = [e for e in _stream(hil, 4, 400) if e[1][0] == "tick" or e[1][1] != 0x200]
    ref, fast, taken = _run_both(hil, stream[:600])
    sensor = sum(1 for _t, e in stream[:600] if e[0] == "rx" and e[1] in (0x118, 0x119))
    assert taken > 0.8 * sensor


def _auth_hil(tmp_path, corners):
    from mrhil.wire.frameauth import BackoffConfig
    from tests.test_frameauth import auth_hil  # the keys and freshness file of that test
    hil = _hil(corners)      # the corners as a tuple of indices, engine python
    a = auth_hil(tmp_path).can
    # a back-off short enough to end, and to reset its level, inside the stream
    # (and the freshness saved every 0.1 s: the save error comes up in a short stream)
    fa = replace(a.frame_auth, freshness_save_period_s=0.1,
                 backoff=BackoffConfig(after_failures=5, backoff_s=0.01, backoff_max_s=0.04,
                                       reset_s=0.06))
    return replace(hil, can=replace(a, frame_auth=fa))


def _unwritable(svc):
    svc.frameauth.state.file.path = svc.frameauth.state.file.path.parent / "gone" / "fv.json"


def _exhausted(corner):
    def fn(svc):
        sg = svc.frameauth.signer
        fid = svc.codec.frame_id(CurrentCommand, corner)
        sg.saved = sg.next[fid]
        sg.next[fid] = (1 << 64) - 1
    return fn


def _restored(corner):
    def fn(svc):
        sg = svc.frameauth.signer
        sg.next[svc.codec.frame_id(CurrentCommand, corner)] = sg.saved
    return fn


@pytest.mark.slow
@pytest.mark.parametrize("corners,seed", [((0,), 5), ((0, 1, 2, 3), 6)])
def test_hot_path_equals_the_reference_on_authenticated_frames_with_every_fault(
        tmp_path, corners, seed):
    hil = _auth_hil(tmp_path, corners)
    assert hil.can.frame_auth.on(hil.can.bus.kind) and make_codec(hil.can).auth
    span = 100 if len(corners) == 1 else 50
    stream = _stream(hil, seed, 16 * span, auth=_Auth(hil), span=span)
    n = len(stream)
    at = {n // 2: _unwritable, (2 * n) // 3: _exhausted(corners[-1]),
          (2 * n) // 3 + 40: _restored(corners[-1])}
    ref, fast, taken = _run_both(hil, stream, raise_at=n // 3, at=at)
    # the stream did exercise the fault paths, the MAC failures and the nominal path
    codes = {e.get("code") for e in ref.events if e["event"] in ("fault_raised", "warning")}
    assert {"E2E_INVALID", "SENSOR_FAULT", "IMPLAUSIBLE", "SENSOR_TIMEOUT", "AUTH_FAILED",
            "CONTROLLER_EXCEPTION", "FORGED_FRAME", "FRESHNESS_SAVE_FAILED"} <= codes, codes
    assert any(e["event"] == "encode_error" for e in ref.events)
    v = ref.frameauth.verifier
    assert {"bad_mac", "stale_freshness", "auth_backoff"} <= set(v.rejected), v.rejected
    assert v.backoffs >= 2 and any(g.level == 0 for g in v.guards.values())
    sensor = sum(1 for _t, e in stream if e[0] == "rx" and e[1] in fast._slot_by_id)
    assert taken > 0.5 * sensor, (taken, sensor)
    assert all(s.steps > 200 for s in fast.slots.values())
    assert fast.frameauth.verifier.accepted == v.accepted > taken


def test_the_flat_consistency_check_equals_the_monitor_past_every_warm_up():
    """With the reference Kalman filter (``updates`` counted): NIS, bias and tracking armed."""
    from types import SimpleNamespace

    from mrhil.config import load_system
    from mrhil.control.controller import build_controller
    from mrhil.control.types import SensorSample
    from mrhil.service.consistency import ConsistencyMonitor, watch_result
    from mrhil.service.consistency_fast import EstimatorTraits, check_and_watch
    from mrhil.service.faults import ServiceFaults
    from mrhil.service.slots import CornerSlot

    system = load_system(CONFIGS / "paper.yaml")
    ctl = build_controller("fsmc", system.vehicle, system.control, system.damper,
                           estimator_kind="kalman")
    sides = []
    for _ in range(2):
        events: list = []
        mon = ConsistencyMonitor(DT, system.damper.coil_time_constant_s)
        svc = SimpleNamespace(events=events, faults=ServiceFaults(events, 0.2), monitors={0: mon})
        sides.append((svc, CornerSlot(0, ctl), mon))
    traits = EstimatorTraits(ctl.estimator)
    rng = random.Random(5)
    for k in range(4200):
        body = 0.4 * math.sin(k / 40) + rng.gauss(0, 0.05) + (0.05 if k > 2600 else 0.0)
        wheel = 4.0 * math.sin(k / 11) + rng.gauss(0, 0.5)
        stroke = 0.004 * math.sin(k / 60) + (0.09 if k == 3900 else 0.0)
        coil = 0.0 if 3000 < k < 3300 else 0.5
        ctl.step(SensorSample(body, wheel, stroke, coil))
        a_svc, a_slot, a_mon = sides[0]
        b_svc, b_slot, b_mon = sides[1]
        a = watch_result(a_svc, a_slot, a_mon.check(body, wheel, stroke, coil, a_slot.last_cmd_a,
                                                    ctl.estimator, k * DT), k * DT)
        b = check_and_watch(b_svc, b_slot, b_mon, traits, body, wheel, stroke, coil, k * DT)
        assert a == b, k
        for s in (a_slot, b_slot):
            s.last_cmd_a = 0.5 + 0.3 * math.sin(k / 30)
    assert vars(sides[0][2]).keys() == vars(sides[1][2]).keys()
    for key, v in vars(sides[0][2]).items():
        w = vars(sides[1][2])[key]
        assert (list(v) if hasattr(v, "maxlen") else v) == (list(w) if hasattr(w, "maxlen") else w), key
    assert sides[0][0].events == sides[1][0].events
    assert sides[0][1].latched == sides[1][1].latched
    assert sides[0][2].nis_max > 0 and sides[0][2].ratio_max > 0     # the checks were armed
    assert sides[0][0].events                                       # and something fired
