"""Plausibility beyond per-value ranges: is the sensor stream consistent with a quarter car?

:class:`ConsistencyMonitor` (one per corner) runs after the control step on every frame used:

* **innovation** (normalised innovation squared, NIS): the Kalman filter's innovation
  y = z - H x^- and its steady-state covariance S (``KinematicKalman.innovation``,
  ``innovation_cov``); NIS = y' S^-1 y is chi-square with 2 degrees of freedom when the model
  holds. Its mean over ``nis_window`` frames above ``nis_limit`` means the accelerations do not
  integrate to the measured stroke and tire load (a body-acceleration burst, a spliced stream).
  The filter's design noise is not the road's, so the limit is not the chi-square quantile: it is
  set from the sweep of every ISO 8608 class A-H at 5-40 m/s and the bump (docs/fault-matrix.md,
  tests/test_service_consistency.py, `python tools/plausibility_sweep.py`), with a margin.
  Checked from ``nis_warmup`` updates after an estimator (re)start.
* **stroke rate**: |stroke_k - stroke_k-1| / dt beyond ``stroke_rate_limit_m_s`` (a damper does
  not move at tens of m/s; the sweep's largest is far below).
* **accelerometer bias**: the innovation of a filter whose model holds is zero-mean; a bias on
  an accelerometer integrates into the prediction and shows as an innovation mean. The
  exponential mean of each normalised innovation over ``bias_time_constant_s`` (2 s) divided by
  its RMS beyond ``bias_ratio_limit`` for ``bias_sustain_s`` is a bias; beyond
  ``bias_burst_ratio`` at once, a burst (the 100 ms 49.9 m/s^2 burst crosses 0.2 after 96 ms).
  Checked from ``bias_warmup`` updates after an estimator (re)start. A 5 mg body offset gives
  0.54 on class A, 0.23 on C, 0.074 on E at 20 m/s; on G and H the road's own innovation hides
  it (0.033), and there its effect on the stroke is small too.
* **coil current tracking**: the measured coil current against the commanded one through the
  coil's first-order lag (``damper.coil_time_constant_s``, Eq. in docs/ASSUMPTIONS.md); the
  exponential mean of the absolute error (``current_filter_s``) beyond ``current_error_limit_a``
  sets ``FaultCurrentTracking`` (the CURRENT_TRACKING service fault).

``check`` returns (what, reason): what is "" when plausible, "implausible" (the corner latches
IMPLAUSIBLE) or "current_tracking" (reported, the corner keeps control: a coil that does not
follow is the damper node's fault, and the fail-safe current would not follow either).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mrhil.service.codes import FaultCode


@dataclass(frozen=True)
class ConsistencyConfig:
    """Thresholds of the consistency monitor (derived: docs/fault-matrix.md)."""
    nis_window: int = 50
    nis_limit: float = 25000.0             # 2 x the sweep's largest (class H, 40 m/s: 12515)
    nis_warmup: int = 200
    stroke_rate_limit_m_s: float = 60.0    # 1.6 x the sweep's largest (H, 40 m/s: 37 m/s)
    bias_time_constant_s: float = 2.0
    bias_warmup: int = 2000
    bias_ratio_limit: float = 0.06         # 2 x the sweep's largest (0.030), held bias_sustain_s
    bias_sustain_s: float = 1.0            # 2.4 x the full car's one-sided bump (0.42 s above)
    bias_burst_ratio: float = 0.2          # at once: 2.3 x the largest transient (0.088)
    current_filter_s: float = 0.02
    current_error_limit_a: float = 0.1


class ConsistencyMonitor:
    def __init__(self, dt_s: float, coil_time_constant_s: float,
                 cfg: ConsistencyConfig | None = None):
        self.cfg = cfg or ConsistencyConfig()
        self.dt = dt_s
        self.coil_alpha = 1.0 - math.exp(-dt_s / coil_time_constant_s) \
            if coil_time_constant_s > 0 else 1.0
        self.bias_alpha = dt_s / self.cfg.bias_time_constant_s
        self.current_alpha = dt_s / self.cfg.current_filter_s
        self.bias_sustain_n = max(1, round(self.cfg.bias_sustain_s / dt_s))
        self.reset()

    def reset(self) -> None:
        self.nis_values: deque[float] = deque(maxlen=self.cfg.nis_window)
        self.nis_sum = 0.0
        self.nis_mean = 0.0
        self.nis_max = 0.0
        self.prev_stroke: float | None = None
        self.stroke_rate_max = 0.0
        self.bias = [0.0, 0.0]
        self.power = [1.0, 1.0]
        self.ratio = 0.0
        self.ratio_max = 0.0
        self.bias_above = 0                # consecutive checks above bias_ratio_limit
        self.expected_a: float | None = None
        self.last_check_s: float | None = None   # the last frame the coil model stepped at
        self.current_err = 0.0
        self.current_err_max = 0.0
        self.tracking = False

    def coil_gain(self, now_s: float | None) -> float:
        """The coil lag's step since the last frame checked: ``coil_alpha`` a period, and
        1 - (1 - coil_alpha)^n over n periods (frames lost or not sent: the coil went on
        following the command; stepping it once would make the model lag the coil)."""
        last, self.last_check_s = self.last_check_s, now_s
        if now_s is None or last is None:
            return self.coil_alpha
        n = round((now_s - last) / self.dt)
        return self.coil_alpha if n <= 1 else 1.0 - (1.0 - self.coil_alpha) ** min(n, 1000)

    def _nis(self, est) -> bool:
        if getattr(est, "updates", 0) < self.cfg.nis_warmup:
            self.nis_values.clear()
            self.nis_sum = 0.0
            return False
        v = est.nis()
        if len(self.nis_values) == self.nis_values.maxlen:
            self.nis_sum -= self.nis_values[0]
        self.nis_values.append(v)
        self.nis_sum += v
        if len(self.nis_values) < self.cfg.nis_window:
            return False
        self.nis_mean = self.nis_sum / len(self.nis_values)
        self.nis_max = max(self.nis_max, self.nis_mean)
        return self.nis_mean > self.cfg.nis_limit

    def _bias(self, est) -> bool:
        S = est.innovation_cov
        if getattr(est, "updates", 0) < 2:
            self.bias = [0.0, 0.0]
            self.power = [1.0, 1.0]
            self.bias_above = 0
        a = self.bias_alpha
        for i in (0, 1):
            z = est.innovation[i] / math.sqrt(S[i][i])
            self.bias[i] += a * (z - self.bias[i])
            self.power[i] += a * (z * z - self.power[i])
        if getattr(est, "updates", 0) < self.cfg.bias_warmup:
            return False
        self.ratio = max(abs(self.bias[i]) / math.sqrt(self.power[i]) for i in (0, 1))
        self.ratio_max = max(self.ratio_max, self.ratio)
        # a bias persists; a transient the quarter-car model cannot follow (the full car's rear
        # wheel over a one-sided bump) passes; a burst is far above either
        self.bias_above = self.bias_above + 1 if self.ratio > self.cfg.bias_ratio_limit else 0
        return self.ratio > self.cfg.bias_burst_ratio or self.bias_above >= self.bias_sustain_n

    def check(self, body_acc: float, wheel_acc: float, stroke: float, current_a: float,
              commanded_a: float, est, now_s: float | None = None) -> tuple[str, str]:
        """One frame used by the controller (``commanded_a``: the command before this frame,
        what the coil was following; ``est``: the corner's estimator after its update;
        ``now_s``: the frame's time, for the coil model's step over lost periods)."""
        cfg = self.cfg
        why = ""
        if self.prev_stroke is not None:
            rate = abs(stroke - self.prev_stroke) / self.dt
            self.stroke_rate_max = max(self.stroke_rate_max, rate)
            if rate > cfg.stroke_rate_limit_m_s:
                why = f"stroke moved at {rate:.2f} m/s (limit {cfg.stroke_rate_limit_m_s:g})"
        self.prev_stroke = stroke
        if hasattr(est, "innovation_cov") and self._bias(est) and not why:
            why = (f"Kalman innovation mean {self.ratio:.3f} of its RMS over "
                   f"{cfg.bias_time_constant_s:g} s (limit {cfg.bias_ratio_limit:g} for "
                   f"{cfg.bias_sustain_s:g} s, {cfg.bias_burst_ratio:g} at once): an "
                   f"accelerometer bias or a sensor stream the model cannot follow")
        if hasattr(est, "nis") and self._nis(est) and not why:
            why = (f"Kalman innovation NIS {self.nis_mean:.0f} (mean of {cfg.nis_window}) "
                   f"beyond {cfg.nis_limit:g}: the accelerations do not match the stroke")
        if why:
            return "implausible", why
        # coil current: the coil lag model from the previous commands
        e = self.expected_a
        gain = self.coil_gain(now_s)
        self.expected_a = commanded_a if e is None else e + gain * (commanded_a - e)
        if e is not None:
            err = abs(current_a - self.expected_a)
            self.current_err += self.current_alpha * (err - self.current_err)
            self.current_err_max = max(self.current_err_max, self.current_err)
        was = self.tracking
        if self.current_err > cfg.current_error_limit_a:
            self.tracking = True
        elif self.current_err < 0.5 * cfg.current_error_limit_a:
            self.tracking = False
        if self.tracking and not was:
            return "current_tracking", (f"coil current off its command by {self.current_err:.3f} A "
                                        f"(mean over {cfg.current_filter_s * 1e3:g} ms)")
        return "", ""

    def snapshot(self) -> dict:
        return {"nis_mean_max": round(self.nis_max, 1),
                "stroke_rate_max_m_s": round(self.stroke_rate_max, 3),
                "innovation_bias_ratio_max": round(self.ratio_max, 4),
                "current_error_max_a": round(self.current_err_max, 4)}


def watch(svc, slot, msg, now_s: float) -> bool:
    """The service's glue: run the corner's monitor after its control step; latch IMPLAUSIBLE
    (True: the frame must not be used) or raise/clear CURRENT_TRACKING (FaultCurrentTracking)."""
    mon = svc.monitors[slot.corner]
    return watch_result(svc, slot, mon.check(msg.body_acc_m_s2, msg.wheel_acc_m_s2, msg.stroke_m,
                                             msg.current_a, slot.last_cmd_a,
                                             slot.controller.estimator, now_s), now_s)


def watch_result(svc, slot, result: tuple[str, str], now_s: float) -> bool:
    """:func:`watch` after the monitor's ``check`` gave ``result`` (the service's hot path)."""
    what, why = result
    if what == "implausible":
        slot.latch(FaultCode.IMPLAUSIBLE, now_s, why, svc.events)
        return True
    if what == "current_tracking":
        svc.faults.raise_(FaultCode.CURRENT_TRACKING, now_s, why, corner=slot.corner)
    elif not any(m.tracking for m in svc.monitors.values()):
        svc.faults.clear(FaultCode.CURRENT_TRACKING, now_s)
    return False
