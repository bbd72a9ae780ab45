# Paper §VI.B.2 (Figs 12-13, Table 3): 2D, five obstacles. Flying straight collides; the
# gate planner chooses the gaps (genex-companion simulate prints them).
name: paper-2d-five-obstacles
frame: enu
start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 90}
destination: {position_m: [35, 35], heading_deg: 0}
obstacles:
  - {center_m: [20, 27], radius_m: 5}
  - {center_m: [10, 25], radius_m: 4}
  - {center_m: [15, 10], radius_m: 11}
  - {center_m: [-7, 20], radius_m: 7}
  - {center_m: [30, 25], radius_m: 5}
