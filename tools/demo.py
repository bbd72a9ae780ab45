"""`make demo`: the built-in vehicle, the daemon with engage auto on a mission, the picture.

    python -m tools.demo [--autopilot px4|ardupilot] [--mission FILE] [--out DIR]

Starts `genex-sitl` and `genex-companion run --engage auto` as two processes on a free loopback
port, waits for the daemon to finish, and draws the flight from the vehicle's ground truth:
DIR/demo.png (plus demo-truth.csv, demo.tlog, demo-summary.json, demo-daemon.log). Exit status:
the daemon's (0 = mission complete), or 1 when the picture could not be made.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

from tools.loopback import (
    Procs,
    daemon_args,
    daemon_url,
    free_port,
    sitl_args,
)

DEFAULT_MISSION = "config/missions/paper-2d-two.yaml"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.demo", description=__doc__.split("\n")[0])
    ap.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4")
    ap.add_argument("--mission", default=DEFAULT_MISSION)
    ap.add_argument("--out", default="out", help="output directory")
    ap.add_argument("--timeout-s", type=float, default=300.0)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    truth, tlog = out / "demo-truth.csv", out / "demo.tlog"
    summary, png = out / "demo-summary.json", out / "demo.png"
    kind = socket.SOCK_DGRAM if args.autopilot == "px4" else socket.SOCK_STREAM
    port = free_port(kind)
    print(f"demo: {args.autopilot} built-in vehicle on port {port}, mission {args.mission}")
    with (
        Procs() as procs,
        open(out / "demo-daemon.log", "w") as dlog,
        open(out / "demo-sitl.log", "w") as slog,
    ):
        procs.start(
            "sitl", sitl_args(args.autopilot, port, truth), stdout=slog, stderr=subprocess.STDOUT
        )
        time.sleep(0.3)
        extra = ["--tlog", str(tlog), "--summary", str(summary), "--log-format", "json"]
        daemon = procs.start(
            "daemon",
            daemon_args(args.mission, daemon_url(args.autopilot, port), extra=extra),
            stdout=dlog,
            stderr=subprocess.STDOUT,
        )
        try:
            code = daemon.wait(args.timeout_s)
        except subprocess.TimeoutExpired:
            print(f"demo: the daemon did not finish within {args.timeout_s:g} s")
            code = 1
        procs.stop("daemon")
        procs.stop("sitl")
    try:
        s = json.loads(summary.read_text())
    except (OSError, ValueError):
        print(f"demo: no summary from the daemon (see {out / 'demo-daemon.log'})")
        return 1
    print(
        f"demo: daemon exit {code}: {s.get('reason')}; reached={s.get('reached')} "
        f"time={s.get('time_s')} s miss={s.get('miss_distance_m')} m "
        f"min clearance={s.get('min_clearance_m')} m cruise={s.get('cruise_speed_m_s')} m/s"
    )
    from genex_companion.cli import main as cli

    rc = cli(
        [
            "plot",
            str(truth),
            "--mission",
            args.mission,
            "--out",
            str(png),
            "--summary",
            str(summary),
        ]
    )
    if rc != 0:
        return 1
    return code


if __name__ == "__main__":
    sys.exit(main())
