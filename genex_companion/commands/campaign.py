"""Fly many seeded random maps through the daemon's planning and control path, and report.

Each map (genex_companion.core.scenarios, defaults like the held-out maps of docs/planner.md) is
built as a mission mapping and validated by the daemon's loader, planned with the daemon's
`prepare_flight` (route, speed fit, pre-flight fly-out check) and flown tick by tick by the
daemon's `FlightController` in its setpoint mode (`tracking.setpoint_mode`, `reference` by
default; `--setpoint-mode accel`) against a vehicle model: the PX4-like or ArduPilot-like
autopilot (commands/campaign_vehicles.py: the built-in vehicle's position/velocity loops and
fitted dynamics answering those setpoints) from a settled hover at the planned start, speed-up
included; or the paper's kinematic model (core/response.py) from the handover point at the
cruise speed, flying the acceleration setpoints of the paper's loop (reference setpoints only
when asked, through PX4's loops). Wind (steady + gusts) acts on the autopilot models; position/
velocity noise on the state the controller sees. Judged on the true state: unsafe = inside an
obstacle; refused = the plan failed; held = the daemon stopped the flight (a phase limit or the
flight monitor) and held; missed = not arrived within the reach tolerance. Outputs: a summary
on stdout, --json, --plot (histograms and the worst flights), --worst DIR (the worst maps as
mission files, replayable with `simulate`). Runs on all cores by default (a process pool;
--workers 1 runs in this process), or on a Ray cluster (--ray).

Exit status: 0 no unsafe flight and no refusal on a map the enclosure check leaves open;
1 otherwise; 2 bad options.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import textwrap
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

PROG = "genex-companion campaign"
MODELS = ("kinematic", "px4", "ardupilot")
# Physics step of the point-mass models [s] (the controller ticks at the daemon's rate).
PHYSICS_DT_S = 0.005
# The path kept per flight for the picture (decimated to about this many points).
PATH_POINTS = 200


@dataclasses.dataclass(frozen=True)
class CampaignOptions:
    """One campaign (picklable: sent to every worker)."""

    spec: object  # core.scenarios.MapSpec
    model: str
    wind_m_s: float
    wind_dir_deg: float
    gust_m_s: float
    position_noise_m: float
    velocity_noise_m_s: float
    altitude_m: float
    config: object = None  # runtime.config.CompanionConfig (None: the built-in defaults)
    setpoint_mode: str | None = None  # tracking.setpoint_mode (None: the config's)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--maps", type=int, default=100, help="number of maps (default 100)")
    parser.add_argument("--first-seed", type=int, default=0, help="seed of the first map")
    parser.add_argument(
        "--dim",
        choices=("2", "3", "both"),
        default="2",
        help="2D circles, 3D spheres, or half of each (default 2)",
    )
    parser.add_argument(
        "--model",
        choices=MODELS,
        default="kinematic",
        help="vehicle response model (default kinematic)",
    )
    parser.add_argument(
        "--setpoint-mode",
        choices=("reference", "accel"),
        help="tracking.setpoint_mode to fly (default: the config's, `reference`; with the "
        "kinematic model `accel`, the paper's loop)",
    )
    parser.add_argument("--obstacles", type=int, nargs=2, metavar=("MIN", "MAX"), default=(3, 8))
    parser.add_argument(
        "--radius",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=(2.0, 7.0),
        help="obstacle radius range [m]",
    )
    parser.add_argument(
        "--leg",
        type=float,
        nargs=2,
        metavar=("MIN", "MAX"),
        default=(40.0, 80.0),
        help="start-destination distance [m]",
    )
    parser.add_argument(
        "--lateral",
        type=float,
        default=12.0,
        help="obstacles lie within this of the line [m] (density)",
    )
    parser.add_argument(
        "--start-spread",
        type=float,
        default=60.0,
        help="start heading up to this off the line of sight [deg]",
    )
    parser.add_argument(
        "--dest-spread",
        type=float,
        default=180.0,
        help="destination heading up to this off the line of sight [deg]",
    )
    parser.add_argument("--speed", type=float, default=10.0, help="mission speed [m/s]")
    parser.add_argument("--wind", type=float, default=0.0, help="steady wind speed [m/s]")
    parser.add_argument(
        "--wind-dir",
        type=float,
        default=0.0,
        help="direction the wind blows toward, math heading [deg]",
    )
    parser.add_argument("--gust", type=float, default=0.0, help="gust sigma [m/s]")
    parser.add_argument(
        "--position-noise",
        type=float,
        default=0.0,
        help="sigma of the position the controller sees [m]",
    )
    parser.add_argument(
        "--velocity-noise",
        type=float,
        default=0.0,
        help="sigma of the velocity the controller sees [m/s]",
    )
    parser.add_argument("--config", metavar="FILE",
                        help="daemon config to fly with (default: the built-in defaults)")
    parser.add_argument("--workers", type=int, default=0, help="processes (default: all cores)")
    parser.add_argument(
        "--ray",
        nargs="?",
        const="auto",
        metavar="ADDRESS",
        help="fly on an existing Ray cluster (its address, host:port or ray://host:port; "
        "default: auto, the one this machine belongs to); needs the ray extra",
    )
    parser.add_argument("--json", metavar="FILE", help="write the summary and flights as JSON")
    parser.add_argument("--plot", metavar="PNG", help="write histograms and the worst flights")
    parser.add_argument("--worst", metavar="DIR", help="write the worst maps as mission files")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _error(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr)
    return 2


def options_from_args(args: argparse.Namespace, dim: int, config=None) -> CampaignOptions:
    from genex_companion.core.scenarios import MapSpec

    spec = MapSpec(
        dim=dim,
        leg_m=tuple(args.leg),
        obstacles=tuple(args.obstacles),
        radius_m=tuple(args.radius),
        lateral_m=args.lateral,
        start_spread_deg=args.start_spread,
        dest_spread_deg=args.dest_spread,
        speed_m_s=args.speed,
    )
    return CampaignOptions(
        spec=spec,
        model=args.model,
        wind_m_s=args.wind,
        wind_dir_deg=args.wind_dir,
        gust_m_s=args.gust,
        position_noise_m=args.position_noise,
        velocity_noise_m_s=args.velocity_noise,
        altitude_m=START_ALTITUDE_M,
        config=config,
        setpoint_mode=args.setpoint_mode,
    )


# 2D maps are flown at this height, 3D maps start there (their destination is 15 m below to
# 25 m above) [m].
START_ALTITUDE_M = 30.0


def mission_mapping(sc, altitude_m: float) -> dict:
    """The scenario as a mission mapping (ENU frame, math headings, values rounded to 1e-6 as
    the file `mission_text` writes them: the flown mission and its replay are the same)."""

    def pt(p: Sequence[float]) -> list[float]:
        return [round(x, 6) for x in p]

    def angles(d: Sequence[float]) -> dict:
        out = {"heading_deg": round(math.degrees(math.atan2(d[1], d[0])), 6)}
        if len(d) == 3:
            out["pitch_deg"] = round(math.degrees(math.asin(max(-1.0, min(1.0, d[2])))), 6)
        return out

    shift = (0.0, 0.0, altitude_m) if sc.dim == 3 else (0.0, 0.0)
    move = lambda p: [a + b for a, b in zip(p, shift, strict=True)]  # noqa: E731
    data: dict = {
        "name": f"campaign-{sc.dim}d-seed-{sc.seed}",
        "frame": "enu",
        "start": {"position_m": pt(move(sc.start_m)), "speed_m_s": sc.speed_m_s,
                  **angles(sc.start_dir)},
        "destination": {"position_m": pt(move(sc.destination_m)), **angles(sc.destination_dir)},
    }
    if sc.dim == 2:
        data["altitude_m"] = altitude_m
    data["obstacles"] = [
        {"center_m": pt(move(o.center_m)), "radius_m": round(o.radius_m, 6)} for o in sc.obstacles
    ]
    return data


def mission_text(sc, altitude_m: float) -> str:
    """The scenario as a mission file, for replaying with `simulate` (`mission_mapping`)."""

    def flow(m: dict) -> str:
        return "{" + ", ".join(f"{k}: {_yaml_value(v)}" for k, v in m.items()) + "}"

    data = mission_mapping(sc, altitude_m)
    lines = [f"name: {data['name']}", "frame: enu", f"start: {flow(data['start'])}",
             f"destination: {flow(data['destination'])}"]  # fmt: skip
    if "altitude_m" in data:
        lines.append(f"altitude_m: {data['altitude_m']!r}")
    if data["obstacles"]:
        lines.append("obstacles:")
        lines += [f"  - {flow(o)}" for o in data["obstacles"]]
    else:
        lines.append("obstacles: []")
    return "\n".join(lines) + "\n"


def _yaml_value(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    return repr(float(v))


# Seconds of hold flown after the daemon stops a flight (a bound tripped): the braking is
# judged for clearance too.
HOLD_JUDGED_S = 5.0
# Seconds the point-mass vehicles hover at the start before the flight, holding position in the
# wind (the autopilot's integrators settle as they would after the take-off).
SETTLE_S = 8.0


def fly_one(task: tuple[CampaignOptions, int]) -> dict:
    """Plan and fly one map; a JSON-ready record (the worker function)."""
    from genex_companion.core.geometry import heading_pitch_rad, segment_distance_m, wrap_angle_rad
    from genex_companion.core.response import Kinematic, Wind, WindParams
    from genex_companion.core.scenarios import draw_scenario
    from genex_companion.mission import parse_mission
    from genex_companion.runtime.config import CompanionConfig
    from genex_companion.runtime.control import FlightController
    from genex_companion.runtime.flightplan import FlightPlanError, prepare_flight
    from genex_companion.runtime.statemachine import Event, State
    from genex_companion.runtime.telemetry import VehicleState

    opts, seed = task
    sc = draw_scenario(opts.spec, seed)
    mission = parse_mission(mission_mapping(sc, opts.altitude_m), f"<campaign seed {seed}>")
    cfg = opts.config if opts.config is not None else CompanionConfig()
    mode = opts.setpoint_mode
    if mode is None and opts.model == "kinematic":
        mode = "accel"  # the paper's vehicle takes an acceleration; it has no position loop
    if mode is not None:
        cfg = dataclasses.replace(
            cfg, tracking=dataclasses.replace(cfg.tracking, setpoint_mode=mode)
        )
    mode = cfg.tracking.setpoint_mode
    rec: dict = {"seed": seed, "dim": sc.dim, "obstacles": len(sc.obstacles), "model": opts.model,
                 "setpoint_mode": mode}  # fmt: skip
    start3 = (
        *mission.start.position_m[:2],
        opts.altitude_m if sc.dim == 2 else mission.start.position_m[2],
    )
    t0 = time.perf_counter()
    try:
        plan = prepare_flight(mission, start3, cfg)
    except FlightPlanError as exc:
        rec.update(
            status="refused",
            reason=str(exc),
            walled=_walled(mission),
            plan_s=time.perf_counter() - t0,
        )
        return rec
    t1 = time.perf_counter()
    rec["plan_s"] = t1 - t0
    rec["waypoints"] = len(plan.waypoints)
    rec["cruise_speed_m_s"] = plan.cruise_speed_m_s
    ctrl = FlightController(mission, plan, cfg)
    rng = np.random.default_rng([seed, sc.dim, 7])
    dim = sc.dim
    tick = 1.0 / cfg.tick.rate_hz
    if opts.model == "kinematic":
        # the paper's vehicle from the handover point at the cruise speed; it takes the
        # acceleration part of whatever setpoint it is sent (the normal part turns it)
        d3 = (*plan.direction, 0.0) if dim == 2 else tuple(plan.direction)
        h = plan.handover_position_m
        p0 = (h[0], h[1], plan.altitude_m) if dim == 2 else tuple(h)
        vehicle = Kinematic(p0, tuple(plan.cruise_speed_m_s * x for x in d3), dim)
        phase = State.GUIDING
        physics_dt = tick
        autopilot = None
        if mode == "reference":
            from genex_companion.commands.campaign_vehicles import KinematicUnderLoops

            vehicle = KinematicUnderLoops(vehicle)
    else:
        from genex_companion.commands.campaign_vehicles import AutopilotVehicle
        from genex_companion.mavlink.autopilot import Autopilot

        # hovering at the planned start (the take-off is the autopilot's own)
        vehicle = AutopilotVehicle(Autopilot(opts.model), plan.start_position_m)
        autopilot = vehicle
        phase = State.ACCELERATING
        physics_dt = vehicle.dt_s
    zero = (0.0, 0.0, 0.0)
    a_w = math.radians(opts.wind_dir_deg)
    wind = Wind(
        WindParams(
            (opts.wind_m_s * math.cos(a_w), opts.wind_m_s * math.sin(a_w), 0.0), opts.gust_m_s
        ),
        rng,
    )
    sub = max(1, round(tick / physics_dt))
    if autopilot is not None:
        # the take-off left the autopilot hovering in this wind: its loops have settled
        from genex_companion.runtime.control import Setpoint

        autopilot.command(Setpoint.pva_enu(plan.start_position_m, zero, zero))
        for _ in range(round(SETTLE_S / physics_dt)):
            autopilot.step(wind.sample(physics_dt))
    length = sum(
        math.dist(a.position_m, b.position_m)
        for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:], strict=True)
    )
    length += math.dist(plan.handover_position_m, plan.waypoints[0].position_m)
    length += math.dist(plan.start_position_m[:dim], plan.handover_position_m)
    t_max = 30.0 + 3.0 * length / plan.cruise_speed_m_s
    dest = plan.waypoints[-1].position_m
    last_wp = len(plan.waypoints) - 1
    t = 0.0
    effort = 0.0
    miss = math.inf
    arrived_v = None
    stop = None
    hold_until = math.inf
    guiding_s = 0.0 if phase is State.GUIDING else None
    path = []
    prev = vehicle.position_m
    sp, sv = opts.position_noise_m, opts.velocity_noise_m_s
    accel = zero
    v1 = vehicle.velocity_m_s
    autopilot_holds = False
    while t < min(t_max, hold_until):
        p, v = vehicle.position_m, v1
        v0 = v  # the true velocity (the controller may see a noisy one)
        path.append(p)
        if stop is None and ctrl.record.waypoint_index >= last_wp:
            miss = min(miss, segment_distance_m(dest, prev[:dim], p[:dim]))
        prev = p
        if sp or sv:
            n = rng.standard_normal(6).tolist()  # floats: numpy scalars are slow in the loop
            p = (p[0] + sp * n[0], p[1] + sp * n[1], p[2] + sp * n[2])
            v = (v[0] + sv * n[3], v[1] + sv * n[4], v[2] + sv * n[5])
        if stop is None:
            res = ctrl.step(phase, t, VehicleState(p, v, t, int(t * 1000)))
            if res.event is Event.AT_SPEED:
                phase = State.GUIDING
                guiding_s = t
            elif res.event is Event.ARRIVED:
                arrived_v = vehicle.velocity_m_s
                break
            elif res.event is not None:
                # the daemon holds (PHASE_LIMIT, TRACKING_LOST, CLEARANCE_BREACH): fly the hold
                stop = f"{res.event.value}: {res.reason}"
                hold_until = t + HOLD_JUDGED_S
            setpoint = res.setpoint
            accel = res.accel_enu_m_s2 if res.accel_enu_m_s2 is not None else zero
        if autopilot is not None:
            if stop is not None:
                if not autopilot_holds:
                    autopilot.hold()  # the daemon asked for the hold mode
                    autopilot_holds = True
            elif setpoint is not None:
                autopilot.command(setpoint)
            for _ in range(sub):
                autopilot.step(wind.sample(physics_dt))
        else:
            if stop is not None:
                break  # the constant-speed vehicle cannot hold
            if isinstance(vehicle, Kinematic):
                vehicle.step(physics_dt, accel)
            else:
                vehicle.command(setpoint)
                vehicle.step(physics_dt)
        v1 = vehicle.velocity_m_s
        if phase is State.GUIDING and stop is None:
            # the manoeuvre flown: the true acceleration, whoever cancels the drag
            dv = (v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2])
            effort += (dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]) / tick
        t += tick
    path.append(vehicle.position_m)
    rec["fly_s"] = time.perf_counter() - t1
    xyz = np.asarray(path)[:, :dim]
    min_clear = _min_clearance(xyz, mission.obstacles, dim)
    rec["min_clearance_m"] = min_clear
    rec["effort_m2_s3"] = effort
    rec["path"] = _decimate(path, dim)
    rec["destination_m"] = list(dest)
    rec["obstacle_list"] = [[*o.center_m, o.radius_m] for o in mission.obstacles]
    if stop is None:
        rec["flight_time_s"] = t - (guiding_s or 0.0)
    if math.isfinite(miss):
        rec["miss_m"] = miss
    if arrived_v is not None:
        h, pch = heading_pitch_rad(arrived_v[:dim])
        fh, fp = heading_pitch_rad(mission.destination.direction)
        rec["heading_error_deg"] = math.degrees(wrap_angle_rad(h - fh))
        rec["pitch_error_deg"] = math.degrees(pch - fp) if dim == 3 else 0.0
        reached = miss <= cfg.control.reach_tolerance_m
        rec["status"] = "flown" if reached else "missed"
    elif stop is not None:
        rec.update(status="held", reason=stop)
    else:
        rec.update(status="missed", reason=f"not arrived within {t_max:.0f} s")
    if min_clear <= 0.0:
        rec["status"] = "unsafe"
    return rec


def _min_clearance(xyz: np.ndarray, obstacles, dim: int) -> float:
    """Least distance of the sampled path to an obstacle surface [m] (negative: inside)."""
    if not obstacles:
        return math.inf
    c = np.array([o.center_m[:dim] for o in obstacles])
    r = np.array([o.radius_m for o in obstacles])
    d = np.linalg.norm(xyz[:, None, :] - c[None, :, :], axis=2) - r[None, :]
    return float(d.min())


def _walled(mission) -> bool:
    """The enclosure check's verdict for a refused map (True: proven walled off)."""
    from genex_companion.core.planner import inputs
    from genex_companion.core.planner.enclosure import enclosure
    from genex_companion.core.planner.obstacle_index import ObstacleIndex

    dim = mission.dim
    centres, radii = inputs.obstacle_arrays(mission.obstacles, dim)
    if not len(radii):
        return False
    wall = enclosure(
        ObstacleIndex(centres, radii),
        np.asarray(mission.start.position_m),
        np.asarray(mission.destination.position_m),
        mission.vehicle.min_gap_m,
    )
    return wall is not None



def _decimate(path: list, dim: int) -> list:
    step = max(1, len(path) // PATH_POINTS)
    kept = path[::step] + ([path[-1]] if len(path) % step != 1 else [])
    return [[round(x, 3) for x in p[:dim]] for p in kept]


class CampaignError(Exception):
    """The campaign cannot run where it was asked to (the message says why, one line)."""


def fly_guarded(task: tuple[CampaignOptions, int]) -> dict:
    """fly_one, with a failure of the code recorded as an `error` flight instead of ending the
    campaign (it is counted and exits 1)."""
    try:
        return fly_one(task)
    except Exception as exc:  # a bug on one map must not lose the other flights
        opts, seed = task
        return {"seed": seed, "dim": opts.spec.dim, "model": opts.model, "status": "error",
                "reason": f"{type(exc).__name__}: {exc}"}  # fmt: skip


# Each worker process holds the campaign's options once (sent at the pool's start, inherited
# with fork); a task is then two integers.
_WORKER_OPTIONS: list[CampaignOptions] = []


def _init_worker(options: list[CampaignOptions]) -> None:
    _WORKER_OPTIONS[:] = options


def _fly_indexed(task: tuple[int, int]) -> dict:
    return fly_guarded((_WORKER_OPTIONS[task[0]], task[1]))


def _fly_batch(options: list[CampaignOptions], batch: list[tuple[int, int]]) -> list[dict]:
    """A Ray task: several flights (fewer round trips to the scheduler)."""
    return [fly_guarded((options[i], seed)) for i, seed in batch]


def _warm_imports() -> None:
    """Import what a flight needs once, before the workers fork (they inherit it)."""
    import genex_companion.commands.campaign_vehicles
    import genex_companion.core.response
    import genex_companion.runtime.control
    import genex_companion.runtime.flightplan  # noqa: F401


def run_campaign(
    tasks: Sequence[tuple[CampaignOptions, int]],
    workers: int,
    progress: bool,
    ray_address: str | None = None,
) -> list[dict]:
    """Fly every task, on `workers` processes (1: here) or on the Ray cluster at
    `ray_address` ("auto": the one this machine belongs to), with a progress bar on stderr.
    Raises CampaignError when Ray is not installed or the cluster cannot be reached."""
    options: list[CampaignOptions] = []
    work: list[tuple[int, int]] = []
    for opts, seed in tasks:
        if opts not in options:
            options.append(opts)
        work.append((options.index(opts), seed))
    out: list[dict] = []
    start = time.perf_counter()
    bar = _Progress(len(tasks), progress)
    if ray_address is not None:
        for rec in _run_on_ray(options, work, ray_address):
            out.append(rec)
            bar.update(len(out), rec)
    elif workers <= 1:
        for i, seed in work:
            out.append(fly_guarded((options[i], seed)))
            bar.update(len(out), out[-1])
    else:
        import multiprocessing

        # The first map is flown here before the workers fork: every lazy import, compiled
        # kernel and cache a flight touches is then loaded once and inherited.
        _warm_imports()
        out.append(fly_guarded((options[work[0][0]], work[0][1])))
        bar.update(len(out), out[-1])
        ctx = multiprocessing.get_context("spawn" if sys.platform == "darwin" else "fork")
        with ctx.Pool(workers, initializer=_init_worker, initargs=(options,)) as pool:
            # one map per task: flights differ by 10x in cost, and a task is two integers
            for rec in pool.imap_unordered(_fly_indexed, work[1:], chunksize=1):
                out.append(rec)
                bar.update(len(out), rec)
    bar.done(time.perf_counter() - start)
    out.sort(key=lambda r: (r["dim"], r["seed"]))
    return out


def _check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A host:port (or ray://host:port) address must accept a TCP connection: ray.init waits
    for an absent cluster without end."""
    if address in ("auto", "local"):
        return
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise CampaignError(f"--ray {address}: expected auto, HOST:PORT or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise CampaignError(f"--ray {address}: no Ray cluster answers there ({exc})") from None


# Flights per Ray task.
RAY_BATCH = 8


def _run_on_ray(options: list[CampaignOptions], work: list[tuple[int, int]], address: str):
    """Yield the records of `work` flown as Ray tasks on the cluster at `address`."""
    try:
        import ray
    except ImportError:
        raise CampaignError(
            "--ray needs Ray: pip install 'genex-companion[ray]'"
        ) from None
    started = False
    if not ray.is_initialized():
        _check_reachable(address)
        try:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        except Exception as exc:  # ConnectionError, a version mismatch, a bad address...
            raise CampaignError(f"--ray {address}: cannot join the cluster: {exc}") from None
        started = True
    try:
        remote = ray.remote(_fly_batch)
        shared = ray.put(options)
        pending = [
            remote.remote(shared, work[k : k + RAY_BATCH]) for k in range(0, len(work), RAY_BATCH)
        ]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            try:
                batch = ray.get(done[0])
            except Exception as exc:  # a worker that cannot import or run the campaign
                first = str(exc).strip().splitlines()
                raise CampaignError(
                    f"--ray {address}: a flight task failed on the cluster (is genex-companion "
                    f"installed on its nodes?): {first[-1] if first else type(exc).__name__}"
                ) from None
            yield from batch
    finally:
        if started:
            ray.shutdown()


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.enabled = enabled and total > 0
        self.bad = 0

    def update(self, n: int, rec: dict) -> None:
        self.bad += rec["status"] != "flown"
        if self.enabled and (n == self.total or n % max(1, self.total // 200) == 0):
            width = 30
            full = width * n // self.total
            sys.stderr.write(
                f"\r[{'#' * full}{'.' * (width - full)}] {n}/{self.total} "
                f"({self.bad} not flown clean)"
            )
            sys.stderr.flush()

    def done(self, seconds: float) -> None:
        if self.enabled:
            sys.stderr.write(f"  {seconds:.1f} s\n")


def summarize(records: Sequence[dict], seconds: float | None = None) -> dict:
    """Counts, distributions and the worst seeds of a campaign."""
    counts = {
        k: sum(r["status"] == k for r in records)
        for k in ("flown", "missed", "held", "refused", "unsafe", "error")
    }
    refused_open = [r for r in records if r["status"] == "refused" and not r.get("walled")]
    counts["refused_open"] = len(refused_open)
    arrived = [r for r in records if "heading_error_deg" in r]
    dist = {}
    for key in (
        "miss_m",
        "heading_error_deg",
        "pitch_error_deg",
        "min_clearance_m",
        "effort_m2_s3",
        "flight_time_s",
        "plan_s",
    ):
        vals = np.array(
            [
                abs(r[key]) if key.endswith("error_deg") else r[key]
                for r in records
                if key in r and math.isfinite(r[key])
            ]
        )
        if len(vals):
            dist[key] = {
                "n": len(vals),
                "min": float(vals.min()),
                "median": float(np.median(vals)),
                "p95": float(np.percentile(vals, 95)),
                "max": float(vals.max()),
            }

    def worst(key: str, largest: bool = True, n: int = 5) -> list[dict]:
        pool = [r for r in records if key in r and math.isfinite(r[key])]
        pool.sort(key=lambda r: abs(r[key]) if largest else r[key], reverse=largest)
        return [{"seed": r["seed"], "dim": r["dim"], key: r[key]} for r in pool[:n]]

    return {
        "maps": len(records),
        "counts": counts,
        "within_0_5_deg": sum(
            max(abs(r["heading_error_deg"]), abs(r["pitch_error_deg"])) <= 0.5 for r in arrived
        ),
        "arrived": len(arrived),
        "distributions": dist,
        "worst": {
            "heading_error_deg": worst("heading_error_deg"),
            "pitch_error_deg": worst("pitch_error_deg"),
            "min_clearance_m": worst("min_clearance_m", largest=False),
            "miss_m": worst("miss_m"),
        },
        "not_flown": [
            {
                "seed": r["seed"],
                "dim": r["dim"],
                "status": r["status"],
                "reason": r.get("reason", "")[:300],
            }
            for r in records
            if r["status"] != "flown"
        ][:50],
        "seconds": seconds,
    }


def _summary_text(s: dict, opts_text: str) -> str:
    c = s["counts"]
    lines = [
        f"campaign {opts_text}",
        f"maps {s['maps']}: flown {c['flown']}, missed {c['missed']}, held {c['held']}, "
        f"unsafe {c['unsafe']}, refused {c['refused']} ({c['refused_open']} on maps the "
        f"enclosure check leaves open)" + (f", errors {c['error']}" if c["error"] else ""),
        f"arrived within 0.5 deg of the heading (and pitch): {s['within_0_5_deg']}/{s['arrived']}",
    ]
    for key, d in s["distributions"].items():
        lines.append(
            f"  {key:18s} median {d['median']:.4g}  p95 {d['p95']:.4g}  "
            f"max {d['max']:.4g}  min {d['min']:.4g}  (n={d['n']})"
        )
    for key, rows in s["worst"].items():
        shown = ", ".join(f"{r['dim']}D seed {r['seed']} ({r[key]:.3g})" for r in rows[:3])
        lines.append(f"  worst {key}: {shown}")
    for r in s["not_flown"][:10]:
        lines.append(f"  {r['status']}: {r['dim']}D seed {r['seed']} {r['reason'][:160]}")
    if s["seconds"]:
        lines.append(f"{s['maps'] / s['seconds']:.1f} flights/s ({s['seconds']:.1f} s)")
    return "\n".join(lines)


def write_worst(records: Sequence[dict], opts_by_dim: dict, directory: str, n: int = 5) -> list:
    """The worst maps (heading, pitch, clearance, and every flight not flown clean) as mission
    files; returns their paths."""
    from genex_companion.core.scenarios import draw_scenario

    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    chosen: dict[tuple[int, int], None] = {}
    for key, largest in (
        ("heading_error_deg", True),
        ("pitch_error_deg", True),
        ("min_clearance_m", False),
    ):
        pool = [r for r in records if key in r]
        pool.sort(key=lambda r: abs(r[key]) if largest else r[key], reverse=largest)
        for r in pool[:n]:
            chosen[(r["dim"], r["seed"])] = None
    for r in records:
        if r["status"] != "flown":
            chosen[(r["dim"], r["seed"])] = None
    paths = []
    for dim, seed in chosen:
        opts = opts_by_dim[dim]
        sc = draw_scenario(opts.spec, seed)
        path = out_dir / f"campaign-{dim}d-seed-{seed}.yaml"
        path.write_text(mission_text(sc, opts.altitude_m), encoding="utf-8")
        paths.append(path)
    return paths


def run(args: argparse.Namespace) -> int:
    if args.maps < 1:
        return _error(f"--maps: expected at least 1, got {args.maps}")
    dims = (2, 3) if args.dim == "both" else (int(args.dim),)
    config = None
    if args.config:
        from genex_companion.runtime.config import ConfigError, load_config

        try:
            config = load_config(args.config)
        except ConfigError as exc:
            return _error(str(exc))
    try:
        opts_by_dim = {d: options_from_args(args, d, config) for d in dims}
    except ValueError as exc:
        return _error(str(exc))
    for name in ("wind", "gust", "position_noise", "velocity_noise"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value >= 0.0):
            return _error(f"--{name.replace('_', '-')}: expected a number >= 0, got {value!r}")
    tasks: list[tuple[CampaignOptions, int]] = []
    per_dim = _split(args.maps, len(dims))
    for d, count in zip(dims, per_dim, strict=True):
        tasks += [(opts_by_dim[d], args.first_seed + k) for k in range(count)]
    workers = args.workers or os.cpu_count() or 1
    t0 = time.perf_counter()
    try:
        records = run_campaign(tasks, workers, not args.no_progress, args.ray)
    except CampaignError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 1
    summary = summarize(records, time.perf_counter() - t0)
    modes = sorted({r["setpoint_mode"] for r in records if "setpoint_mode" in r})
    dim_text = "2D+3D" if args.dim == "both" else f"{args.dim}D"
    opts_text = (
        f"model {args.model}, {'/'.join(modes) or '-'} setpoints, {dim_text}, "
        f"wind {args.wind:g} m/s toward {args.wind_dir:g} deg, gusts {args.gust:g}, "
        f"noise {args.position_noise:g} m / {args.velocity_noise:g} m/s"
    )
    summary["options"] = opts_text
    print(_summary_text(summary, opts_text), flush=True)
    try:
        if args.worst:
            paths = write_worst(records, opts_by_dim, args.worst)
            print(
                f"worst maps: {len(paths)} mission files in {args.worst} "
                f"(replay: genex-companion simulate {paths[0] if paths else 'FILE'})"
            )
        if args.json:
            slim = [
                {k: v for k, v in r.items() if k not in ("path", "obstacle_list")} for r in records
            ]
            Path(args.json).write_text(
                json.dumps({"summary": summary, "flights": slim}, indent=1) + "\n", encoding="utf-8"
            )
        if args.plot:
            plot_campaign(records, summary, args.plot)
    except OSError as exc:
        print(f"{PROG}: cannot write output: {exc}", file=sys.stderr)
        return 1
    c = summary["counts"]
    return 0 if c["unsafe"] == 0 and c["refused_open"] == 0 and c["error"] == 0 else 1


def _split(total: int, parts: int) -> list[int]:
    base = [total // parts] * parts
    for k in range(total - sum(base)):
        base[k] += 1
    return base


def plot_campaign(records: Iterable[dict], summary: dict, path: str) -> None:
    """Histograms of the distributions and the four worst flights (by heading error and by
    clearance), drawn from above."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = list(records)
    keys = [
        ("heading_error_deg", "|heading error| [deg]"),
        ("pitch_error_deg", "|pitch error| [deg]"),
        ("miss_m", "miss [m]"),
        ("min_clearance_m", "min clearance [m]"),
        ("effort_m2_s3", "∫|a|² dt, true acceleration [m²/s³]"),
        ("flight_time_s", "flight time [s]"),
    ]
    fig, axes = plt.subplots(3, 4, figsize=(16, 11))
    flat = axes.ravel()
    for ax, (key, label) in zip(flat[:6], keys, strict=True):
        vals = [
            abs(r[key]) if key.endswith("deg") else r[key]
            for r in records
            if key in r
            and math.isfinite(r[key])
            and not (key == "pitch_error_deg" and r["dim"] == 2)
        ]
        if vals:
            ax.hist(vals, bins=40, color="tab:blue")
        ax.set_xlabel(label)
        ax.set_ylabel("flights")
    c = summary["counts"]
    flat[6].axis("off")
    flat[6].text(
        0.0,
        0.95,
        f"{textwrap.fill(summary['options'], 46)}\nmaps {summary['maps']}: flown {c['flown']}, "
        f"missed {c['missed']}, held {c['held']}\nunsafe {c['unsafe']}, refused {c['refused']} "
        f"({c['refused_open']} open)\nwithin 0.5°: {summary['within_0_5_deg']}/"
        f"{summary['arrived']}",
        va="top",
        fontsize=10,
    )
    flat[7].axis("off")
    flown = [r for r in records if "path" in r]
    bad = sorted((r for r in flown if r["status"] != "flown"), key=lambda r: r["min_clearance_m"])
    by_heading = sorted(flown, key=lambda r: -abs(r.get("heading_error_deg", 0.0)))[:3]
    by_clear = sorted(flown, key=lambda r: r["min_clearance_m"])[:2]
    drawn = list({(r["dim"], r["seed"]): r for r in (*bad, *by_heading, *by_clear)}.values())
    for ax, r in zip(flat[8:], drawn[:4], strict=False):
        for *c_xy, rad in r["obstacle_list"]:
            ax.add_patch(plt.Circle((c_xy[0], c_xy[1]), rad, color="0.6", alpha=0.6))
        xy = np.array(r["path"])
        ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:red", lw=1.2)
        ax.plot(*r["destination_m"][:2], "k*", ms=10)
        ax.set_aspect("equal", adjustable="box")
        he = r.get("heading_error_deg", math.nan)
        ax.set_title(
            f"{r['dim']}D seed {r['seed']}: {r['status']}, heading err {he:.2f}°,\n"
            f"clearance {r['min_clearance_m']:.2f} m",
            fontsize=9,
        )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
