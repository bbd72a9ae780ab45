# Paper §VI.C.1 (Figs 14-20): 3D, two spheres, one gate.
name: paper-3d-two-obstacles
frame: enu
start: {position_m: [0, 0, 0], speed_m_s: 10, heading_deg: 20, pitch_deg: 20}
destination: {position_m: [15, 45, 25], heading_deg: 45, pitch_deg: 45}
obstacles:
  - {center_m: [20, 30, 20], radius_m: 7}
  - {center_m: [5, 15, 10], radius_m: 5}
