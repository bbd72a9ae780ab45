# Daemon settings for a vehicle that does not cancel its own drag (the campaign's PX4-like
# model: accel setpoints are feed-forward, ~1 m/s² of drag per m/s). With the defaults the
# speed-up (control.accelerate_m_s2 = 1.5) cannot beat the drag at the cruise speed, so the
# handover speed (0.9 of cruise) is never reached. Here the speed-up uses the vehicle's
# horizontal limit, the speed hold is stiffer (a = 2 (V - |v|): it holds 2/3 of V against
# 1 /s of drag), and GENEX takes over from 0.5 of cruise speed.
control:
  accelerate_m_s2: 4.0
  speed_hold_gain_1_s: 2.0
  handover_speed_fraction: 0.5
