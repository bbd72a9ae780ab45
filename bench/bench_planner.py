"""Planner time and memory on random maps with 10, 100 and 1000 obstacles (targets: median
<= 5 ms at 100 obstacles, every 1000-obstacle map solved with median <= 0.5 s, memory linear).

Run: .venv/bin/python bench/bench_planner.py [--repeats 3] [--maps 10] [--counts 10 100 1000]
     .venv/bin/python bench/bench_planner.py --paper        (the paper's four maps)
     .venv/bin/python bench/bench_planner.py --accuracy --counts 10 100 --maps 20
     .venv/bin/python bench/bench_planner.py --profile 25 --counts 100   (where the time goes)
     [--step 0.25 --verify-step none]   (planner options, in any mode)

Maps (seeded, so every run sees the same ones): obstacles of radius 1-3 m dropped uniformly in a
square whose area grows with the count (one obstacle per 100 m² on average, about 12 % of the
area covered), never overlapping each other and at least 5 m from the start (one corner) and
the destination (the opposite corner). The vehicle starts heading at the destination at 10 m/s
and must arrive heading the same way. Times are the planner's wall time (`plan`: roadmap search,
shaping, and the fly-outs that judge the routes, including the verification flight), split into
the fly-outs and the rest (geometry), and the median CPU time of this process per plan ("cpu
ms", `time.process_time`: on a shared machine the wall time also counts the waits for a core,
which the load moves by half from one minute to the next); memory is the tracemalloc peak of one
`plan` call. A map with no route is reported with whether the enclosure check proved it walled
off.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import numpy as np

from genex_companion.core.geometry import Obstacle
from genex_companion.core.guidance import GuidanceParams
from genex_companion.core.planner import NoRouteError, plan

SPEED_M_S = 10.0
AREA_PER_OBSTACLE_M2 = 100.0
RADIUS_RANGE_M = (1.0, 3.0)
KEEP_OUT_M = 5.0


def random_map(count: int, seed: int, dim: int = 2):
    """(start, start_dir, destination, destination_dir, obstacles) of a seeded random map."""
    rng = np.random.default_rng(seed)
    side = math.sqrt(count * AREA_PER_OBSTACLE_M2) if dim == 2 else (count * 1000.0) ** (1 / 3)
    start = np.zeros(dim)
    dest = np.full(dim, side)
    direction = tuple(float(x) for x in (dest - start) / np.linalg.norm(dest - start))
    centres: list[np.ndarray] = []
    radii: list[float] = []
    tries = 0
    while len(centres) < count and tries < 100 * count:
        tries += 1
        c = rng.uniform(0.0, side, dim)
        r = float(rng.uniform(*RADIUS_RANGE_M))
        if min(np.linalg.norm(c - start), np.linalg.norm(c - dest)) - r < KEEP_OUT_M:
            continue
        if centres and np.min(np.linalg.norm(np.array(centres) - c, axis=1) - np.array(radii)) < r:
            continue
        centres.append(c)
        radii.append(r)
    obstacles = [
        Obstacle(tuple(float(x) for x in c), r) for c, r in zip(centres, radii, strict=True)
    ]
    return tuple(start.tolist()), direction, tuple(dest.tolist()), direction, obstacles


def bench(count: int, repeats: int, dim: int, maps: int, options: dict) -> dict:
    import tracemalloc

    from genex_companion.core.planner import flyout

    params = GuidanceParams()
    times_ms: list[float] = []
    cpu_ms: list[float] = []
    flyout_ms: list[float] = []
    rejected, walled = [], []
    gates, flyouts, peaks_kb, errors = [], [], [], []
    spent = [0.0]
    original = flyout.FlyOutCheck._fly

    def timed(self, wps, dt):
        t = time.perf_counter()
        try:
            return original(self, wps, dt)
        finally:
            spent[0] += time.perf_counter() - t

    flyout.FlyOutCheck._fly = timed
    try:
        for seed in range(maps):
            start, sdir, dest, ddir, obstacles = random_map(count, seed, dim)
            tracemalloc.start()
            try:
                report = plan(
                    start, sdir, dest, ddir, obstacles, params, speed_m_s=SPEED_M_S, **options
                )
            except NoRouteError as err:
                rejected.append(seed)
                if err.report is not None and err.report.wall:
                    walled.append(seed)
                continue
            finally:
                peaks_kb.append(tracemalloc.get_traced_memory()[1] / 1024.0)
                tracemalloc.stop()
            gates.append(len(report.gates))
            flyouts.append(report.flyouts)
            errors.append(report.final_direction_error_deg)
            for _ in range(repeats):
                spent[0] = 0.0
                c0, t0 = time.process_time(), time.perf_counter()
                plan(start, sdir, dest, ddir, obstacles, params, speed_m_s=SPEED_M_S, **options)
                times_ms.append((time.perf_counter() - t0) * 1e3)
                cpu_ms.append((time.process_time() - c0) * 1e3)
                flyout_ms.append(spent[0] * 1e3)
    finally:
        flyout.FlyOutCheck._fly = original
    return {
        "count": count,
        "median_ms": statistics.median(times_ms) if times_ms else math.nan,
        "max_ms": max(times_ms) if times_ms else math.nan,
        "cpu_median_ms": statistics.median(cpu_ms) if cpu_ms else math.nan,
        "flyout_median_ms": statistics.median(flyout_ms) if flyout_ms else math.nan,
        "geometry_median_ms": (
            statistics.median(t - f for t, f in zip(times_ms, flyout_ms, strict=True))
            if times_ms else math.nan
        ),
        "maps": maps - len(rejected),
        "rejected_seeds": rejected,
        "walled_seeds": walled,
        "mean_gates": statistics.mean(gates) if gates else math.nan,
        "mean_flyouts": statistics.mean(flyouts) if flyouts else math.nan,
        "peak_kb": max(peaks_kb) if peaks_kb else math.nan,
        "max_error_deg": max(errors) if errors else math.nan,
    }


def paper_maps() -> dict:
    """The paper's four maps, from config/missions/ (the files the tests and the daemon fly):
    (start, start_dir, speed, destination, destination_dir, obstacles)."""
    from pathlib import Path

    from genex_companion.mission import load_mission

    missions = Path(__file__).resolve().parents[1] / "config" / "missions"
    maps = {}
    for name in ("paper-2d-two", "paper-2d-five", "paper-3d-two", "paper-3d-eight"):
        m = load_mission(missions / f"{name}.yaml")
        maps[name] = (
            m.start.position_m,
            m.start.direction,
            m.start.speed_m_s,
            m.destination.position_m,
            m.destination.direction,
            list(m.obstacles),
        )
    return maps


def paper(repeats: int, options: dict) -> None:
    """Route, clearance and planner time on the paper's maps (obstacles numbered from 1)."""
    params = GuidanceParams()
    for name, (start, sdir, speed, dest, ddir, obstacles) in paper_maps().items():
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            report = plan(start, sdir, dest, ddir, obstacles, params, speed_m_s=speed, **options)
            times.append((time.perf_counter() - t0) * 1e3)
        route = []
        for wp in report.waypoints[:-1]:
            g = wp.gate
            where = "(" + ", ".join(f"{x:.2f}" for x in wp.position_m) + ")"
            route.append(f"{g.i + 1}-{g.j + 1} {where}" if g else f"turn {where}")
        print(
            f"{name}: {' -> '.join(route) or 'straight'}; clearance "
            f"{report.min_clearance_m:.2f} m; arrival {report.final_direction_error_deg:.3f} deg; "
            f"{len(report.candidates)} routes, {report.flyouts} flights; median "
            f"{statistics.median(times):.1f} ms"
        )


def accuracy(count: int, maps: int, fine_dt_s: float, options: dict) -> None:
    """How much the accepted route's clearance moves between the planner's fly-out step and a
    fine step (what the clearance margin must cover)."""
    from genex_companion.core.simulator import fly

    params = GuidanceParams()
    diffs, worst = [], math.inf
    for seed in range(maps):
        start, sdir, dest, ddir, obstacles = random_map(count, seed)
        try:
            report = plan(
                start, sdir, dest, ddir, obstacles, params, speed_m_s=SPEED_M_S, **options
            )
        except NoRouteError:
            continue
        velocity = tuple(SPEED_M_S * d for d in sdir)
        flight = fly(start, velocity, report.waypoints, obstacles, params, fine_dt_s)
        diffs.append(abs(report.min_clearance_m - flight.min_clearance_m))
        worst = min(worst, flight.min_clearance_m)
    print(
        f"{count} obstacles, {len(diffs)} maps: planner vs dt={fine_dt_s:g} s clearance differs "
        f"by at most {max(diffs):.3f} m (median {statistics.median(diffs):.3f}); smallest "
        f"clearance at the fine step {worst:.3f} m"
    )


def campaign_map(seed: int, dim: int):
    """(start, start_dir, speed, destination, destination_dir, obstacles, min_gap, margin,
    params) of the campaign's default map `seed`, as `prepare_flight` plans it first."""
    import dataclasses

    from genex_companion.commands.campaign import START_ALTITUDE_M, mission_text
    from genex_companion.core.scenarios import MapSpec, draw_scenario
    from genex_companion.mission import parse_mission_text
    from genex_companion.runtime.config import CompanionConfig

    cfg = CompanionConfig()
    m = parse_mission_text(mission_text(draw_scenario(MapSpec(dim=dim), seed), START_ALTITUDE_M),
                           f"<campaign {dim}D seed {seed}>")  # fmt: skip
    params = dataclasses.replace(m.guidance, accel_limit_m_s2=math.inf)
    speed = min(m.start.speed_m_s, cfg.vehicle.max_speed_m_s)
    return (m.start.position_m, m.start.direction, speed, m.destination.position_m,
            m.destination.direction, list(m.obstacles), m.vehicle.min_gap_m,
            cfg.control.clearance_margin_m, params)  # fmt: skip


def agreement(maps: int, dim: int, counts: list[int], options: dict) -> None:
    """How far the planner's fly-out (its acceptance step) is from flights of the accepted route
    at 5 cm and 2 cm steps (what a single acceptance flight must allow for): the clearance and
    arrival-error differences, on the bench maps of each count and on the campaign's maps
    (count 0: campaign seeds 0..maps-1)."""
    from genex_companion.core.simulator import fly

    for count in counts:
        d_clear, d_err, worst_fine = [], [], (math.inf, None)
        refused = 0
        for seed in range(maps):
            if count == 0:
                start, sdir, speed, dest, ddir, obstacles, gap, margin, params = campaign_map(
                    seed, dim
                )
                kw = {"min_gap_m": gap, "clearance_margin_m": margin}
            else:
                start, sdir, dest, ddir, obstacles = random_map(count, seed, dim)
                speed, params, kw = SPEED_M_S, GuidanceParams(), {}
            try:
                report = plan(start, sdir, dest, ddir, obstacles, params, speed_m_s=speed,
                              **kw, **options)  # fmt: skip
            except NoRouteError:
                refused += 1
                continue
            velocity = tuple(speed * d for d in sdir)
            for step in (0.05, 0.02):
                f = fly(start, velocity, report.waypoints, obstacles, params, step / speed)
                err = math.degrees(max(abs(f.final_heading_error_rad),
                                       abs(f.final_pitch_error_rad)))  # fmt: skip
                d_clear.append(abs(f.min_clearance_m - report.min_clearance_m))
                d_err.append(abs(err - report.final_direction_error_deg))
                if f.min_clearance_m < worst_fine[0]:
                    worst_fine = (f.min_clearance_m, seed)
        name = "campaign maps" if count == 0 else f"{count} obstacles"
        print(
            f"{dim}D {name}, {maps} maps ({refused} refused): fine-step flights differ from the "
            f"acceptance flight by at most {max(d_clear, default=math.nan):.4f} m of clearance "
            f"and {max(d_err, default=math.nan):.4f} deg of arrival error (medians "
            f"{statistics.median(d_clear) if d_clear else math.nan:.4f} m, "
            f"{statistics.median(d_err) if d_err else math.nan:.4f} deg); smallest fine-step "
            f"clearance {worst_fine[0]:.3f} m (seed {worst_fine[1]})"
        )


def profile(count: int, repeats: int, dim: int, maps: int, options: dict, top: int) -> None:
    """cProfile of `plan` over the seeded maps (after one untimed plan each): the functions with
    the most cumulative time, per plan."""
    import cProfile
    import pstats

    params = GuidanceParams()
    cases = [random_map(count, seed, dim) for seed in range(maps)]
    for start, sdir, dest, ddir, obstacles in cases:
        plan(start, sdir, dest, ddir, obstacles, params, speed_m_s=SPEED_M_S, **options)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    for _ in range(repeats):
        for start, sdir, dest, ddir, obstacles in cases:
            plan(start, sdir, dest, ddir, obstacles, params, speed_m_s=SPEED_M_S, **options)
    prof.disable()
    runs = repeats * maps
    print(f"{count} obstacles: {(time.perf_counter() - t0) / runs * 1e3:.2f} ms per plan under "
          f"the profiler ({runs} plans); cumulative ms per plan:")  # fmt: skip
    stats = pstats.Stats(prof).stats
    rows = sorted(((v[3], f"{k[0].split('genex_companion/')[-1]}:{k[2]}") for k, v in
                   stats.items()), reverse=True)  # fmt: skip
    for cum, name in rows[:top]:
        print(f"  {cum / runs * 1e3:8.2f}  {name}")


def _reference_us() -> float:
    """A fixed CPU reference (as bench_core prints) to compare runs on a shared machine."""
    import timeit

    return min(timeit.repeat("sum(range(100))", number=20000, repeat=5)) / 20000 * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per map")
    parser.add_argument("--maps", type=int, default=10, help="seeded maps per size")
    parser.add_argument("--dim", type=int, choices=(2, 3), default=2)
    parser.add_argument("--counts", type=int, nargs="+", default=[10, 100, 1000])
    parser.add_argument("--paper", action="store_true", help="the paper's maps instead")
    parser.add_argument(
        "--accuracy", action="store_true", help="planner vs fine-step clearance instead"
    )
    parser.add_argument(
        "--agreement", action="store_true",
        help="acceptance flight vs 5 cm / 2 cm flights of the accepted routes instead "
        "(--counts 0: the campaign's maps)",
    )
    parser.add_argument(
        "--profile", type=int, metavar="TOP", help="cProfile instead: the TOP functions by "
        "cumulative time per plan"
    )
    parser.add_argument("--step", type=float, help="flyout_step_m (default: the planner's)")
    parser.add_argument(
        "--verify-step", help="verify_step_m, or 'none' to skip (default: the planner's)"
    )
    args = parser.parse_args(argv)
    options: dict = {}
    if args.step is not None:
        options["flyout_step_m"] = args.step
    if args.verify_step is not None:
        vs = args.verify_step
        options["verify_step_m"] = None if vs.lower() == "none" else float(vs)
    if args.paper:
        paper(args.repeats, options)
        return 0
    if args.agreement:
        agreement(args.maps, args.dim, args.counts, options)
        return 0
    if args.profile:
        print(f"reference sum(range(100)): {_reference_us():.2f} us")
        for count in args.counts:
            profile(count, args.repeats, args.dim, args.maps, options, args.profile)
        return 0
    if args.accuracy:
        for count in args.counts:
            accuracy(count, args.maps, 0.002, options)
        return 0
    print(
        f"planner benchmark, {args.dim}D, {args.maps} maps x {args.repeats} runs per size, "
        f"options {options or 'default'}; reference sum(range(100)): {_reference_us():.2f} us"
    )
    print(
        f"{'obstacles':>9} {'median ms':>10} {'fly-outs':>9} {'geometry':>9} {'max ms':>8} "
        f"{'cpu ms':>7} {'maps':>5} {'gates':>6} {'flights':>8} {'peak KiB':>9} {'max err deg':>11}"
    )
    for count in args.counts:
        r = bench(count, args.repeats, args.dim, args.maps, options)
        print(
            f"{r['count']:>9} {r['median_ms']:>10.1f} {r['flyout_median_ms']:>9.1f} "
            f"{r['geometry_median_ms']:>9.1f} {r['max_ms']:>8.1f} {r['cpu_median_ms']:>7.1f} "
            f"{r['maps']:>5} "
            f"{r['mean_gates']:>6.1f} {r['mean_flyouts']:>8.2f} {r['peak_kb']:>9.0f} "
            f"{r['max_error_deg']:>11.3f}"
            + (f"  (no route on seeds {r['rejected_seeds']}, walled off: {r['walled_seeds']})"
               if r["rejected_seeds"] else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
