"""The coil-tracking check's coil model steps over the periods since the last frame
(mrhil/service/consistency.py ``coil_gain``)."""

import math

from mrhil.service.consistency import ConsistencyMonitor

DT, TAU = 0.001, 0.01


def test_the_coil_model_steps_once_per_period_and_over_a_gap():
    mon = ConsistencyMonitor(DT, TAU)
    alpha = 1.0 - math.exp(-DT / TAU)
    assert mon.coil_gain(None) == alpha            # no time given: one period
    assert mon.coil_gain(1.000) == alpha           # the first frame
    assert mon.coil_gain(1.001) == alpha           # one period later
    # five periods without a frame: the coil followed the command all along
    assert math.isclose(mon.coil_gain(1.006), 1.0 - (1.0 - alpha) ** 5, rel_tol=1e-12)
    assert math.isclose(1.0 - (1.0 - alpha) ** 5, 1.0 - math.exp(-5 * DT / TAU), rel_tol=1e-9)


def test_a_coil_that_followed_through_a_gap_is_not_a_tracking_fault():
    """The command steps 0 -> 1 A at period 100; the frames of periods 101-120 are lost (the
    coil goes on following), then come again: with the model stepped over the gap the error
    stays small; stepped once per frame, the model lags the coil by up to ~0.85 A and the
    fault is raised."""
    class Est:
        pass

    def run(with_time):
        mon = ConsistencyMonitor(DT, TAU)
        coil, raised = 0.0, []
        for k in range(300):
            cmd = 1.0 if k >= 100 else 0.0
            if 101 <= k <= 120:                                 # frames lost
                coil += (cmd - coil) * (1.0 - math.exp(-DT / TAU))
                continue
            # the frame of period k: the coil as it is, the command it was following
            prev_cmd = 1.0 if k - 1 >= 100 else 0.0
            code, _ = mon.check(0.0, 0.0, 0.0, coil, prev_cmd, Est(),
                                k * DT if with_time else None)
            raised.append(code)
            coil += (cmd - coil) * (1.0 - math.exp(-DT / TAU))  # towards the new command
        return raised, mon.current_err_max
    raised, err_max = run(True)
    assert "current_tracking" not in raised and err_max < 0.05
    raised, err_max = run(False)
    assert "current_tracking" in raised and err_max > 0.1
