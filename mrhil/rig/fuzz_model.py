"""A reference model of the controller service's per-corner state machine, for the fuzzer.

Written from the specification and the docs, not from the service's code (it imports nothing
from ``mrhil.service``): AUTOSAR E2E profile 2 and the E2E state machine with the parameters
docs/fault-matrix.md derives from the bus file, the deadline monitoring and missed-period
checks (mrhil/wire/e2e.py's docstring), the MAC/freshness/back-off, second-sender and
plausibility rules, the latch, the debounce and the mode selection of docs/fault-matrix.md.

What the model takes from outside (inputs, not predictions):

* the DBC codec's decode of the bytes (CRC, length, value ranges) and the AES-CMAC of a frame
  (``AuthLayout.mac``): the wire primitives, not the state machine;
* the gateway's requested mode and the running strategy (mode requests are not modelled);
* the verdict of the Kalman-innovation consistency monitor (NIS, bias, stroke rate) on the
  frames the model says reach the control step: the model predicts *whether* the monitor runs,
  the fuzzer checks that it ran exactly then, and feeds its verdict back.

What it predicts and the oracle compares after every frame and tick: each corner's E2E channel
state (NODATA, INIT, VALID, INVALID, TIMEOUT), whether a frame was accepted, the latched fault
codes, the recovery start, whether the corner was ever valid, which corners get a command, its
mode, and whether its current is the fail-safe, the passive or the controller's one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# profile 2 statuses and the state machine's inputs (names after the specification)
P_OK, P_OKSOMELOST, P_SYNC, P_INITIAL = "OK", "OKSOMELOST", "SYNC", "INITIAL"
P_REPEATED, P_WRONGSEQ, P_WRONGCRC, P_NONEW = "REPEATED", "WRONGSEQUENCE", "WRONGCRC", "NONEWDATA"
SM_OK, SM_REPEATED, SM_WRONGSEQ, SM_ERROR, SM_NONEW = "ok", "rep", "wseq", "err", "nonew"
NODATA, INIT, VALID, INVALID, TIMEOUT = "no_data", "init", "valid", "invalid", "timeout"
TO_SM = {P_OK: SM_OK, P_OKSOMELOST: SM_OK, P_SYNC: SM_OK, P_INITIAL: SM_WRONGSEQ,
         P_REPEATED: SM_REPEATED, P_WRONGSEQ: SM_WRONGSEQ, P_NONEW: SM_NONEW,
         P_WRONGCRC: SM_ERROR}
ACCEPTED = (P_INITIAL, P_OK, P_OKSOMELOST, P_SYNC)

# fault codes by name (the service's FaultCode names, compared as names)
TIMEOUT_CODE, E2E_CODE, IMPL_CODE, SENSOR_CODE = ("SENSOR_TIMEOUT", "E2E_INVALID", "IMPLAUSIBLE",
                                                  "SENSOR_FAULT")
FORGED_CODE, AUTH_CODE = "FORGED_FRAME", "AUTH_FAILED"


class E2EModel:
    """One sensor channel: profile 2 check, the state machine, deadline monitoring.

    Defaults of the bus file (N bad, M good, J jump): MaxDeltaCounterInit J - 1,
    MaxNoNewOrRepeatedData ceil(timeout) - 1, SyncCounterInit 0, one window of W = N + M - 1,
    VALID -> INVALID unless >= M OK and <= N - 1 ERROR in the window; INIT/INVALID -> VALID at
    W OK and no ERROR; INIT -> INVALID at any ERROR."""

    def __init__(self, p, period_s: float):
        overrides = [f for f in ("max_delta_counter_init", "max_no_new_or_repeated_data",
                                 "sync_counter_init", "window_size_init", "window_size_valid",
                                 "window_size_invalid", "min_ok_state_init",
                                 "max_error_state_init", "min_ok_state_valid",
                                 "max_error_state_valid", "min_ok_state_invalid",
                                 "max_error_state_invalid") if getattr(p, f) is not None]
        if overrides or not p.profile_behavior or p.clear_to_invalid:
            raise ValueError(f"the reference model covers the bus file's derived E2E defaults "
                             f"only, not {overrides or 'legacy profile behaviour'}")
        n, m = p.invalid_after_bad_frames, p.valid_after_good_frames
        self.w, self.min_ok_valid, self.max_err_valid = n + m - 1, m, n - 1
        self.mdc_init = p.max_counter_jump - 1
        self.max_nonew = min(14, max(0, math.ceil(p.timeout_periods) - 1))
        self.check_period_s = period_s * p.check_period_periods
        self.timeout_s = p.timeout_periods * period_s
        # profile 2
        self.first, self.last_counter, self.mdc, self.nonew = True, 0, 0, 0
        # state machine
        self.sm, self.window, self.top = NODATA, [None] * self.w, 0
        # deadline monitoring
        self.last_good_s: float | None = None
        self.timed_out = False
        self.last_rx_s: float | None = None
        self.missed_done = 0
        self.timeouts = 0

    @property
    def state(self) -> str:
        return TIMEOUT if self.timed_out else self.sm

    @property
    def valid(self) -> bool:
        return self.sm == VALID and not self.timed_out

    def _p02(self, crc_ok: bool | None, counter: int) -> str:
        self.mdc = min(self.mdc + 1, 15)
        if crc_ok is None:
            self.nonew = min(self.nonew + 1, 14)
            return P_NONEW
        if not crc_ok:
            return P_WRONGCRC
        if self.first:
            self.first, self.mdc, self.last_counter = False, self.mdc_init, counter
            return P_INITIAL
        d = (counter - self.last_counter) % 16
        if d == 0:
            self.nonew = min(self.nonew + 1, 14)
            return P_REPEATED
        if d <= max(1, self.mdc):
            self.mdc, self.last_counter = self.mdc_init, counter
            gap, self.nonew = self.nonew, 0
            if gap > self.max_nonew:
                return P_SYNC
            return P_OK if d == 1 else P_OKSOMELOST
        self.nonew = 0
        return P_WRONGSEQ

    def _sm(self, status: str) -> None:
        if self.sm == NODATA:
            if status not in (SM_ERROR, SM_NONEW):
                self.sm = INIT
            return
        self.window[self.top] = status
        self.top = (self.top + 1) % self.w
        ok, err = self.window.count(SM_OK), self.window.count(SM_ERROR)
        if self.sm == VALID:
            if not (ok >= self.min_ok_valid and err <= self.max_err_valid):
                self.sm = INVALID
        elif ok >= self.w and err == 0:
            self.sm = VALID
        elif self.sm == INIT and err > 0:
            self.sm = INVALID

    def _missed(self, now_s: float) -> None:
        if self.last_rx_s is None:
            return
        due = math.floor((now_s - self.last_rx_s) / self.check_period_s - 0.5 + 1e-9)
        n, self.missed_done = due - self.missed_done, max(due, self.missed_done)
        for _ in range(min(max(n, 0), 64)):
            self._p02(None, 0)
            self._sm(SM_NONEW)
        if n > 64 and self.sm != NODATA:      # a window full of NONEWDATA: only the index moves
            self.top = (self.top + n - 64) % self.w

    def check_timeout(self, now_s: float) -> bool:
        self._missed(now_s)
        if self.last_good_s is not None and not self.timed_out \
                and now_s - self.last_good_s > self.timeout_s:
            self.timed_out = True
            self.timeouts += 1
            return True
        return False

    def feed(self, kind: str, counter: int, now_s: float) -> str | None:
        """``kind``: "ok" (decoded, authentic), "crc" (wrong CRC) or "error" (any other
        rejection: length, range, MAC). -> the profile 2 status (None: the check errored)."""
        self.check_timeout(now_s)
        self.last_rx_s, self.missed_done = now_s, 0
        if kind == "error":
            self._sm(SM_ERROR)
            return None
        status = self._p02(kind == "ok", counter)
        self._sm(TO_SM[status])
        if status in ACCEPTED:
            self.last_good_s, self.timed_out = now_s, False
        return status


class AuthModel:
    """MAC and freshness of one secured sensor id, with the back-off (8 failures in a row:
    the id is ignored for 0.1 s, doubling to 10 s; the level resets after 60 s clean)."""

    def __init__(self, layout, latest: int, backoff):
        self.lay, self.latest, self.b = layout, latest, backoff
        self.failures, self.level = 0, 0
        self.until_s: float | None = None
        self.last_fail_s: float | None = None

    def verify(self, data: bytes, now_s: float) -> str:
        """"ok", or why not: "bad_mac", "stale_freshness", "auth_backoff"."""
        b = self.b
        if self.until_s is not None:
            if now_s < self.until_s:
                return "auth_backoff"
            self.until_s = None
        if self.level and self.last_fail_s is not None and now_s - self.last_fail_s >= b.reset_s:
            self.level = 0
        why = self._check(data)
        if why == "ok":
            self.failures = 0
            return why
        self.failures += 1
        self.last_fail_s = now_s
        if self.failures >= b.after_failures:
            self.until_s = now_s + min(b.backoff_s * 2 ** self.level, b.backoff_max_s)
            self.level, self.failures = min(self.level + 1, 30), 0
        return why

    def _check(self, data: bytes) -> str:
        lay = self.lay
        if len(data) != lay.length:
            return "bad_mac"
        trunc, mac = lay.fields(data)
        m = lay.fv_modulo
        cand = self.latest + ((trunc - self.latest) % m or m)   # the next value with those bits
        if lay.mac(data, cand) == mac:
            self.latest = cand
            return "ok"
        older = cand - m
        return "stale_freshness" if 0 <= older <= self.latest and lay.mac(data, older) == mac \
            else "bad_mac"


class GuardModel:
    """Second-sender rules (docs/fault-matrix.md): k periods since the reference, counter step
    d: a frame fits when d != 0 and d - 1 <= k + 0.5 (within 7 periods); a token bucket of 5
    frames, one per period; a fitting frame < 3/4 period after the last one's slot (the last
    slot + whole periods if it came then or <= 1/2 period later, else its arrival) is unused."""

    def __init__(self, period_s: float):
        self.period_s, self.ref = period_s, None
        self.ref_s, self.ref_data, self.slot_s = 0.0, b"", 0.0
        self.tokens, self.tokens_s = 5.0, None

    def verdict(self, counter: int, data: bytes, now_s: float) -> str:
        if self.tokens_s is not None:
            self.tokens = min(5.0, self.tokens + (now_s - self.tokens_s) / self.period_s)
        self.tokens_s, slot = now_s, now_s
        if self.ref is not None and (now_s - self.ref_s) / self.period_s < 7.0:
            k, d = (now_s - self.ref_s) / self.period_s, (counter - self.ref) % 16
            whole = (now_s - self.slot_s) // self.period_s
            if d == 0:
                return "duplicate" if data == self.ref_data else "repeat"
            if d - 1 > k + 0.5:
                return "regression" if d > 8 else "jump"
            if whole >= 1 and now_s - self.slot_s - whole * self.period_s <= 0.5 * self.period_s:
                slot = self.slot_s + whole * self.period_s
        if self.tokens < 1.0:
            return "rate"
        self.tokens -= 1.0
        early = self.ref is not None and now_s - self.slot_s < 0.75 * self.period_s
        self.ref, self.ref_s, self.ref_data, self.slot_s = counter, now_s, data, slot
        return "early" if early else "ok"


@dataclass
class Answer:
    """A predicted command: its mode ("FAIL_SAFE", "PASSIVE", "CONTROL") and what its current
    is limited from ("fail_safe", "passive", "control")."""
    mode: str
    target: str


class CornerModel:
    def __init__(self, corner: int, e2e: E2EModel, guard: GuardModel, auth: AuthModel | None,
                 plaus, saturation, debounce_s: float, stuck_frames: int):
        self.corner = corner
        self.e2e, self.guard, self.auth = e2e, guard, auth
        self.plaus, self.saturation = plaus, saturation
        self.debounce_s, self.stuck_frames = debounce_s, stuck_frames
        self.latched: set[str] = set()
        self.clean_since_s: float | None = None
        self.ever_valid = False
        self.last_data = b""
        self.stuck_vals: list = [None, None]
        self.stuck_counts = [0, 0]
        self.last_cmd_s: float | None = None

    def latch(self, code: str) -> None:
        self.clean_since_s = None
        self.latched.add(code)

    def good_input(self, now_s: float) -> None:
        if not self.latched:
            return
        if self.clean_since_s is None:
            self.clean_since_s = now_s
        elif now_s - self.clean_since_s >= self.debounce_s:
            self.latched.clear()
            self.clean_since_s = None

    def implausible(self, m) -> str | None:
        p = self.plaus
        if m.any_fault:
            return SENSOR_CODE
        vals = (m.body_acc_m_s2, m.wheel_acc_m_s2, m.stroke_m)
        if not all(math.isfinite(v) for v in (*vals, m.current_a)):
            return IMPL_CODE
        if abs(vals[0]) > p.body_acc_limit_m_s2 or abs(vals[1]) > p.wheel_acc_limit_m_s2 \
                or abs(vals[2]) > p.stroke_limit_m:
            return IMPL_CODE
        if any(v <= lo or v >= hi for (lo, hi), v in zip(self.saturation, vals)):
            return IMPL_CODE
        for i in (0, 1):
            if vals[i] == self.stuck_vals[i]:
                self.stuck_counts[i] += 1
            else:
                self.stuck_vals[i], self.stuck_counts[i] = vals[i], 0
        return IMPL_CODE if max(self.stuck_counts) >= self.stuck_frames else None


class ServiceModel:
    """All corners. ``sensor(...)`` and ``tick(...)`` -> {corner: Answer} predicted; the fuzzer
    compares them and the per-corner state with the service."""

    def __init__(self, corners: dict[int, CornerModel], cmd_corner: dict[int, int],
                 sensor_corner: dict[int, int], mode_request_id: int, timeout_s: float,
                 period_s: float):
        self.corners = corners
        self.cmd_corner, self.sensor_corner = cmd_corner, sensor_corner
        self.mode_request_id = mode_request_id
        self.timeout_s, self.period_s = timeout_s, period_s
        self.started_s: float | None = None
        self.monitor_expected: int | None = None   # the corner whose monitor must run now
        self.accepted: bool | None = None          # the last sensor frame's E2E + MAC verdict
        self.auth_reason: str | None = None
        self.requested, self.strategy_mode = "ACTIVE", "CONTROL"   # inputs, set by the fuzzer

    def mode_for(self, c: CornerModel, requested: str, strategy_mode: str) -> str:
        if c.latched or not c.ever_valid or requested == "SAFE":
            return "FAIL_SAFE"
        return "PASSIVE" if requested == "STANDBY" else strategy_mode

    def frame(self, can_id: int, data: bytes, now_s: float, extended: bool, remote: bool,
              decoded, monitor) -> dict[int, Answer]:
        """One received frame. ``decoded``: the codec's result for the bytes (Decoded or a
        Rejection with ``.reason.value``); ``monitor(corner) -> "implausible" | ""``."""
        self.accepted, self.auth_reason, self.monitor_expected = None, None, None
        if self.started_s is None:
            self.started_s = now_s
        if remote:
            return {}
        if not extended and can_id in self.cmd_corner:
            self.corners[self.cmd_corner[can_id]].latch(FORGED_CODE)
            return {}
        if extended or can_id not in self.sensor_corner:
            return {}
        c = self.corners[self.sensor_corner[can_id]]
        data = bytes(data)
        ok = getattr(decoded, "message", None) is not None
        kind, counter = "ok", decoded.counter if ok else 0
        if not ok:
            kind = "crc" if decoded.reason.value == "bad_crc" else "error"
        elif c.auth is not None:
            self.auth_reason = c.auth.verify(data, now_s)
            if self.auth_reason != "ok":
                kind = "error"
        timeouts = c.e2e.timeouts
        status = c.e2e.feed(kind, counter, now_s)
        accepted = status in ACCEPTED
        self.accepted = accepted
        valid = c.e2e.valid
        if c.e2e.timeouts != timeouts and c.ever_valid:
            c.latch(TIMEOUT_CODE)
        if accepted or status in (P_REPEATED, P_WRONGSEQ):
            v = c.guard.verdict(counter, data, now_s)
            if v in ("duplicate", "early"):
                return {}
            if v != "ok":
                c.latch(FORGED_CODE if v == "rate" else E2E_CODE)
                return {}
        if not accepted:
            if self.auth_reason not in (None, "ok"):
                c.latch(AUTH_CODE)
            elif c.ever_valid and ((status == P_REPEATED and data != c.last_data) or not valid):
                c.latch(E2E_CODE)
            return {}
        c.last_data = data
        code = c.implausible(decoded.message)
        if code:
            c.latch(code)
        elif not valid and c.ever_valid and not c.latched:
            c.latch(E2E_CODE)
        c.ever_valid = c.ever_valid or valid
        target = "fail_safe"
        if not code:
            self.monitor_expected = c.corner
            if monitor(c.corner) == "implausible":
                c.latch(IMPL_CODE)
            elif valid:
                c.good_input(now_s)
        return {c.corner: self._answer(c, now_s, target if code or not valid else None)}

    def _answer(self, c: CornerModel, now_s: float | None, target: str | None) -> Answer:
        req, strat = self.requested, self.strategy_mode
        mode = self.mode_for(c, req, strat)
        if target is None:
            target = {"FAIL_SAFE": "fail_safe", "PASSIVE": "passive"}.get(mode, "control")
        if now_s is not None:
            c.last_cmd_s = now_s
        return Answer(mode if mode in ("FAIL_SAFE", "PASSIVE") else "CONTROL", target)

    def tick(self, now_s: float) -> dict[int, Answer]:
        if self.started_s is None:
            self.started_s = now_s
        for c in self.corners.values():
            if c.e2e.check_timeout(now_s):
                c.latch(TIMEOUT_CODE)
        out = {}
        for c in self.corners.values():
            if c.e2e.last_good_s is None and now_s - self.started_s > c.e2e.timeout_s:
                c.latch(TIMEOUT_CODE)
        for c in self.corners.values():
            if c.latched and (c.last_cmd_s is None or now_s - c.last_cmd_s >= 0.95 * self.period_s):
                out[c.corner] = self._answer(c, now_s, "fail_safe")
        return out

