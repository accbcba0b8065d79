"""The rig's in-process bus (``mrhil.service.bus.LeanVirtualBus``) against python-can's own
``virtual`` bus: the same messages arrive field for field, each side hears the other on a
shared channel, and a received message is a copy of the one sent."""

from __future__ import annotations

import can
import pytest
from can.interfaces.virtual import VirtualBus

from mrhil.service.bus import LeanVirtualBus, open_virtual_bus, private_channel

FIELDS = ("timestamp", "arbitration_id", "is_extended_id", "is_remote_frame", "is_error_frame",
          "channel", "dlc", "data", "is_fd", "is_rx", "bitrate_switch", "error_state_indicator")

MESSAGES = [
    can.Message(arbitration_id=0x123, data=b"\x01\x02\x03", is_extended_id=False),
    can.Message(arbitration_id=0x1ABCDEF0, data=bytes(8), is_extended_id=True),
    can.Message(arbitration_id=0x200, data=bytes(range(64)), is_fd=True, bitrate_switch=True,
                error_state_indicator=True, is_extended_id=False),
    can.Message(arbitration_id=0x300, is_remote_frame=True, dlc=4, is_extended_id=False),
    can.Message(is_error_frame=True, dlc=0),
    can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False, timestamp=12.5),
]


def fields(msg: can.Message) -> tuple:
    return tuple(getattr(msg, f) for f in FIELDS)


def received(sender_cls, receiver_cls, ch: str, **kwargs) -> list[tuple]:
    tx, rx = sender_cls(channel=ch, **kwargs), receiver_cls(channel=ch, **kwargs)
    try:
        out = []
        for m in MESSAGES:
            tx.send(m)
            got = rx.recv(1.0)
            assert got is not None
            out.append(fields(got))
        assert rx.recv(0.0) is None
        return out
    finally:
        tx.shutdown()
        rx.shutdown()


@pytest.mark.parametrize("pair", [(LeanVirtualBus, LeanVirtualBus), (VirtualBus, LeanVirtualBus),
                                  (LeanVirtualBus, VirtualBus)])
def test_the_lean_bus_delivers_what_python_cans_virtual_bus_delivers(pair):
    # preserve_timestamps: the sender's stamps go through, so every field can be compared
    ch = private_channel("lean")
    want = received(VirtualBus, VirtualBus, ch, preserve_timestamps=True)
    assert received(*pair, ch, preserve_timestamps=True) == want
    assert want[0][FIELDS.index("is_rx")] is True
    assert want[2][FIELDS.index("data")] == bytearray(range(64))


def test_a_received_message_is_a_copy_and_stamped_at_send_without_preserve_timestamps():
    ch = private_channel("lean")
    a, b, c = (open_virtual_bus(ch) for _ in range(3))
    try:
        m = can.Message(arbitration_id=0x10, data=b"\xaa\xbb", is_extended_id=False, timestamp=1.0)
        a.send(m)
        m.data[0] = 0
        got_b, got_c = b.recv(1.0), c.recv(1.0)
        assert got_b is not None and got_c is not None and got_b is not got_c
        assert got_b.data == got_c.data == bytearray(b"\xaa\xbb")
        assert got_b.timestamp > 1e9 and got_b.channel == ch     # time.time(), not 1.0
        assert a.recv(0.0) is None                               # never its own messages
    finally:
        for bus in (a, b, c):
            bus.shutdown()


def test_own_messages_bounded_queues_and_shutdown_behave_as_python_cans():
    ch = private_channel("lean")
    own = LeanVirtualBus(ch, receive_own_messages=True)
    bounded = LeanVirtualBus(ch, rx_queue_size=1)
    try:
        own.send(can.Message(arbitration_id=1, data=b"\x01", is_extended_id=False))
        echo = own.recv(1.0)
        assert echo is not None and echo.is_rx is False          # its own frame back, as Tx
        with pytest.raises(can.CanOperationError):               # the bounded queue is full
            own.send(can.Message(arbitration_id=2, data=b"\x02", is_extended_id=False), 0.01)
        assert bounded.recv(0.0).arbitration_id == 1
    finally:
        own.shutdown()
        bounded.shutdown()
    from can.interfaces.virtual import channels
    assert ch not in channels                                    # both queues left the channel
    with pytest.raises(can.CanOperationError):
        own.send(can.Message(arbitration_id=3))


def test_receive_filters_and_timeouts_behave_as_python_cans():
    ch = private_channel("lean")
    tx, rx, plain = open_virtual_bus(ch), open_virtual_bus(ch), VirtualBus(channel=ch)
    try:
        assert rx.recv(0.0) is None and rx.recv(0.01) is None and rx.recv(-1.0) is None
        for bus in (rx, plain):
            bus.set_filters([{"can_id": 0x20, "can_mask": 0x7FF, "extended": False}])
        for can_id in (0x10, 0x20, 0x30):
            tx.send(can.Message(arbitration_id=can_id, data=b"\x00", is_extended_id=False))
        assert rx.recv(0.05).arbitration_id == plain.recv(0.05).arbitration_id == 0x20
        assert rx.recv(0.01) is None and plain.recv(0.01) is None
        rx.set_filters(None)
        tx.send(can.Message(arbitration_id=0x30, data=b"\x00", is_extended_id=False))
        assert rx.recv(0.05).arbitration_id == 0x30
    finally:
        for bus in (tx, rx, plain):
            bus.shutdown()


def test_the_in_process_loop_runs_on_the_lean_bus():
    from mrhil.rig.loop import run_loop
    from mrhil.service.config import load_hil
    from mrhil.sim.campaign import Scenario
    from tests.conftest import CONFIGS
    hil = load_hil(CONFIGS / "hil_virtual.yaml")
    run = run_loop(hil, Scenario(strategy="passive", road_kind="bump", seed=1, duration_s=0.05))
    assert isinstance(run.plant.port.bus, LeanVirtualBus)
    assert run.plant.n_steps == 50 and run.plant.lockstep_timeouts == 0   # every frame answered
