"""The modal layer on the wire (issue 15): the DBC's Mode values MODAL_SKYHOOK (6) and MODAL_SMC
(7), reported by the service (the readable handler and its hot path), shown by the monitor and
accepted by the damper nodes (the generated C node and the rig's Python node alike).
(Mode 8, outside the value table, is refused: tests/test_wire_codec.py.)"""

from __future__ import annotations

import math
import random
from dataclasses import replace
from types import SimpleNamespace

import pytest

from mrhil.rig.monitor import MonitorState
from mrhil.service import ControllerService
from mrhil.service.codes import STRATEGY_MODE, strategy_modes
from mrhil.service.config import load_hil, make_codec
from mrhil.wire.codec import Codec
from mrhil.wire.e2e import Sender
from mrhil.wire.messages import (
    ControllerMode,
    ControllerStatus,
    CurrentCommand,
    SensorFrame,
    Strategy,
)
from tests.conftest import CONFIGS
from tests.test_wire_c_secoc import (  # noqa: F401  (the C node's harness)
    _nodes,
    harness,
    node_script,
)

DT = 0.001


@pytest.fixture(scope="module")
def hil():
    return load_hil(CONFIGS / "hil_full.yaml")


def test_the_dbc_has_the_modal_modes_and_the_mode_request_does_not():
    assert (ControllerMode.MODAL_SKYHOOK, ControllerMode.MODAL_SMC) == (6, 7)
    assert {m.name for m in Strategy} == {n.upper() for n in STRATEGY_MODE}   # unchanged
    for wire in ("classic", "fd"):
        codec = Codec(wire)
        for mode in (ControllerMode.MODAL_SKYHOOK, ControllerMode.MODAL_SMC):
            for msg in (CurrentCommand(2, 0.75, mode, 9), ControllerStatus(mode)):
                f = Sender(codec).encode(msg)
                assert codec.decode(f.can_id, f.data).message.mode is mode
    assert strategy_modes("none") == STRATEGY_MODE
    assert strategy_modes("skyhook")["skyhook"] is ControllerMode.MODAL_SKYHOOK
    assert strategy_modes("smc")["smc"] is ControllerMode.MODAL_SMC
    assert strategy_modes("smc")["skyhook"] is ControllerMode.SKYHOOK


def _drive(hil, layer, strategy, periods=60):
    """Four sensor nodes feeding the service for ``periods``; the decoded commands and status
    frames it sent, and the frames as python-can-like messages for the monitor."""
    svc = ControllerService(replace(hil, controller=replace(hil.controller, modal_layer=layer)),
                            strategy=strategy)
    codec = make_codec(hil.can)
    node = Sender(codec)
    out, raw = [], []
    for k in range(periods):
        t = k * DT
        for c in range(4):
            f = node.encode(SensorFrame(c, 0.3 * math.sin(40 * t + c), 2.0 * math.sin(70 * t),
                                        0.004 * math.sin(30 * t + c), 0.3))
            sent = svc.handle(f.can_id, f.data, t)
            raw.append((t, f))
            raw += [(t, g) for g in sent]
            out += [codec.decode(g.can_id, g.data).message for g in sent]
        sent = svc.tick(t)
        raw += [(t, g) for g in sent]
        out += [codec.decode(g.can_id, g.data).message for g in sent]
    return svc, out, raw, codec


@pytest.mark.parametrize("layer, strategy, want", [
    ("skyhook", "skyhook", ControllerMode.MODAL_SKYHOOK),
    ("smc", "smc", ControllerMode.MODAL_SMC),
    ("smc", "skyhook", ControllerMode.SKYHOOK),          # the layer replaces only its strategy
    ("none", "skyhook", ControllerMode.SKYHOOK),
])
def test_the_service_reports_the_modal_layer_in_commands_and_status(hil, layer, strategy, want):
    svc, out, raw, codec = _drive(hil, layer, strategy)
    cmds = [m for m in out if isinstance(m, CurrentCommand)]
    assert svc._hot is not None              # the hot path answers the nominal frames
    late = [m.mode for m in cmds[-40:]]
    assert set(late) == {want} and {m.corner for m in cmds[-40:]} == {0, 1, 2, 3}
    status = [m for m in out if isinstance(m, ControllerStatus)]
    assert status and status[-1].mode is want
    # the monitor names it
    mon = MonitorState(codec, hil.can.e2e, control_period_s=DT)
    for t, f in raw:
        mon.feed(SimpleNamespace(timestamp=t, arbitration_id=f.can_id, data=f.data,
                                 is_error_frame=False, is_extended_id=False))
    snap = mon.snapshot()
    name = {ControllerMode.MODAL_SKYHOOK: "modal-skyhook", ControllerMode.MODAL_SMC: "modal-smc"
            }.get(want, want.name.lower())
    assert {c["mode"] for c in snap["corners"].values()} == {want.name}
    assert {c["strategy"] for c in snap["corners"].values()} == {name}


def test_the_c_and_python_damper_nodes_take_modal_commands(harness):  # noqa: F811
    """Commands in MODAL_SKYHOOK / MODAL_SMC are taken (their setpoints, clamped to I_max) by
    the generated C node exactly as by the rig's Python node."""
    codec, key, lim, py, _ = _nodes(False)
    tx = Sender(codec)
    rng = random.Random(4)
    frames = [tx.encode(CurrentCommand(0, round(rng.uniform(0, 2.0), 3),
                                       (ControllerMode.MODAL_SKYHOOK, ControllerMode.MODAL_SMC)[k % 2],
                                       k % 16)) for k in range(200)]
    lines, want = node_script(frames, py, False, key, lim)
    out = harness(lines)
    got = [float(x.split()[1]) for x in out[1:]]
    assert got == pytest.approx(want, abs=1e-9)
    assert {x.split()[0] for x in out[20:]} == {"0"}               # all accepted once valid
    assert max(got) <= lim.current_max_a and len(set(got[20:])) > 50   # the setpoints, clamped
