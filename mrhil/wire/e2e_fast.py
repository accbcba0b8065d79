"""The nominal case of ``Channel.feed`` (mrhil/wire/e2e.py) in two straight functions.

A frame whose CRC is right, arriving with no missed-period check and no timeout due, with the
E2E profile 2 alive counter one up from the last (status OK, no SYNC pending), on a channel
whose state machine is VALID and stays VALID, is the case of nearly every frame. For it,
:func:`nominal` decides *without changing anything* and :func:`commit` then makes the state
changes ``Channel.feed`` would make, in its order. Anything else (``nominal`` returns None)
goes to ``Channel.feed``, the reference, from the start.

Used by the service's hot path (mrhil/service/hotpath.py, sensor frames) and by the rig's
damper nodes (mrhil/rig/nodes.py, command frames); tests/test_service_hotpath.py and
tests/test_plant_engines.py check them against the reference.
"""

from __future__ import annotations

from math import floor

from mrhil.wire.e2e_p02 import P02Status, PStatus, SMState

_OK = PStatus.OK
_ERROR = PStatus.ERROR
_VALID = SMState.VALID
_P02_OK = P02Status.OK


def nominal(ch, counter: int, now_s: float) -> tuple[int, int, int] | None:
    """``(window index, OK count, ERROR count)`` for :func:`commit` if ``ch.feed`` of a frame
    with a right CRC and alive counter ``counter`` at ``now_s`` is the nominal case (see the
    module docstring), else None. Changes nothing."""
    last_rx = ch._last_rx_s
    if last_rx is not None and floor((now_s - last_rx) / ch.check_period_s - 0.5 + 1e-9) \
            > ch._missed_done:
        return None
    if ch.timed_out or (ch.last_good_s is not None and now_s - ch.last_good_s > ch.timeout_s):
        return None
    p02, cfg = ch.p02, ch.p02_config
    if (p02.wait_for_first_data or (counter - p02.last_valid_counter) % 16 != 1
            or p02.no_new_or_repeated_data_counter > cfg.max_no_new_or_repeated_data
            or p02.sync_counter > 0):
        return None
    sm, smc = ch.sm, ch.sm_config
    if sm.sm_state is not _VALID:
        return None
    window = sm.profile_status_window
    size = smc.window_size_valid
    if len(window) != size:
        return None
    top = sm.window_top_index
    if top >= size:
        top = 0
    old = window[top]
    ok = window.count(_OK) + (old is not _OK)
    err = window.count(_ERROR) - (old is _ERROR)
    if err > smc.max_error_state_valid or ok < smc.min_ok_state_valid:
        return None
    return top, ok, err


def commit(ch, counter: int, now_s: float, top: int, ok: int, err: int) -> None:
    """``ch.feed``'s state changes for the nominal frame :func:`nominal` judged (all but
    ``ch.last``, the accepted ``Decoded``, which the caller sets if it keeps one)."""
    ch.received += 1
    ch._last_rx_s = now_s
    ch._missed_done = 0
    p02 = ch.p02
    p02.new_data_available = True
    # (E2E_P02Check first counts MaxDeltaCounter up, then, the counter being one up, sets it to
    # MaxDeltaCounterInit: only the second leaves a trace)
    p02.max_delta_counter = ch.p02_config.max_delta_counter_init
    p02.last_valid_counter = counter
    p02.lost_data = 0
    p02.no_new_or_repeated_data_counter = 0
    p02.status = _P02_OK
    sm = ch.sm
    sm.profile_status_window[top] = _OK
    sm.ok_count = ok
    sm.error_count = err
    sm.window_top_index = 0 if top == ch.sm_config.window_size_valid - 1 else top + 1
    ch.accepted += 1
    ch.last_good_s = now_s
    ch.timed_out = False
