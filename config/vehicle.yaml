# The built-in vehicle (genex-sitl): model and parameters. Every value shown is the default;
# delete a line to keep the default. Reference: docs/sitl.md, docs/sitl-fidelity.md.

# multirotor | constant-speed-2d | constant-speed-3d (the paper's model, used while the vehicle
# obeys acceleration setpoints; take-off, hold and landing stay multirotor)
model: multirotor
constant_speed_m_s: 5.0          # V of the constant-speed models

home:                            # PX4 SITL's default home; --home LAT,LON,ALT overrides
  lat_deg: 47.397742
  lon_deg: 8.545594
  alt_m: 488.0                   # AMSL
heading_deg: 0.0                 # initial heading, from north, clockwise

physics_rate_hz: 200.0           # fixed integration step of the dynamics

multirotor:                      # the ArduPilot flavor's dynamics (GUIDED closes the loop)
  accel_lag_s: 0.05              # first-order lag of the thrust (ArduPilot adds PSC_JERK_XY
                                 #   shaping: together 0.17 s intercept as in the trace)
  drag_linear_per_s: 0.3         # drag accel = k1*v + k2*v*|v| on the air-relative velocity
  drag_quadratic_per_m: 0.03     #   (fitted to the ArduCopter trace's tilt-vs-speed and the
                                 #    4 m/s^2 saturation at ANGLE_MAX 30 deg)
  drag_comp_lag_s: 0.1           # how fast the autopilot's loops cancel a change of drag
  climb_accel_max_m_s2: 8.0      # thrust headroom above hover
  descent_accel_max_m_s2: 8.0
  yaw_accel_max_rad_s2: 10.0
  tilt_rate_max_rad_s: 2.0       # attitude rate limit when tilting

feedforward:                     # the PX4 flavor's dynamics (PX4 + SIH, fitted to the 1.17
                                 #   recording, docs/sitl-fidelity.md): accel setpoints only
                                 #   set the thrust direction, nothing cancels the drag
  drag_per_s: 1.2                # linear drag per m/s (SIH_KDV / SIH_MASS); --drag, 0: none
  lag_s: 0.08                    # first-order lag of the thrust direction; --lag
  delay_s: 0.14                  # dead time from setpoint to thrust
  climb_accel_max_m_s2: 8.0
  descent_accel_max_m_s2: 8.0
  yaw_accel_max_rad_s2: 10.0

wind_ned_m_s: [0.0, 0.0, 0.0]    # steady wind (north, east, down)

noise:                           # added to what the vehicle reports, never to the ground truth
  seed: null                     # an integer makes the noise repeatable (--seed)
  position_std_m: 0.0
  velocity_std_m_s: 0.0
  attitude_std_rad: 0.0

px4:
  ekf_ready_s: 1.0               # position estimate valid this long after boot
  attitude_ready_s: 0.5          # health checks pass this long after boot
  takeoff_spool_s: 0.5           # NAV_TAKEOFF to lift-off
  offboard_min_stream_s: 1.0     # OFFBOARD refused until setpoints streamed > 2 Hz this long
                                 #   (the PX4 docs' rule; 0 = Commander's check: any fresh one)
  params: {}                     # e.g. {COM_OF_LOSS_T: 1.0, MPC_TILTMAX_AIR: 45.0}

ardupilot:
  ekf_ready_s: 4.0               # "EKF3 IMU0 is using GPS": the real SITL took 42 s (trace);
                                 #   short here so CI does not wait (deliberate difference)
  attitude_ready_s: 2.0          # STABILIZE armable (real SITL: ~23 s)
  takeoff_spool_s: 2.4           # NAV_TAKEOFF to climb start (trace: lift-off at 2.9 s)
  rc_throttle: center            # "low" = the SITL's default RC (LOITER sinks at 2.5 m/s, trace);
                                 #   "center" = a pilot's sticks centred (holds altitude)
  params: {}                     # e.g. {GUID_TIMEOUT: 3.0, ANGLE_MAX: 3000, WPNAV_ACCEL: 250}

# Keep-out zones served over the mission protocol (mission_type FENCE) as
# MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION items; also --fence FILE (YAML or a QGC .plan).
fence: []
#  - {lat_deg: 47.3980, lon_deg: 8.5460, radius_m: 10.0}
