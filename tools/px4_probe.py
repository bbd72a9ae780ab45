"""Probe a real PX4 SITL (or the built-in vehicle) with what the 1.17 recordings lack.

    python -m tools.px4_probe --instance 5 --out /tmp/probe.tlog      # records both directions
    python -m tools.px4_probe --analyse /tmp/probe.tlog [--drag K]    # real vs built-in replay

Development only (needs a running PX4: /work/realsitl/px4-run.sh N). As companion 1/191 on
udpin:0.0.0.0:14540+N it takes off in OFFBOARD with position setpoints to 10 m, then flies:
1.5 m/s² north for 10 s (the terminal speed 1.5/k gives the drag k), 1.5 m/s² for 2 s (the step
of the recording again), 2 m/s east for 15 s (the PID's slow approach), the daemon's speed-up law
a = min(1.5, 1.0 (V - v)) with V = 5 m/s for 20 s, then stops the stream (offboard loss). The
tlog has the recordings' format, so `--analyse` replays it on the built-in vehicle with
tools.fidelity_px4 and prints the same measures for both.
"""

from __future__ import annotations

import argparse
import math
import struct
import sys
import time
from dataclasses import replace
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2
ACC, VEL, POS = 3135, 3527, 3576

# (name, seconds, kind, values): the probe's setpoint program after the climb
PROGRAM = (
    ("hold", 4.0, VEL, (0.0, 0.0, 0.0)),
    ("accel_10s", 10.0, ACC, (1.5, 0.0, 0.0)),
    ("brake1", 6.0, VEL, (0.0, 0.0, 0.0)),
    ("accel_2s", 2.0, ACC, (1.5, 0.0, 0.0)),
    ("brake2", 6.0, VEL, (0.0, 0.0, 0.0)),
    ("vel_east", 15.0, VEL, (0.0, 2.0, 0.0)),
    ("brake3", 6.0, VEL, (0.0, 0.0, 0.0)),
    ("speed_up", 20.0, "law", (5.0, 0.0, 0.0)),
    ("brake4", 6.0, VEL, (0.0, 0.0, 0.0)),
)


class Recorder:
    def __init__(self, path: Path) -> None:
        self.f = path.open("wb")

    def write(self, raw: bytes) -> None:
        self.f.write(struct.pack(">Q", int(time.time() * 1e6)) + raw)


def run(instance: int, out: Path) -> int:
    from pymavlink import mavutil

    port = 14540 + instance
    conn = mavutil.mavlink_connection(
        f"udpin:0.0.0.0:{port}", source_system=1, source_component=191
    )
    rec = Recorder(out)
    state = {"vx": 0.0, "vy": 0.0, "z": 0.0}
    sysid = 1

    def pump(seconds: float, setpoint=None, rate_hz: float = 50.0) -> None:
        end, nxt = time.monotonic() + seconds, time.monotonic()
        while time.monotonic() < end:
            msg = conn.recv_match(blocking=True, timeout=0.005)
            if msg is not None and msg.get_type() != "BAD_DATA":
                rec.write(bytes(msg.get_msgbuf()))
                if msg.get_type() == "LOCAL_POSITION_NED":
                    state.update(vx=msg.vx, vy=msg.vy, z=msg.z)
            if setpoint is not None and time.monotonic() >= nxt:
                nxt += 1.0 / rate_hz
                send(conn.mav.set_position_target_local_ned_encode(0, sysid, 1, 1, *setpoint()))

    def send(m) -> None:
        conn.mav.send(m)
        rec.write(bytes(m.get_msgbuf()))

    def target(kind, vals):
        def sp():
            if kind == "law":
                a = max(-1.5, min(1.5, 1.0 * (vals[0] - state["vx"])))
                return (ACC, 0, 0, 0, 0, 0, 0, a, 0, 0, 0, 0)
            if kind == ACC:
                return (ACC, 0, 0, 0, 0, 0, 0, *vals, 0, 0)
            if kind == POS:
                return (POS, *vals, 0, 0, 0, 0, 0, 0, 0, 0)
            return (VEL, 0, 0, 0, *vals, 0, 0, 0, 0, 0)

        return sp

    hb = conn.wait_heartbeat(timeout=60)
    if hb is None:
        print(f"px4_probe: no HEARTBEAT on {port}", file=sys.stderr)
        return 1
    rec.write(bytes(hb.get_msgbuf()))
    sysid = conn.target_system
    print(f"PX4 system {sysid} on {port}", file=sys.stderr)
    pump(15.0)  # estimator
    hold = target(VEL, (0.0, 0.0, 0.0))
    pump(1.0, hold)
    send(conn.mav.command_long_encode(sysid, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
    pump(0.5, hold)
    send(conn.mav.command_long_encode(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    pump(14.0, target(POS, (0.0, 0.0, -10.0)))
    for name, seconds, kind, vals in PROGRAM:
        print(f"{name} {seconds} s", file=sys.stderr)
        pump(seconds, target(kind, vals))
    pump(25.0)  # stream stops: offboard loss, descent, landing
    rec.f.close()
    return 0


def analyse(path: Path, drag_per_s: float | None = None) -> int:
    from genex_sitl.tlog import read_tlog
    from tools import fidelity_px4 as fp
    from tools.px4_response import accel_response

    records = read_tlog(path)
    ins = fp.inputs(records)
    segs = fp.segments(ins)
    cfg = fp.replay_config(records)
    if drag_per_s is not None:
        cfg = replace(cfg, feedforward=replace(cfg.feedforward, drag_per_s=drag_per_s))
    for label, events in (("PX4", fp.real_outputs(records)), ("built-in", fp.replay(records, cfg))):
        s = fp.Series(events)
        _, long_b = fp._first(segs, lambda k: k[1] == ACC and k[8] == 1.5)
        v10 = s.at(long_b).vx
        a2, b2 = fp._first(segs, lambda k: k[1] == ACC and k[8] == 1.5, after=long_b + 1.0)
        r = accel_response(
            [(t - a2, x.vx) for t, x in s.window(a2 - 0.5, b2 + 0.5)], 1.5, b2 - a2 + 0.02
        )
        ve, ve_b = fp._first(segs, lambda k: k[1] == VEL and k[7] == 2.0)
        law = [x for k, x0, x1 in segs if k[1] == ACC for x in (x0, x1)]
        law_a, law_b = max(law) - 20.0, max(law)
        vlaw = [x.vx for t, x in s.window(law_a, law_b)]
        delays = fp._failsafe_delays(ins, events)
        print(
            f"{label}: 1.5 m/s² for 10 s: v_end {v10:.2f} m/s (k = 1.5 / v = "
            f"{1.5 / v10 if v10 else math.nan:.2f}); step 2 s: t50 {r.t50_s:.2f} s, peak "
            f"{r.peak_m_s2:.2f} m/s² at {r.peak_t_s:.2f} s, dv {r.dv_m_s:.2f} m/s; 2 m/s east: "
            f"{s.at(ve + 3).vy:.2f} at 3 s, {s.at(ve + 10).vy:.2f} at 10 s, {s.at(ve_b).vy:.2f} "
            f"at 15 s; speed-up law V = 5: max {max(vlaw):.2f} m/s, last {vlaw[-1]:.2f}; "
            f"failsafe delay {delays[-1] if delays else math.nan:.2f} s"
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="px4_probe", description=__doc__)
    p.add_argument("--instance", type=int, default=5)
    p.add_argument("--out", type=Path, default=Path("/tmp/px4-probe.tlog"))
    p.add_argument("--analyse", type=Path)
    p.add_argument("--drag", type=float, help="the built-in vehicle's drag for --analyse")
    a = p.parse_args(argv)
    if a.analyse:
        return analyse(a.analyse, a.drag)
    return run(a.instance, a.out)


if __name__ == "__main__":
    sys.exit(main())
