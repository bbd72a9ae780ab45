"""The compiled fly-out (core/kernel.fly_loop behind simulator.fly) against the reference flown
one Guidance.step at a time, and the compiled law against the same source run as plain Python."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

from genex_companion.core import kernel
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.planner import NoRouteError, plan_route
from genex_companion.core.scenarios import MapSpec, draw_scenario
from genex_companion.core.simulator import fly, fly_stepwise

SEEDS = range(6)


def _route(dim: int, seed: int):
    """A seeded campaign map and the planner's route through it (or, refused, the destination
    alone: a flight that meets the obstacles, so the barrier acts)."""
    sc = draw_scenario(MapSpec(dim=dim), seed)
    params = GuidanceParams(accel_limit_m_s2=math.inf)
    try:
        wps = plan_route(sc.start_m, sc.start_dir, sc.destination_m, sc.destination_dir,
                         sc.obstacles, params, speed_m_s=sc.speed_m_s)  # fmt: skip
    except NoRouteError:
        wps = (Waypoint(sc.destination_m, sc.destination_dir),)
    velocity = tuple(sc.speed_m_s * d for d in sc.start_dir)
    return sc, wps, velocity, params


def _assert_same_flight(fast, ref) -> None:
    assert fast.complete == ref.complete and fast.reached == ref.reached
    assert len(fast.t_s) == len(ref.t_s)
    assert np.array_equal(fast.waypoint_index, ref.waypoint_index)
    for name in ("t_s", "position_m", "velocity_m_s", "accel_m_s2", "genex_accel_m_s2",
                 "barrier_accel_m_s2", "heading_rad", "pitch_rad", "accel_horizontal_m_s2",
                 "accel_vertical_m_s2"):  # fmt: skip
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=1e-9,
                                   err_msg=name)  # fmt: skip
    assert fast.reached_at_s == pytest.approx(ref.reached_at_s, abs=1e-12)
    assert fast.min_clearance_m == pytest.approx(ref.min_clearance_m, abs=1e-9)
    assert fast.miss_distance_m == pytest.approx(ref.miss_distance_m, abs=1e-9)
    assert fast.peak_accel_m_s2 == pytest.approx(ref.peak_accel_m_s2, rel=1e-12)
    assert fast.flight_time_s == ref.flight_time_s
    assert fast.final_heading_error_rad == pytest.approx(ref.final_heading_error_rad, abs=1e-9)
    assert fast.final_pitch_error_rad == pytest.approx(ref.final_pitch_error_rad, abs=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", SEEDS)
def test_compiled_flyout_is_the_stepwise_flight(dim, seed):
    # GIVEN a seeded campaign map, its route and the planner's unsaturated parameters
    sc, wps, velocity, params = _route(dim, seed)
    for dt in (0.02, 0.002):
        # WHEN flown by the compiled loop and one public Guidance.step at a time
        fast = fly(sc.start_m, velocity, wps, sc.obstacles, params, dt_s=dt)
        ref = fly_stepwise(sc.start_m, velocity, wps, sc.obstacles, params, dt_s=dt)
        # THEN every sample, command, switch time and the summary agree
        _assert_same_flight(fast, ref)


def test_compiled_flyout_with_saturation_literal_barrier_and_timeout():
    # GIVEN a refused-route flight straight at the destination through the obstacles, with a
    # low command limit (saturation), the paper's literal eq. 22, and a time limit
    sc = draw_scenario(MapSpec(dim=3), 3)
    wps = (Waypoint(sc.destination_m, sc.destination_dir),)
    velocity = tuple(sc.speed_m_s * d for d in sc.start_dir)
    for params, t_max in ((GuidanceParams(accel_limit_m_s2=3.0), None),
                          (GuidanceParams(literal_eq22=True), None),
                          (GuidanceParams(barrier_reference_speed_m_s=None), 2.0)):  # fmt: skip
        # WHEN flown both ways THEN the same flight
        fast = fly(sc.start_m, velocity, wps, sc.obstacles, params, dt_s=0.01, t_max_s=t_max)
        ref = fly_stepwise(sc.start_m, velocity, wps, sc.obstacles, params, dt_s=0.01,
                           t_max_s=t_max)  # fmt: skip
        _assert_same_flight(fast, ref)
    assert fast.flight_time_s == pytest.approx(2.0) and not fast.complete


@pytest.mark.parametrize("dim", [2, 3])
def test_compiled_flyout_among_many_obstacles_is_the_stepwise_flight(dim):
    # GIVEN 300 obstacles scattered round a straight 120 m leg, many of them met on the way
    # (the compiled loop then keeps only the obstacles within reach in its barrier loop and
    # its clearance, core/kernel.py)
    rng = np.random.default_rng(11 + dim)
    obstacles = []
    for _ in range(300):
        c = rng.uniform(-20.0, 20.0, dim)
        c[0] = rng.uniform(5.0, 115.0)
        obstacles.append(Obstacle(tuple(float(x) for x in c), float(rng.uniform(0.3, 1.5))))
    dest = (120.0,) + (0.0,) * (dim - 1)
    wps = (Waypoint(dest, (1.0,) + (0.0,) * (dim - 1)),)
    velocity = (10.0,) + (0.0,) * (dim - 1)
    params = GuidanceParams(accel_limit_m_s2=40.0)
    start = (0.0,) * dim
    # WHEN flown both ways
    fast = fly(start, velocity, wps, obstacles, params, dt_s=0.005)
    ref = fly_stepwise(start, velocity, wps, obstacles, params, dt_s=0.005)
    # THEN the same flight, and the barrier did act (the cut table is not empty on the way)
    _assert_same_flight(fast, ref)
    assert (np.abs(fast.barrier_accel_m_s2).max(axis=1) > 0.0).sum() > 20


_PLAIN_PYTHON = """
import json, math, sys
from genex_companion.core import kernel
from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams
from genex_companion.core.scenarios import MapSpec, draw_scenario
from genex_companion.core.guidance import Waypoint
from genex_companion.core.simulator import fly
out = []
for dim, seed in json.loads(sys.argv[1]):
    sc = draw_scenario(MapSpec(dim=dim), seed)
    wps = (Waypoint(sc.destination_m, sc.destination_dir),)
    v = tuple(sc.speed_m_s * d for d in sc.start_dir)
    f = fly(sc.start_m, v, wps, sc.obstacles, GuidanceParams(accel_limit_m_s2=20.0), dt_s=0.01)
    out.append({"jit": kernel.JIT, "p": f.position_m.tolist(), "a": f.accel_m_s2.tolist()})
print(json.dumps(out))
"""


def test_compiled_law_matches_the_same_source_as_plain_python():
    # GIVEN flights straight through seeded maps (barrier, saturation, switching all acting)
    cases = [(2, 0), (2, 4), (3, 1), (3, 5)]
    # WHEN the same flights are flown in a process where numba is off (NUMBA_DISABLE_JIT=1:
    # core/kernel.py runs as plain CPython)
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    done = subprocess.run([sys.executable, "-c", _PLAIN_PYTHON, json.dumps(cases)], env=env,
                          capture_output=True, text=True, timeout=240, check=True)  # fmt: skip
    plain = json.loads(done.stdout)
    # THEN that process did run plain Python, and the compiled flights here agree with it to
    # rounding (LLVM and CPython's libm may differ in the last bit of atan2, log, cos)
    assert kernel.JIT and not any(r["jit"] for r in plain)
    for (dim, seed), r in zip(cases, plain, strict=True):
        sc = draw_scenario(MapSpec(dim=dim), seed)
        wps = (Waypoint(sc.destination_m, sc.destination_dir),)
        v = tuple(sc.speed_m_s * d for d in sc.start_dir)
        f = fly(sc.start_m, v, wps, sc.obstacles, GuidanceParams(accel_limit_m_s2=20.0), dt_s=0.01)
        assert f.position_m.shape == np.asarray(r["p"]).shape
        np.testing.assert_allclose(f.position_m, r["p"], rtol=0, atol=1e-6)
        np.testing.assert_allclose(f.accel_m_s2, r["a"], rtol=0, atol=1e-6)


def test_cache_falls_back_to_a_temporary_directory(monkeypatch):
    # GIVEN no NUMBA_CACHE_DIR, and neither the package's __pycache__ nor the user's cache
    # directory writable (a service under ProtectSystem=strict with DynamicUser)
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")  # restored after the test
    tmp = tempfile.gettempdir()
    real_access = os.access

    def access(path, mode):
        return str(path).startswith(tmp) and real_access(path, mode)

    monkeypatch.setattr(kernel.os, "access", access)
    # WHEN the cache location is chosen
    usable = kernel._cache_usable()
    # THEN numba is pointed at a per-user directory in the temporary directory
    assert usable
    chosen = os.environ["NUMBA_CACHE_DIR"]
    assert chosen.startswith(tmp) and f"-{os.getuid()}" in chosen and os.path.isdir(chosen)


def test_no_cache_when_nothing_is_writable(monkeypatch):
    # GIVEN nothing writable at all, not even the temporary directory
    monkeypatch.setenv("NUMBA_CACHE_DIR", "")
    monkeypatch.setattr(kernel.os, "access", lambda p, mode: False)
    # WHEN the cache location is chosen THEN numba compiles without a cache (no crash at import)
    assert kernel._cache_usable() is False
    assert not os.environ["NUMBA_CACHE_DIR"]
