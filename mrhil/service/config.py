"""Configuration of the HIL shell: the CAN port, the controller service and the plant simulator.

One YAML file serves both processes (``configs/hil_virtual.yaml``, ``configs/vehicle_can0.yaml``)::

    system: paper.yaml            # damper, vehicle, control, road, sensors (mrhil.config)
    can:                          # the python-can Bus and the wire profile
      interface: virtual          # any python-can interface: socketcan on a car; left out:
      channel: mrhil              # python-can's own config (~/.canrc, CAN_INTERFACE, ...)
      bus_kwargs: {}              # passed through to can.Bus (interface options)
      bus: bus_fd.yaml            # the bus file: kind (fd/classic), bit rates, corners, E2E
                                  # receiver parameters (mrhil.config.BusConfig)
    controller: {...}             # ControllerServiceConfig
    plant: {...}                  # PlantConfig

Parsed with the same typed, validated reader as every other config (``mrhil.yamlread.Section``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from mrhil.config import BusConfig, SystemConfig, load_bus, load_system
from mrhil.control.modal import MODAL_LAYERS
from mrhil.control.registry import SERVICE_STRATEGIES
from mrhil.errors import ConfigError
from mrhil.models import full_car
from mrhil.models.full_car import FullCarParams
from mrhil.wire.e2e import E2EConfig
from mrhil.wire.frameauth import BackoffConfig, FrameAuthConfig
from mrhil.yamlread import Section, read_yaml

CORNERS = ("FL", "FR", "RL", "RR")


# where CanConfig.interface came from: named in the YAML ("config"), on the command line
# ("option"), by python-can's own configuration ("python-can"), or nowhere ("default": virtual,
# which `mrhil controller` refuses)
INTERFACE_SOURCES = ("config", "option", "python-can", "default")
# can.Bus arguments that have their own key (refused in can.bus_kwargs)
OWN_BUS_KWARGS = {"interface": "can.interface", "channel": "can.channel",
                  "fd": "the bus file's kind", "bitrate": "the bus file's nominal_bitrate_bps",
                  "data_bitrate": "the bus file's data_bitrate_bps"}


@dataclass(frozen=True)
class CanConfig:
    """The python-can bus to open and the wire profile (a bus file) spoken on it."""
    interface: str = "virtual"
    channel: str | None = "mrhil"
    bus: BusConfig = field(default_factory=BusConfig)
    send_retries: int = 3
    send_backoff_s: float = 0.0005
    send_backoff_max_s: float = 0.05   # while sends fail (bus-off): one attempt per back-off
    bus_kwargs: tuple[tuple[str, object], ...] = ()   # can.bus_kwargs, passed to can.Bus
    interface_source: str = "config"                  # one of INTERFACE_SOURCES
    frame_auth: FrameAuthConfig = field(default_factory=FrameAuthConfig)

    @property
    def kind(self) -> str:
        return self.bus.kind

    @property
    def frame_auth_on(self) -> bool:
        """Authenticated sensor and command frames (the DBC's fd_auth layouts)."""
        return self.frame_auth.on(self.bus.kind)

    @property
    def e2e(self) -> E2EConfig:
        return self.bus.e2e

    @property
    def bitrate(self) -> int:
        return self.bus.nominal_bitrate_bps

    @property
    def data_bitrate(self) -> int | None:
        return self.bus.data_bitrate_bps


@dataclass(frozen=True)
class PlausibilityConfig:
    """Limits beyond which a sensor value is not believed (a stuck, saturated or broken sensor)."""
    body_acc_limit_m_s2: float = 50.0
    wheel_acc_limit_m_s2: float = 500.0
    stroke_limit_m: float = 0.1
    stuck_frames: int = 200          # identical readings in a row (all three signals) = stuck


@dataclass(frozen=True)
class ModeRequestAuthConfig:
    """SecOC-style authentication of the gateway's mode requests (mrhil.wire.secoc).

    ``enabled: false`` is for benches without a key: the controller then acts on any valid
    ModeRequest frame and says so loudly in its log. With it on, ``key_file`` (mode 0600, the
    same key as the gateway's) is required and ``freshness_file`` keeps the last accepted
    freshness value across restarts (null: in memory only, so that after a restart the
    gateway's counter must be within 2^20 - 1 of 0: benches and tests).
    ``sender_freshness_file`` is the gateway side's counter file (`mrhil mode-request`).
    """
    enabled: bool = True
    key_file: str | None = None
    freshness_file: str | None = None
    freshness_save_period_s: float = 1.0
    sender_freshness_file: str | None = None


@dataclass(frozen=True)
class ControllerServiceConfig:
    corners: tuple[int, ...] = (0,)
    strategy: str = "fsmc"
    modal_layer: str = "none"
    fail_safe_current_a: float = 0.5
    recovery_debounce_s: float = 0.2
    require_mode_request: bool = False
    mode_request_timeout_s: float = 1.0
    stats_log_period_s: float = 1.0
    plausibility: PlausibilityConfig = field(default_factory=PlausibilityConfig)
    mode_request_auth: ModeRequestAuthConfig = field(default_factory=ModeRequestAuthConfig)


# the rig plant's physics step (mrhil/sim/plant_step.py): auto = c where gcc builds it, else python
PLANT_ENGINES = ("auto", "c", "python", "reference")


@dataclass(frozen=True)
class PlantConfig:
    mode: str = "quarter-car"
    clock: str = "lockstep"
    corners: tuple[int, ...] = (0,)
    lockstep_timeout_s: float = 0.05
    sensor_delay_periods: int = 0
    engine: str = "auto"          # one of PLANT_ENGINES (mrhil/sim/plant_step.py)
    realtime_priority: int | None = 50   # realtime clock: SCHED_FIFO priority (None: normal)
    # realtime clock: the one CPU of the plant thread and an in-process controller thread
    # (they share the GIL, so they never run at once; a hand-off on one CPU wakes no other
    # CPU; None: the kernel chooses; ``last`` in the file: the highest-numbered CPU)
    realtime_cpu: int | None = None


@dataclass(frozen=True)
class HilConfig:
    system: SystemConfig
    can: CanConfig
    controller: ControllerServiceConfig
    plant: PlantConfig
    source: str
    # the full vehicle (``vehicle_full: FILE``, configs/hil_full.yaml): each corner's controller
    # is configured with its corner's quarter car; the rig's plant is the 7-DOF car
    vehicle_full: FullCarParams | None = None


def _corners(sec: Section, key: str, default: tuple[int, ...]) -> tuple[int, ...]:
    raw = sec.raw(key, None)
    if raw is None:
        return default
    if not isinstance(raw, list) or not raw or len(raw) > 4:
        raise sec.fail(key, raw, "expected a list of 1 to 4 corners from FL, FR, RL, RR")
    out = []
    for c in raw:
        if c not in CORNERS:
            raise sec.fail(key, raw, f"corner {c!r} is not one of FL, FR, RL, RR")
        if CORNERS.index(c) in out:
            raise sec.fail(key, raw, f"corner {c} is listed twice")
        out.append(CORNERS.index(c))
    return tuple(out)


def _opt_priority(sec: Section, key: str, default: int) -> int | None:
    """A SCHED_FIFO priority 1..99, or null (the normal scheduler)."""
    if key in sec.data and sec.data[key] is None:
        sec.raw(key, None)
        return None
    return sec.integer(key, default, ge=1, le=99)


def _opt_cpu(sec: Section, key: str) -> int | None:
    """A CPU number (>= 0), ``last`` (the highest-numbered CPU this process may run on, when
    the file is read), or null (the kernel chooses). A CPU the process may not use is refused
    at run time, in the loop's ``realtime.refused``."""
    v = sec.raw(key, None)
    if v is None:
        return None
    if v == "last":
        return max(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
        raise sec.fail(key, v, "expected a CPU number (0, 1, ...), last or null")
    return v


def _opt_int(sec: Section, key: str) -> int | None:
    v = sec.raw(key, None)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
        raise sec.fail(key, v, "expected a positive integer (bit/s) or null")
    return v


def _opt_path(sec: Section, key: str, base: Path) -> str | None:
    v = sec.raw(key, None)
    if v is None:
        return None
    if not isinstance(v, str) or not v:
        raise sec.fail(key, v, "expected a file path or null")
    return str((base / v).resolve())


def _mode_request_auth(c: Section, base: Path) -> ModeRequestAuthConfig:
    a = c.sub("mode_request_auth")
    cfg = ModeRequestAuthConfig(
        enabled=a.flag("enabled", True),
        key_file=_opt_path(a, "key_file", base),
        freshness_file=_opt_path(a, "freshness_file", base),
        freshness_save_period_s=a.num("freshness_save_period_s", 1.0, ge=0.0, le=3600.0),
        sender_freshness_file=_opt_path(a, "sender_freshness_file", base),
    )
    a.done()
    return cfg


def _frame_auth(can_s: Section, base: Path) -> FrameAuthConfig:
    a = can_s.sub("frame_auth")
    raw = a.raw("enabled", None)
    b = a.sub("backoff")
    cfg = FrameAuthConfig(
        enabled=None if raw is None else a.flag("enabled", True),
        key_dir=_opt_path(a, "key_dir", base),
        freshness_file=_opt_path(a, "freshness_file", base),
        freshness_save_period_s=a.num("freshness_save_period_s", 1.0, ge=0.0, le=3600.0),
        backoff=BackoffConfig(
            after_failures=b.integer("after_failures", 8, ge=1, le=1000),
            backoff_s=b.num("backoff_s", 0.1, gt=0.0, le=60.0),
            backoff_max_s=b.num("backoff_max_s", 10.0, gt=0.0, le=3600.0),
            reset_s=b.num("reset_s", 60.0, gt=0.0, le=86400.0)))
    b.done()
    a.done()
    return cfg


def load_hil(path: str | Path) -> HilConfig:
    data, source = read_yaml(path)
    top = Section(data, "", source)
    base = Path(path).resolve().parent
    system = load_system(base / top.text("system"))

    can_s = top.sub("can")
    # the control period lives in the system file (control.period_s), the bus file follows it
    bus_cfg = load_bus(base / can_s.text("bus", "bus_fd.yaml"),
                       control_period_s=system.control.period_s)
    interface, channel, iface_source = _interface_channel(can_s)
    can_cfg = CanConfig(
        interface=interface,
        channel=channel,
        interface_source=iface_source,
        bus_kwargs=_bus_kwargs(can_s),
        bus=bus_cfg,
        send_retries=can_s.integer("send_retries", 3, ge=0, le=100),
        send_backoff_s=can_s.num("send_backoff_s", 0.0005, ge=0.0, le=1.0),
        send_backoff_max_s=can_s.num("send_backoff_max_s", 0.05, gt=0.0, le=10.0),
        frame_auth=_frame_auth(can_s, base),
    )
    # udp_multicast: refused by service/bus.py outside a private network namespace
    can_s.done()

    c = top.sub("controller")
    pl = c.sub("plausibility")
    # keys that had a second home before: one place per value now (docs/architecture.md)
    for sec, key, where in ((c, "estimator", "the service always runs the Kalman estimator of "
                             "the system file's control.estimator"),
                            (c, "inverse_model_path", "name the inverse in the system file: "
                             "control.inverse: anfis and control.inverse_model_path"),
                            (pl, "stroke_limit_m", "the limit is the system file's "
                             "vehicle.stroke_limit_m")):
        if key in sec.data:
            raise sec.fail(key, sec.data[key], f"this key was removed: {where}; delete it")
    i_max = system.damper.current_max_a
    ctl = ControllerServiceConfig(
        corners=_corners(c, "corners", (0,)),
        strategy=c.choice("strategy", SERVICE_STRATEGIES, "fsmc"),
        modal_layer=c.choice("modal_layer", MODAL_LAYERS, "none"),
        fail_safe_current_a=c.num("fail_safe_current_a", 0.5, ge=system.damper.current_min_a,
                                  le=i_max),
        recovery_debounce_s=c.num("recovery_debounce_s", 0.2, ge=0.0, le=60.0),
        require_mode_request=c.flag("require_mode_request", False),
        mode_request_timeout_s=c.num("mode_request_timeout_s", 1.0, gt=0.0),
        stats_log_period_s=c.num("stats_log_period_s", 1.0, gt=0.0),
        plausibility=PlausibilityConfig(
            body_acc_limit_m_s2=pl.num("body_acc_limit_m_s2", 50.0, gt=0.0),
            wheel_acc_limit_m_s2=pl.num("wheel_acc_limit_m_s2", 500.0, gt=0.0),
            stroke_limit_m=system.vehicle.stroke_limit_m,     # one place: the vehicle's
            stuck_frames=pl.integer("stuck_frames", 200, ge=2),
        ),
        mode_request_auth=_mode_request_auth(c, base),
    )
    pl.done()
    c.done()

    p = top.sub("plant")
    plant = PlantConfig(
        mode=p.choice("mode", ("quarter-car", "bench"), "quarter-car"),
        clock=p.choice("clock", ("lockstep", "realtime"), "lockstep"),
        corners=_corners(p, "corners", ctl.corners),
        lockstep_timeout_s=p.num("lockstep_timeout_s", 0.05, gt=0.0, le=10.0),
        sensor_delay_periods=p.integer("sensor_delay_periods", 0, ge=0, le=100),
        engine=p.choice("engine", PLANT_ENGINES, "auto"),
        realtime_priority=_opt_priority(p, "realtime_priority", 50),
        realtime_cpu=_opt_cpu(p, "realtime_cpu"),
    )
    p.done()
    vf = _opt_path(top, "vehicle_full", base)
    top.done()
    full = FullCarParams.from_document(*read_yaml(vf)) if vf else None
    hil = HilConfig(system=system, can=can_cfg, controller=ctl, plant=plant, source=source,
                    vehicle_full=full)
    from mrhil.service.config_checks import check_hil
    check_hil(hil)
    return hil


def corner_vehicle(hil: HilConfig, corner: int):
    """The quarter car corner ``corner``'s controller is configured with: the system's vehicle,
    or with ``vehicle_full`` that corner's share of the full car."""
    if hil.vehicle_full is None:
        return hil.system.vehicle
    return full_car.corner_vehicle(hil.system.vehicle, hil.vehicle_full, corner)


def python_can_config(given: dict | None = None) -> dict:
    """python-can's own configuration (its config file ~/.canrc or ~/can.conf or ./can.ini,
    and the ``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_CONFIG`` environment variables), through
    python-can's loader ``can.util.load_config``, with ``given`` on top as python-can does;
    {} when it names no interface."""
    import can
    try:
        return dict(can.util.load_config(config=dict(given or {})))
    except (can.CanInterfaceNotImplementedError, ValueError, KeyError):
        return {}
    except Exception as exc:   # a broken config file: say which
        raise ConfigError(f"python-can's configuration (~/.canrc, CAN_* variables) cannot be "
                          f"read: {exc}; fix it or set can.interface and can.channel") from None


def _interface_channel(can_s: Section) -> tuple[str, str | None, str]:
    iface = can_s.raw("interface", None)
    chan = can_s.raw("channel", None)
    if iface is not None and (not isinstance(iface, str) or not iface):
        raise can_s.fail("interface", iface, "expected a python-can interface name (socketcan, "
                                             "pcan, kvaser, vector, slcan, gs_usb, virtual)")
    if chan is not None and not isinstance(chan, (str, int)):
        raise can_s.fail("channel", chan, "expected a channel name or number (can0, PCAN_USBBUS1)")
    source = "config"
    if iface is None or chan is None:
        given = {k: v for k, v in (("interface", iface), ("channel", chan)) if v is not None}
        pc = python_can_config(given)
        if iface is None and pc.get("interface"):
            iface, source = pc["interface"], "python-can"
        if chan is None and pc.get("channel") is not None:
            chan = pc["channel"]
    if iface is None:
        iface, source = "virtual", "default"
    if chan is None and iface == "virtual":
        chan = "mrhil"
    return iface, None if chan is None else str(chan), source


def _bus_kwargs(can_s: Section) -> tuple[tuple[str, object], ...]:
    raw = can_s.raw("bus_kwargs", None)
    if raw is None:
        return ()
    if not isinstance(raw, dict):
        raise can_s.fail("bus_kwargs", raw, "expected a mapping of can.Bus arguments, e.g. "
                                            "{f_clock_mhz: 80}")
    for k, v in raw.items():
        if k in OWN_BUS_KWARGS:
            raise can_s.fail(f"bus_kwargs.{k}", v, f"set it with {OWN_BUS_KWARGS[k]}")
        if not isinstance(v, (str, int, float, bool)) and v is not None:
            raise can_s.fail(f"bus_kwargs.{k}", v, "expected a number, a string or a boolean")
    return tuple(sorted(raw.items()))


def make_codec(can_cfg: CanConfig):
    """The codec of the configured wire profile (the bus file's DBC, or the package's)."""
    from mrhil.wire.codec import Codec
    return Codec(can_cfg.kind, can_cfg.bus.dbc_path, auth=can_cfg.frame_auth_on)
