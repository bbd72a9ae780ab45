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
# The paper flies between the two obstacles. From (0, 0) the planner picks that gate by itself,
# but the daemon plans from the vehicle's live state after its speed-up, from where the shortest
# clear route skirts obstacle 2 instead: the gate is fixed so that both fly the paper's scenario.
route: [[1, 2]]
