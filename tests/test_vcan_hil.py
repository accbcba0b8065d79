"""The CAN loop over real SocketCAN (vcan0): controller and plant as separate OS processes.

Run natively where vcan0 exists, or in the throwaway VM (`make test-vcan`). Python is ~40x
slower in the VM, so these tests assert behaviour, not timing, and use lenient E2E timeouts.
"""

from __future__ import annotations

import json
import re
import sys
import time
from dataclasses import replace
from pathlib import Path

import can
import pytest

from mrhil.rig.loop import run_loop
from mrhil.service.config import load_hil, make_codec
from mrhil.sim.campaign import Scenario
from mrhil.sim.metrics import metrics
from mrhil.wire.codec import Decoded
from mrhil.wire.messages import ControllerMode, CurrentCommand
from tests.conftest import CONFIGS
from tests.vcan_support import (  # noqa: F401
    background_process,
    requires_vcan,
    slow_machine_bus,
    startup_timeout_s,
)

pytestmark = pytest.mark.vcan


def write_configs(tmp: Path, channel: str, timeout_periods: int,
                  period_s: float | None = None) -> Path:
    """The HIL config for vcan ``channel`` in ``tmp``; ``period_s``: another control period
    (the system file copied with it)."""
    bus = slow_machine_bus((CONFIGS / "bus_fd.yaml").read_text(), timeout_periods)
    (tmp / "bus.yaml").write_text(bus)
    system = CONFIGS / "paper.yaml"
    if period_s is not None:
        text = system.read_text()
        new, n = re.subn(r"^  period_s: 0\.001\b", f"  period_s: {period_s}", text, flags=re.M)
        assert n == 1, "the system file's control.period_s line moved"
        for name in set(re.findall(r"^\s*\w+: (\w+\.yaml)", text, flags=re.M)):
            new = new.replace(f": {name}", f": {CONFIGS / name}")
        system = tmp / "system.yaml"
        system.write_text(new)
    hil = (CONFIGS / "hil_virtual.yaml").read_text()
    hil = hil.replace("system: paper.yaml", f"system: {system}")
    # the plant process on the normal scheduler: in the emulated VM (~40x slower) a SCHED_FIFO
    # plant that cannot keep its rate never yields, and the other processes starve
    hil = hil.replace("plant:\n  mode: quarter-car", "plant:\n  realtime_priority: null\n"
                      "  mode: quarter-car")
    assert "realtime_priority: null" in hil
    # and on the CPU the kernel chooses (the plant is its own process here)
    hil = hil.replace("  realtime_cpu: last\n", "  realtime_cpu: null\n")
    assert "realtime_cpu: null" in hil
    hil = hil.replace("bus: bus_fd.yaml", f"bus: {tmp / 'bus.yaml'}")
    hil = hil.replace("interface: virtual", "interface: socketcan")
    hil = hil.replace("channel: mrhil", f"channel: {channel}")
    hil = hil.replace("lockstep_timeout_s: 0.05", "lockstep_timeout_s: 5.0")
    assert "interface: socketcan" in hil and f"channel: {channel}" in hil
    path = tmp / "hil_vcan.yaml"
    path.write_text(hil)
    return path


def test_two_processes_on_vcan0_match_the_virtual_bus_run(tmp_path, requires_vcan):
    """Controller as its own process on vcan0, plant here, lockstep, FSMC on the random road:
    the run completes and its metrics equal the in-process virtual-bus run of the same seed."""
    path = write_configs(tmp_path, requires_vcan, timeout_periods=1000)
    hil = load_hil(path)
    sc = Scenario(strategy="fsmc", road_kind="random", seed=5, duration_s=1.0)
    log = tmp_path / "vcan_run.log"           # candump format, recorded on vcan0
    run = run_loop(hil, sc, clock="lockstep", log_path=str(log))
    recs, loop, ctl = run.records, run.loop, run.controller
    assert ctl["returncode"] == 0, ctl
    assert loop["lockstep_timeouts"] == 0, loop
    # the candump log of the vcan run replays: a fresh controller fed the recorded sensor
    # frames at their recorded (wall-clock) times sends the recorded commands, bit for bit
    from mrhil.rig.replay import replay_file
    res = replay_file(hil, log, strategy="fsmc", clock="recorded")
    assert res.equal, res.as_dict()
    assert res.compared >= 900, res.as_dict()
    virtual = replace(hil, can=replace(hil.can, interface="virtual", channel="vcan-twin"))
    run = run_loop(virtual, sc, clock="lockstep")
    recs_v, _loop_v, _ = run.records, run.loop, run.controller
    m_can, m_virtual = metrics(recs[0], 0.2), metrics(recs_v[0], 0.2)
    for key, value in m_virtual.items():
        assert m_can[key] == pytest.approx(value, rel=0.005), key


def _commands(bus: can.BusABC, codec, seconds: float) -> list[CurrentCommand]:
    out = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        msg = bus.recv(0.1)
        if msg is None:
            continue
        res = codec.decode(msg.arbitration_id, msg.data)
        if isinstance(res, Decoded) and isinstance(res.message, CurrentCommand):
            out.append(res.message)
    return out


def _wait_for_mode(bus, codec, want, timeout_s: float) -> list[CurrentCommand]:
    t_end = time.monotonic() + timeout_s
    seen = []
    while time.monotonic() < t_end:
        cmds = _commands(bus, codec, 0.5)
        seen += cmds
        if any(c.mode is want for c in cmds):
            return seen
    pytest.fail(f"no command with mode {want.name} within {timeout_s} s; saw "
                f"{sorted({c.mode.name for c in seen})}")


def test_plant_killed_then_restarted(tmp_path, requires_vcan):
    """Plant killed mid-run: the controller commands the fail-safe current and reports the
    timeout; plant started again: the controller recovers."""
    path = write_configs(tmp_path, requires_vcan, timeout_periods=50)
    hil = load_hil(path)
    codec = make_codec(hil.can)
    log = tmp_path / "controller.jsonl"
    plant_cmd = [sys.executable, "-m", "mrhil.cli", "plant", "--config", str(path),
                 "--clock", "realtime", "--duration", "600"]
    listener = can.Bus(interface="socketcan", channel=requires_vcan, fd=True)   # FD frames too
    try:
        with background_process([sys.executable, "-m", "mrhil.cli", "controller", "--config",
                                 str(path), "--json-log", str(log)], name="controller") as ctl:
            with background_process(plant_cmd, name="plant") as plant:
                _wait_for_mode(listener, codec, ControllerMode.FSMC, startup_timeout_s())
                plant.proc.kill()                 # the plant dies without a word
                plant.proc.wait()
            cmds = _wait_for_mode(listener, codec, ControllerMode.FAIL_SAFE, 60)
            fail_safe = [c for c in cmds if c.mode is ControllerMode.FAIL_SAFE]
            assert all(0.0 <= c.current_a <= hil.system.damper.current_max_a for c in cmds)
            assert fail_safe[-1].current_a == pytest.approx(hil.controller.fail_safe_current_a,
                                                            abs=0.002)
            with background_process(plant_cmd, name="plant again"):
                _wait_for_mode(listener, codec, ControllerMode.FSMC, startup_timeout_s())
            assert ctl.stop(timeout_s=60) == 0, ctl.output()
    finally:
        listener.shutdown()
    events = [json.loads(line) for line in log.read_text().splitlines()]
    raised = [e for e in events if e["event"] == "fault_raised" and e.get("code") == "SENSOR_TIMEOUT"]
    cleared = [e for e in events if e["event"] == "fault_cleared"]
    assert raised and cleared, [e["event"] for e in events]
    assert events[-1]["event"] == "stop"
