"""The simulated damper nodes: what the firmware of a corner node does with the frames.

* The sensor node signs its sensor frames when the layout is authenticated
  (:class:`mrhil.wire.frameauth.FrameSigner` with the node's key).
* The damper node (:class:`DamperNode`) checks a command frame as the C node does
  (``firmware_protocol/mrhil_node.c``): CRC, MAC and freshness (authenticated layout), the
  E2E alive counter and state machine, the value range. It then **clamps to its own I_max**
  (whatever the controller sent) and applies its **fail-safe current** while commands are
  invalid (channel not VALID), forged (an authentication failure in the last
  ``auth_hold_periods`` periods) or missing (no accepted command for ``timeout_periods``).

The node's freshness counters live in memory (a real node keeps them in NVM with a lease);
they start above the values in the controller's freshness file so that a rig run continues
where the last one stopped.
"""

from __future__ import annotations

from dataclasses import dataclass

from mrhil.wire.codec import Codec, Decoded, Frame, Rejection
from mrhil.wire.e2e import Channel
from mrhil.wire.e2e_fast import commit, nominal
from mrhil.wire.frameauth import (
    AUTH_REASONS,
    FrameSigner,
    FrameVerifier,
    FreshnessFile,
    FreshnessState,
    load_node_keys,
)
from mrhil.wire.messages import CurrentCommand, SensorFrame


@dataclass(frozen=True)
class NodeLimits:
    """The damper node's own limits (its firmware's, not the controller's)."""
    current_max_a: float
    fail_safe_a: float
    timeout_periods: int = 5        # missing commands: fail-safe after this many periods
    auth_hold_periods: int = 200    # forged commands: fail-safe for this long after the last


class DamperNode:
    """One corner's damper node: receive commands, decide the coil current."""

    def __init__(self, codec: Codec, corner: int, limits: NodeLimits, channel: Channel,
                 verifier: FrameVerifier | None, decode=None, lean: bool = False):
        self.codec = codec
        self.decode = decode or codec.decode   # the straight-line codec's: the same results
        # the lean plant's node: a nominal frame's E2E check by mrhil.wire.e2e_fast (the same
        # state changes as Channel.feed; tests/test_damper_node_lean.py)
        self.lean = lean
        self.spec = codec.spec_for(CurrentCommand, corner)
        self.limits = limits
        self.channel = channel
        self.off = False                        # unpowered: no coil current until a command
        self.verifier = verifier if verifier is not None and verifier.covers(self.spec.frame_id) \
            else None
        self.commanded_a: float | None = None   # last accepted command, unclamped
        self.periods_since_good = limits.timeout_periods   # start-up: nothing received yet
        self.periods_since_forged = limits.auth_hold_periods
        self.accepted = 0
        self.rejected = 0
        self.auth_failures = 0
        self.clamped = 0

    def feed(self, data, now_s: float) -> Decoded | None:
        """One frame with this node's command id: the accepted command, or None."""
        result: Decoded | Rejection = self.decode(self.spec.frame_id, data)
        if self.lean and self.verifier is None and type(result) is Decoded:
            e2e = nominal(self.channel, result.counter, now_s)
            if e2e is not None:        # Channel.feed's nominal case (accepted, VALID)
                commit(self.channel, result.counter, now_s, *e2e)
                self.channel.last = result
                return self._accept(result, True)
        if isinstance(result, Decoded) and self.verifier is not None:
            verdict = self.verifier.verify(self.spec.frame_id, bytes(data), now_s)
            if not verdict.ok and verdict.reason is not None:
                result = Rejection(verdict.reason, self.spec.frame_id, self.spec.name,
                                   verdict.detail)
        if isinstance(result, Rejection) and result.reason in AUTH_REASONS:
            self.auth_failures += 1
            self.periods_since_forged = 0
        res = self.channel.feed(result, now_s)
        if not res.accepted:
            self.rejected += 1
            return None
        return self._accept(res.decoded, res.valid)

    def _accept(self, decoded: Decoded, valid: bool) -> Decoded:
        """An accepted command: the node's latest (``valid``: the channel VALID)."""
        self.accepted += 1
        self.off = False
        cmd: CurrentCommand = decoded.message
        self.commanded_a = cmd.current_a
        if valid:
            self.periods_since_good = 0
        return decoded

    def period(self) -> None:
        """Once per control period (the node's own clock)."""
        self.periods_since_good += 1
        self.periods_since_forged += 1

    @property
    def current_a(self) -> float:
        """The coil current this node drives now."""
        lim = self.limits
        if self.off:
            return 0.0
        if (self.commanded_a is None or not self.channel.valid
                or self.periods_since_good > lim.timeout_periods
                or self.periods_since_forged < lim.auth_hold_periods):
            return lim.fail_safe_a
        if self.commanded_a > lim.current_max_a:
            self.clamped += 1
            return lim.current_max_a
        return max(0.0, self.commanded_a)

    def stats(self) -> dict:
        return {"accepted": self.accepted, "rejected": self.rejected,
                "auth_failures": self.auth_failures, "clamped": self.clamped,
                "state": self.channel.state.value}


class NodeCrypto:
    """The nodes' keys and counters in the rig (None when the layout is not authenticated)."""

    def __init__(self, hil, codec: Codec, corners):
        a = hil.can.frame_auth
        keys = load_node_keys(codec, a.key_dir, corners)
        stored = FreshnessFile(a.freshness_file).load() if a.freshness_file else {}
        self.state = FreshnessState(None)
        sensors = [codec.spec_for(SensorFrame, c).name for c in corners]
        commands = [codec.spec_for(CurrentCommand, c).name for c in corners]
        # a node that kept its NVM: sensor counters above what the controller accepted
        start = max([stored.get(f"rx:{n}", 0) for n in sensors] + [0]) + 1
        self.signer = FrameSigner(codec, keys, sensors, self.state, start=start)
        self.verifier = FrameVerifier(codec, keys, commands, self.state)

    @classmethod
    def build(cls, hil, codec: Codec, corners) -> NodeCrypto | None:
        return cls(hil, codec, corners) if codec.auth else None

    def sign(self, frame: Frame) -> Frame:
        return self.signer.sign(frame)
