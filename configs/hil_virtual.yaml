# The embedded default: controller and plant on python-can's in-process virtual bus.
# `mrhil hil` uses it; `mrhil controller --config` / `mrhil plant --config` read the same file.
system: paper.yaml

can:
  interface: virtual      # python-can interface (socketcan on a car; see vehicle_can0.yaml)
  channel: mrhil
  bus: bus_fd.yaml        # wire profile: CAN FD, bit rates, E2E receiver parameters
  send_retries: 3
  send_backoff_s: 0.0005
  send_backoff_max_s: 0.05   # while sends fail (bus-off): one attempt per back-off, doubling to this
  frame_auth:               # SecOC-style MAC + freshness on sensor and command frames (docs/fault-matrix.md)
    enabled: false          # on by default on CAN FD; off here: the rig's plain loop (the tests
                            # run the authenticated loop with their own keys, tests/test_frameauth.py)

controller:
  corners: [FL]
  strategy: fsmc          # passive, skyhook, groundhook, smc, fsmc (a mode request may change it)
  fail_safe_current_a: 0.5   # docs/controller-service.md says why 0.5 A and not 0 A
  recovery_debounce_s: 0.2
  require_mode_request: false
  mode_request_timeout_s: 1.0
  stats_log_period_s: 1.0
  plausibility:              # the stroke limit is the system file's vehicle.stroke_limit_m
    body_acc_limit_m_s2: 50.0
    wheel_acc_limit_m_s2: 500.0
    stuck_frames: 200
  mode_request_auth:         # SecOC-style authentication of ModeRequest (docs/fault-matrix.md)
    enabled: false           # a bench without the gateway's key; the controller warns loudly
    key_file: null           # on a car: the 16-byte key, mode 0600 (`mrhil secoc-key FILE`)
    freshness_file: null     # the last accepted freshness value, kept across restarts

plant:
  mode: quarter-car
  clock: lockstep
  lockstep_timeout_s: 0.05
  sensor_delay_periods: 0
  # real-time clock: the plant thread and the in-process controller thread on one CPU (the
  # highest-numbered): they share the GIL, and a hand-off on one CPU wakes no other CPU
  # (docs/full-vehicle.md, "Real time")
  realtime_cpu: last
