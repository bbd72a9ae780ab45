# Paper §VI.C.2 (Figs 21-27, Table 4): 3D, eight spheres.
name: paper-3d-eight-obstacles
frame: enu
start: {position_m: [0, 0, 0], speed_m_s: 5, heading_deg: 20, pitch_deg: 20}
destination: {position_m: [47, 47, 33], heading_deg: 45, pitch_deg: 45}
obstacles:
  - {center_m: [38, 38, 33], radius_m: 7}
  - {center_m: [0, 20, 15], radius_m: 7}
  - {center_m: [20, 10, 0], radius_m: 10}
  - {center_m: [12, 28, 20], radius_m: 8}
  - {center_m: [23, 24, 10], radius_m: 6}
  - {center_m: [22, 23, 28], radius_m: 7}
  - {center_m: [33, 33, 17], radius_m: 7}
  - {center_m: [44, 44, 20], radius_m: 5}
