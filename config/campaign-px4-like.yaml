# Daemon settings for flying the acceleration-only setpoint mode on the campaign's PX4-like model
# (`campaign --model px4 --setpoint-mode accel --config config/campaign-px4-like.yaml`). PX4
# takes an acceleration setpoint as the thrust direction and closes no loop on it, and nothing
# cancels the fitted SIH drag (1.2 m/s² per m/s): with the defaults the speed-up
# (control.accelerate_m_s2 = 1.5) balances the drag below the handover speed and the daemon
# holds at the speed-up's distance limit. Here the speed-up uses more of the vehicle's
# horizontal limit, the speed hold is stiffer (a = 2 (V - |v|)), and GENEX takes over from 0.5
# of cruise speed. The daemon's default, tracking.setpoint_mode reference, needs none of this.
control:
  accelerate_m_s2: 4.0
  speed_hold_gain_1_s: 2.0
  handover_speed_fraction: 0.5
