"""``docs/config-reference.md`` from the configuration readers themselves.

``python -m mrhil.configref [--check] [OUT]`` writes (or, with ``--check``, compares) the
reference of every key of the system file (damper, vehicle, control, road, sensors,
simulation), the damper file, the HIL/vehicle file (can, controller, plant) and the bus file.

How: the shipped files (``configs/hil_virtual.yaml``, which names the others) are loaded with
every :class:`mrhil.yamlread.Section` read recorded: the key, the reader used (number, integer,
choice, flag, text, mapping), the default it was given, its bounds and choices. So a key the
parser reads is in the reference, with the default and range the parser applies, whether it is
declared with :func:`mrhil.params.param` (whose unit and text are added) or read by hand
(``mrhil.service.config``, the E2E block of the bus file). Units of hand-read keys come from the
key's suffix (``_s``, ``_a``, ``_m_s2``, ...: the project's naming rule); the description is the
parameter's ``doc``, else the note below, else the comment beside the key in the shipped file.
Cross-field rules (``current.min_a < current.max_a``, ...) are the readers'; they are not listed.
"""

from __future__ import annotations

import argparse
import re
import sys
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mrhil import yamlread
from mrhil.params import spec_of
from mrhil.yamlread import _MISSING, Section

DOC_PATH = Path(__file__).resolve().parent.parent / "docs" / "config-reference.md"

# Suffix -> unit, longest first (the project's rule: the unit in the name).
_SUFFIX_UNITS = (("_periods", "periods"), ("_frames", "frames"), ("_ns_per_m", "N s/m"),
                 ("_n_per_m", "N/m"), ("_a_per_s", "A/s"),
                 ("_m_s2", "m/s^2"), ("_m2_s", "m^2/s"), ("_rad_s", "rad/s"), ("_m_s", "m/s"),
                 ("_bps", "bit/s"), ("_hz", "Hz"), ("_kg", "kg"), ("_pa", "Pa"), ("_m3", "m^3"),
                 ("_m2", "m^2"), ("_s", "s"), ("_a", "A"), ("_m", "m"), ("_n", "N"))

# Text for keys the readers leave undescribed (no param doc, no comment in the shipped file),
# and the rules the recorder cannot see (bounds taken from other keys).
NOTES = {
    "system:damper": "the damper: a damper file's path (relative to this file) or its keys inline",
    "system:control.inverse_model_path": "ANFIS inverse file from `mrhil train-inverse` (relative "
                                         "to this file); null: none",
    "system:road.bump_start_s": "when the bump starts; null: Eq. (46)'s W0/u",
    "damper:table1": "Table 1 rows (list of mappings; identification reference only)",
    "damper:coil_time_constant_s": "first-order lag of the coil current",
    "hil:system": "the system file (path relative to this file)",
    "hil:can.bus": "the bus file (path relative to this file)",
    "hil:can.channel": "python-can channel (vcan0, can0, a virtual bus name)",
    "hil:can.send_retries": "send attempts after the first before a frame is dropped",
    "hil:can.send_backoff_s": "first back-off after a failed send (doubling)",
    "hil:controller.corners": "corners this controller serves: a list of FL, FR, RL, RR",
    "hil:controller.fail_safe_current_a": "current commanded in fail-safe; between the damper's "
                                          "current.min_a and current.max_a",
    "hil:controller.recovery_debounce_s": "good input this long before leaving fail-safe",
    "hil:controller.require_mode_request": "stay passive until the gateway's ModeRequest",
    "hil:controller.mode_request_timeout_s": "ModeRequest older than this: back to passive",
    "hil:controller.stats_log_period_s": "period of the JSON statistics line",
    "hil:controller.plausibility.body_acc_limit_m_s2": "body acceleration beyond this is not "
                                                       "believed",
    "hil:controller.plausibility.wheel_acc_limit_m_s2": "wheel acceleration beyond this is not "
                                                        "believed",
    "hil:controller.plausibility.stuck_frames": "identical readings in a row (all three signals) "
                                                "= a stuck sensor",
    "hil:controller.mode_request_auth.freshness_save_period_s": "how often the freshness value "
                                                                "is saved",
    "hil:controller.mode_request_auth.sender_freshness_file": "the gateway side's counter file "
                                                              "(`mrhil mode-request`)",
    "hil:plant.mode": "quarter-car, or bench (the damper test rig)",
    "hil:plant.clock": "lockstep (wait for each command) or realtime (wall clock, deadlines)",
    "hil:plant.corners": "corners the plant simulates (default: the controller's)",
    "hil:plant.lockstep_timeout_s": "lockstep: wait this long for a command, then go on",
    "hil:plant.sensor_delay_periods": "sensor frames delayed by this many periods",
    "hil:plant.engine": "the plant node's step: auto (c, or python without gcc), c, python "
                        "(flat twin), reference (readable models)",
    "hil:plant.realtime_priority": "realtime clock: SCHED_FIFO priority of the plant thread and "
                                   "of an in-process controller thread, where granted",
    "hil:plant.realtime_cpu": "realtime clock: the one CPU of the plant thread and of an "
                              "in-process controller thread (they share the GIL)",
    "bus:data_bitrate_bps": "fd only (classic: leave it out): the data phase",
    "damper:law": "Eq. (4)-(5): a1 = m1 I + n1, a3 = m2 I + n2, and Table 1's means",
    "damper:law.m1": "a1 = m1 I + n1: the current's share of the tanh force amplitude",
    "damper:law.n1": "a1 at 0 A (Coulomb-like force of the tanh term)",
    "damper:law.m2": "a3 = m2 I + n2: the current's share of the viscous coefficient",
    "damper:law.n2": "a3 at 0 A (viscous coefficient)",
    "damper:law.a2": "tanh slope: F ~ a1 tanh(a2 (v + k x))",
    "damper:law.k": "stroke weight in v + k x (hysteresis)",
    "damper:law.f0": "force offset (carried by the static equilibrium)",
    "damper:current": "the coil current range the controller may command",
    "damper:current.min_a": "below current.max_a",
}

# Allowed values that depend on other keys (the recorder sees only the numbers of one file).
ALLOWED = {
    "bus:data_bitrate_bps": ">= nominal_bitrate_bps, <= 8000000",
    "hil:controller.fail_safe_current_a": "damper current.min_a .. current.max_a",
    "hil:controller.corners": "1 to 4 of FL, FR, RL, RR, each once",
    "hil:plant.corners": "1 to 4 of FL, FR, RL, RR, each once",
    "hil:plant.realtime_priority": ">= 1, <= 99, or null (the normal scheduler)",
    "hil:plant.realtime_cpu": "a CPU number, last (the highest this process may use), or null "
                              "(the kernel chooses)",
}
# Types and defaults of the keys read as raw values (the recorder sees no reader type).
TYPES = {
    "system:damper": "path or mapping",
    "system:control.inverse_model_path": "path",
    "system:road.bump_start_s": "number",
    "damper:table1": "list",
    "hil:can.channel": "string or integer",
    "hil:controller.corners": "list",
    "hil:plant.corners": "list",
    "hil:plant.realtime_cpu": "integer or last",
    "hil:controller.mode_request_auth.key_file": "path",
    "hil:controller.mode_request_auth.freshness_file": "path",
    "hil:controller.mode_request_auth.sender_freshness_file": "path",
    "bus:dbc": "path",
}
DEFAULTS = {"hil:controller.corners": "[FL]", "hil:plant.corners": "controller.corners"}

FILES = (  # kind, title, what it is
    ("system", "System file", "`configs/paper.yaml`: the models and the control (`--config` of "
                              "`simulate`, `system:` of a HIL file)"),
    ("damper", "Damper file", "`configs/damper_paper.yaml`: the MR damper of Eq. (5) "
                              "(`damper:` of the system file, or its keys inline there)"),
    ("hil", "HIL / vehicle file", "`configs/hil_virtual.yaml`, `configs/vehicle_can0.yaml`: the "
                                  "CAN port, the controller service and the plant simulator"),
    ("bus", "Bus file", "`configs/bus_fd.yaml`: the wire profile (`can.bus` of a HIL file)"),
)


@dataclass
class Key:
    kind: str                 # file kind: system, damper, hil, bus
    path: str                 # dotted key
    reader: str               # number, integer, choice, flag, text, mapping, value
    default: Any = _MISSING
    bounds: dict = field(default_factory=dict)
    choices: tuple = ()
    unit: str | None = None
    doc: str | None = None
    nullable: bool = False
    source: str = ""


class _Recorder:
    def __init__(self) -> None:
        self.keys: dict[tuple[str, str], Key] = {}
        self.spec: Any = None       # the param spec of the field being read
        self.nullable = False
        self.depth = 0
        self.sources: dict[str, str] = {}   # source path -> file kind

    def kind_of(self, source: str) -> str:
        return self.sources.setdefault(source, _kind_from_name(source))

    def record(self, sec: Section, key: str, reader: str, default: Any, **extra: Any) -> None:
        path = re.sub(r"\[\d+\]", "[]", sec._name(key))
        kind = self.kind_of(sec.source)
        if kind == "system" and path.startswith("damper."):
            kind, path = "damper", path[len("damper."):]   # an inline damper: the damper file's
        k = self.keys.get((kind, path))
        if k is None or (k.reader == "value" and reader != "value"):
            k = Key(kind, path, reader, default, source=sec.source, **extra)
            if self.spec is not None:
                k.unit, k.doc = self.spec.unit, self.spec.doc
            k.nullable = self.nullable or default is None
            self.keys[(kind, path)] = k


def _kind_from_name(source: str) -> str:
    name = Path(source).name
    if name.startswith("bus"):
        return "bus"
    if name.startswith("damper"):
        return "damper"
    if name.startswith(("hil", "vehicle", "bench")):
        return "hil"
    return "system"


@contextmanager
def _recording(rec: _Recorder):
    orig = {n: getattr(Section, n) for n in ("raw", "num", "integer", "choice", "flag", "text",
                                              "sub")}
    orig_read_value = yamlread.read_value

    def typed(name, reader):
        def wrapper(self, key, *args, **kwargs):
            default = args[0] if args else kwargs.get("default", _MISSING)
            extra: dict[str, Any] = {}
            if name == "choice":
                choices = args[0] if args else kwargs["choices"]
                default = args[1] if len(args) > 1 else kwargs.get("default", _MISSING)
                extra["choices"] = tuple(choices)
            elif name == "sub":
                required = args[0] if args else kwargs.get("required", False)
                default = _MISSING if required else {}
            else:
                extra["bounds"] = {b: kwargs[b] for b in ("gt", "ge", "lt", "le")
                                   if kwargs.get(b) is not None}
            rec.record(self, key, reader, default, **extra)
            rec.depth += 1
            try:
                return orig[name](self, key, *args, **kwargs)
            finally:
                rec.depth -= 1
        return wrapper

    def raw(self, key, default=_MISSING):
        if rec.depth == 0:
            rec.record(self, key, "value", default)
        return orig["raw"](self, key, default)

    def read_value(sec, cls, name, key=None):
        f, hint = yamlread._fields(cls)[name]
        saved = rec.spec, rec.nullable
        rec.spec = spec_of(f)
        rec.nullable = "None" in str(hint)
        try:
            return orig_read_value(sec, cls, name, key)
        finally:
            rec.spec, rec.nullable = saved

    readers = {"num": "number", "integer": "integer", "choice": "choice", "flag": "flag",
               "text": "text", "sub": "mapping"}
    try:
        Section.raw = raw
        for n, r in readers.items():
            setattr(Section, n, typed(n, r))
        yamlread.read_value = read_value
        yield rec
    finally:
        for n, fn in orig.items():
            setattr(Section, n, fn)
        yamlread.read_value = orig_read_value


def collect(hil_path: str | Path | None = None) -> list[Key]:
    """Every key the readers read while loading the HIL file ``hil_path`` (default
    ``configs/hil_virtual.yaml``: it names the system, damper and bus files)."""
    from mrhil.config import repo_configs_dir
    from mrhil.service.config import load_hil
    rec = _Recorder()
    with _recording(rec):
        load_hil(hil_path or repo_configs_dir() / "hil_virtual.yaml")
    return list(rec.keys.values())


def _unit(k: Key) -> str:
    if k.unit:
        return k.unit
    if k.reader in ("number", "integer", "value"):
        leaf = k.path.rsplit(".", 1)[-1]
        for suffix, unit in _SUFFIX_UNITS:
            if leaf.endswith(suffix):
                return unit
    return ""


def _default(k: Key) -> str:
    if k.reader == "mapping":
        return "required" if k.default is _MISSING else ""
    if k.default is _MISSING:
        return "required"
    if k.default is None:
        return "null"
    if isinstance(k.default, bool):
        return "true" if k.default else "false"
    if isinstance(k.default, float):
        return f"{k.default:.6g}"
    if isinstance(k.default, int):
        return _num(k.default)
    if isinstance(k.default, (list, tuple)):
        return "[" + ", ".join(str(x) for x in k.default) + "]"
    return str(k.default)


def _num(v: float) -> str:
    return str(int(v)) if float(v).is_integer() and abs(v) < 1e12 else f"{v:g}"


def _allowed(k: Key) -> str:
    if k.choices:
        return ", ".join(str(c) for c in k.choices)
    parts = []
    sym = {"gt": ">", "ge": ">=", "lt": "<", "le": "<="}
    lows = [f"{sym[b]} {_num(v)}" for b, v in k.bounds.items() if b in ("gt", "ge")]
    highs = [f"{sym[b]} {_num(v)}" for b, v in k.bounds.items() if b in ("lt", "le")]
    parts = lows + highs
    text = ", ".join(parts)
    if k.nullable and k.reader != "mapping":
        text = (text + "; " if text else "") + "or null"
    return text


_TYPES = {"number": "number", "integer": "integer", "choice": "choice", "flag": "bool",
          "text": "string", "mapping": "mapping", "value": "see text"}


def _comments(path: str) -> dict[str, str]:
    """``dotted.key -> comment`` of the inline comments of a YAML file (mapping keys only)."""
    out: dict[str, str] = {}
    stack: list[tuple[int, str]] = []
    try:
        lines = Path(path).read_text().splitlines()
    except OSError:
        return out
    for line in lines:
        m = re.match(r"^(\s*)([A-Za-z_][\w]*):(?:\s[^#]*)?(?:#\s?(.*))?$", line)
        if not m:
            continue
        indent, key, comment = len(m.group(1)), m.group(2), m.group(3)
        while stack and stack[-1][0] >= indent:
            stack.pop()
        dotted = ".".join([s for _, s in stack] + [key])
        stack.append((indent, key))
        if comment:
            out[dotted] = comment.strip()
    return out


def _grouped(keys: list[Key]) -> list[Key]:
    """Keys in reading order, each mapping's keys right after it."""
    first = {k.path: i for i, k in enumerate(keys)}

    def order(k: Key) -> tuple:
        parts = k.path.split(".")
        prefixes = [".".join(parts[:i + 1]) for i in range(len(parts))]
        return tuple(first.get(p, first.get(p.replace("[]", ""), first[k.path]))
                     for p in prefixes)
    return sorted(keys, key=order)


def _escape(text: str) -> str:
    return text.replace("|", "\\|")


def render(keys: list[Key] | None = None) -> str:
    """The reference as markdown."""
    keys = collect() if keys is None else keys
    comments: dict[str, dict[str, str]] = {}
    lines = ["# Configuration reference", "",
             "Generated by `python -m mrhil.configref` from the configuration readers (do not "
             "edit; `tests/test_configref.py` fails when this file is stale). Every key the "
             "readers accept, with the reader's type, unit, default and allowed range. A key "
             "not listed is refused; a key given twice is refused. SI units throughout.", ""]
    for kind, title, what in FILES:
        rows = _grouped([k for k in keys if k.kind == kind])
        if not rows:
            continue
        lines += [f"## {title}", "", what + ".", "",
                  "| key | type | unit | default | allowed | description |",
                  "|---|---|---|---|---|---|"]
        for k in rows:
            if k.source not in comments:
                comments[k.source] = _comments(k.source)
            doc = k.doc or NOTES.get(f"{kind}:{k.path}") or comments[k.source].get(k.path, "")
            name = f"{kind}:{k.path}"
            lines.append("| " + " | ".join([
                f"`{k.path}`", TYPES.get(name, _TYPES[k.reader]), _unit(k),
                _escape(DEFAULTS.get(name, _default(k))),
                _escape(ALLOWED.get(name, _allowed(k))), _escape(doc)]) + " |")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mrhil.configref",
                                description="Write docs/config-reference.md from the readers.")
    p.add_argument("out", nargs="?", default=str(DOC_PATH))
    p.add_argument("--check", action="store_true", help="exit 1 if OUT differs from the output")
    args = p.parse_args(argv)
    text = render()
    out = Path(args.out)
    if args.check:
        if not out.is_file() or out.read_text() != text:
            print(f"{out} is stale; regenerate it with `python -m mrhil.configref`",
                  file=sys.stderr)
            return 1
        return 0
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
