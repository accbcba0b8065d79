"""The thin CAN layer: every byte mrhil puts on or takes off a bus passes through here.

This is the only module of the package that constructs a python-can bus (``open_bus`` for
the configured interface, ``open_virtual_bus`` for the rig's in-process loops; a test checks
it), for the service and the rig alike.

Built on python-can's ``Bus``; the interface and channel come from config (``socketcan`` on
``can0`` on a car, ``virtual`` for the in-process default). Send errors (bus-off, a full
transmit queue) are retried with back-off and counted, never raised to the caller.
"""

from __future__ import annotations

import logging
import queue
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

import can
from can import CanProtocol
from can.interfaces.virtual import VirtualBus
from can.interfaces.virtual import channels_lock as virtual_channels_lock

from mrhil.errors import ConfigError
from mrhil.service import mcast
from mrhil.service.config import CanConfig
from mrhil.wire.codec import Frame

_CAN_LOG = logging.getLogger("can.bus")     # python-can's BusABC.recv logs here


def bus_kwargs(cfg: CanConfig, channel: str | None = None) -> dict:
    """The arguments of ``can.Bus`` for ``cfg``: interface, channel, ``fd`` from the bus file's
    kind, its bit rates (not for ``virtual``), then ``can.bus_kwargs`` as given."""
    kwargs: dict = {"interface": cfg.interface, "fd": cfg.kind == "fd"}
    if (channel or cfg.channel) is not None:
        kwargs["channel"] = channel or cfg.channel
    if cfg.interface == "virtual":
        kwargs["receive_own_messages"] = False
    elif cfg.interface != "udp_multicast":     # a multicast group has no bit rate
        if cfg.bitrate:
            kwargs["bitrate"] = cfg.bitrate
        if cfg.data_bitrate and cfg.kind == "fd":
            kwargs["data_bitrate"] = cfg.data_bitrate
    kwargs.update(dict(cfg.bus_kwargs))
    return kwargs


def open_bus(cfg: CanConfig, channel: str | None = None) -> can.BusABC:
    """Open the configured bus; a clear error (not a traceback) if it cannot be opened."""
    if cfg.interface == "udp_multicast":     # only inside a private network namespace
        problem = mcast.netns_problem() or mcast.group_problem(channel or cfg.channel)
        if problem is not None:
            raise ConfigError(f"can.interface udp_multicast is refused: {problem}; outside a "
                              f"private network namespace it sends out of the real network "
                              f"card; {mcast.RUN_HINT}")
    kwargs = bus_kwargs(cfg, channel)
    try:
        bus = can.Bus(**kwargs)  # type: ignore[arg-type]   # python-can's kwargs are per interface
        return mcast.OwnEchoFilter(bus) if cfg.interface == "udp_multicast" else bus  # type: ignore[return-value]
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError, TypeError) as exc:
        hint = ""
        ch = kwargs.get("channel")
        if cfg.interface == "socketcan":
            hint = (f"; is {ch} up? (`ip link show {ch}`; for a test bus: `sudo modprobe vcan && "
                    f"sudo ip link add {ch} type vcan && sudo ip link set {ch} up`)")
        elif cfg.interface == "udp_multicast" and "msgpack" in str(exc):
            hint = "; install python-can's multicast extra: pip install 'python-can[multicast]'"
        elif isinstance(exc, TypeError):
            hint = "; check can.bus_kwargs against python-can's page for this interface"
        raise ConfigError(f"cannot open CAN bus {cfg.interface}:{ch} "
                          f"({' '.join(str(exc).split())}){hint}") from None


def private_channel(prefix: str = "mrhil") -> str:
    """A fresh virtual-bus channel name (one in-process loop's own bus)."""
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


class LeanVirtualBus(VirtualBus):
    """python-can's ``virtual`` bus with a cheaper hand-over: the same channels (a plain
    ``can.Bus(interface="virtual")`` on the channel sees its frames and it theirs), the same
    received messages field for field, at a quarter of the cost.

    ``VirtualBus.send`` gives every receiver a ``copy.deepcopy`` of the message and its
    receive queue is a ``queue.Queue`` (a lock and a condition in Python); on the rig's
    4-corner loop that was 6.8 us per frame sent and received, a tenth of the period's work
    (docs/full-vehicle.md, "Real time"). Here the copy is one ``Message`` with the data's
    bytes copied (all a deep copy does for a message whose channel is a string) and the
    receive queue, when unbounded, a ``queue.SimpleQueue`` (C), and a receive without filters
    skips ``BusABC.recv``'s filter loop: 1.4 us.
    tests/test_bus_lean_virtual.py checks it against python-can's own."""

    def __init__(self, channel: str, receive_own_messages: bool = False, rx_queue_size: int = 0,
                 **kwargs) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages,
                         rx_queue_size=rx_queue_size, **kwargs)
        if rx_queue_size == 0:          # a bounded queue keeps python-can's (queue.Full)
            lean: queue.SimpleQueue = queue.SimpleQueue()
            with virtual_channels_lock:
                self.channel[self.channel.index(self.queue)] = lean  # type: ignore[call-overload]
            self.queue = lean  # type: ignore[assignment]

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._check_if_open()
        stamp = msg.timestamp if self.preserve_timestamps else time.time()
        own = self.queue
        all_sent = True
        for bus_queue in self.channel:
            if bus_queue is own and not self.receive_own_messages:
                continue
            copy = can.Message(timestamp=stamp, arbitration_id=msg.arbitration_id,
                               is_extended_id=msg.is_extended_id,
                               is_remote_frame=msg.is_remote_frame,
                               is_error_frame=msg.is_error_frame, channel=self.channel_id,
                               dlc=msg.dlc, data=bytearray(msg.data), is_fd=msg.is_fd,
                               is_rx=bus_queue is not own, bitrate_switch=msg.bitrate_switch,
                               error_state_indicator=msg.error_state_indicator)
            try:
                bus_queue.put(copy, block=True, timeout=timeout)
            except queue.Full:
                all_sent = False
        if not all_sent:
            raise can.CanOperationError("Could not send message to one or more recipients")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """``BusABC.recv`` without its filter loop when no filters are set (with filters:
        python-can's own). The same message, the same None after ``timeout``."""
        if self._filters is not None:
            return super().recv(timeout)
        self._check_if_open()
        try:
            msg = self.queue.get(True, None if timeout is None else max(0.0, timeout))
        except queue.Empty:
            return None
        if _CAN_LOG.isEnabledFor(self.RECV_LOGGING_LEVEL):
            _CAN_LOG.log(self.RECV_LOGGING_LEVEL, "Received: %s", msg)
        return msg


def open_virtual_bus(channel: str, fd: bool = False) -> can.BusABC:
    """An in-process ``virtual`` bus on ``channel`` (never its own messages back):
    :class:`LeanVirtualBus`, python-can's virtual bus with a cheaper hand-over."""
    return LeanVirtualBus(channel, receive_own_messages=False,
                          protocol=CanProtocol.CAN_FD if fd else CanProtocol.CAN_20)


LOG_SUFFIXES = (".log", ".asc", ".blf")
STDOUT_LOG = "-"
_frame_streams: list[IO[str]] = []


@contextmanager
def frames_to_stream(stream: IO[str]) -> Iterator[None]:
    """Within the block, a ``--log -`` writer writes to ``stream`` (the command's real stdout,
    while its human output goes to stderr: ``commands.common.log_streams``)."""
    _frame_streams.append(stream)
    try:
        yield
    finally:
        _frame_streams.pop()


class _KeepOpen:
    """A text stream for a log writer that must not close it (stdout): ``close`` flushes.
    Written through, flushed at most every 0.1 s, so a pipe reader sees frames as they come."""

    def __init__(self, stream: IO[str]):
        self.stream = stream
        self._flushed = time.monotonic()

    def write(self, text: str) -> int:
        n = self.stream.write(text)
        now = time.monotonic()
        if now - self._flushed > 0.1:
            self.stream.flush()
            self._flushed = now
        return n

    def flush(self) -> None:
        self.stream.flush()

    def close(self) -> None:
        try:
            self.stream.flush()
        except (BrokenPipeError, ValueError):   # the reader went away: nothing left to do
            pass


def open_log_writer(path: str):
    """python-can's writer for ``path``: ``.log`` (candump -L), ``.asc`` (Vector ASCII) or
    ``.blf`` (Vector binary); ``-``: candump -L format on stdout (``can.CanutilsLogWriter``).
    A clear error for another suffix or a file that cannot be made."""
    if path == STDOUT_LOG:
        stream = _frame_streams[-1] if _frame_streams else sys.stdout
        return can.CanutilsLogWriter(_KeepOpen(stream))  # type: ignore[arg-type]   # a TextIO
    suffix = Path(path).suffix.lower()
    if suffix not in LOG_SUFFIXES:
        raise ConfigError(f"--log {path}: unknown log format {suffix or '(no suffix)'!r}; use a "
                          f"file ending in .log (candump), .asc (Vector ASCII) or .blf (Vector "
                          f"binary), or - for candump frames on stdout")
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        if suffix == ".log":
            return can.Logger(path, append=True)      # a restart continues the recording
        _rotate(Path(path))                           # .asc/.blf: the old one is kept aside
        return can.Logger(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"--log {path}: cannot create the log file ({exc})") from None


def _rotate(path: Path) -> None:
    """An existing ``run.asc`` becomes ``run.1.asc`` (or the first free number)."""
    if not path.exists():
        return
    n = 1
    while (old := path.with_name(f"{path.stem}.{n}{path.suffix}")).exists():
        n += 1
    path.rename(old)


FLUSH_PERIOD_S = 0.05    # a frame log is flushed this often: SIGKILL loses at most ~0.1 s


def flush_writer(writer) -> None:
    """Push a python-can writer's buffered frames to the OS (BLF: its open container too)."""
    if hasattr(writer, "_flush") and hasattr(writer, "_buffer_size"):
        if writer._buffer_size:
            writer._flush()
    f = getattr(writer, "file", None)
    if f is not None:
        f.flush()


def _bus_channel(bus: can.BusABC) -> str | None:
    """The channel name a bus was opened on (socketcan: ``channel``, virtual: ``channel_id``)."""
    for attr in ("channel_id", "channel"):
        value = getattr(bus, attr, None)
        if isinstance(value, (str, int)) and not isinstance(value, bool):
            return str(value)
    return None


class CanPort:
    """A bus plus the optional log writer (python-can's ``.log``/``.asc``/``.blf`` writers).

    Every frame sent (direction Tx) and received (Rx) goes to the writer, under one channel name
    (``log_channel``: the bus's channel, e.g. ``can0``; ``.asc``/``.blf`` number it 1).
    Timestamps are the wall clock (``time.time()``; the bus's receive time for Rx) unless
    ``log_time_s`` is set: then every frame is logged at that time (the lockstep loop sets it to
    the simulation time, so a recording can be replayed exactly: docs/controller-service.md).
    A writer that fails (disk full) is closed and counted in ``log_errors``; it never stops the
    loop.
    """

    def __init__(self, bus: can.BusABC, log_path: str | None = None, retries: int = 3,
                 backoff_s: float = 0.0005, log_channel: str | None = None):
        self.bus = bus
        self.retries = retries
        self.backoff_s = backoff_s
        self.writer = open_log_writer(log_path) if log_path else None
        self.log_path = log_path
        self.log_channel = log_channel or _bus_channel(bus) or "can0"
        self.log_time_s: float | None = None
        self._flushed_s = time.monotonic()
        self.logged = 0
        self.log_errors = 0
        self.sent = 0
        self.send_errors = 0
        self.received = 0
        self.last_error: str | None = None

    def to_message(self, frame: Frame) -> can.Message:
        return can.Message(arbitration_id=frame.can_id, data=frame.data, is_extended_id=False,
                           is_fd=frame.is_fd, bitrate_switch=frame.is_fd,
                           timestamp=time.time())

    def _log(self, msg: can.Message, is_rx: bool) -> None:
        t = self.log_time_s
        if t is not None or msg.is_rx != is_rx or msg.channel != self.log_channel:
            msg = can.Message(timestamp=msg.timestamp if t is None else t,
                              arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                              is_remote_frame=msg.is_remote_frame,
                              is_error_frame=msg.is_error_frame, dlc=msg.dlc, data=msg.data,
                              is_fd=msg.is_fd, bitrate_switch=msg.bitrate_switch,
                              error_state_indicator=msg.error_state_indicator, is_rx=is_rx,
                              channel=self.log_channel, check=False)
        writer = self.writer
        if writer is None:
            return
        try:
            writer.on_message_received(msg)
            self.logged += 1
            self._maybe_flush()
        except Exception as exc:   # a full disk must not stop the controller
            self._writer_failed(writer, exc)

    def _maybe_flush(self) -> None:
        now = time.monotonic()
        if self.writer is not None and now - self._flushed_s >= FLUSH_PERIOD_S:
            self._flushed_s = now
            flush_writer(self.writer)

    def _writer_failed(self, writer, exc: BaseException) -> None:
        self.log_errors += 1
        self.last_error = f"log writer: {exc}"
        self.writer = None
        try:
            writer.stop()
        except Exception:
            pass

    def send(self, frame: Frame) -> bool:
        """Send with up to ``retries`` retries and doubling back-off; False if it failed."""
        msg = self.to_message(frame)
        delay = self.backoff_s
        for attempt in range(self.retries + 1):
            try:
                self.bus.send(msg)
            except (can.CanError, OSError) as exc:
                self.send_errors += 1
                self.last_error = str(exc)
                if attempt < self.retries:
                    time.sleep(delay)
                    delay *= 2
                continue
            self.sent += 1
            if self.writer is not None:
                msg.is_rx = False
                msg.channel = self.log_channel
                self._log(msg, False)
            return True
        return False

    def recv(self, timeout: float | None) -> can.Message | None:
        try:
            msg = self.bus.recv(timeout)
        except (can.CanError, OSError) as exc:
            self.last_error = str(exc)
            time.sleep(min(timeout or 0.0, 0.001))
            return None
        if msg is not None:
            self.received += 1
            if self.writer is not None:
                self._log(msg, True)
        elif self.writer is not None:         # a quiet bus: the last frames reach the disk too
            try:
                self._maybe_flush()
            except Exception as exc:
                self._writer_failed(self.writer, exc)
        return msg

    def close(self) -> None:
        if self.writer is not None:
            try:
                self.writer.stop()
            except Exception as exc:
                self.log_errors += 1
                self.last_error = f"log writer: {exc}"
            self.writer = None
        try:
            self.bus.shutdown()
        except Exception:   # closing a broken bus must not mask the real exit status
            pass
