"""Fly MISSION over MAVLink with GENEX guidance at a fixed rate: the companion daemon.

Connects to a PX4 or ArduPilot autopilot (detected from its HEARTBEAT), plans the route from
the vehicle's live position, fits the cruise speed to the vehicle's acceleration limits, and
flies: engage `auto` arms, takes off and switches to OFFBOARD/GUIDED by itself (SITL, CI);
engage `operator` (the default) waits for the pilot to arm and switch. It stops commanding at
once when someone else changes the mode, on a disarm or a landing, holds on stale telemetry or
a guidance error, keeps reconnecting after a link loss (never resuming by itself), and on
SIGTERM/SIGINT holds and exits 0. Logs are JSON lines unless stdout is a terminal.

Connection URLs: udpin:127.0.0.1:14540 (PX4 SITL), tcp:127.0.0.1:5760 (ArduPilot SITL),
udpout:HOST:PORT, tcpin:HOST:PORT, serial:/dev/ttyACM0:921600. Defaults and every tunable:
config/companion.yaml (docs/daemon.md, docs/safety.md).

Exit status: 0 mission complete (destination reached) or stopped by a signal; 1 aborted (the
reason is logged: mode taken, disarmed, stale telemetry, rejected command, missed
destination, ...); 2 bad input (mission, config, URL) or a mission that cannot be flown
within the limits.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from genex_companion.mavlink.transport import LinkUrlError, parse_url
from genex_companion.mission import MissionError, load_mission

PROG = "genex-companion run"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mission", required=True, metavar="MISSION", help="mission file (YAML)")
    parser.add_argument(
        "--config", metavar="FILE", help="daemon configuration (default config/companion.yaml)"
    )
    parser.add_argument("--connect", metavar="URL", help="MAVLink URL (overrides the config)")
    parser.add_argument(
        "--engage",
        choices=("auto", "operator"),
        help="auto: arm, take off and switch mode by itself; operator: wait for the pilot",
    )
    parser.add_argument("--rate-hz", type=float, metavar="HZ", help="guidance tick rate")
    parser.add_argument("--tlog", metavar="FILE", help="record the MAVLink traffic (.tlog)")
    parser.add_argument("--summary", metavar="FILE", help="write the end summary as JSON")
    parser.add_argument(
        "--log-format",
        choices=("auto", "json", "console"),
        default="auto",
        help="auto: JSON lines unless stdout is a terminal",
    )


def _error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    from genex_companion.runtime import logs
    from genex_companion.runtime.config import ConfigError, load_config
    from genex_companion.runtime.daemon import Daemon
    from genex_companion.runtime.flightplan import FlightPlanError, check_altitudes

    if not Path(args.mission).exists():
        return _error(
            f"{args.mission}: cannot read the file (no such file): mount or install your mission "
            "there (examples: config/missions/, in the container image /etc/genex-companion/"
            "missions/)"
        )
    try:
        mission = load_mission(args.mission)
        cfg = load_config(args.config).with_overrides(
            url=args.connect, engage=args.engage, rate_hz=args.rate_hz
        )
        parse_url(cfg.connection.url)
    except (MissionError, ConfigError, LinkUrlError) as exc:
        return _error(str(exc))
    if mission.geodetic is None:  # a geodetic mission is checked once placed on the vehicle
        try:
            check_altitudes(mission, cfg)
        except FlightPlanError as exc:
            return _error(f"{mission.source}: {exc}")
    if args.tlog:
        try:
            Path(args.tlog).parent.mkdir(parents=True, exist_ok=True)
            open(args.tlog, "ab").close()  # writable here, not a traceback in the daemon
        except OSError as exc:
            return _error(f"--tlog {args.tlog}: {exc.strerror or exc}")
    logs.configure(json={"auto": None, "json": True, "console": False}[args.log_format])
    daemon = Daemon(mission, cfg, tlog_path=args.tlog)
    try:
        code = asyncio.run(daemon.run())
    except KeyboardInterrupt:  # a second Ctrl-C while shutting down
        return 0
    if args.summary:
        try:
            Path(args.summary).write_text(json.dumps(daemon.summary, indent=2) + "\n")
        except OSError as exc:
            print(f"{PROG}: warning: --summary {args.summary}: {exc}", file=sys.stderr)
    if code != 0:
        print(f"{PROG}: {daemon.summary.get('reason', 'failed')}", file=sys.stderr)
    return code
