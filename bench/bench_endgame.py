"""GENEX end-game: how far off the destination's direction a flight arrives, and why the
planner ends every route with a straight approach.

Run: .venv/bin/python -m bench.bench_endgame [--maps 100] [--old-commit c65faa0]

1. One clear 40 m leg flown at 10 m/s (dt 1 ms, n = 1, path-corrected t_go, barrier off): the
   arrival error against the angle between the destination's direction and the line of sight.
2. The held-out map spread of docs/planner.md (core/scenarios.py, seeds 0..maps-1, 2D and 3D):
   the planner of --old-commit (read with `git show`, nothing installed) against this one,
   each route flown at dt 1 ms: refusals and the arrival error distribution.
3. The daemon's terminal fade (control.terminal_fade_s = 0.5 s) on the kinematic campaign path,
   with and without the entry rule (DIRECT_CONE_DEG, 15 deg vs 60 deg).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from genex_companion.core.geometry import direction_from_angles
from genex_companion.core.guidance import GuidanceParams, Waypoint
from genex_companion.core.scenarios import MapSpec, draw_scenario
from genex_companion.core.simulator import fly

ROOT = Path(__file__).resolve().parents[1]


def single_leg() -> None:
    params = GuidanceParams(barrier_enabled=False)
    print("1. one 40 m leg, arrival error [deg] vs destination direction off the line of sight")
    for off in (0, 30, 60, 90, 120, 140, 150, 160):
        d = direction_from_angles(2, math.radians(90 + off))
        f = fly((0.0, 0.0), (0.0, 10.0), (Waypoint((0.0, 40.0), d),), [], params, dt_s=0.001)
        err = abs(math.degrees(f.final_heading_error_rad))
        print(f"   {off:>3} deg: {err:7.2f}  (reached {f.reached}, miss {f.miss_distance_m:.2f} m)")


def load_old_planner(commit: str):
    text = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{commit}:genex_companion/core/planner.py"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / "old_planner.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("old_planner", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["old_planner"] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def compare(maps: int, commit: str) -> None:
    from genex_companion.core import planner as new

    old = load_old_planner(commit)
    params = GuidanceParams()
    print(f"2. planner {commit} vs this one on {maps} maps per dimension (flown at dt 1 ms)")
    for dim in (2, 3):
        for name, module in ((commit, old), ("this", new)):
            errors, refused, unsafe = [], 0, 0
            for seed in range(maps):
                sc = draw_scenario(MapSpec(dim=dim), seed)
                try:
                    wps = module.plan_route(
                        sc.start_m,
                        sc.start_dir,
                        sc.destination_m,
                        sc.destination_dir,
                        sc.obstacles,
                        params,
                        speed_m_s=sc.speed_m_s,
                    )
                except module.NoRouteError:
                    refused += 1
                    continue
                f = fly(
                    sc.start_m,
                    tuple(sc.speed_m_s * d for d in sc.start_dir),
                    wps,
                    sc.obstacles,
                    params,
                    dt_s=0.001,
                )
                unsafe += int(f.min_clearance_m <= 0.0 or not f.reached)
                errors.append(
                    math.degrees(max(abs(f.final_heading_error_rad), abs(f.final_pitch_error_rad)))
                )
            e = np.array(errors)
            print(
                f"   {dim}D {name:>8}: refused {refused}, unsafe or missed {unsafe}, arrival "
                f"error median {np.median(e):.3f} p95 {np.percentile(e, 95):.3f} max "
                f"{e.max():.2f} deg, > 0.5 deg: {int((e > 0.5).sum())}, > 1 deg: "
                f"{int((e > 1.0).sum())}"
            )


def fade(maps: int) -> None:
    from genex_companion.commands.campaign import CampaignOptions, fly_one
    from genex_companion.core import planner

    print(f"3. kinematic campaign path (terminal fade 0.5 s), {maps} 2D maps")
    opts = CampaignOptions(MapSpec(dim=2), "kinematic", 0.0, 0.0, 0.0, 0.0, 0.0, 30.0)
    for cone in (planner.ENTRY_CONE_DEG, planner.DIRECT_CONE_DEG):
        saved = planner.DIRECT_CONE_DEG
        planner.DIRECT_CONE_DEG = cone
        try:
            errs = [
                abs(r["heading_error_deg"])
                for r in (fly_one((opts, s)) for s in range(maps))
                if "heading_error_deg" in r
            ]
        finally:
            planner.DIRECT_CONE_DEG = saved
        print(
            f"   straight into the destination within {cone:g} deg: median "
            f"{statistics.median(errs):.4f}, max {max(errs):.3f} deg, > 0.5 deg: "
            f"{sum(e > 0.5 for e in errs)} of {len(errs)}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=100)
    parser.add_argument("--fade-maps", type=int, default=40)
    parser.add_argument("--old-commit", default="c65faa0")
    args = parser.parse_args(argv)
    single_leg()
    compare(args.maps, args.old_commit)
    fade(args.fade_maps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
