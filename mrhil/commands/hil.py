"""`mrhil controller`, `mrhil plant` and `mrhil hil`: the CAN loop."""

from __future__ import annotations

from pathlib import Path

from mrhil.commands.common import (
    DEFAULT_HIL,
    DEFAULT_HIL_FULL,
    ProgressView,
    add_bus_options,
    add_quiet_option,
    add_scenario_arguments,
    hil_with_bus,
    report,
    scenarios_from_args,
    vehicle_full_params,
)
from mrhil.errors import ConfigError
from mrhil.service.config import SERVICE_STRATEGIES


def cmd_controller(args) -> int:
    from mrhil.service.app import ControllerApp, JsonLog
    hil = hil_with_bus(args)
    if hil.can.interface == "virtual" and hil.can.interface_source == "default":
        raise ConfigError(f"{hil.source}: no CAN interface: the can: section names none and "
                          "python-can's config (~/.canrc, CAN_INTERFACE) has none; set "
                          "can.interface and can.channel (socketcan, can0), or -i/-c (the "
                          "in-process virtual bus only when named: can.interface: virtual)")
    if args.strategy and args.strategy not in SERVICE_STRATEGIES:
        raise ConfigError(f"--strategy {args.strategy}: choose from {', '.join(SERVICE_STRATEGIES)}")
    bus = None
    if args.inject:     # fault injection in the controller's own bus (send errors)
        from mrhil.rig.faults import controller_bus_with_faults, parse_specs
        from mrhil.service.bus import open_bus
        specs = parse_specs(args.inject, allowed=("send-error",),
                            where="in `mrhil controller` (the plant injects the others: "
                                  "`mrhil plant --inject`)")
        bus = controller_bus_with_faults(open_bus(hil.can), specs)
    try:
        app = ControllerApp(hil, bus=bus, log=JsonLog(path=args.json_log),
                            can_log_path=args.log, strategy=args.strategy)
    except BaseException:
        if bus is not None:       # closed on every path (no "not properly shut down")
            bus.shutdown()
        raise
    return app.serve(duration_s=args.duration)


def cmd_plant(args) -> int:
    import json

    from mrhil.rig.loop import run_loop
    from mrhil.sim.campaign import Scenario
    from mrhil.sim.metrics import metrics
    hil = hil_with_bus(args)
    if (args.mode or hil.plant.mode) == "bench":
        from mrhil.rig.bench import run_bench_plant
        out = run_bench_plant(hil, clock=args.clock, truth=args.truth, seed=args.seed,
                              log_path=args.log, duration_s=args.duration)
    else:
        system = hil.system
        duration = args.duration or system.simulation.random_duration_s
        sc = Scenario(strategy=args.strategy, road_kind=args.road,
                      road_class=args.road_class or system.road.road_class,
                      speed_m_s=args.speed or system.road.speed_m_s,
                      seed=system.road.seed if args.seed is None else args.seed,
                      duration_s=duration)
        specs = []
        if args.inject:
            from mrhil.rig.faults import KINDS, parse_specs
            specs = parse_specs(args.inject, duration,
                                [k for k, v in KINDS.items() if v.where == "plant"],
                                "by the plant (send-error: `mrhil controller --inject`; "
                                "controller-restart: `mrhil hil --inject`)")
        run = run_loop(hil, sc, clock=args.clock or hil.plant.clock, controller="external",
                       faults=specs, log_path=args.log)
        settle = 1.0 if sc.road_kind == "random" and duration > 1 else 0.0
        out = {"loop": run.loop,
               "results": {str(c): metrics(r, settle) for c, r in run.records.items()}}
        if specs:
            out["faults"] = run.faults
    if args.json == "-":
        print(f"plant: {len(out.get('results', {}))} corner(s), JSON on stdout")
    else:
        print(json.dumps(out, indent=2, default=str))
    if args.json:
        from mrhil.commands.output import write_json
        write_json(args.json, out)
    return 0


def _modal_run(hil, sc):
    """``modal-skyhook`` / ``modal-smc`` on the full car: the service's skyhook / smc under its
    modal layer (``controller.modal_layer``, service/modal.py); any other strategy unchanged."""
    if not sc.strategy.startswith("modal-"):
        return hil, sc
    from dataclasses import replace
    base = sc.strategy.removeprefix("modal-")
    return (replace(hil, controller=replace(hil.controller, modal_layer=base)),
            replace(sc, strategy=base))


def cmd_hil(args) -> int:
    from mrhil.rig.faults import format_faults, parse_specs
    from mrhil.rig.loop import run_loop
    if args.config is None:     # the default depends on --vehicle
        args.config = DEFAULT_HIL_FULL if args.vehicle == "full" else DEFAULT_HIL
    hil = hil_with_bus(args)
    if args.vehicle == "full":
        from mrhil.rig.full_plant import full_vehicle_hil
        params = hil.vehicle_full if hil.vehicle_full and not args.vehicle_file \
            else vehicle_full_params(args)
        hil = full_vehicle_hil(hil, params)
    if hil.vehicle_full and args.road == "bump" and args.duration is None:
        # the offline full-car bump run's length: the rear wheels pass the bump too
        from mrhil.sim.full_vehicle import BUMP_START_S
        args.duration = BUMP_START_S + hil.vehicle_full.wheelbase_m / \
            hil.system.road.bump_speed_m_s + 2.5
    scs, settle = scenarios_from_args(args, hil.system)
    modal = {s.strategy for s in scs} & {"modal-skyhook", "modal-smc"} if hil.vehicle_full else set()
    bad = [s.strategy for s in scs if s.strategy not in SERVICE_STRATEGIES and
           s.strategy not in modal]
    if bad:
        raise ConfigError(f"--strategies: {bad} cannot run on the CAN service; choose from "
                          + ", ".join(SERVICE_STRATEGIES))
    if args.estimator == "ideal":
        raise ConfigError("--estimator ideal: the CAN controller sees only the frames; use kalman")
    specs = parse_specs(args.inject, min(sc.duration_s for sc in scs)) if args.inject else []
    records = []
    loop = {}
    faults = []
    for sc in scs:
        log = None
        if args.log == "-":                 # every strategy's frames, one after another
            log = "-"
        elif args.log:
            p = Path(args.log)
            log = str(p.with_name(f"{p.stem}_{sc.strategy}{p.suffix}"))
            print(f"{sc.strategy}: frames -> {log}", flush=True)
        with ProgressView(f"{sc.strategy} ({args.clock}, {sc.duration_s:g} s)",
                          quiet=args.quiet) as bar:
            run = run_loop(*_modal_run(hil, sc), clock=args.clock, faults=specs,
                           log_path=log, progress=lambda k, n: bar.update(k, n))
        loop_stats = run.loop
        if specs:
            faults += [{"strategy": sc.strategy, **f} for f in run.faults]
            loop_stats = {**loop_stats, "faults": run.faults}
            print(f"{sc.strategy}: faults\n{format_faults(run.faults)}", flush=True)
        rec = run.plant.full_record() if hil.vehicle_full else run.records[hil.plant.corners[0]]
        if hil.vehicle_full:
            rec["strategy"] = sc.strategy
            print(f"{sc.strategy}: bus load {_bus_load_line(run.loop['bus_load'])}", flush=True)
        else:
            rec.info["scenario"] = sc
            rec.info["latency_us"] = list(run.plant.latency_us)    # the report's histogram
        records.append(rec)
        loop[sc.strategy] = {**loop_stats, "controller": {k: run.controller.get(k) for k in
                                                          ("step_us", "e2e", "exceptions",
                                                           "returncode") if k in run.controller}}
        print(f"{sc.strategy}: latency p50 {loop_stats['latency_us']['p50']} us, "
              f"p99 {loop_stats['latency_us']['p99']} us, deadline misses "
              f"{loop_stats['deadline_misses']}, lockstep timeouts {loop_stats['lockstep_timeouts']}"
              + (f", skipped periods {loop_stats['skipped_periods']} (run-in lost "
                 f"{loop_stats['run_in_lost']}), schedule shift {loop_stats['schedule_shift_ms']} ms"
                 if args.clock == "realtime" else ""), flush=True)
    extra = {"loop": loop, "clock": args.clock, "interface": hil.can.interface}
    if specs:
        extra["faults"] = faults
    if hil.vehicle_full:
        from mrhil.sim import full_report
        full_report.report(args, hil.system, {r["strategy"]: r for r in records}, settle, extra)
        return 0
    report(args, hil.system, records, settle, extra=extra)
    return 0


def _bus_load_line(b: dict) -> str:
    return (f"{b['measured_percent_worst']} % worst case ({b['measured_percent_min']} % without "
            f"stuff bits), {b['frames_per_s']} frames/s measured; bus file for 4 corners: "
            f"{b['analytic_percent_worst']} % worst case")


def register(sub) -> None:
    c = sub.add_parser("controller", help="the controller service on CAN",
                       description="Run the FSMC controller service on the configured CAN bus.")
    c.add_argument("--config", required=True, help="HIL/vehicle YAML (configs/vehicle_can0.yaml)")
    c.add_argument("--strategy", default=None,
                   help="override controller.strategy: " + ", ".join(SERVICE_STRATEGIES))
    add_bus_options(c)
    c.add_argument("--log", default=None, help="record every frame (.log candump, .asc, .blf; "
                                                   "- : candump frames on stdout)")
    c.add_argument("--json-log", default=None, help="JSON-lines log file (default: stderr)")
    c.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    c.add_argument("--inject", action="append", default=None, metavar="send-error@T[:DURATION]",
                   help="fault injection: the bus refuses to send (bus-off) T s after the first "
                        "received frame, for DURATION s (docs/fault-matrix.md)")
    c.set_defaults(func=cmd_controller)

    p = sub.add_parser("plant", help="the plant simulator on CAN (quarter car or bench)")
    p.add_argument("--config", default=DEFAULT_HIL)
    p.add_argument("--mode", choices=("quarter-car", "bench"), default=None,
                   help="quarter-car or bench (the damper test rig driven by BenchControl "
                        "frames; configs/bench_virtual.yaml); default: the config's plant.mode")
    p.add_argument("--truth", choices=("tanh", "bouc-wen"), default="tanh",
                   help="bench mode: the simulated damper (Table 1 tanh, default, or Bouc-Wen)")
    p.add_argument("--clock", choices=("lockstep", "realtime"), default=None)
    p.add_argument("--strategy", default="fsmc",
                   help="the strategy under test (passive selects the passive damper plant)")
    p.add_argument("--road", choices=("random", "bump"), default="random")
    p.add_argument("--road-class", default=None)
    p.add_argument("--speed", type=float, default=None)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--duration", type=float, default=None)
    add_bus_options(p)
    p.add_argument("--log", default=None, help="record every frame (.log, .asc, .blf; - : "
                                                   "candump frames on stdout)")
    p.add_argument("--json", default=None)
    p.add_argument("--inject", action="append", default=None, metavar="KIND@T[:DURATION][/CORNER]",
                   help="inject a fault in the sensor frames or on the bus (repeatable; "
                        "docs/fault-matrix.md); the JSON gets a `faults` list")
    p.set_defaults(func=cmd_plant)

    h = sub.add_parser("hil", help="plant + controller over CAN, compared like `simulate`",
                       description="Run each strategy through the CAN loop (plant simulator and "
                                   "controller service) and compare like `mrhil simulate`.")
    add_scenario_arguments(h)
    h.set_defaults(config=None)     # configs/hil_virtual.yaml, or hil_full.yaml for --vehicle full
    for a in h._actions:         # hil's own defaults and choices in the shared options' help
        if a.dest == "config":
            a.help = ("HIL/vehicle YAML (default: configs/hil_virtual.yaml, configs/hil_full.yaml "
                      "with --vehicle full; `mrhil config init`)")
        elif a.dest == "strategies":
            a.help = "comma-separated, from: " + ",".join(SERVICE_STRATEGIES)
    h.add_argument("--clock", choices=("lockstep", "realtime"), default="lockstep")
    add_bus_options(h)
    h.add_argument("--log", default=None, help="record every frame; one file per strategy; - : "
                                               "candump frames on stdout (the table on stderr)")
    h.add_argument("--inject", action="append", default=None, metavar="KIND@T[:DURATION][/CORNER]",
                   help="inject a fault (repeatable): sensor-timeout, bad-crc, counter-repeat, "
                        "counter-jump, out-of-range, invalid-value, stuck-sensor, "
                        "saturated-sensor, wrong-length, unknown-flood, forged-sensor, "
                        "forged-command, forged-frame, send-error, plant-restart, "
                        "controller-restart (docs/fault-matrix.md); the JSON gets `faults`")
    add_quiet_option(h)
    h.set_defaults(func=cmd_hil)
