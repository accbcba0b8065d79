"""A second sender on a sensor id against the whole service (E2E profile 2 + service/guards.py).

The attacker knows the DBC (it computes the CRC like any node) and can record and replay. The
genuine node sends one frame per 1 ms period; from period ATTACK on, the attacker adds its frames
0.1 ms after each genuine one (BodyAcc 9 m/s^2 and stroke 40 mm mark them) until period STOP.
Each attack must be detected with its fault code within 3 control periods, the corner must be
commanded FAIL_SAFE from then until the forger stops, no command in a control mode may come
from a forged value,
exactly one command per corner per period goes out, and the corner recovers after the forger
stops (debounce 0.2 s + the guard's horizon).
"""

import math

import pytest

from mrhil.service.config import load_hil, make_codec
from mrhil.service.core import ControllerService, FaultCode
from mrhil.service.guards import SecondSenderGuard, Verdict
from mrhil.wire.messages import ControllerMode, CurrentCommand, SensorFrame
from tests.conftest import CONFIGS

P = 0.001
ATTACK, STOP, END = 300, 700, 1000
FORGED_BODY = 9.0


@pytest.fixture(scope="module")
def hil():
    return load_hil(CONFIGS / "hil_virtual.yaml")


def genuine(codec, k):
    t = k * P
    return codec.encode(SensorFrame(0, 0.1 * math.sin(40 * t), 2.0 * math.sin(70 * t),
                                    0.005 * math.sin(30 * t), 0.3), k % 16)


def forged(codec, counter):
    return codec.encode(SensorFrame(0, FORGED_BODY, 0.0, 0.04, 0.3), counter % 16)


def plus2(codec, k, sent, mem):
    return [forged(codec, k + 2)]


def burst(n):
    return lambda codec, k, sent, mem: [forged(codec, k + 2 + i) for i in range(n)]


def replay14(codec, k, sent, mem):
    return [sent[k - 14]]


def own_sequence(n, start=8):
    def attack(codec, k, sent, mem):
        mem.setdefault("c", k + start)
        out = [forged(codec, mem["c"] + i) for i in range(n)]
        mem["c"] += n
        return out
    return attack


def sparse(every):
    return lambda codec, k, sent, mem: [forged(codec, k + 2)] if k % every == 0 else []


def pump(n, jump=8):
    def attack(codec, k, sent, mem):
        if "c" not in mem:
            mem["c"] = k + jump
            return [forged(codec, mem["c"])] * n
        mem["c"] += 1
        return [forged(codec, mem["c"])]
    return attack


def run(hil, attack):
    svc = ControllerService(hil)
    codec = make_codec(hil.can)
    sent, mem, cmds, codes_at = [], {}, [], {}
    seen_bodies = []
    for k in range(END):
        t = k * P
        g = genuine(codec, k)
        sent.append(g)
        out = svc.handle(g.can_id, g.data, t)
        if ATTACK <= k < STOP:
            for i, f in enumerate(attack(codec, k, sent, mem)):
                out += svc.handle(f.can_id, f.data, t + (i + 1) * P / 10)
        out += svc.tick(t + 0.9 * P)
        est = svc.slots[0].controller.estimate
        seen_bodies.append(None if est is None else est.body_acc_m_s2)
        cmds.append([m for m in (codec.decode(f.can_id, f.data).message for f in out)
                     if isinstance(m, CurrentCommand)])
        for ev in svc.drain_events():
            if ev["event"] == "fault_raised":
                codes_at.setdefault(ev["code"], k)
    return svc, cmds, codes_at, seen_bodies


ATTACKS = {
    "plus2": (plus2, "E2E_INVALID"),
    "burst2": (burst(2), "E2E_INVALID"),
    "burst3": (burst(3), "E2E_INVALID"),
    "burst6": (burst(6), "E2E_INVALID"),
    "replay14": (replay14, "E2E_INVALID"),
    "own4": (own_sequence(4), "E2E_INVALID"),
    "own8": (own_sequence(8), "E2E_INVALID"),
    "sparse4": (sparse(4), "E2E_INVALID"),
    "sparse8": (sparse(8), "E2E_INVALID"),
    "pump8": (pump(8), "E2E_INVALID"),
}


@pytest.mark.parametrize("name", sorted(ATTACKS))
def test_second_sender_detected_fail_safe_and_recovers(hil, name):
    attack, code = ATTACKS[name]
    svc, cmds, codes_at, bodies = run(hil, attack)
    # before the attack: normal control, one command per period
    assert all(len(c) == 1 for c in cmds)                       # exactly one per period, always
    assert all(c[0].mode is ControllerMode.FSMC for c in cmds[ATTACK - 50:ATTACK])
    assert codes_at.get(code) is not None, codes_at
    first_forged = ATTACK if name not in ("sparse4", "sparse8") else next(
        k for k in range(ATTACK, STOP) if attack(make_codec(hil.can), k, [], {}))
    detected = codes_at[code] - first_forged
    assert 0 <= detected <= 3, (name, codes_at)
    # fail-safe from detection until the forger stops
    assert all(c[0].mode is ControllerMode.FAIL_SAFE for c in cmds[codes_at[code] + 1:STOP])
    # no command in a control mode was computed from a forged frame (while the corner is
    # fail-safe a flooding forger's frames may reach the estimator, which restarts when the
    # corner recovers)
    assert all(bodies[k] != FORGED_BODY for k in range(END) if cmds[k][0].mode is not
               ControllerMode.FAIL_SAFE)
    assert bodies[STOP - 1] != FORGED_BODY or name.startswith("own")
    # recovered after the forger stops: debounce 0.2 s (+ 5 OK checks, + the guard's horizon)
    back = next((k for k in range(STOP, END) if cmds[k][0].mode is ControllerMode.FSMC), None)
    assert back is not None and (back - STOP) * P <= 0.2 + 0.015, (name, back)
    assert not svc.slots[0].latched


def test_a_flood_of_consistent_frames_is_too_many_per_period(hil):
    """A forger whose own sequence fits (the genuine node silenced, say): more frames than
    periods is FORGED_FRAME within 3 periods (the bucket holds 5 periods of burst)."""
    svc = ControllerService(hil)
    codec = make_codec(hil.can)
    raised = None
    for k in range(400):
        n = 1 if k < ATTACK else 4                  # 4 frames per period, counter + 1 each
        for i in range(n):
            c = k if k < ATTACK else ATTACK + (k - ATTACK) * 4 + i
            f = genuine(codec, c) if k < ATTACK else forged(codec, c)
            svc.handle(f.can_id, f.data, k * P + i * P / 10)
        svc.tick(k * P + 0.9 * P)
        for ev in svc.drain_events():
            if ev["event"] == "fault_raised" and ev["code"] == "FORGED_FRAME" and raised is None:
                raised = k
    assert raised is not None and raised - ATTACK <= 3
    assert svc.service_faults & FaultCode.FORGED_FRAME


# ------------------------------------------------------------------ the guard alone

def test_guard_accepts_a_genuine_node_with_losses_jitter_and_a_reboot():
    g = SecondSenderGuard(P)
    t, c = 0.0, 0
    for k in range(2000):
        step = 3 if k % 97 == 0 else 1                  # two frames lost now and then
        t += step * P + (0.2 * P if k % 2 else -0.2 * P) * (k % 3 == 0)
        c = (c + step) % 16
        assert g.check(c, bytes([k % 256]), t) is Verdict.OK, k
    assert g.check(0, b"boot", t + 0.1) is Verdict.OK    # a reboot after a 100-period gap
    assert g.flagged == 0


@pytest.mark.parametrize("counter, dt_periods, verdict", [
    (1, 1.0, Verdict.OK), (2, 0.1, Verdict.JUMP), (2, 1.0, Verdict.OK), (3, 1.0, Verdict.JUMP),
    (3, 1.6, Verdict.OK), (15, 1.0, Verdict.REGRESSION), (9, 1.0, Verdict.REGRESSION),
    (8, 1.0, Verdict.JUMP), (0, 1.0, Verdict.REPEAT), (5, 7.0, Verdict.OK),
    (7, 6.9, Verdict.OK), (9, 6.9, Verdict.REGRESSION),
])
def test_guard_verdicts(counter, dt_periods, verdict):
    g = SecondSenderGuard(P)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(counter, b"b", dt_periods * P) is verdict


def test_guard_duplicate_and_reference_kept_on_a_flag():
    g = SecondSenderGuard(P)
    g.check(4, b"x", 0.0)
    assert g.check(4, b"x", 0.5 * P) is Verdict.DUPLICATE
    assert g.check(9, b"f", 0.6 * P) is Verdict.JUMP
    assert g.check(5, b"y", 1.0 * P) is Verdict.OK        # the reference did not move
    assert g.snapshot() == {"flagged": 1, "early": 0, "jump": 1}


def test_guard_rate_bucket():
    g = SecondSenderGuard(P)
    got = [g.check(i % 16, bytes([i]), i * 0.01 * P) for i in range(7)]
    # consistent counters, but 5 in a period: the first used, 4 early (not used), then too many
    assert got[:5] == [Verdict.OK] + [Verdict.EARLY] * 4 and got[5] is Verdict.RATE
    assert g.check(5, b"z", 2.0 * P) is Verdict.OK       # refilled: 1 token per period


def test_a_frame_on_the_controllers_own_command_id_is_forged(hil):
    svc = ControllerService(hil)
    codec = make_codec(hil.can)
    f = codec.encode(CurrentCommand(0, 1.0, ControllerMode.FSMC, 3), 0)
    status = codec.encode(__import__("mrhil.wire.messages", fromlist=["ControllerStatus"])
                          .ControllerStatus(ControllerMode.FSMC), 0)
    assert svc.handle(f.can_id, f.data, 0.01) == []
    assert svc.slots[0].latched & FaultCode.FORGED_FRAME
    assert svc.service_faults & FaultCode.FORGED_FRAME and svc.forged_frames == 1
    ev = [e for e in svc.drain_events() if e["event"] == "fault_raised"]
    assert {e["code"] for e in ev} == {"FORGED_FRAME"} and len(ev) == 2
    name = codec.spec_for(CurrentCommand, 0).name
    assert all(e["detail"] == f"received {name} (0x{f.can_id:X}), an id only this controller "
               "sends" and e["t_s"] == 0.01 for e in ev), ev
    assert svc.handle(f.can_id, f.data, 0.02) == [] and svc.forged_frames == 2
    svc2 = ControllerService(hil)
    svc2.handle(status.can_id, status.data, 0.01)     # its status id: a service fault only
    assert not svc2.slots[0].latched and svc2.service_faults & FaultCode.FORGED_FRAME


def test_the_guard_stops_the_use_of_a_second_senders_frame_and_counts_it(hil):
    svc = ControllerService(hil)
    codec = make_codec(hil.can)
    for k in range(300):
        g = genuine(codec, k)
        svc.handle(g.can_id, g.data, k * P)
        svc.tick(k * P + 0.9 * P)
    est = svc.slots[0].controller.estimate
    f = forged(codec, 299 + 2)
    assert svc.handle(f.can_id, f.data, 299 * P + 0.1 * P) == []
    assert svc.slots[0].controller.estimate is est            # not used
    assert svc.slots[0].latched == FaultCode.E2E_INVALID
    assert svc.guards[0].snapshot() == {"flagged": 1, "early": 0, "jump": 1}
    ev = [e for e in svc.drain_events() if e["event"] == "fault_raised"]
    assert ev[-1]["code"] == "E2E_INVALID" and "(counter 13)" in ev[-1]["detail"]
    assert "second sender" in ev[-1]["detail"]
    assert svc.stats()["guards"]["FL"]["flagged"] == 1


# ------------------------------------------------------------------ the guard's edges, exactly

P2 = 2.0 ** -10      # a period that is a binary fraction: the edge times below are exact


@pytest.mark.parametrize("counter, dt_periods, verdict", [
    (3, 1.5, Verdict.OK),          # d - 1 == k + slack: still consistent
    (4, 1.5, Verdict.JUMP),
    (9, 7.0, Verdict.OK),          # k == horizon: beyond the look-back, the new reference
    (9, 6.5, Verdict.REGRESSION),
    (1, 0.75, Verdict.OK),         # exactly early_periods after the reference: used
    (1, 0.5, Verdict.EARLY),
])
def test_guard_verdicts_at_the_edges(counter, dt_periods, verdict):
    g = SecondSenderGuard(P2)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(counter, b"b", dt_periods * P2) is verdict


def test_guard_rate_bucket_edge_and_counts():
    """burst_periods (5) tokens: 5 frames at one instant pass (the 5th takes the last whole
    token), the 6th and 7th are RATE; every verdict is counted in the statistics."""
    g = SecondSenderGuard(P2)
    got = [g.check(min(i, 5), bytes([i]), 0.0) for i in range(7)]
    assert got == [Verdict.OK] + [Verdict.EARLY] * 4 + [Verdict.RATE] * 2   # ref stays at 4
    assert g.tokens == 0.0
    assert g.snapshot() == {"flagged": 2, "early": 4, "rate": 2}
    # refill: one token per period, never more than burst_periods
    assert g.check(5, b"z", 1.0 * P2) is Verdict.OK and g.tokens == 0.0
    assert g.check(6, b"y", 100.0 * P2) is Verdict.OK and g.tokens == 4.0
    g.reset()
    assert g.snapshot() == {"flagged": 0, "early": 0} and g.ref is None and g.tokens == 5.0


def test_the_flood_fault_names_the_rate_with_its_time(hil):
    """The corner latch and the service fault of a RATE verdict carry the frame's time and the
    reason (counter included)."""
    svc = ControllerService(hil)
    codec = make_codec(hil.can)
    for k in range(50):
        f = genuine(codec, k)
        svc.handle(f.can_id, f.data, k * P)
        svc.tick(k * P + 0.9 * P)
    svc.drain_events()
    t = 50 * P
    for i in range(6):                        # 6 consistent frames within 0.06 periods
        f = forged(codec, 50 + i)
        svc.handle(f.can_id, f.data, t + i * P / 100)
    ev = [e for e in svc.drain_events() if e["event"] == "fault_raised"]
    assert [(e["code"], e.get("corner")) for e in ev] == [("FORGED_FRAME", "FL"),
                                                           ("FORGED_FRAME", None)]
    t_rate = round(t + 5 * P / 100, 6)        # the 6th frame: the bucket (5 frames) is empty
    assert all(e["t_s"] == t_rate for e in ev), ev
    assert all(e["detail"] == "more sensor frames than control periods: a second sender on "
               f"this id (counter {(50 + 5) % 16})" for e in ev), ev
    assert svc.guards[0].snapshot() == {"flagged": 1, "early": 4, "rate": 1}


def test_a_frame_with_a_bad_crc_is_not_judged_by_the_guard(hil):
    """Anyone can put noise on the id: a frame whose CRC is wrong says nothing about who sent
    it, so it must neither move the guard's reference nor be flagged (only E2E counts it)."""
    svc = ControllerService(hil)
    codec = make_codec(hil.can)
    for k in range(100):
        g = genuine(codec, k)
        svc.handle(g.can_id, g.data, k * P)
        if k == 60:                                    # the next counter, CRC broken
            bad = bytearray(genuine(codec, k + 1).data)
            bad[0] ^= 0xFF
            assert svc.handle(g.can_id, bytes(bad), k * P + 0.1 * P) == []
        svc.tick(k * P + 0.9 * P)
    assert svc.guards[0].snapshot() == {"flagged": 0, "early": 0}
    assert not svc.slots[0].latched
    assert svc.receiver.channels[g.can_id].rejected_total == 1


@pytest.mark.parametrize("delay_periods, verdict", [
    (0.0, Verdict.OK),
    (0.3, Verdict.OK),     # held up on the bus within the slack: keeps its slot, the next is used
    (0.5, Verdict.OK),     # exactly slack_periods late: still its slot
    (0.6, Verdict.EARLY),  # later than the slack: its arrival is its slot, the next comes early
])
def test_guard_a_delayed_genuine_frame_keeps_its_slot(delay_periods, verdict):
    """Frames 0 and 1 on time, frame 2 held up ``delay_periods``, frame 3 on time (0.4-1.0
    periods after frame 2): frame 3 is used while frame 2 was at most ``slack_periods`` late
    (the slot of next_slot), and is not used (EARLY) when frame 2 came later than that."""
    g = SecondSenderGuard(P2)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(1, b"b", 1.0 * P2) is Verdict.OK
    assert g.check(2, b"c", (2.0 + delay_periods) * P2) is Verdict.OK
    assert g.ref is not None and g.ref.t_s == (2.0 + delay_periods) * P2
    assert g.ref.slot_s == (2.0 if delay_periods <= 0.5 else 2.0 + delay_periods) * P2
    assert g.check(3, b"d", 3.0 * P2) is verdict


def test_guard_slot_never_lets_two_frames_through_one_slot():
    """The slot is kept only for a frame that came in it or after it: a frame ahead of its
    slot takes its arrival, so one an on-time frame follows 0.5 periods later is EARLY, and a
    forger's frame 0.3 periods after a held-up genuine frame is EARLY too."""
    g = SecondSenderGuard(P2)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(1, b"b", 0.6 * P2) is Verdict.EARLY        # ahead of slot 1: its arrival
    assert g.ref is not None and g.ref.slot_s == 0.6 * P2
    assert g.check(2, b"c", 1.1 * P2) is Verdict.EARLY        # 0.5 after that slot
    g = SecondSenderGuard(P2)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(1, b"b", 1.4 * P2) is Verdict.OK          # held up 0.4: slot 1.0
    assert g.check(2, b"x", 1.7 * P2) is Verdict.EARLY        # 0.7 after slot 1.0: not used


def test_guard_slot_follows_the_schedule_across_a_skipped_period():
    """The sender skipped period 2 (no frame, the counter not stepped) and sent the next frame
    0.3 periods late: its slot is period 3 by time, so the frame on time at period 4 is used."""
    g = SecondSenderGuard(P2)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(1, b"b", 1.0 * P2) is Verdict.OK
    assert g.check(2, b"c", 3.3 * P2) is Verdict.OK
    assert g.ref is not None and g.ref.slot_s == 3.0 * P2
    assert g.check(3, b"d", 4.0 * P2) is Verdict.OK


def test_guard_slot_restarts_at_the_arrival_after_the_horizon():
    """A frame 10.3 periods after the reference (beyond the 7-period horizon, the new
    reference) takes its arrival as its slot, not the old schedule's 10.0: the next frame 0.7
    periods later is EARLY."""
    g = SecondSenderGuard(P2)
    assert g.check(0, b"a", 0.0) is Verdict.OK
    assert g.check(5, b"b", 10.3 * P2) is Verdict.OK
    assert g.ref is not None and g.ref.slot_s == 10.3 * P2
    assert g.check(6, b"c", 11.0 * P2) is Verdict.EARLY
