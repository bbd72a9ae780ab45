"""genex-sitl: the built-in MAVLink vehicle, a PX4 or ArduPilot Copter stand-in.

PX4 flavor: like PX4 SITL instance N (--instance, default 0), sends to UDP 127.0.0.1:14540+N
from local port 14580+N as system id N+1 (a companion listens with udpin:127.0.0.1:14540).
ArduPilot flavor: like ArduPilot SITL, serves TCP 127.0.0.1:5760+10N as system id 1. Runs in
real time until SIGINT/SIGTERM (or --duration). See docs/sitl.md.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
from dataclasses import replace
from pathlib import Path

from genex_companion.mavlink.autopilot import Autopilot
from genex_companion.mavlink.transport import LinkUrlError, parse_url

from .config import MODELS, VehicleConfigError, _num, load_config, load_fence, parse_home
from .flavors import FLAVORS
from .server import LinkSpec, SitlServer, TruthWriter
from .vehicle import Vehicle

DEFAULT_CONFIG = Path("config/vehicle.yaml")


def default_link(autopilot: Autopilot, instance: int) -> LinkSpec:
    """The link the real autopilot's SITL instance opens (ports from POLICIES)."""
    policy = autopilot.policy
    port = policy.sitl_port(instance)
    if policy.sitl_transport == "udp":
        return LinkSpec(f"udpout:127.0.0.1:{port}", policy.sitl_source_port(instance))
    return LinkSpec(f"tcpin:127.0.0.1:{port}", None)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="genex-sitl", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--autopilot",
        choices=("px4", "ardupilot"),
        default="px4",
        help="which autopilot to behave like (default px4)",
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="vehicle model and parameters (default config/vehicle.yaml if present)",
    )
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        metavar="N",
        help="behave like SITL instance N: its default ports and system id (default 0)",
    )
    p.add_argument(
        "--system-id",
        type=int,
        metavar="ID",
        help="MAVLink system id (default: the stock start-up's for the instance)",
    )
    p.add_argument("--home", metavar="LAT,LON,ALT", help="home: degrees, degrees, metres AMSL")
    p.add_argument("--heading", type=float, metavar="DEG", help="initial heading (deg from north)")
    p.add_argument("--model", choices=MODELS, help="dynamics model (overrides the config)")
    p.add_argument("--truth", metavar="FILE", help="write ground truth CSV here")
    p.add_argument(
        "--truth-rate",
        type=float,
        default=50.0,
        metavar="HZ",
        help="ground-truth rows per second (default 50)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="URL",
        help="send to a peer: udpout:HOST:PORT, tcp:HOST:PORT or serial:DEV:BAUD (repeatable)",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="URL",
        help="wait for peers: udpin:HOST:PORT or tcpin:HOST:PORT (repeatable)",
    )
    p.add_argument(
        "--local-port",
        type=int,
        metavar="PORT",
        help="source port of the first udpout link (PX4 default 14580; 0: ephemeral)",
    )
    p.add_argument(
        "--fence",
        metavar="FILE",
        help="preload fence circles (YAML list / {circles: [...]} or a QGC .plan)",
    )
    p.add_argument(
        "--ekf-ready",
        type=float,
        metavar="S",
        help="seconds after boot until the position estimate is ready",
    )
    p.add_argument(
        "--signing-key", metavar="HEX", help="MAVLink 2 signing key, 64 hex digits (off by default)"
    )
    p.add_argument(
        "--drag",
        type=float,
        metavar="PER_S",
        help="linear drag, m/s² per m/s (PX4 like SIH_KDV, default 1.2 as fitted; ArduPilot: "
        "its model's linear term); 0: no drag",
    )
    p.add_argument(
        "--lag",
        type=float,
        metavar="S",
        help="first-order lag of the thrust response (PX4 default 0.08 s as fitted)",
    )
    p.add_argument("--seed", type=int, help="seed of the sensor noise")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a parameter (repeatable), e.g. COM_OF_LOSS_T=0.5",
    )
    p.add_argument("--duration", type=float, metavar="S", help="exit after this many seconds")
    p.add_argument("--quiet", action="store_true", help="no status lines on stderr")
    return p


def _links(args: argparse.Namespace, autopilot: Autopilot) -> list[LinkSpec]:
    urls = [*args.connect, *args.listen]
    for url in args.connect:
        if parse_url(url).kind not in ("udpout", "tcp", "serial"):
            raise LinkUrlError(f"--connect {url!r}: expected udpout:, tcp: or serial:")
    for url in args.listen:
        if parse_url(url).kind not in ("udpin", "tcpin"):
            raise LinkUrlError(f"--listen {url!r}: expected udpin: or tcpin:")
    default = default_link(autopilot, args.instance)
    if not urls:
        urls = [default.url]
    specs = []
    first_udpout = True
    for url in urls:
        local = None
        if parse_url(url).kind == "udpout" and first_udpout:
            first_udpout = False
            if args.local_port is not None:
                local = args.local_port or None
            elif url == default.url:
                local = default.local_port
        specs.append(LinkSpec(url, local))
    return specs


def _system_id(args: argparse.Namespace, autopilot: Autopilot) -> int:
    if args.system_id is not None:
        if not 1 <= args.system_id <= 250:
            raise VehicleConfigError("--system-id: expected 1..250")
        return args.system_id
    return autopilot.policy.sitl_system_id(args.instance)


def _config(args: argparse.Namespace, autopilot: Autopilot):
    path = args.config
    if path is None and DEFAULT_CONFIG.exists():
        path = DEFAULT_CONFIG
    cfg = load_config(path)
    if args.home:
        cfg = replace(cfg, home=parse_home(args.home))
    if args.heading is not None:
        cfg = replace(cfg, heading_deg=_num("--heading", args.heading))
    if args.model:
        cfg = replace(cfg, model=args.model)
    if args.fence:
        cfg = replace(cfg, fence=load_fence(args.fence))
    if args.seed is not None:
        cfg = replace(cfg, noise=replace(cfg.noise, seed=args.seed))
    for flag, value in (("--drag", args.drag), ("--lag", args.lag)):
        if value is not None:
            _num(flag, value, lo=0, hi=100)
    px4 = FLAVORS[autopilot].feedforward_dynamics
    if args.drag is not None:
        cfg = replace(
            cfg,
            feedforward=replace(cfg.feedforward, drag_per_s=args.drag) if px4 else cfg.feedforward,
            multirotor=cfg.multirotor
            if px4
            else replace(cfg.multirotor, drag_linear_per_s=args.drag),
        )
    if args.lag is not None:
        cfg = replace(
            cfg,
            feedforward=replace(cfg.feedforward, lag_s=args.lag) if px4 else cfg.feedforward,
            multirotor=cfg.multirotor if px4 else replace(cfg.multirotor, accel_lag_s=args.lag),
        )
    fcfg = cfg.flavor(autopilot)
    if args.ekf_ready is not None:
        if not 0 <= args.ekf_ready <= 600:
            raise VehicleConfigError("--ekf-ready: expected seconds in [0, 600]")
        fcfg = replace(
            fcfg,
            ekf_ready_s=args.ekf_ready,
            attitude_ready_s=min(fcfg.attitude_ready_s, args.ekf_ready),
        )
    params = dict(fcfg.params)
    specs = {s.name: s for s in FLAVORS[autopilot].params}
    for item in args.param:
        name, _, value = item.partition("=")
        if name not in specs:
            raise VehicleConfigError(
                f"--param {item!r}: unknown {autopilot.value} parameter; known: {sorted(specs)}"
            )
        try:
            number = float(value)
        except ValueError:
            raise VehicleConfigError(f"--param {item!r}: expected NAME=NUMBER") from None
        # Checked like the config file's params: a NaN COM_OF_LOSS_T would disable the failsafe.
        spec = specs[name]
        params[name] = _num(f"--param {name}", number, lo=spec.min_value, hi=spec.max_value)
    fcfg = replace(fcfg, params=params)
    return replace(cfg, **{autopilot.value: fcfg})


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    autopilot = Autopilot(args.autopilot)
    try:
        if not 0 <= args.instance <= 99:
            raise VehicleConfigError("--instance: expected 0..99")
        cfg = _config(args, autopilot)
        links = _links(args, autopilot)
        system_id = _system_id(args, autopilot)
        key = None
        if args.signing_key is not None:
            try:
                key = bytes.fromhex(args.signing_key)
            except ValueError:
                key = b""
            if len(key) != 32:
                raise VehicleConfigError("--signing-key: expected 64 hex digits (32 bytes)")
        if not args.truth_rate > 0:
            raise VehicleConfigError("--truth-rate: expected a positive number")
    except (VehicleConfigError, LinkUrlError) as exc:
        print(f"genex-sitl: {exc}", file=sys.stderr)
        return 2
    truth = None
    try:
        if args.truth:
            truth = TruthWriter(args.truth, args.truth_rate)
    except OSError as exc:
        print(f"genex-sitl: --truth {args.truth}: {exc.strerror}", file=sys.stderr)
        return 2

    def make_vehicle(now_s: float, unix_offset_s: float) -> Vehicle:
        return Vehicle(
            autopilot, cfg, now_s=now_s, unix_time_offset_s=unix_offset_s, system_id=system_id
        )

    server = SitlServer(
        make_vehicle, links, truth=truth, signing_key=key, log=None if args.quiet else sys.stderr
    )

    async def go() -> None:
        await server.start()
        if not args.quiet:
            h = cfg.home
            print(
                f"genex-sitl: {autopilot.value} vehicle, model {cfg.model}, system id "
                f"{system_id}, home "
                f"{h.lat_deg:.7f},{h.lon_deg:.7f},{h.alt_m:.1f}"
                f"{', signing on' if key else ''}",
                file=sys.stderr,
                flush=True,
            )
        await server.run(args.duration)

    try:
        asyncio.run(go())
    except OSError as exc:
        print(f"genex-sitl: cannot open link: {exc}", file=sys.stderr)
        if truth is not None:
            truth.close()
        return 1
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
