"""The consistency monitor's check, written flat for the service's hot path.

:func:`check_and_watch` is ``watch_result(svc, slot, monitor.check(...), now_s)`` of
:mod:`mrhil.service.consistency` (the readable reference, which the reference handler runs)
with the monitor's attributes read once, one read of the estimator's innovation instead of
two, and the square roots of the (steady-state, constant) innovation covariance's diagonal
kept per estimator object. Same arithmetic in the same order, same state, same faults and
events: tests/test_service_hotpath.py runs the reference handler (with the reference check)
and the hot path (with this one) on the same streams and compares everything.
"""

from __future__ import annotations

import math

from mrhil.service.codes import FaultCode

_IMPLAUSIBLE = FaultCode.IMPLAUSIBLE
_TRACKING = FaultCode.CURRENT_TRACKING
_TRACKING_BIT = int(FaultCode.CURRENT_TRACKING)


class EstimatorTraits:
    """What the monitor asks of an estimator, looked up once per estimator object."""
    __slots__ = ("est", "has_cov", "has_nis", "sq0", "sq1", "cov")

    def __init__(self, est):
        self.est = est
        self.has_cov = hasattr(est, "innovation_cov")
        self.has_nis = hasattr(est, "nis")
        self.cov = est.innovation_cov if self.has_cov else None
        if self.cov is not None:
            self.sq0, self.sq1 = math.sqrt(self.cov[0][0]), math.sqrt(self.cov[1][1])


def check_and_watch(svc, slot, mon, traits: EstimatorTraits, body: float, wheel: float,
                    stroke: float, current_a: float, now_s: float) -> bool:
    """True if the frame is implausible as a stream (the corner is latched), as
    ``watch`` (:mod:`mrhil.service.consistency`)."""
    cfg = mon.cfg
    est = traits.est
    why = ""
    prev = mon.prev_stroke
    if prev is not None:
        rate = abs(stroke - prev) / mon.dt
        if rate > mon.stroke_rate_max:
            mon.stroke_rate_max = rate
        if rate > cfg.stroke_rate_limit_m_s:
            why = f"stroke moved at {rate:.2f} m/s (limit {cfg.stroke_rate_limit_m_s:g})"
    mon.prev_stroke = stroke
    updates = getattr(est, "updates", 0)
    if traits.has_cov:
        S = est.innovation_cov
        if S is not traits.cov:         # (a filter whose covariance object changed)
            sq0, sq1 = math.sqrt(S[0][0]), math.sqrt(S[1][1])
        else:
            sq0, sq1 = traits.sq0, traits.sq1
        if updates < 2:
            mon.bias = [0.0, 0.0]
            mon.power = [1.0, 1.0]
            mon.bias_above = 0
        a = mon.bias_alpha
        y0, y1 = est.innovation
        b, p = mon.bias, mon.power
        z = y0 / sq0
        b[0] += a * (z - b[0])
        p[0] += a * (z * z - p[0])
        z = y1 / sq1
        b[1] += a * (z - b[1])
        p[1] += a * (z * z - p[1])
        if updates >= cfg.bias_warmup:
            r0 = abs(b[0]) / math.sqrt(p[0])
            r1 = abs(b[1]) / math.sqrt(p[1])
            ratio = r1 if r1 > r0 else r0
            mon.ratio = ratio
            if ratio > mon.ratio_max:
                mon.ratio_max = ratio
            above = mon.bias_above = mon.bias_above + 1 if ratio > cfg.bias_ratio_limit else 0
            if (ratio > cfg.bias_burst_ratio or above >= mon.bias_sustain_n) and not why:
                why = (f"Kalman innovation mean {mon.ratio:.3f} of its RMS over "
                       f"{cfg.bias_time_constant_s:g} s (limit {cfg.bias_ratio_limit:g} for "
                       f"{cfg.bias_sustain_s:g} s, {cfg.bias_burst_ratio:g} at once): an "
                       f"accelerometer bias or a sensor stream the model cannot follow")
    if traits.has_nis:
        vals = mon.nis_values
        if updates < cfg.nis_warmup:
            vals.clear()
            mon.nis_sum = 0.0
        else:
            v = est.nis()
            if len(vals) == vals.maxlen:
                mon.nis_sum -= vals[0]
            vals.append(v)
            mon.nis_sum += v
            if len(vals) >= cfg.nis_window:
                mon.nis_mean = mon.nis_sum / len(vals)
                if mon.nis_mean > mon.nis_max:
                    mon.nis_max = mon.nis_mean
                if mon.nis_mean > cfg.nis_limit and not why:
                    why = (f"Kalman innovation NIS {mon.nis_mean:.0f} (mean of "
                           f"{cfg.nis_window}) beyond {cfg.nis_limit:g}: the accelerations "
                           f"do not match the stroke")
    if why:
        slot.latch(_IMPLAUSIBLE, now_s, why, svc.events)
        return True
    e = mon.expected_a
    commanded_a = slot.last_cmd_a
    gain = mon.coil_gain(now_s)
    mon.expected_a = commanded_a if e is None else e + gain * (commanded_a - e)
    if e is not None:
        err = abs(current_a - mon.expected_a)
        mon.current_err += mon.current_alpha * (err - mon.current_err)
        if mon.current_err > mon.current_err_max:
            mon.current_err_max = mon.current_err
    was = mon.tracking
    limit = cfg.current_error_limit_a
    if mon.current_err > limit:
        mon.tracking = True
    elif mon.current_err < 0.5 * limit:
        mon.tracking = False
    if mon.tracking and not was:
        svc.faults.raise_(_TRACKING, now_s,
                          f"coil current off its command by {mon.current_err:.3f} A "
                          f"(mean over {cfg.current_filter_s * 1e3:g} ms)", corner=slot.corner)
    elif svc.faults.flags._value_ & _TRACKING_BIT:
        for m in svc.monitors.values():
            if m.tracking:
                break
        else:
            svc.faults.clear(_TRACKING, now_s)
    return False
