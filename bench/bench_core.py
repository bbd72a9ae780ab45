"""Core speed: one guidance command (GENEX + barrier + sequencing) and the offline simulator.

Run: .venv/bin/python bench/bench_core.py [--repeats 5]

Guidance: the states of the paper-2d-five (5 obstacles, 2D) and paper-3d-eight (8 obstacles,
3D) flights, at 1 ms, replayed through a fresh Guidance each repeat, so every call does the
sequencing, GENEX and the barrier loop over all obstacles; each call timed with perf_counter_ns.
Targets: median <= 20 us. Simulator: `fly` of a 10.0 s flight at a 1 ms step (10 000
RK4 steps with a guidance call each), wall time; target <= 0.5 s.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import sys
import time
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from genex_companion.commands.simulate import plan_waypoints
from genex_companion.core.guidance import Guidance
from genex_companion.core.simulator import fly
from genex_companion.mission import load_mission

MISSIONS = Path(__file__).resolve().parents[1] / "config" / "missions"


def _percentile(sorted_ns: list[int], q: float) -> float:
    return sorted_ns[min(len(sorted_ns) - 1, int(q * len(sorted_ns)))] / 1e3


def bench_guidance(name: str, repeats: int) -> dict:
    m = load_mission(MISSIONS / f"{name}.yaml")
    wps, _ = plan_waypoints(m, m.guidance)
    f = fly(m.start.position_m, m.start.velocity_m_s, wps, m.obstacles, m.guidance, dt_s=0.001)
    pairs = zip(f.position_m.tolist(), f.velocity_m_s.tolist(), strict=True)
    states = [(tuple(p), tuple(v)) for p, v in pairs]
    clock = time.perf_counter_ns
    times: list[int] = []
    barrier_active = 0
    for _ in range(repeats):
        g = Guidance(wps, m.obstacles, m.guidance)
        step = g.step
        for k, (p, v) in enumerate(states):
            t0 = clock()
            cmd = step(k * 0.001, p, v)
            times.append(clock() - t0)
            barrier_active += cmd.barrier_accel_m_s2 != (0.0,) * m.dim
    times.sort()
    return {
        "case": f"{m.dim}D, {len(m.obstacles)} obstacles ({name})",
        "calls": len(times),
        "median_us": _percentile(times, 0.5),
        "p99_us": _percentile(times, 0.99),
        "barrier_active": barrier_active / len(times),
    }


def bench_simulator(name: str, repeats: int, speed_m_s: float | None = None) -> dict:
    """Wall time of `fly` for the mission (optionally at another speed), cut at 10.0 s."""
    m = load_mission(MISSIONS / f"{name}.yaml")
    label = name
    if speed_m_s is not None:
        m = dataclasses.replace(m, start=dataclasses.replace(m.start, speed_m_s=speed_m_s))
        label = f"{name} at {speed_m_s:g} m/s"
    wps, _ = plan_waypoints(m, m.guidance)
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f = fly(m.start.position_m, m.start.velocity_m_s, wps, m.obstacles, m.guidance,
                dt_s=0.001, t_max_s=10.0)  # fmt: skip
        walls.append(time.perf_counter() - t0)
    assert f.flight_time_s >= 10.0 - 1e-9, "the bench flight must last the full 10 s"
    return {"case": f"{label}, 10.0 s at 1 ms ({len(f.t_s) - 1} steps)",
            "median_s": statistics.median(walls), "max_s": max(walls)}  # fmt: skip


def bench_prepare(maps: int, dim: int = 2) -> dict:
    """prepare_flight (route per handover guess, speed fit, pre-flight check) on the campaign
    benchmark's maps (bench/bench_campaign.py: seeded, 5 obstacles), one process, wall time
    per map; and the fly-outs it made (simulator.fly calls, counted)."""
    import genex_companion.core.planner.flyout as flyout_mod
    import genex_companion.core.simulator as sim_mod
    import genex_companion.runtime.flightplan as fp_mod
    from genex_companion.commands.campaign import mission_text
    from genex_companion.core.scenarios import MapSpec, draw_scenario
    from genex_companion.mission import parse_mission_text
    from genex_companion.runtime.config import CompanionConfig

    calls = {"n": 0}
    real_fly = sim_mod.fly

    def counted(*a, **k):
        calls["n"] += 1
        return real_fly(*a, **k)

    patched = [m for m in (fp_mod, flyout_mod, sim_mod) if getattr(m, "fly", None) is real_fly]
    for m in patched:
        m.fly = counted
    cfg = CompanionConfig()
    cfg = dataclasses.replace(cfg, tracking=dataclasses.replace(cfg.tracking,
                                                                setpoint_mode="accel"))
    walls, flights, refused = [], [], 0
    try:
        for seed in range(maps):
            sc = draw_scenario(MapSpec(dim=dim, obstacles=(5, 5)), seed)
            mission = parse_mission_text(mission_text(sc, 30.0), f"<seed {seed}>")
            start = (*mission.start.position_m[:2],
                     30.0 if dim == 2 else mission.start.position_m[2])  # fmt: skip
            calls["n"] = 0
            t0 = time.perf_counter()
            try:
                fp_mod.prepare_flight(mission, start, cfg)
            except fp_mod.FlightPlanError:
                refused += 1
            walls.append(time.perf_counter() - t0)
            flights.append(calls["n"])
    finally:
        for m in patched:
            m.fly = real_fly
    return {"case": f"prepare_flight, {dim}D 5-obstacle campaign maps, {maps} maps",
            "median_s": statistics.median(walls), "max_s": max(walls),
            "flights": statistics.mean(flights), "refused": refused}  # fmt: skip


def compare_implementations(repeats: int) -> None:
    """The options for a fast fly-out (docs/guidance.md, Speed of the fly-out): the compiled
    kernel, the same source as plain CPython (NUMBA_DISABLE_JIT=1, in a child process), the
    Python loop over the public Guidance.step, and numpy vectorisation of the one part of a step
    that could be vectorised (the barrier over the obstacles); plus the import cost."""
    import os
    import subprocess

    import numpy as np

    from genex_companion.core import kernel
    from genex_companion.core.simulator import fly_stepwise

    def flights(fn) -> tuple[float, float]:
        out = []
        for name, speed in (("paper-3d-eight", None), ("paper-2d-two", 5.0)):
            m = load_mission(MISSIONS / f"{name}.yaml")
            if speed is not None:
                m = dataclasses.replace(m, start=dataclasses.replace(m.start, speed_m_s=speed))
            wps, _ = plan_waypoints(m, m.guidance)
            walls = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                fn(m.start.position_m, m.start.velocity_m_s, wps, m.obstacles, m.guidance,
                   dt_s=0.001, t_max_s=10.0)  # fmt: skip
                walls.append(time.perf_counter() - t0)
            out.append(statistics.median(walls))
        return out[0], out[1]

    if not kernel.JIT:  # the child: plain Python
        a, b = flights(fly)
        print(f"{a} {b}")
        return
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    child = subprocess.run([sys.executable, __file__, "--implementations",
                            "--repeats", str(max(1, repeats // 2))], env=env,
                           capture_output=True, text=True, check=True)  # fmt: skip
    plain = tuple(float(x) for x in child.stdout.split()[-2:])
    rows = (("compiled kernel (simulator.fly, numba)", flights(fly)),
            ("Python loop over Guidance.step (fly_stepwise)", flights(fly_stepwise)),
            ("the kernel's source as plain CPython (NUMBA_DISABLE_JIT=1)", plain))  # fmt: skip
    print("fly-out, 10.0 s at 1 ms (10 000 steps): paper-3d-eight / paper-2d-two at 5 m/s")
    for label, (a, b) in rows:
        print(f"  {label:60s} {a * 1e3:8.1f} / {b * 1e3:8.1f} ms")
    print("barrier term of one step over K obstacles (5 % of them in their zone), per call:")
    rng = np.random.default_rng(0)
    for count in (5, 100, 1000):
        centres = rng.uniform(-50.0, 50.0, (count, 3))
        radii = rng.uniform(1.0, 3.0, count)
        table = np.ascontiguousarray(np.column_stack(
            [centres, np.ones(count), radii, np.full(count, 1.0), np.full(count, 2.0)]))
        p = centres[0] + np.array([radii[0] + 0.5, 0.0, 0.0])
        u = np.array([-1.0, 0.0, 0.0])

        def vectorised(p=p, u=u, centres=centres, radii=radii):
            d = p - centres
            dist = np.sqrt(np.einsum("ij,ij->i", d, d))
            gap = dist - radii
            on = (gap < 1.0) & (dist > 1e-12)
            w = np.clip(-(d[on] @ u) / dist[on] / 0.25, 0.0, 1.0)
            k = 2.0 * np.log(1.0 / np.maximum(gap[on], 0.05)) / dist[on] * w
            return (k[:, None] * d[on]).sum(axis=0)

        prm = kernel_params_for_bench()
        wp = np.array([[1e3, 0.0, 0.0, 1.0, 0.0, 0.0]])
        n = 2000
        t_vec = min(timeit_n(vectorised, n) for _ in range(3))
        def compiled(p=p, table=table, wp=wp, prm=prm):
            return kernel.step(p[0], p[1], p[2], -10.0, 0.0, 0.0, 0, wp, table, prm)

        t_ker = min(timeit_n(compiled, n) for _ in range(3))
        print(f"  K = {count:4d}: numpy vectorised barrier alone {t_vec * 1e6:7.1f} us, "
              f"the whole compiled step {t_ker * 1e6:6.2f} us")
    print("import cost (python -c 'import genex_companion.core.simulator'), wall:")
    for label, extra in (("numba cache warm", {}), ("plain Python, NUMBA_DISABLE_JIT=1",
                                                    {"NUMBA_DISABLE_JIT": "1"})):  # fmt: skip
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", "import genex_companion.core.simulator"],
                           env={**os.environ, **extra}, check=True)  # fmt: skip
            walls.append(time.perf_counter() - t0)
        print(f"  {label:40s} {min(walls):.2f} s")
    import tempfile

    with tempfile.TemporaryDirectory() as cold:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "import genex_companion.core.simulator"],
                       env={**os.environ, "NUMBA_CACHE_DIR": cold}, check=True)  # fmt: skip
        print(f"  {'numba cache empty (compile, then cached)':40s} "
              f"{time.perf_counter() - t0:.2f} s")


def kernel_params_for_bench():
    from genex_companion.core.guidance import GuidanceParams, kernel_params

    return kernel_params(GuidanceParams(), 3)


def timeit_n(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def compare_designs() -> None:
    """The numbers behind the defaults in docs/guidance.md: n and the t_go mode on the five
    missions, and the final-direction envelope of each t_go mode."""
    import math

    from genex_companion.core.guidance import GuidanceParams, Waypoint

    print("n and t_go mode on the shipped missions (planner route, barrier on, dt 1 ms):")
    print(f"  {'mission':16s} {'t_go':17s} n  ok    time_s  head_err  pitch_err  clear_m  peak")
    for name in ("paper-2d-two", "paper-2d-five", "paper-3d-two", "paper-3d-eight",
                 "barrier-walls"):  # fmt: skip
        m = load_mission(MISSIONS / f"{name}.yaml")
        for mode in ("range_over_speed", "path_corrected"):
            for n in (0.0, 1.0, 2.0):
                p = dataclasses.replace(m.guidance, t_go_mode=mode, n=n)
                wps, _ = plan_waypoints(m, p)
                f = fly(m.start.position_m, m.start.velocity_m_s, wps, m.obstacles, p)
                ok = f.reached and f.min_clearance_m > 0
                print(f"  {name:16s} {mode:17s} {n:g}  {ok!s:5s} {f.flight_time_s:7.2f} "
                      f"{math.degrees(f.final_heading_error_rad):8.2f} "
                      f"{math.degrees(f.final_pitch_error_rad):9.2f} "
                      f"{f.min_clearance_m:8.3f} {f.peak_accel_m_s2:6.1f}")  # fmt: skip
    print("barrier-walls, barrier variants: min clearance [m] / closest obstacle / peak |a| "
          "[m/s²] / command variation sum|Δa| per second [m/s³] (chatter):")
    m = load_mission(MISSIONS / "barrier-walls.yaml")
    wps, _ = plan_waypoints(m, m.guidance)
    variants = (("off", {"barrier_enabled": False}), ("corrected (default)", {}),
                ("literal eq. 22", {"literal_eq22": True}),
                ("corrected, hard closing switch", {"barrier_closing_ramp": 1e-9}),
                ("corrected, not speed-scaled", {"barrier_reference_speed_m_s": None}))  # fmt: skip
    for label, change in variants:
        for speed in (2.0, 5.0, 10.0):
            p = dataclasses.replace(m.guidance, **change)
            v0 = tuple(speed * d for d in m.start.direction)
            f = fly(m.start.position_m, v0, wps, m.obstacles, p)
            from genex_companion.core.simulator import clearance_along

            per = [float(clearance_along(f.position_m, [o]).min()) for o in m.obstacles]
            k = min(range(len(per)), key=per.__getitem__)
            import numpy as np

            tv = float(np.linalg.norm(np.diff(f.accel_m_s2, axis=0), axis=1).sum())
            print(f"  {label:32s} {speed:4.0f} m/s  {per[k]:7.3f} / {k + 1} / "
                  f"{f.peak_accel_m_s2:5.1f} / {tv / f.flight_time_s:7.1f}  "
                  f"reached {f.reached}")  # fmt: skip
    print("final direction at angle theta from the initial LOS (50 m ahead, 10 m/s, n = 1,")
    print("no obstacles, no limit): final heading error [deg] / peak |a| [m/s²]")
    for mode in ("range_over_speed", "path_corrected"):
        cells = []
        for th in (30, 60, 90, 120, 135, 150, 170):
            a = math.radians(th)
            wps = (Waypoint((50.0, 0.0), (math.cos(a), math.sin(a))),)
            p = GuidanceParams(t_go_mode=mode, accel_limit_m_s2=math.inf)
            f = fly((0.0, 0.0), (10.0, 0.0), wps, (), p)
            err = math.degrees(f.final_heading_error_rad)
            cells.append(f"{th}°: {err:.1f}/{f.peak_accel_m_s2:.0f}")
        print(f"  {mode:17s} " + "  ".join(cells))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--prepare", type=int, default=20, metavar="MAPS",
                    help="prepare_flight on this many campaign maps (0: skip)")  # fmt: skip
    ap.add_argument("--compare", action="store_true",
                    help="print the n / t_go comparison of docs/guidance.md")  # fmt: skip
    ap.add_argument("--implementations", action="store_true",
                    help="compare the fly-out implementations (docs/guidance.md)")  # fmt: skip
    args = ap.parse_args(argv)
    if args.implementations:
        compare_implementations(args.repeats)
        return 0
    if args.compare:
        compare_designs()
        return 0
    import timeit

    ref_us = min(timeit.repeat("sum(range(100))", number=20000, repeat=5)) / 20000 * 1e6
    print(f"python {platform.python_version()} ({platform.python_implementation()}), "
          f"{platform.machine()}; machine reference: sum(range(100)) = {ref_us:.2f} us "
          "(compare runs on a busy or other machine with this)")  # fmt: skip
    print("guidance command (GENEX + barrier + sequencing):")
    ok = True
    for name in ("paper-2d-five", "paper-3d-eight"):
        r = bench_guidance(name, args.repeats)
        ok &= r["median_us"] <= 20.0
        share = 100 * r["barrier_active"]
        print(f"  {r['case']:42s} median {r['median_us']:6.2f} us  p99 {r['p99_us']:6.2f} us  "
              f"({r['calls']} calls, barrier active in {share:.0f} %)")  # fmt: skip
    print("simulator (fly):")
    # paper-3d-eight at its 5 m/s lasts about 17 s, paper-2d-two at 5 m/s (the paper's timing)
    # about 11.5 s: both are cut at 10 s.
    for name, speed in (("paper-3d-eight", None), ("paper-2d-two", 5.0)):
        r = bench_simulator(name, args.repeats, speed)
        ok &= r["median_s"] <= 0.5
        print(f"  {r['case']:52s} median {r['median_s']:.3f} s  max {r['max_s']:.3f} s")
    if args.prepare:
        print("daemon pre-flight (runtime/flightplan.py):")
        r = bench_prepare(args.prepare)
        print(f"  {r['case']:52s} median {r['median_s'] * 1e3:.1f} ms  max "
              f"{r['max_s'] * 1e3:.1f} ms  ({r['flights']:.1f} fly-outs per map, "
              f"{r['refused']} refused)")  # fmt: skip
    print("targets met" if ok else "TARGET MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
