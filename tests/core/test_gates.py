"""Gates: GAP, GMP and final direction against the paper's numbers and the vector form."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from genex_companion.core.gates import gate_final_direction, make_gate
from genex_companion.core.geometry import Obstacle

PAPER_2D = (Obstacle((20.0, 27.0), 5.0), Obstacle((10.0, 25.0), 4.0))


def test_paper_two_obstacle_gate():
    # GIVEN the paper's two-obstacle map (§VI.B.1) and a 0.8 m wide vehicle with margin
    # WHEN the gate between them is made
    gate = make_gate(PAPER_2D, 0, 1, 0.8)
    # THEN GAP = 1.198 m and GMP = (14.51, 25.90) as in the reference note §6
    assert gate is not None
    assert gate.gap_m == pytest.approx(math.sqrt(104.0) - 9.0, abs=1e-12)
    assert round(gate.gap_m, 3) == 1.198
    assert_allclose(gate.gmp_m, (14.51, 25.90), atol=5e-3)
    # and the axis is the unit vector C_i -> C_j
    assert_allclose(gate.axis, (-10.0 / math.sqrt(104), -2.0 / math.sqrt(104)), atol=1e-12)


def test_paper_two_obstacle_final_heading():
    # GIVEN the paper's gate, the start (0, 0) and the destination (25, 45)
    gate = make_gate(PAPER_2D, 0, 1, 0.8)
    # WHEN the final direction at its GMP is chosen
    d = gate_final_direction(gate, (0.0, 0.0), (25.0, 45.0))
    # THEN it is ψ_f = α + 90° with α = atan2 of C_1 -> C_2, i.e. 101.31°, perpendicular to
    # the axis and pointing along the travel
    assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(101.31, abs=0.005)
    assert d[0] * gate.axis[0] + d[1] * gate.axis[1] == pytest.approx(0.0, abs=1e-12)
    assert d[0] * 25.0 + d[1] * 45.0 > 0.0


def test_gate_is_symmetric_in_its_obstacles():
    # GIVEN the same pair listed both ways WHEN gates are made THEN the GMP is the same point
    # (the paper's eqs 14-15 point from C_2 to C_1 and would move it; the vector form does not)
    a = make_gate(PAPER_2D, 0, 1, 0.8)
    b = make_gate(PAPER_2D, 1, 0, 0.8)
    assert_allclose(a.gmp_m, b.gmp_m, atol=1e-12)
    assert a.gap_m == pytest.approx(b.gap_m)


@pytest.mark.parametrize("min_gap_m", [math.sqrt(104.0) - 9.0, 1.2, 5.0])
def test_gate_narrower_than_vehicle_does_not_exist(min_gap_m):
    # GIVEN a gap of 1.19804 m WHEN the vehicle needs at least min_gap_m (GAP <= width +
    # margin) THEN there is no gate
    assert make_gate(PAPER_2D, 0, 1, min_gap_m) is None
    # and just below it there is one
    assert make_gate(PAPER_2D, 0, 1, 1.19) is not None


def test_overlapping_obstacles_never_form_a_gate():
    # GIVEN two overlapping circles WHEN a gate is asked with a zero or negative width
    obs = (Obstacle((0.0, 0.0), 3.0), Obstacle((4.0, 0.0), 3.0))
    # THEN there is none
    assert make_gate(obs, 0, 1, 0.0) is None
    assert make_gate(obs, 0, 1, -10.0) is None


def test_3d_gmp_lies_between_the_spheres():
    # GIVEN the paper's 3D two-sphere map (§VI.C.1)
    obs = (Obstacle((20.0, 30.0, 20.0), 7.0), Obstacle((5.0, 15.0, 10.0), 5.0))
    gate = make_gate(obs, 0, 1, 0.8)
    # THEN the GMP is GAP/2 from both surfaces (not on the far side of obstacle 1)
    d1 = math.dist(gate.gmp_m, obs[0].center_m) - 7.0
    d2 = math.dist(gate.gmp_m, obs[1].center_m) - 5.0
    assert d1 == pytest.approx(gate.gap_m / 2, abs=1e-9)
    assert d2 == pytest.approx(gate.gap_m / 2, abs=1e-9)
    assert gate.gap_m == pytest.approx(math.sqrt(15**2 + 15**2 + 10**2) - 12.0)


def test_3d_final_direction_heading_and_pitch():
    # GIVEN the 3D gate, the start and the destination (15, 45, 25)
    obs = (Obstacle((20.0, 30.0, 20.0), 7.0), Obstacle((5.0, 15.0, 10.0), 5.0))
    gate = make_gate(obs, 0, 1, 0.8)
    nxt = (15.0, 45.0, 25.0)
    d = gate_final_direction(gate, (0.0, 0.0, 0.0), nxt)
    # THEN it is a unit vector whose heading is perpendicular to the axis' horizontal part
    assert math.hypot(*d) == pytest.approx(1.0)
    assert d[0] * gate.axis[0] + d[1] * gate.axis[1] == pytest.approx(0.0, abs=1e-12)
    # and whose pitch is eq. 21 with atan2: the vertical LOS angle from the GMP to the next point
    g = gate.gmp_m
    pitch = math.atan2(nxt[2] - g[2], math.hypot(nxt[0] - g[0], nxt[1] - g[1]))
    assert math.atan2(d[2], math.hypot(d[0], d[1])) == pytest.approx(pitch, abs=1e-12)


def test_3d_vertical_axis_is_not_degenerate():
    # GIVEN two spheres stacked vertically WHEN the final direction is chosen
    obs = (Obstacle((0.0, 0.0, 0.0), 2.0), Obstacle((0.0, 0.0, 10.0), 2.0))
    gate = make_gate(obs, 0, 1, 0.8)
    d = gate_final_direction(gate, (-20.0, 0.0, 5.0), (20.0, 0.0, 5.0))
    # THEN it is finite, unit, and keeps the travel heading (+x)
    assert all(math.isfinite(x) for x in d)
    assert_allclose(d, (1.0, 0.0, 0.0), atol=1e-12)
