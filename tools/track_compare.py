"""Fly the shipped missions with the per-tick logic against the built-in vehicle, in memory.

Development tool (not in the wheel): compares tracking.setpoint_mode `reference` and `accel` on
the built-in vehicle's flavors without sockets or real time. The vehicle (genex_sitl.Vehicle,
the same code `genex-sitl` runs) is stepped at its physics rate; every message goes through the
real codec both ways; the controller gets the vehicle's LOCAL_POSITION_NED at 50 Hz and runs the
daemon's phase sequence from hover. Judged from the vehicle's ground truth.

    .venv/bin/python -m tools.track_compare [--autopilot px4|ardupilot] [--mode reference|accel]
        [--drag K] [--lag S] [--no-comp] [--mission NAME ...] [--config FILE]

--drag K: linear drag [1/s] (ArduPilot: quadratic drag off); --lag S: thrust response lag [s];
--no-comp: ArduPilot's model does not learn the drag.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from genex_companion.core.arrival import track_arrival
from genex_companion.core.geometry import clearance_m, heading_pitch_rad, wrap_angle_rad
from genex_companion.mavlink.autopilot import Autopilot, set_mode_params
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mission import load_mission
from genex_companion.runtime.config import CompanionConfig, load_config
from genex_companion.runtime.control import FlightController, Setpoint
from genex_companion.runtime.flightplan import prepare_flight
from genex_companion.runtime.statemachine import Event, State
from genex_companion.runtime.telemetry import VehicleState
from genex_sitl.config import VehicleConfig
from genex_sitl.vehicle import Vehicle

MISSIONS = Path(__file__).resolve().parents[1] / "config" / "missions"
NEXT = {
    Event.AIRBORNE: State.ACCELERATING,
    Event.AT_SPEED: State.GUIDING,
    Event.ARRIVED: State.BRAKING,
    Event.AT_REST: State.COMPLETE,
}
STEP_S = 0.005
TICK_S = 0.02


class Link:
    """The companion's codec and the vehicle's, in memory."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self.me = MavCodec(1, 191)
        self.vrx, self.vtx = MavCodec(1, 1), MavCodec(1, 1)
        self.rx = MavCodec(1, 191)
        self.positions: list = []
        vehicle.add_link(0)

    def send(self, msg, t: float) -> None:
        for m in self.vrx.decode(self.me.encode(msg)):
            self._deliver(self.v.handle(m, t, 0))

    def tick(self, t: float) -> None:
        self._deliver(self.v.tick(t))

    def _deliver(self, outs) -> None:
        for o in outs:
            data = o.raw if o.raw is not None else self.vtx.encode(o.msg)
            for m in self.rx.decode(data):
                if m.get_type() == "LOCAL_POSITION_NED":
                    self.positions.append(m)

    def command(self, t: float, cmd: int, *p: float) -> None:
        p = tuple(p) + (0.0,) * (7 - len(p))
        self.send(self.me.command_long_encode(1, 1, cmd, 0, *p), t)

    def setpoint(self, t: float, sp: Setpoint) -> None:
        x = sp.value_ned
        if sp.kind == "accel":
            vals = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *x)
        elif sp.kind == "pva":
            vals = (*x, *sp.velocity_ned, *sp.accel_ned)
        else:
            vals = (0.0, 0.0, 0.0, *x, 0.0, 0.0, 0.0)
        self.send(
            self.me.set_position_target_local_ned_encode(
                int(t * 1000), 1, 1, 1, sp.type_mask, *vals, 0.0, 0.0
            ),
            t,
        )


def vehicle_config(drag: float | None, lag: float | None, comp: bool) -> VehicleConfig:
    """The built-in vehicle's defaults; --drag / --lag change the PX4 model's feed-forward
    response (as genex-sitl --drag/--lag do) and ArduPilot's multirotor model."""
    cfg = VehicleConfig()
    ff = cfg.feedforward
    if drag is not None:
        ff = dataclasses.replace(ff, drag_per_s=drag)
    if lag is not None:
        ff = dataclasses.replace(ff, lag_s=lag)
    cfg = dataclasses.replace(cfg, feedforward=ff)
    mp = cfg.multirotor
    if drag is not None:
        mp = dataclasses.replace(mp, drag_linear_per_s=drag, drag_quadratic_per_m=0.0)
    if lag is not None:
        mp = dataclasses.replace(mp, accel_lag_s=lag)
    if not comp:
        mp = dataclasses.replace(mp, drag_comp_lag_s=1e9)
    return dataclasses.replace(
        cfg,
        multirotor=mp,
        px4=dataclasses.replace(cfg.px4, ekf_ready_s=1.0, attitude_ready_s=0.5),
        ardupilot=dataclasses.replace(cfg.ardupilot, ekf_ready_s=2.0, attitude_ready_s=1.0),
    )


def fly(mission_file: Path, autopilot: Autopilot, cfg: CompanionConfig, vcfg: VehicleConfig,
        t_max_s: float = 300.0) -> dict:  # fmt: skip
    """One flight from the ground; the judged figures (ground truth) and the end state."""
    mission = load_mission(mission_file)
    veh = Vehicle(autopilot, vcfg, now_s=0.0)
    link = Link(veh)
    t = 0.0

    def run(seconds: float, every=None) -> None:
        nonlocal t
        end = t + seconds
        next_tick = t
        while t < end - 1e-9:
            t = round(t + STEP_S, 6)
            if every is not None and t >= next_tick - 1e-9:
                every(t)
                next_tick += TICK_S
            link.tick(t)

    run(3.0)
    link.command(t, 511, 32, 20000.0)  # LOCAL_POSITION_NED at 50 Hz
    plan = prepare_flight(mission, (0.0, 0.0, 0.0), cfg)
    ctrl = FlightController(mission, plan, cfg)
    hover = Setpoint("velocity", (0.0, 0.0, 0.0))
    if autopilot is Autopilot.PX4:
        run(1.5, lambda tt: link.setpoint(tt, hover))
        link.command(t, 176, *set_mode_params(autopilot, "OFFBOARD", armed=False)[:3])
        link.command(t, 400, 1.0)
    else:
        link.command(t, 176, *set_mode_params(autopilot, "GUIDED", armed=False)[:3])
        link.command(t, 400, 1.0)
        link.command(t, 22, 0, 0, 0, 0, 0, 0, plan.takeoff_altitude_m)
    phase = State.TAKING_OFF
    truth: list[tuple] = []
    result = {"phase": None, "reason": ""}
    last_k = [len(link.positions)]

    def every(tt: float) -> None:
        nonlocal phase
        if phase in (State.COMPLETE, State.ABORTED):
            return
        if len(link.positions) == 0:
            return
        m = link.positions[-1]
        st = VehicleState((m.y, m.x, -m.z), (m.vy, m.vx, -m.vz), tt, m.time_boot_ms)
        res = ctrl.step(phase, tt, st)
        px4 = autopilot is Autopilot.PX4
        if res.setpoint is not None and (px4 or phase is not State.TAKING_OFF):
            link.setpoint(tt, res.setpoint)
        if res.event is not None:
            if res.event in NEXT:
                phase = NEXT[res.event]
            else:
                phase = State.ABORTED
                result["reason"] = res.reason
        last_k[0] = len(link.positions)

    t_end = t + t_max_s
    while t < t_end and phase not in (State.COMPLETE, State.ABORTED):
        run(0.02, every)
        b = veh.body
        truth.append((t, phase, (b.east_m, b.north_m, -b.down_m), (b.ve_m_s, b.vn_m_s, -b.vd_m_s),
                      (b.ae_m_s2, b.an_m_s2, -b.ad_m_s2)))  # fmt: skip
    result["phase"] = phase
    return judge(mission, plan, ctrl, truth, result)


def judge(mission, plan, ctrl, truth, result) -> dict:
    dim = plan.dim
    p = np.array([r[2] for r in truth])
    v = np.array([r[3] for r in truth])
    a = np.array([r[4] for r in truth])
    flying = np.array([r[1] in (State.ACCELERATING, State.GUIDING) for r in truth])
    dest = np.asarray(mission.destination.position_m)
    d = np.linalg.norm(p[:, :dim] - dest, axis=1)
    k = int(np.argmin(d))
    h, pch = heading_pitch_rad(v[k, :dim])
    fh, fp = heading_pitch_rad(mission.destination.direction)
    ref = plan.reference
    track = [ref.distance_m(q[:dim]) for q, f in zip(p, flying, strict=True) if f]
    # the arrival as the daemon's completion check judges it: the track over 0.5 s before the
    # pass (ground truth, up to the braking)
    t_s = np.array([r[0] for r in truth])
    upto = int(np.nonzero(flying)[0][-1]) + 10 if flying.any() else len(t_s)
    arr = track_arrival(t_s[:upto], p[:upto, :dim], dest, mission.destination.direction, 0.5)
    t_acc = next((r[0] for r in truth if r[1] is State.ACCELERATING), math.nan)
    t_arr = next((r[0] for r in truth if r[1] is State.BRAKING), math.nan)
    return {
        "end": result["phase"].value,
        "reason": result["reason"],
        "miss_m": float(d[k]),
        "heading_err_deg": math.degrees(wrap_angle_rad(h - fh)),
        "track_heading_err_deg": math.degrees(arr.heading_error_rad),
        "track_pitch_err_deg": math.degrees(arr.pitch_error_rad),
        "pitch_err_deg": math.degrees(pch - fp) if dim == 3 else 0.0,
        "min_clearance_m": min(clearance_m(q[:dim], mission.obstacles) for q in p),
        "max_track_m": max(track) if track else math.nan,
        "rms_track_m": float(np.sqrt(np.mean(np.square(track)))) if track else math.nan,
        "flight_time_s": t_arr - t_acc,
        "cruise_m_s": plan.cruise_speed_m_s,
        "peak_achieved_m_s2": float(np.max(np.linalg.norm(a[flying, :2], axis=1)))
        if flying.any() else math.nan,
        "summary": ctrl.summary_fields(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--autopilot", default="px4", choices=("px4", "ardupilot"))
    ap.add_argument("--mode", default="reference", choices=("reference", "accel"))
    ap.add_argument("--drag", type=float)
    ap.add_argument("--lag", type=float)
    ap.add_argument("--no-comp", action="store_true")
    ap.add_argument("--lead", type=float)
    ap.add_argument("--mission", nargs="*")
    ap.add_argument("--config", help="a daemon config file (default: the built-in defaults)")
    args = ap.parse_args(argv)
    cfg = load_config(args.config) if args.config else CompanionConfig()
    tr = dataclasses.replace(cfg.tracking, setpoint_mode=args.mode)
    if args.lead is not None:
        tr = dataclasses.replace(tr, feedforward_lead_s=args.lead)
    cfg = dataclasses.replace(cfg, tracking=tr)
    vcfg = vehicle_config(args.drag, args.lag, not args.no_comp)
    names = args.mission or sorted(p.name for p in MISSIONS.glob("*.yaml"))
    print("mission               end       miss_m  head°   pitch°  (track's)      clear_m  "
          "track_max/rms  time_s  V      a_ach")
    for name in names:
        r = fly(MISSIONS / name, Autopilot(args.autopilot), cfg, vcfg)
        print(f"{name:21s} {r['end']:9s} {r['miss_m']:6.3f} {r['heading_err_deg']:6.2f} "
              f"{r['pitch_err_deg']:6.2f} ({r['track_heading_err_deg']:6.2f} "
              f"{r['track_pitch_err_deg']:6.2f}) {r['min_clearance_m']:7.3f}  "
              f"{r['max_track_m']:5.3f}/"
              f"{r['rms_track_m']:5.3f}  {r['flight_time_s']:6.1f} {r['cruise_m_s']:5.2f} "
              f"{r['peak_achieved_m_s2']:5.2f} {r['reason'][:80]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
