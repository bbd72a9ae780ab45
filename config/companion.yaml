# genex-companion daemon configuration (`genex-companion run --config FILE`).
# Every key is optional: a missing key keeps the default written here. Units are in the names.
# Validated at start-up (genex_companion/runtime/config.py): a bad value stops the daemon with
# one line naming this file, the key and what was expected. Behaviour: docs/daemon.md,
# faults: docs/safety.md.

connection:
  # pymavlink/MAVProxy-style URL. PX4 SITL and mavlink-router send to 127.0.0.1:14540, so
  # listen on loopback only; bind another address only if the autopilot's traffic really
  # arrives there (docs/daemon.md). ArduPilot SITL: tcp:127.0.0.1:5760; a flight controller
  # on USB: serial:/dev/ttyACM0:921600. udpin answers only the address the autopilot's
  # HEARTBEAT comes from; other senders are counted and ignored.
  url: udpin:127.0.0.1:14540
  system_id: 1               # our MAVLink system id (the autopilot's, as companions use)
  component_id: 191          # our component id (MAV_COMP_ID_ONBOARD_COMPUTER range)
  target_system_id: 1        # the autopilot we fly; telemetry from any other id is rejected;
                             # auto: the first PX4/ArduPilot autopilot heard
  target_component_id: 1
  heartbeat_period_s: 1.0    # our HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER)
  link_timeout_s: 3.0        # no autopilot HEARTBEAT for this long = link lost
  reconnect_period_s: 1.0    # wait between reconnection attempts (tcp, serial)
  signing_key_hex: null      # 64 hex digits: sign MAVLink 2 traffic with this 32-byte key
  setpoint_loss_timeout_s: null  # set GUID_TIMEOUT (ArduPilot) / COM_OF_LOSS_T (PX4) to this
                             # at start-up (0.1-60 s); null: leave the autopilot's value
  allow_from: []             # udpin/tcpin: only these addresses/networks (e.g. [10.0.0.2]); []: any

engage:
  # operator: wait until the pilot arms and switches to OFFBOARD (PX4) / GUIDED (ArduPilot),
  #           then fly. The default for real vehicles.
  # auto:     arm, take off and switch mode by itself (SITL, CI). Happens once per process:
  #           after a link loss or any stop the daemon only accepts an operator engagement.
  mode: operator
  prestream_s: 1.5           # PX4: setpoints streamed before OFFBOARD is asked for (needs > 1 s)
  timeout_s: 60.0            # give up an auto engagement after this long (arming refused, ...)
  command_timeout_s: 1.0     # wait this long for a COMMAND_ACK ...
  command_retries: 3         # ... and resend this many times
  arm_retry_period_s: 2.0    # pre-arm checks failing: try arming again this often

tick:
  rate_hz: 50.0              # the guidance tick (sustainable at 200 Hz)
  timer: timerfd             # Linux: a timerfd wakes the loop at each deadline on the kernel's
                             # hrtimer, one wake-up per tick (elsewhere: sleep); sleep: the two
                             # sleeps below (docs/benchmarks.md)
  receive: arrival           # wake for each datagram and handle it at once (TCP always does);
                             # tick (UDP, serial): read the link at each tick, one wake-up per
                             # tick, ~9 % less CPU but up to a tick of latency (docs/benchmarks.md)
  precise_sleep_s: 0.002     # sleep: asyncio timers are 1 ms granular: its sleep ends this early
                             # and one high-resolution OS sleep covers the rest (never a spin)
  max_sleep_s: 1.0           # sleep: the asyncio part of the wait in pieces of at most this
                             # (each piece is a wake-up, i.e. CPU; 1.0 = one per tick)
  status_period_s: 1.0       # periodic status log line

telemetry:
  rate_hz: 0.0               # LOCAL_POSITION_NED rate asked for; 0 = the tick rate
  stale_s: 0.5               # a state older than this is absent: the vehicle is told to hold
  max_position_jump_m: 1.0   # a sample further than this from the previous one's prediction ...
  max_velocity_jump_m_s: 1.5 # ... or a velocity change this much beyond what ...
  max_accel_m_s2: 12.0       # ... this acceleration explains is rejected (and counted); the
                             # interval is the arrival time (monotonic), not the sender's clock
  trust_samples: 3           # after link-up this many consecutive samples must agree before
                             # the state is trusted (1-50)
  area_margin_m: 100.0       # samples further than this outside the mission's box (start,
                             # destination, obstacles) are rejected (1-10000 m)
  trust_timeout_s: 10.0      # samples arriving but none trusted this long: exit 1 (1-600 s)

vehicle:
  # The real limits of the airframe (ArduCopter at ANGLE_MAX 30 deg saturates near 4 m/s^2).
  max_accel_horizontal_m_s2: 4.0
  max_accel_vertical_m_s2: 2.5
  max_speed_m_s: 10.0        # cruise speed never above this

speed:
  # With t_go = R/V a GENEX path does not depend on the speed, its command scales with V^2.
  # fit:    fly at the fastest speed whose fly-out peak command fits the budget (logged as
  #         speed_limited when slower than the mission's start.speed_m_s).
  # refuse: exit 2 with that speed when the mission's own speed does not fit.
  policy: fit
  guidance_accel_budget_m_s2: 2.0  # peak GENEX + barrier command the fit allows; the rest of
                                   # the limit is left to speed hold, altitude hold, switching
  min_speed_m_s: 0.5         # refuse a mission that fits only below this speed

control:
  speed_hold_gain_1_s: 1.0   # tangential a = k (V_cruise - |v|)
  altitude_kp_1_s2: 1.0      # 2D missions: a_z = kp (altitude - z) - kd v_z
  altitude_kd_1_s: 1.6
  accelerate_m_s2: 1.5       # speed-up from hover along the start direction
  cross_track_kp_1_s2: 1.0   # speed-up: PD toward the start line
  cross_track_kd_1_s: 1.6
  handover_speed_fraction: 0.9  # GENEX blends in from this fraction of the cruise speed ...
  handover_blend_s: 0.5      # ... over this long (no jump in the command)
  clearance_margin_m: 0.2    # the planned route and the speed-up line keep this from obstacles
  reach_tolerance_m: 1.0     # destination reached when passed within this (docs/daemon.md)
  terminal_fade_s: 0.5       # GENEX command fades to 0 over the last 0.5 s of t_go to the end:
                             # its 1/t_go^2 gain turns telemetry noise into saturation there
  max_final_heading_error_deg: 0.5  # the pre-flight fly-out must arrive within this of the
                             # destination's heading (and pitch), or nothing is flown

takeoff:
  min_altitude_m: 3.0        # 3D missions take off to max(start z, this); 2D: altitude_m
  climb_speed_m_s: 1.5       # PX4 climbs with velocity setpoints at this rate
  altitude_tolerance_m: 0.3  # airborne within this of the target
  timeout_s: 40.0            # give up (and hold) when the climb takes longer

brake:
  stop_speed_m_s: 0.2        # at the destination: velocity-zero setpoints until slower than
  settle_s: 0.5              # this for this long (or timeout_s), then the hold mode
  timeout_s: 10.0            # also the stop along the path after a clearance trip (reference mode)

keepout:
  # Where the obstacles come from (docs/keep-out-zones.md):
  # mission: the mission file's obstacles. fence: the exclusion circles of the autopilot's
  # fence (mission protocol, type FENCE), downloaded at start-up and placed about the vehicle's
  # EKF origin with the autopilot's own projection. both: the mission's, then the fence's.
  # Inclusion circles and polygons are logged as not used. Geodetic missions (origin_lla,
  # *_lla) are also placed about the vehicle's origin, whatever this says.
  obstacles_from: mission
  origin_timeout_s: 15.0     # wait this long for GPS_GLOBAL_ORIGIN / HOME_POSITION
  fence_timeout_s: 1.5       # resend a fence request after this long without an answer ...
  fence_retries: 5           # ... at most this many times

planning:
  timeout_s: 30.0            # keep-out set-up plus route planning from the live state; past
                             # this the planning is cancelled and the run exits 1 (1-600 s)

altitude:
  # Heights the vehicle may be sent to, metres up from the local (EKF) origin: a mission's z,
  # a 2D mission's altitude_m, the takeoff height and the pre-flight fly-out must stay within.
  # `check` and `run` refuse a mission outside them (exit 2) before anything flies.
  floor_m: 0.0               # nothing planned below the origin's height (no underground points)
  ceiling_m: 120.0           # the usual limit for small drones; raise it only where allowed

tracking:
  # How the planned path is flown (docs/guidance.md#setpoints).
  # reference: position + velocity + acceleration setpoints (type_mask 3072) along the planned
  #            GENEX path; the autopilot's own loops close the tracking. Flies PX4 and ArduPilot.
  # accel:     acceleration-only setpoints (3135), GENEX closed on the measured state (the
  #            paper's loop); only for an autopilot that delivers the acceleration asked for.
  setpoint_mode: reference
  speedup_settle_s: 1.0      # speed-up line = V^2/(2 accelerate) + V * this
  speed_lead_m_s: 1.0        # the reference speed never runs more than this ahead of the vehicle
  speed_kp_1_s: 1.0          # the daemon's speed loop along the path (the velocity setpoint
                             # carries the measured speed: the autopilot's loop does not act there)
  drag_estimate_gain_1_s2: 2.0  # drag left by the autopilot, learned from the speed error ...
  max_drag_estimate_1_s: 2.0 # ... (k in [0, this], m/s^2 per m/s) and fed forward along the path
  feedforward_lead_s: 0.15   # curvature taken this far ahead on the path (response lag) ...
  velocity_lead_s: 0.07      # ... and the velocity direction (more pulls inside steady turns)
  cross_track_kp_1_s2: 1.0   # cross-track PI(D) added to the feed-forward, in the path's
  cross_track_ki_1_s3: 0.5   # normal plane (the integral turns with the path) ...
  cross_track_kd_1_s: 0.0    # (the autopilot's loop damps; PX4 SIH's velocity is rotated)
  cross_track_max_int_m_s2: 1.5  # ... its integral at most this
  min_handover_speed_fraction: 0.5  # slower than this x V at the end of the speed-up: hold
  runout_s: 1.0              # the path goes on this long past the destination
  velocity_bias_tau_s: 1.0   # reported velocity minus the track's (PX4 SIH: up to 10 deg off),
  max_velocity_bias_m_s: 1.0 # low-passed (0: off) and bounded; corrected and carried back
  velocity_bias_window_s: 0.4  # ... both as means over windows of at least this
  # The final stretch: the last terminal_s x V of the path (0: off), where the arrival is
  # judged on the track the reported positions draw; PX4 SIH's reported velocity wanders
  # 0.1-0.9 m/s from that track (docs/guidance.md#setpoints).
  terminal_s: 4.0
  terminal_mode: own         # own: across the path the autopilot gets its own position and
                             # velocity, the daemon's acceleration closes the loop on the track:
  terminal_own_kp_1_s2: 1.5  #   (cross_track_kp + this) x offset ...
  terminal_own_kd_1_s: 2.5   #   ... + this x the track's velocity across, back to the line
                             # bias: the velocity setpoint carries the bias of now instead ...
  terminal_kd_1_s: 0.8       #   ... and this x the track's velocity across damps
  terminal_velocity_window_s: 0.25  # the bias of now: mean reported velocity - positions' slope
  terminal_integral_tau_s: 1.0  # the cross-track integral fades with this there (0: at once)
  terminal_vertical: false   # 3D: the horizontal normal only (vertically it swung real PX4 SIH)

monitor:
  # Bounds of every phase and of the flight (docs/safety.md). Leaving one: brake, hold, exit 1.
  max_path_distance_m: 1.0   # distance from the planned path (speed-up and GENEX phases)
  min_clearance_m: 0.1       # the flight's margin to every obstacle: closer is never "complete"
  min_predicted_clearance_m: 0.0  # clearance predicted horizon_s ahead (along the path while flying it)
  horizon_s: 1.0
  phase_time_factor: 2.0     # a phase may last factor x its planned time + margin
  phase_time_margin_s: 10.0
  phase_distance_margin_m: 2.0  # past the handover point / the destination along the path
  takeoff_max_drift_m: 2.0   # horizontal drift allowed while climbing
  takeoff_max_overshoot_m: 1.5  # above the take-off altitude
  accel_window_s: 0.2        # achieved acceleration: velocity difference over >= this
  tracking_confirm_s: 1.5    # the path bound trips once left this long (a disarm or take-over
                             # shows in the next 1 Hz HEARTBEAT first); clearance trips at once
  max_arrival_heading_error_deg: 2.0  # the track (its displacement over arrival_window_s
  arrival_window_s: 0.5      # before the pass) arrives within this of the destination's heading
                             # and pitch, or the flight is not "complete" (exit 1)
  arrival_max_se_deg: 0.35   # that direction: a least-squares fit of the positions over the
                             # shortest span around the pass with this standard error or less
