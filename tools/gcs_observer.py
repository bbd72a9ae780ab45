"""A second MAVLink client (a GCS, 255/190) that records a tlog and can switch the mode.

Development tool for the real-SITL fault runs (docs/real-autopilots.md): it watches the vehicle
on its own link while the daemon flies, asks for LOCAL_POSITION_NED at 10 Hz, and optionally
sends DO_SET_MODE when the vehicle is at least --after-m metres from where it was first heard
(mid-flight), or just records (for a `kill -9` of the daemon).

    .venv/bin/python -m tools.gcs_observer URL OUT.tlog --seconds S [--autopilot px4|ardupilot]
        [--mode NAME --after-m M] [--system-id N]

URL: pymavlink style, e.g. udpout:127.0.0.1:18570 (PX4 instance 0's GCS link) or
tcp:127.0.0.1:5762 (ArduCopter SERIAL1).
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import time

from pymavlink import mavutil

from genex_companion.mavlink.autopilot import Autopilot, set_mode_params


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("url")
    ap.add_argument("out")
    ap.add_argument("--seconds", type=float, required=True)
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--mode")
    ap.add_argument("--after-m", type=float, default=10.0)
    ap.add_argument("--system-id", type=int, default=1)
    args = ap.parse_args(argv)
    conn = mavutil.mavlink_connection(args.url, source_system=255, source_component=190,
                                      dialect="common")  # fmt: skip
    autopilot = Autopilot.PX4 if args.autopilot == "px4" else Autopilot.ARDUPILOT
    fill = math.nan if autopilot is Autopilot.PX4 else 0.0
    out = open(args.out, "wb")  # noqa: SIM115 - closed below
    start = time.monotonic()
    first = None
    switched = False
    next_hb = 0.0
    asked = False
    while time.monotonic() - start < args.seconds:
        now = time.monotonic()
        if now >= next_hb:
            conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # GCS, MAV_AUTOPILOT_INVALID
            next_hb = now + 1.0
        msg = conn.recv_match(blocking=True, timeout=0.1)
        if msg is None:
            continue
        out.write(struct.pack(">Q", int(time.time() * 1e6)) + msg.get_msgbuf())
        if msg.get_srcSystem() != args.system_id:
            continue
        if not asked and msg.get_type() == "HEARTBEAT":
            conn.mav.command_long_send(args.system_id, 1, 511, 0, 32, 100000, *(fill,) * 5)
            asked = True
        if msg.get_type() == "LOCAL_POSITION_NED":
            if first is None:
                first = (msg.x, msg.y)
            far = math.dist(first, (msg.x, msg.y))
            if args.mode and not switched and far >= args.after_m:
                p = set_mode_params(autopilot, args.mode, armed=True)
                conn.mav.command_long_send(args.system_id, 1, 176, 0, *p[:3], *(fill,) * 4)
                print(f"{time.time():.3f} DO_SET_MODE {args.mode} at {far:.1f} m", flush=True)
                switched = True
        if msg.get_type() == "COMMAND_ACK" and msg.command == 176:
            print(f"{time.time():.3f} ACK {msg.result}", flush=True)
    out.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
