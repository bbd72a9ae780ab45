# Our equivalent of the paper's Fig. 9 (its walls are not given): the paper-2d-two gate plus two
# "walls". The route is fixed through the gate between obstacles 1 and 2 (the walls are there to
# shape the trajectory, as in the paper), and GENEX alone, curving out to the right on the way
# to the GMP, cuts into wall 3 (about 0.8 m deep) and passes 0.31 m from wall 4. With the
# barrier term (safety radius and mu of the paper's eq. 23: R_s = 9 m, mu = 6.5 for the wall it
# enters, R_s = 5 m, mu = 1.75 for the one it grazes, rho = 2) it stays outside both.
# Compare: genex-companion simulate config/missions/barrier-walls.yaml --no-barrier
name: barrier-walls
frame: enu
start: {position_m: [0, 0], speed_m_s: 10, heading_deg: 90}
destination: {position_m: [25, 45], heading_deg: 0}
obstacles:
  - {center_m: [20, 27], radius_m: 5}
  - {center_m: [10, 25], radius_m: 4}
  - {center_m: [24, 16], radius_m: 10.3, safety_radius_m: 9, mu: 6.5}   # wall 3 (entered)
  - {center_m: [8, 42], radius_m: 7.3, safety_radius_m: 5, mu: 1.75}    # wall 4 (grazed)
route: [[1, 2]]
barrier: {enabled: true, rho: 2}
