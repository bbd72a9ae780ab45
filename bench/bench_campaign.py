"""Campaign throughput: flights per second on a process pool, 2D maps with 5 obstacles,
planning included (target >= 20 flights/s on 2 cores).

Run: .venv/bin/python -m bench.bench_campaign [--maps 40] [--workers 2] [--model kinematic]
     [--setpoint-mode accel|reference] [--ray ADDRESS]

Each flight is what `genex-companion campaign` does per map: draw the seeded map, validate it
as a mission, `prepare_flight` (route, speed fit, pre-flight fly-out), then fly it tick by tick
through the daemon's FlightController against the response model. Prints the flights per
second, the per-flight medians of planning and flying (measured inside the workers), the
campaign's own overhead (wall time x workers - the workers' planning and flying: pool start,
pickling, scheduling, idle tail) and the `sum(range(100))` reference (the machine is shared).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

from genex_companion.commands.campaign import MODELS, CampaignOptions, run_campaign
from genex_companion.core.scenarios import MapSpec


def _reference_us() -> float:
    import timeit

    return min(timeit.repeat("sum(range(100))", number=20000, repeat=5)) / 20000 * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model", default="kinematic", choices=MODELS)
    parser.add_argument("--setpoint-mode", choices=("reference", "accel"))
    parser.add_argument("--ray", metavar="ADDRESS")
    args = parser.parse_args(argv)
    opts = CampaignOptions(
        MapSpec(dim=2, obstacles=(5, 5)), args.model, 0.0, 0.0, 0.0, 0.0, 0.0, 30.0,
        None, args.setpoint_mode,
    )  # fmt: skip
    tasks = [(opts, seed) for seed in range(args.maps)]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    records = run_campaign(tasks, args.workers, progress=False, ray_address=args.ray)
    seconds = time.perf_counter() - t0
    plan_s = [r["plan_s"] for r in records if "plan_s" in r]
    fly_s = [r["fly_s"] for r in records if "fly_s" in r]
    busy = sum(plan_s) + sum(fly_s)
    statuses = {
        s: sum(r["status"] == s for r in records)
        for s in ("flown", "missed", "held", "refused", "unsafe", "error")
    }
    mode = records[0].get("setpoint_mode", "?") if records else "?"
    print(
        f"campaign throughput, {args.model} ({mode} setpoints), 2D 5-obstacle maps, {args.maps} "
        f"maps on {args.workers} workers: {args.maps / seconds:.2f} flights/s ({seconds:.1f} s); "
        f"per flight median: prepare_flight {statistics.median(plan_s) * 1e3:.0f} ms, flight "
        f"{statistics.median(fly_s) * 1e3:.0f} ms; overhead "
        f"{(seconds * args.workers - busy) / args.maps * 1e3:.0f} ms per map; {statuses}; "
        f"load average {load:.2f} at the start; reference sum(range(100)): "
        f"{_reference_us():.2f} us"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
