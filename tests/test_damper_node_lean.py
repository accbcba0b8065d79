"""The lean plant's damper node (``DamperNode(lean=True)``: a nominal command frame's E2E
check by ``mrhil.wire.e2e_fast``) against the readable node (``Channel.feed``) on one hostile
command stream: frames lost, repeated, replayed, with a counter jump, a bad CRC, a value out of
range, a silence past the timeout. After every frame both return the same and hold the same
state (node, channel, profile 2 state, state machine)."""

from __future__ import annotations

import dataclasses
import random
from dataclasses import replace

import pytest

from mrhil.rig.nodes import DamperNode, NodeLimits
from mrhil.service.config import load_hil, make_codec
from mrhil.wire.e2e import Receiver, Sender
from mrhil.wire.fastcodec import FastCodec
from mrhil.wire.messages import ControllerMode, CurrentCommand
from tests.conftest import CONFIGS


def state(node: DamperNode) -> dict:
    ch = node.channel
    skip = {"spec", "params", "p02", "sm", "p02_config", "sm_config"}
    return {"node": {k: v for k, v in vars(node).items()
                     if k not in {"codec", "decode", "spec", "limits", "channel", "verifier",
                                  "lean"}},
            "current_a": node.current_a,
            "channel": {k: v for k, v in vars(ch).items() if k not in skip},
            "p02": attrs(ch.p02), "sm": attrs(ch.sm)}


def attrs(obj) -> dict:
    """A (slotted) dataclass's fields, lists copied."""
    return {f.name: (list(v) if isinstance(v := getattr(obj, f.name), list) else v)
            for f in dataclasses.fields(obj)}


def make_nodes(hil, e2e=None):
    codec = make_codec(hil.can)
    e2e = e2e or hil.can.e2e
    fast = FastCodec(codec)
    dt = hil.system.control.period_s
    name = codec.spec_for(CurrentCommand, 0).name
    lim = NodeLimits(hil.system.damper.current_max_a, hil.controller.fail_safe_current_a,
                     timeout_periods=int(hil.can.e2e.timeout_periods))
    out = []
    for lean in (True, False):
        ch = Receiver(codec, e2e, control_period_s=dt, names=[name]).channel_for(
            CurrentCommand, 0)
        out.append(DamperNode(codec, 0, lim, ch, None, fast.decode, lean=lean))
    return codec, dt, out


# the bus file's E2E parameters, and ones that re-synchronise (SyncCounterInit 2) after a
# pause of two checks (MaxNoNewOrRepeatedData 1) and stay VALID through more errors
E2E_VARIANTS = {"bus file": {}, "sync": {"sync_counter_init": 2, "max_no_new_or_repeated_data": 1,
                                         "invalid_after_bad_frames": 6}}


@pytest.mark.parametrize("variant", list(E2E_VARIANTS))
def test_the_lean_node_equals_the_readable_node_on_a_hostile_stream(variant):
    hil = load_hil(CONFIGS / "hil_full.yaml")
    codec, dt, (lean, ref) = make_nodes(hil, replace(hil.can.e2e, **E2E_VARIANTS[variant]))
    sender = Sender(codec)
    rng = random.Random(11)
    t = 0.0
    last = None
    kinds: dict[str, int] = {}
    taken_lean = 0
    for i in range(6000):
        kind = rng.choices(["ok", "lost", "repeat", "replay", "jump", "crc", "range", "silence",
                            "pause", "half"], [80, 5, 3, 2, 3, 3, 2, 1, 3, 3])[0]
        kinds[kind] = kinds.get(kind, 0) + 1
        if kind == "half":
            t += 1.5 * dt          # a missed-period check due exactly now (the 1e-9 of its rule)
        else:
            t += dt * (1 + rng.uniform(-0.2, 0.2))
        if kind == "pause":
            t += 2.5 * dt          # the sender paused: no frame, the counter not moved on
        current = rng.uniform(0.0, 2.0) if kind != "range" else 4.0   # above the node's I_max
        frame = sender.encode(CurrentCommand(0, current, ControllerMode.FSMC, i % 16))
        data = frame.data
        if kind == "lost":
            continue                           # never on the bus; the counter moved on
        if kind == "silence":
            t += 20 * dt                       # past the timeout
        if kind == "repeat" and last is not None:
            data = last
        elif kind == "replay" and last is not None:
            data = last
            t += 3 * dt
        elif kind == "jump":
            sender.encode(CurrentCommand(0, current, ControllerMode.FSMC, 0))   # skip one
            data = sender.encode(CurrentCommand(0, current, ControllerMode.FSMC, i % 16)).data
        elif kind == "crc":
            data = bytes([data[0] ^ 0x01]) + data[1:]
        before = lean.accepted
        got = lean.feed(data, t), ref.feed(data, t)
        taken_lean += lean.accepted - before
        assert got[0] == got[1], (i, kind)
        assert state(lean) == state(ref), (i, kind)
        if i % 7 == 0:
            lean.period()
            ref.period()
        last = data
    assert ref.accepted > 4000 and ref.rejected > 300          # both kinds, many times
    assert ref.channel.timeouts >= 3
    assert all(kinds[k] > 10 for k in kinds)


def test_the_lean_path_takes_the_nominal_frames():
    """Not vacuous: most frames go through e2e_fast (the reference's Channel.feed not called)."""
    hil = load_hil(CONFIGS / "hil_full.yaml")
    codec, dt, (lean, _ref) = make_nodes(hil)
    calls = []
    feed = lean.channel.feed
    lean.channel.feed = lambda *a: calls.append(1) or feed(*a)    # type: ignore[method-assign]
    sender = Sender(codec)
    for i in range(200):
        lean.feed(sender.encode(CurrentCommand(0, 0.5, ControllerMode.FSMC, i % 16)).data,
                  (i + 1) * dt)
    assert lean.accepted == 200
    assert len(calls) < 10            # the first frames (NODATA -> INIT -> VALID) only
