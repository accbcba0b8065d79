"""Second-sender detection on a corner's sensor frames, independent of the E2E state machine.

AUTOSAR E2E profile 2 cannot tell who sent a frame whose CRC is right and whose counter is
plausible: a flood with its own counter outvotes the genuine node in the state machine's window,
and an isolated forged frame (counter = genuine + 2, or a replay of a frame 14 periods old) is
accepted and used (tests/test_wire_e2e_hostile.py). A genuine node, however, sends exactly one
frame per period with the counter one up each time; a second sender on the id cannot avoid
breaking that, because the genuine node goes on sending. :class:`SecondSenderGuard` checks every
frame whose CRC is right (accepted by E2E or rejected for its counter) against the last frame
that fitted, in time:

* **counter against time**: with ``k`` periods since the reference frame and ``d`` the counter
  step (mod 16), a frame is consistent when ``d - 1 <= k + slack`` (no more frames missing than
  periods went by; ``slack`` half a period of jitter) and ``d != 0``. A counter *regression*
  (``d`` of 9..15, i.e. back by 1..7: the genuine node's next frame after a forged + 2), a
  *jump* not explained by the time (+ 2 within half a period, a forger's own sequence, a
  resynchronisation attempt) and a *repeat* with other data are faults. The check looks back
  ``horizon_periods`` (7: a 4-bit counter is unambiguous up to 7 periods either way); after a
  longer gap (a timeout, a node reboot) the next frame is the new reference.
* **one per period**: a consistent frame less than ``early_periods`` (3/4) after the last
  one's *slot* is the new reference but is not used (not a fault: two genuine frames can come
  close together); so one frame is used, and answered, per corner per period. The slot is
  when the sender's timer fired, as far as the receiver can tell (:func:`next_slot`): the
  last slot plus whole periods when the frame came then or at most ``slack_periods`` later,
  else its arrival. A genuine frame held up on the bus (arbitration behind other frames, a
  busy sender: up to half a period) so keeps its slot, and the next frame, on time, is used;
  measured from the delayed frame's arrival it would come "early" and go unanswered.
  The serving loop gives each frame its receive time (``service/realtime.py``
  ``ArrivalClock``), so a backlog after a stall of the loop keeps the frames' spacing.
* **rate**: a token bucket of ``burst_periods`` frames, one token per period: more consistent
  frames than periods (a flooding forger whose own sequence became the reference) is a fault.

A frame that is not consistent is not used (the service neither runs its controller step nor
answers it) and does not move the reference; the corner latches and goes fail-safe
(docs/fault-matrix.md: counter anomalies are ``E2E_INVALID``, too many frames ``FORGED_FRAME``).
The reference follows the consistent sequence, so the genuine node's frames keep fitting while a
forger's are flagged; when the forger stops, the corner recovers after the usual debounce.

Limits (docs/fault-matrix.md): a sender that silences the genuine node (bus-off attack, a
compromised node) and then sends one frame per period with the right counter cannot be told
from the node; only authenticated frames (mrhil.wire.secoc) stop it. A frame lost on the bus in
the same period as a processing stall that delivers two frames at once looks like a + 2 jump.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from mrhil.service.codes import FaultCode
from mrhil.wire.codec import Reason
from mrhil.wire.crc import p02_counter

COUNTER_MODULO = 16
_COUNTER_REASONS = (Reason.COUNTER_REPEATED, Reason.COUNTER_JUMP)


class Verdict(str, Enum):
    OK = "ok"                  # consistent: the new reference
    DUPLICATE = "duplicate"    # the reference frame again, byte for byte (nothing new, harmless)
    EARLY = "early"            # consistent, but less than early_periods after the last one:
                               # the new reference, not used (one frame used per period)
    REGRESSION = "regression"  # the counter went back (a second sender, a replay)
    JUMP = "jump"              # more counter steps than periods went by
    REPEAT = "repeat"          # the same counter with other data
    RATE = "rate"              # more consistent frames than periods


class RefFrame(NamedTuple):
    """The last consistent frame (the hot path, service/hotpath.py, writes it too): its
    counter, arrival, data and slot (:func:`next_slot`)."""
    counter: int
    t_s: float
    data: bytes
    slot_s: float


def next_slot(ref: RefFrame | None, now_s: float, period_s: float,
              slack_periods: float) -> float:
    """The slot of a consistent frame that arrived at ``now_s``: a whole number (one or more)
    of periods after ``ref``'s slot if the frame came then or at most ``slack_periods``
    later (on schedule, held up); otherwise (early, later, no reference within the horizon:
    ``ref`` None) its arrival. By time, not by the counter step: a sender that skipped a
    period keeps its schedule."""
    if ref is None:
        return now_s
    j = int((now_s - ref.slot_s) / period_s)
    due_s = ref.slot_s + j * period_s
    return due_s if j >= 1 and now_s - due_s <= slack_periods * period_s else now_s


@dataclass(frozen=True)
class GuardConfig:
    """Second-sender detection thresholds, in control periods (see the module docstring)."""
    horizon_periods: float = 7.0
    slack_periods: float = 0.5
    burst_periods: float = 5.0
    early_periods: float = 0.75


class SecondSenderGuard:
    """One corner's second-sender check. ``check(counter, data, now_s) -> Verdict``."""

    def __init__(self, period_s: float, cfg: GuardConfig | None = None):
        self.cfg = cfg or GuardConfig()
        self.period_s = period_s
        self.reset()

    def reset(self) -> None:
        self.ref: RefFrame | None = None     # the last consistent frame
        self.tokens = self.cfg.burst_periods
        self.tokens_s: float | None = None
        self.flagged = 0
        self.early = 0
        self.by_verdict: dict[str, int] = {}

    def _refill(self, now_s: float) -> None:
        if self.tokens_s is not None:
            self.tokens = min(self.cfg.burst_periods,
                              self.tokens + (now_s - self.tokens_s) / self.period_s)
        self.tokens_s = now_s

    def check(self, counter: int, data: bytes, now_s: float) -> Verdict:
        v = self._verdict(counter, data, now_s)
        if v is Verdict.EARLY:
            self.early += 1
        elif v is not Verdict.OK and v is not Verdict.DUPLICATE:
            self.flagged += 1
            self.by_verdict[v.value] = self.by_verdict.get(v.value, 0) + 1
        return v

    def _verdict(self, counter: int, data: bytes, now_s: float) -> Verdict:
        cfg = self.cfg
        self._refill(now_s)
        ref = self.ref
        d = 0                  # the counter step from a reference within the horizon
        if ref is not None:
            k = (now_s - ref.t_s) / self.period_s
            if k < cfg.horizon_periods:
                d = (counter - ref.counter) % COUNTER_MODULO
                if d == 0:
                    return Verdict.DUPLICATE if data == ref.data else Verdict.REPEAT
                if d - 1 > k + cfg.slack_periods:
                    return Verdict.REGRESSION if d > COUNTER_MODULO // 2 else Verdict.JUMP
        if self.tokens < 1.0:
            return Verdict.RATE
        self.tokens -= 1.0
        early = ref is not None and now_s - ref.slot_s < cfg.early_periods * self.period_s
        slot = next_slot(ref if d else None, now_s, self.period_s, cfg.slack_periods)
        self.ref = RefFrame(counter, now_s, bytes(data), slot)
        return Verdict.EARLY if early else Verdict.OK

    def snapshot(self) -> dict:
        return {"flagged": self.flagged, "early": self.early, **self.by_verdict}


DETAIL = {
    Verdict.REGRESSION: "alive counter went back against the last consistent frame: a second "
                        "sender (forged or replayed frames) on this id",
    Verdict.JUMP: "alive counter stepped further than the periods since the last consistent "
                  "frame: a second sender (forger's own sequence, resynchronisation) on this id",
    Verdict.REPEAT: "alive counter repeated with different data: a second sender on this id or "
                    "a node whose counter is stuck",
    Verdict.RATE: "more sensor frames than control periods: a second sender on this id",
}


def screen(svc, slot, res, can_id: int, data, now_s: float) -> bool:
    """Run the corner's guard on a sensor frame the E2E receiver checked; latch the fault of a
    frame that does not fit. True if the frame may be used (or had no good CRC to judge)."""
    if res.decoded is not None:
        counter = res.decoded.counter
    elif res.rejection is not None and res.rejection.reason in _COUNTER_REASONS:
        counter = p02_counter(data)   # CRC good, E2E refused the counter
    else:
        return True
    v = svc.guards[slot.corner].check(counter, bytes(data), now_s)
    if v is Verdict.OK:
        return True
    if v is Verdict.DUPLICATE or v is Verdict.EARLY:
        return False           # nothing new, or a second frame this period: not used
    detail = f"{DETAIL[v]} (counter {counter})"
    if v is Verdict.RATE:
        slot.latch(FaultCode.FORGED_FRAME, now_s, detail, svc.events)
        svc.faults.raise_(FaultCode.FORGED_FRAME, now_s, detail)
    else:
        slot.latch(FaultCode.E2E_INVALID, now_s, detail, svc.events)
    return False


def own_id_frame(svc, can_id: int, now_s: float) -> None:
    """A frame with an id only this controller sends: another node forges or duplicates it."""
    svc.forged_frames += 1
    corner = svc._own_cmd_ids.get(can_id)
    name = svc._tx_names[can_id]      # every transmitted id is a DBC message
    detail = f"received {name} (0x{can_id:X}), an id only this controller sends"
    if corner is not None:
        svc.slots[corner].latch(FaultCode.FORGED_FRAME, now_s, detail, svc.events)
    svc.faults.raise_(FaultCode.FORGED_FRAME, now_s, detail)
