# The full vehicle on the virtual bus: the 7-DOF car of vehicle_full.yaml under four corners,
# FL FR RL RR at 1 kHz on CAN FD (1 / 5 Mbit/s: bus_fd_4corners.yaml). Each corner's controller
# is configured with its corner's quarter car (docs/full-vehicle.md). `mrhil hil --vehicle full`
# uses it; `mrhil controller --config` / `mrhil plant --config` read the same file.
system: paper.yaml
vehicle_full: vehicle_full.yaml

can:
  interface: virtual
  channel: mrhil
  bus: bus_fd_4corners.yaml
  send_retries: 3
  send_backoff_s: 0.0005
  send_backoff_max_s: 0.05
  frame_auth:               # SecOC-style MAC + freshness on sensor and command frames
    enabled: false          # on by default on CAN FD; off here: the rig's plain loop

controller:
  corners: [FL, FR, RL, RR]
  strategy: fsmc
  modal_layer: none        # skyhook: the gateway's modal skyhook for the skyhook strategy
  fail_safe_current_a: 0.5
  recovery_debounce_s: 0.2
  require_mode_request: false
  mode_request_timeout_s: 1.0
  stats_log_period_s: 1.0
  plausibility:
    body_acc_limit_m_s2: 50.0
    wheel_acc_limit_m_s2: 500.0
    stuck_frames: 200
  mode_request_auth:
    enabled: false
    key_file: null
    freshness_file: null

plant:
  mode: quarter-car
  clock: lockstep
  lockstep_timeout_s: 0.05
  sensor_delay_periods: 0
  # real-time clock: the plant thread and the in-process controller thread on one CPU (the
  # highest-numbered): they share the GIL, and a hand-off on one CPU wakes no other CPU
  # (docs/full-vehicle.md, "Real time")
  realtime_cpu: last
