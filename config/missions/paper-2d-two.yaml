# Paper §VI.B.1 (Figs 10-11): 2D, two obstacles, one gate.
# The paper states 10 m/s; its 6.31 s to the GMP fits 5 m/s (the path does not depend on the
# speed with t_go = R/V, only the time axis and the command scale do).
name: paper-2d-two-obstacles
frame: enu
start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 90}
destination: {position_m: [25, 45], heading_deg: 0}
obstacles:
  - {center_m: [20, 27], radius_m: 5}
  - {center_m: [10, 25], radius_m: 4}
