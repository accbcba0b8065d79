"""python-can's udp_multicast only inside a private network namespace (mrhil.rig.netns).

Outside one (this machine has a real network card) service/bus.py refuses the interface in one
line; inside one made by ``python -m mrhil.rig.netns`` frames cross between buses and
processes, a bus never hands its own frames back (a replayed copy still comes through), and a
hostile sender's junk datagrams never raise out of the port."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from mrhil.errors import ConfigError
from mrhil.rig import netns
from mrhil.service import mcast
from mrhil.service.bus import open_bus
from mrhil.service.config import CanConfig

GROUP = mcast.DEFAULT_GROUP


def _need_netns() -> None:
    reason = netns.unavailable_reason()
    if reason is not None:
        pytest.skip(f"no private network namespace here: {reason}")


def test_udp_multicast_is_refused_in_this_test_process():
    problem = mcast.netns_problem()
    if problem is None:
        pytest.skip("this test process itself runs in a namespace with only lo")
    assert not mcast.private_netns_ok()
    with pytest.raises(ConfigError) as e:
        open_bus(CanConfig(interface="udp_multicast", channel=GROUP))
    msg = str(e.value)
    assert "refused" in msg and "python -m mrhil.rig.netns" in msg and "\n" not in msg
    assert "not private" in msg


@pytest.mark.parametrize("view", ["_names_if", "_names_proc", "_names_sys"])
def test_any_view_that_lists_more_than_lo_refuses(monkeypatch, view):
    for name in ("_names_if", "_names_proc", "_names_sys"):
        monkeypatch.setattr(mcast, name, lambda: {"lo"})
    assert mcast.private_netns_ok()
    monkeypatch.setattr(mcast, view, lambda: {"lo", "eth0"})
    assert not mcast.private_netns_ok()
    assert "eth0" in mcast.netns_problem()
    with pytest.raises(ConfigError, match="refused"):
        open_bus(CanConfig(interface="udp_multicast", channel=GROUP))


def test_a_channel_that_is_no_ipv4_multicast_group_is_refused(monkeypatch):
    for name in ("_names_if", "_names_proc", "_names_sys"):
        monkeypatch.setattr(mcast, name, lambda: {"lo"})
    for channel in ("mrhil", "10.0.0.1", "ff15::1", None):
        with pytest.raises(ConfigError, match="IPv4 multicast group"):
            open_bus(CanConfig(interface="udp_multicast", channel=channel))


def test_the_cli_refuses_udp_multicast_outside_a_namespace_in_one_line():
    if mcast.private_netns_ok():
        pytest.skip("this test process itself runs in a namespace with only lo")
    r = subprocess.run([sys.executable, "-m", "mrhil", "controller", "--config",
                        "configs/hil_virtual.yaml", "--duration", "0.1", "-i", "udp_multicast",
                        "-c", GROUP], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "refused" in lines[0] and "Traceback" not in r.stderr


def test_netns_reports_a_missing_command_in_one_line():
    _need_netns()
    r = subprocess.run(netns.netns_command(["mrhil-no-such-command"]), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "mrhil netns: cannot run mrhil-no-such-command: No such file or directory"]


def test_netns_without_privileges_says_so_in_one_line():
    import os
    import shutil
    if os.geteuid() != 0 or shutil.which("setpriv") is None:
        pytest.skip("needs root and setpriv (util-linux) to drop to an unprivileged user")
    nobody = ["setpriv", "--reuid", "65534", "--regid", "65534", "--clear-groups"]
    # the unprivileged user must reach this checkout (a clone in a 0700 `mktemp -d` it cannot)
    probe = subprocess.run([*nobody, sys.executable, "-c", "import mrhil.rig.netns"],
                           capture_output=True, text=True, timeout=60)
    if probe.returncode != 0:
        pytest.skip("the unprivileged user cannot run this Python and import mrhil here: "
                    f"{probe.stderr.strip().splitlines()[-1:]}")
    r = subprocess.run([*nobody, *netns.netns_command(["true"])], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrhil netns: unshare(CLONE_NEWNET) is not "
                                                   "permitted"), r.stderr


INSIDE = textwrap.dedent(f"""
    import os, subprocess, sys, can
    from mrhil.service import mcast
    from mrhil.service.bus import open_bus
    from mrhil.service.config import CanConfig
    assert mcast.private_netns_ok(), mcast.netns_problem()
    assert sorted(os.listdir("/sys/class/net")) == ["lo"]
    cfg = CanConfig(interface="udp_multicast", channel="{GROUP}")
    a, b = open_bus(cfg), open_bus(cfg)
    m = can.Message(arbitration_id=0x123, data=bytes(range(12)), is_extended_id=False,
                    is_fd=True, bitrate_switch=True)
    a.send(m)
    got = b.recv(1.0)
    assert got is not None and got.arbitration_id == 0x123 and bytes(got.data) == bytes(range(12))
    extra = b.recv(0.1)
    assert got.is_fd and extra is None, (extra, got)
    assert a.recv(0.1) is None and a.own_dropped == 1      # its own copy, dropped
    a.send(m); b.send(m)                                    # a replay of a's frame by b
    assert a.recv(0.5) is not None and a.recv(0.1) is None  # a sees the replay once
    # a second process on the same group
    p = subprocess.Popen([sys.executable, "-c", "from mrhil.service.bus import open_bus;"
        "from mrhil.service.config import CanConfig; import can, sys;"
        "bus = open_bus(CanConfig(interface='udp_multicast', channel='{GROUP}'));"
        "print('ready', flush=True); m = bus.recv(10.0);"
        "bus.send(can.Message(arbitration_id=m.arbitration_id + 1, data=m.data,"
        " is_extended_id=False, is_fd=True)); bus.shutdown()"], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "ready"
    a.send(can.Message(arbitration_id=0x200, data=b"ping", is_extended_id=False, is_fd=True))
    back = a.recv(10.0)
    while back is not None and back.arbitration_id != 0x201:
        back = a.recv(10.0)
    assert back is not None and bytes(back.data) == b"ping", back
    assert p.wait(10) == 0
    # a hostile sender's junk datagrams on the group: no frame, no exception, the next frame on
    import socket
    from mrhil.service.bus import CanPort
    port = CanPort(open_bus(cfg))
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for data in (b"\\x00garbage", b"\\x81\\xa1x\\x01", b"", bytes(4000)):
        junk.sendto(data, ("{GROUP}", 43113))
    for _ in range(4):
        assert port.recv(0.5) is None
    assert port.last_error
    a.send(m)
    got = port.recv(1.0)
    assert got is not None and bytes(got.data) == bytes(range(12))
    port.close(); a.shutdown(); b.shutdown()
    print("inside ok")
""")


def test_frames_cross_processes_in_a_namespace_and_no_bus_hears_itself():
    _need_netns()
    r = subprocess.run(netns.netns_command([sys.executable, "-c", INSIDE]), capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert "inside ok" in r.stdout
