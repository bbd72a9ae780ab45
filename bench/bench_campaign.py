"""Campaign throughput: flights per second on a process pool, 2D maps with 5 obstacles,
planning included (target >= 20 flights/s on 2 cores).

Run: .venv/bin/python -m bench.bench_campaign [--maps 40] [--workers 2] [--model kinematic]

Each flight is what `genex-companion campaign` does per map: draw the seeded map, write and
load it as a mission, `prepare_flight` (route, speed fit, pre-flight fly-out), then fly it tick
by tick through the daemon's FlightController against the response model. Prints the
`sum(range(100))` reference (the machine is shared).
"""

from __future__ import annotations

import argparse
import sys
import time

from genex_companion.commands.campaign import CampaignOptions, run_campaign
from genex_companion.core.scenarios import MapSpec


def _reference_us() -> float:
    import timeit

    return min(timeit.repeat("sum(range(100))", number=20000, repeat=5)) / 20000 * 1e6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", type=int, default=40)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model", default="kinematic", choices=("kinematic", "px4", "ardupilot"))
    args = parser.parse_args(argv)
    opts = CampaignOptions(
        MapSpec(dim=2, obstacles=(5, 5)), args.model, 0.0, 0.0, 0.0, 0.0, 0.0, 30.0
    )
    tasks = [(opts, seed) for seed in range(args.maps)]
    t0 = time.perf_counter()
    records = run_campaign(tasks, args.workers, progress=False)
    seconds = time.perf_counter() - t0
    plan_s = sorted(r["plan_s"] for r in records)
    statuses = {
        s: sum(r["status"] == s for r in records) for s in ("flown", "refused", "missed", "unsafe")
    }
    print(
        f"campaign throughput, {args.model}, 2D 5-obstacle maps, {args.maps} maps on "
        f"{args.workers} workers: {args.maps / seconds:.2f} flights/s ({seconds:.1f} s); "
        f"prepare_flight median {plan_s[len(plan_s) // 2] * 1e3:.0f} ms; {statuses}; "
        f"reference sum(range(100)): {_reference_us():.2f} us"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
