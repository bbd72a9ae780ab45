"""A whole mission flown in memory: the daemon's core and the built-in vehicle on one clock.

What `genex-companion run --engage auto` and `genex-sitl --truth FILE` fly over loopback, minus
the sockets and the wall clock: the daemon's configuration file (config/companion.yaml) with
engage auto, the vehicle's configuration exactly as `genex-sitl` builds it from its command line
(config/vehicle.yaml, then flags such as `--drag 0`), and the ground truth written by the
vehicle runner's own TruthWriter at its default rate and read back with flightlog, as the
loopback tests read it. A 35-80 s flight takes a few seconds of CPU.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from genex_companion import flightlog
from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mission import Mission, load_mission
from genex_companion.runtime.config import load_config
from genex_sitl import cli as sitl_cli
from genex_sitl.server import TruthWriter
from tests.runtime.pair import CorePair


@dataclass(frozen=True)
class MemFlight:
    """The end of an in-memory flight: exit code (None: not finished), the state targets in
    order, the core's summary (the daemon's without its timing figures), the ground truth."""

    exit_code: int | None
    states: list[str]
    summary: dict[str, Any]
    truth: flightlog.FlightLog
    mission: Mission


def vehicle_config(autopilot: str, extra: Sequence[str] = ()):
    """The VehicleConfig `genex-sitl --autopilot AUTOPILOT EXTRA...` flies."""
    args = sitl_cli.build_parser().parse_args(["--autopilot", autopilot, *extra])
    return sitl_cli._config(args, Autopilot(autopilot)), args.truth_rate


def fly_in_memory(
    autopilot: str,
    mission_path: str | Path,
    truth_path: Path,
    *,
    sitl_extra: Sequence[str] = (),
    timeout_s: float = 240.0,
) -> MemFlight:
    """Fly `mission_path` with engage auto until the core finishes or `timeout_s` of flight
    time [s] have passed; the truth CSV is written to `truth_path`."""
    vcfg, truth_rate_hz = vehicle_config(autopilot, sitl_extra)
    cfg = load_config().with_overrides(engage="auto")
    mission = load_mission(mission_path)
    pair = CorePair(Autopilot(autopilot), mission, cfg, vehicle_cfg=vcfg)
    truth = TruthWriter(truth_path, truth_rate_hz)

    def record() -> bool:  # after every vehicle step, as the runner writes after every tick
        truth.write(pair.vehicle.truth_row(), pair.t)
        return False

    try:
        pair.run(timeout_s, until=record)
        truth.write(pair.vehicle.truth_row(), float("inf"))  # the runner's last row on stop
    finally:
        truth.close()
    return MemFlight(
        exit_code=None if pair.finished is None else pair.finished.exit_code,
        states=pair.states(),
        summary=pair.core.summary(),
        truth=flightlog.read_truth_csv(truth_path),
        mission=mission,
    )
