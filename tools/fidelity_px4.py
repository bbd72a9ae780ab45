"""Replay the companion and GCS side of the PX4 1.17 SIH recordings against the built-in vehicle.

    python -m tools.fidelity_px4 [N ...]     # the fact table of recordings N (default 1 2 3)

The recordings (tests/data/px4-1.17-sih-offboard-N.tlog, trimmed by tools/trim_tlog.py from
shared/reference/traces/) carry one socket with three identities: PX4 (1/1), a companion (1/191)
and a GCS (255/190). Everything the companion and the GCS sent is fed, at its recorded time, to
an in-memory PX4 `Vehicle` (injected clock); the same measuring functions then run on what the
real PX4 sent and on what the built-in vehicle sent, fact by fact. tests/sitl/test_fidelity.py
asserts every fact within its tolerance; docs/sitl-fidelity.md is the table with notes.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from genex_companion.mavlink.autopilot import POLICIES, Autopilot
from genex_sitl.config import VehicleConfig
from genex_sitl.tlog import Record, read_tlog
from genex_sitl.vehicle import Vehicle
from tools.px4_response import accel_response

DATA = Path(__file__).resolve().parents[1] / "tests/data"
INPUT_IDS = frozenset({(1, 191), (255, 190)})  # the companion and the GCS of the recordings
STEP_S = 0.005
OFFBOARD = POLICIES[Autopilot.PX4].custom_mode("OFFBOARD")
POSCTL = POLICIES[Autopilot.PX4].custom_mode("POSCTL")


def tlog_path(n: int) -> Path:
    return DATA / f"px4-1.17-sih-offboard-{n}.tlog"


@dataclass(frozen=True)
class Event:
    t_s: float  # seconds from the start of the recording
    msg: object


def _ids(msg) -> tuple[int, int]:
    return msg.get_srcSystem(), msg.get_srcComponent()


def inputs(records: list[Record]) -> list[Event]:
    t0 = records[0].t_s
    return [Event(r.t_s - t0, r.msg) for r in records if _ids(r.msg) in INPUT_IDS]


def px4_ids(records: list[Record]) -> tuple[int, int]:
    """PX4's (system, component): the sender of the first PX4 HEARTBEAT (1/1 in the recordings,
    N+1/1 for a stock instance N)."""
    return next(
        _ids(r.msg)
        for r in records
        if r.msg.get_type() == "HEARTBEAT" and r.msg.autopilot == 12 and _ids(r.msg)[1] == 1
    )


def real_outputs(records: list[Record]) -> list[Event]:
    t0, ids = records[0].t_s, px4_ids(records)
    return [Event(r.t_s - t0, r.msg) for r in records if _ids(r.msg) == ids]


def replay_config(records: list[Record]) -> VehicleConfig:
    """Defaults, with the recording's home and heading (the PX4 was booted with the probe)."""
    cfg = VehicleConfig()
    home = next((r.msg for r in records if r.msg.get_type() == "HOME_POSITION"), None)
    att = next(r.msg for r in records if r.msg.get_type() == "ATTITUDE")
    if home is not None:
        cfg = replace(
            cfg,
            home=replace(
                cfg.home,
                lat_deg=home.latitude / 1e7,
                lon_deg=home.longitude / 1e7,
                alt_m=home.altitude / 1000.0,
            ),
        )
    return replace(cfg, heading_deg=math.degrees(att.yaw))


def replay(records: list[Record], cfg: VehicleConfig | None = None) -> list[Event]:
    """Feed the recording's inputs to a built-in PX4 vehicle booted at the recording's start."""
    sysid = px4_ids(records)[0]
    vehicle = Vehicle(Autopilot.PX4, cfg or replay_config(records), now_s=0.0, system_id=sysid)
    vehicle.add_link(0)
    out: list[Event] = []
    # The HEARTBEATs go out at the recorded PX4's times: its 1 Hz phase (PX4's lockstep clock
    # runs at 0.98 of wall time) decides which short states a HEARTBEAT catches, not the model.
    beats = [e.t_s for e in real_outputs(records) if e.msg.get_type() == "HEARTBEAT"]
    vehicle.next_heartbeat_s = beats[0]

    def collect(outs, now) -> None:
        for o in outs:
            if o.msg is None:
                continue
            out.append(Event(now, o.msg))
            if o.msg.get_type() == "HEARTBEAT":
                vehicle.next_heartbeat_s = next((b for b in beats if b > now + 0.05), now + 1.0)

    now = 0.0
    ins = inputs(records)
    for e in ins:
        while now + STEP_S < e.t_s:
            now += STEP_S
            collect(vehicle.tick(now), now)
        collect(vehicle.tick(e.t_s), e.t_s)  # what is due before the message (a HEARTBEAT)
        collect(vehicle.handle(e.msg, e.t_s, 0), e.t_s)
    end = records[-1].t_s - records[0].t_s + STEP_S  # up to and with the last record
    while now + STEP_S < end:
        now += STEP_S
        collect(vehicle.tick(now), now)
    return out


# --------------------------------------------------------------------------- measurements
def _of(events: list[Event], kind: str) -> list[Event]:
    return [e for e in events if e.msg.get_type() == kind]


def texts(events: list[Event]) -> list[tuple[float, str]]:
    """STATUSTEXTs with MAVLink 2 chunks joined (PX4's own "[logger]" lines left out)."""
    out: list[tuple[float, str]] = []
    open_chunks: dict[int, int] = {}
    for e in _of(events, "STATUSTEXT"):
        m = e.msg
        if m.id and m.id in open_chunks and m.chunk_seq > 0:
            i = open_chunks[m.id]
            out[i] = (out[i][0], out[i][1] + m.text)
            continue
        if m.id:
            open_chunks[m.id] = len(out)
        out.append((e.t_s, m.text))
    return [(t, x.strip()) for t, x in out if not x.startswith("[logger]")]


def text_sequence(events: list[Event]) -> list[str]:
    """Distinct STATUSTEXTs in order, repeats collapsed (one per message is PX4's habit)."""
    seq: list[str] = []
    for _, x in texts(events):
        if not seq or seq[-1] != x:
            seq.append(x)
    return seq


def heartbeat_sequence(events: list[Event]) -> list[tuple[int, int, int]]:
    seq: list[tuple[int, int, int]] = []
    for e in _of(events, "HEARTBEAT"):
        k = (e.msg.custom_mode, e.msg.base_mode, e.msg.system_status)
        if not seq or seq[-1] != k:
            seq.append(k)
    return seq


def acks(ins: list[Event], events: list[Event]) -> list[tuple]:
    """(command, results) per COMMAND_LONG, in order; () when it got no ACK. Each ACK belongs to
    the latest command before it with the same command id from the ACK's target (PX4 answers
    in a few ms; DO_SET_MODE twice)."""
    cmds = [c for c in ins if c.msg.get_type() == "COMMAND_LONG"]
    got: list[list[int]] = [[] for _ in cmds]
    for a in _of(events, "COMMAND_ACK"):
        to = (a.msg.target_system, a.msg.target_component)
        match = [
            i
            for i, c in enumerate(cmds)
            if c.msg.command == a.msg.command and _ids(c.msg) == to and c.t_s <= a.t_s
        ]
        if match and a.t_s - cmds[match[-1]].t_s <= 0.5:
            got[match[-1]].append(a.msg.result)
    return [(c.msg.command, tuple(r)) for c, r in zip(cmds, got, strict=True)]


class Series:
    def __init__(self, events: list[Event]) -> None:
        self.lpn = [(e.t_s, e.msg) for e in _of(events, "LOCAL_POSITION_NED")]
        self.att = [(e.t_s, e.msg) for e in _of(events, "ATTITUDE")]
        self.events = events

    def at(self, t_s: float):
        for t, m in self.lpn:
            if t >= t_s:
                return m
        return self.lpn[-1][1]

    def window(self, a: float, b: float) -> list:
        return [(t, m) for t, m in self.lpn if a <= t <= b]


def segments(ins: list[Event]) -> list[tuple[tuple, float, float]]:
    """Setpoint segments (key, first, last): same frame, mask, target and values."""
    segs: list[list] = []
    for e in ins:
        m = e.msg
        if m.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
            continue
        key = (
            m.coordinate_frame,
            m.type_mask,
            m.target_system,
            *(round(v, 1) for v in (m.x, m.y, m.z)),
            *(round(v, 2) for v in (m.vx, m.vy, m.afx, m.afy)),
        )
        if segs and segs[-1][0] == key and e.t_s - segs[-1][2] < 0.6:
            segs[-1][2] = e.t_s
        else:
            segs.append([key, e.t_s, e.t_s])
    return [(k, a, b) for k, a, b in segs]


def _first(segs, pred: Callable[[tuple], bool], after: float = 0.0) -> tuple[float, float]:
    return next((a, b) for k, a, b in segs if a >= after and pred(k))


def _rate(events: list[Event], kind: str, a: float, b: float) -> float:
    return sum(1 for e in events if e.msg.get_type() == kind and a <= e.t_s < b) / (b - a)


def _failsafe_delays(ins: list[Event], events: list[Event]) -> list[float]:
    """Seconds from the last setpoint (to us) before each "Failsafe activated"."""
    # the vehicle's id: what most setpoints are addressed to (a few go to a stranger, 7)
    targets = [e.msg.target_system for e in ins if e.msg.get_type() == "COMMAND_LONG"]
    sysids = {max(set(targets), key=targets.count)} if targets else {1}
    sps = [
        e.t_s
        for e in ins
        if e.msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        and e.msg.target_system in (0, *sysids)
        and not e.msg.type_mask & (1 << 9)
        and e.msg.coordinate_frame in (1, 8)
    ]
    out = []
    for t, x in texts(events):
        if x == "Failsafe activated":
            last = max((s for s in sps if s < t), default=math.nan)
            out.append(t - last)
    return out


def measure_1(ins: list[Event], events: list[Event]) -> dict[str, float]:
    """Recording 1: streams, intervals, acceleration response, type_mask variants, loss."""
    s, segs, m = Series(events), segments(ins), {}
    for kind in (
        "LOCAL_POSITION_NED",
        "ODOMETRY",
        "ATTITUDE",
        "GLOBAL_POSITION_INT",
        "SYS_STATUS",
        "EXTENDED_SYS_STATE",
        "POSITION_TARGET_LOCAL_NED",
        "HEARTBEAT",
    ):
        m[f"default_rate_{kind}_hz"] = _rate(events, kind, 3.5, 8.5)  # all streams running
    # SET_MESSAGE_INTERVAL at 41.6 s: LPN 50 Hz, then 200 Hz (5000 µs), then 50 Hz again.
    t_int = next(e.t_s for e in ins if e.msg.get_type() == "COMMAND_LONG" and e.msg.command == 511)
    m["interval_lpn_5000us_hz"] = _rate(events, "LOCAL_POSITION_NED", t_int + 0.5, t_int + 2.9)
    m["interval_attitude_250000us_hz"] = _rate(events, "ATTITUDE", t_int + 0.5, t_int + 2.9)
    m["interval_lpn_20000us_hz"] = _rate(events, "LOCAL_POSITION_NED", t_int + 3.5, t_int + 7.5)
    av = _of(events, "AUTOPILOT_VERSION")
    m["autopilot_version_sw"] = av[0].msg.flight_sw_version if av else math.nan
    m["autopilot_version_capabilities"] = av[0].msg.capabilities if av else math.nan
    # Acceleration steps (from a position hold at 10 m).
    for name, afx, sat in (("accel_1p5", 1.5, False), ("accel_20", 20.0, True)):
        a, b = _first(segs, lambda k, afx=afx: k[:2] == (1, 3135) and k[8] == afx)
        b += 0.02
        samples = [(t - a, x.vx) for t, x in s.window(a - 0.5, b + 0.5)]
        r = accel_response(samples, afx, b - a, saturated=sat)
        m[f"{name}_t50_s"], m[f"{name}_peak_m_s2"] = r.t50_s, r.peak_m_s2
        m[f"{name}_peak_t_s"], m[f"{name}_dv_m_s"] = r.peak_t_s, r.dv_m_s
        if sat:
            pitch = [p.pitch for t, p in s.att if a <= t <= b + 0.2]
            m["accel_20_max_tilt_deg"] = -math.degrees(min(pitch))
            m["accel_20_climb_m"] = -s.at(b).z + s.at(a).z
            # release: velocity-zero setpoints follow; time until the smoothed accel is below
            # half of its value at the release
            after = [(t - b, x.vx) for t, x in s.window(b - 0.3, b + 1.0)]
            rel = accel_response([(t, -v) for t, v in after], 1.0, 0.8)
            m["accel_20_release_50pct_s"] = rel.t50_s
    # Position-only 3576, +5 m north from a hold (the segment at 114.5 s).
    a, b = _first(segs, lambda k: k[1] == 3576 and k[3] == 10.7 and k[4] == 1.7)
    m["pos_only_5m_dx_3s_m"] = s.at(b).x - s.at(a).x
    # Velocity-only 3527, 2 m/s east for 3 s.
    a, b = _first(segs, lambda k: k[1] == 3527 and k[7] == 2.0)
    m["vel_only_2ms_v_end_m_s"] = s.at(b).vy
    m["vel_only_2ms_v_1s_m_s"] = s.at(a + 1.0).vy
    # Mask 0: pos here + vel 0 holds; pos here + vel 2 m/s north.
    a, b = _first(segs, lambda k: k[1] == 0 and k[6] == 0.0)
    m["mask0_hold_drift_m"] = max(
        math.hypot(x.x - s.at(a).x, x.y - s.at(a).y) for _, x in s.window(a, b)
    )
    a, b = _first(segs, lambda k: k[1] == 0 and k[6] == 2.0)
    m["mask0_vel_dx_m"] = s.at(b).x - s.at(a).x
    m["mask0_vel_v_end_m_s"] = s.at(b).vx
    # Partial accel group 3391: velocity-zero hold.
    a, b = _first(segs, lambda k: k[1] == 3391)
    m["partial_3391_dvx_m_s"] = s.at(b).vx - s.at(a).vx
    # BODY_NED accel 1.5 forward: direction of the velocity gained relative to the heading.
    a, b = _first(segs, lambda k: k[0] == 8)
    dvn, dve = s.at(b).vx - s.at(a).vx, s.at(b).vy - s.at(a).vy
    yaw = next(p.yaw for t, p in s.att if t >= a)
    m["body_ned_dir_minus_heading_deg"] = (
        math.degrees(math.atan2(dve, dvn) - yaw) + 180.0
    ) % 360.0 - 180.0
    # GCS switches to AUTO.LOITER while 2 m/s north setpoints stream (163.05 s).
    a, b = _first(segs, lambda k: k[1] == 3527 and k[6] == 2.0 and k[2] == 1, after=160.0)
    m["gcs_loiter_dx_m"] = s.at(b).x - s.at(a).x
    # Offboard loss: delays, descent, landing.
    delays = _failsafe_delays(ins, events)
    m["failsafe_delay_last_s"] = delays[-1] if delays else math.nan
    t_fs = [t for t, x in texts(events) if x == "Failsafe activated"][-1]
    pts = [(t, -x.z) for t, x in s.window(t_fs + 2.0, t_fs + 12.0)]
    m["loss_descent_m_s"] = -(pts[-1][1] - pts[0][1]) / (pts[-1][0] - pts[0][0])
    t_land = next((t for t, x in texts(events) if x == "Landing detected" and t > t_fs), math.nan)
    m["loss_landing_after_last_setpoint_s"] = t_land - (t_fs - m["failsafe_delay_last_s"])
    return m


def measure_2(ins: list[Event], events: list[Event]) -> dict[str, float]:
    """Recording 2: the loss failsafe delay and the pre-flight auto-disarm."""
    m: dict[str, float] = {}
    delays = _failsafe_delays(ins, events)
    m["failsafe_delay_first_s"] = delays[0] if delays else math.nan
    t_arm = next(t for t, x in texts(events) if x == "Armed by external command")
    t_dis = next(
        (t for t, x in texts(events) if x == "Disarmed by auto preflight disarming"), math.nan
    )
    m["preflight_disarm_after_arming_s"] = t_dis - t_arm
    return m


def measure_3(ins: list[Event], events: list[Event]) -> dict[str, float]:
    """Recording 3: failsafe delays after OFFBOARD entered with an old setpoint."""
    return {f"failsafe_delay_{i}_s": d for i, d in enumerate(_failsafe_delays(ins, events))}


def _drop_lost_texts(ours: list[Event]) -> list[str]:
    """Our STATUSTEXT sequence without the texts PX4 loses: a "Failsafe activated" sent while
    "coordinate frame N unsupported" goes out at 20 per second in two chunks each (recording 1,
    153.9 s: the HEARTBEAT shows the failsafe but no text came; PX4's STATUSTEXT queue
    overflows). The built-in vehicle sends it; the comparison leaves it out."""
    timed = texts(ours)
    frame = [t for t, x in timed if "coordinate frame" in x]
    seq: list[str] = []
    for t, x in timed:
        flooded = any(0 < t - f < 0.3 for f in frame) and any(0 < f - t < 0.3 for f in frame)
        if x == "Failsafe activated" and flooded:
            continue
        if not seq or seq[-1] != x:
            seq.append(x)
    return seq


def _abs(tol: float) -> tuple[str, Callable[[float, float], bool]]:
    return f"± {tol:g}", lambda a, b: abs(a - b) <= tol


def _rel(frac: float) -> tuple[str, Callable[[float, float], bool]]:
    return f"± {frac:.0%}", lambda a, b: abs(a - b) <= frac * abs(a)


def _exact() -> tuple[str, Callable[[float, float], bool]]:
    return "identical", lambda a, b: a == b


TOLERANCES: dict[int, dict[str, tuple[str, Callable[[float, float], bool]]]] = {
    1: {
        "default_rate_LOCAL_POSITION_NED_hz": _rel(0.05),
        "default_rate_ODOMETRY_hz": _rel(0.05),
        "default_rate_ATTITUDE_hz": _rel(0.05),
        "default_rate_GLOBAL_POSITION_INT_hz": _rel(0.05),
        "default_rate_SYS_STATUS_hz": _rel(0.05),
        "default_rate_EXTENDED_SYS_STATE_hz": _rel(0.05),
        "default_rate_POSITION_TARGET_LOCAL_NED_hz": _rel(0.05),
        "default_rate_HEARTBEAT_hz": _abs(0.13),
        "interval_lpn_5000us_hz": _rel(0.1),
        "interval_attitude_250000us_hz": _abs(0.5),
        "interval_lpn_20000us_hz": _rel(0.05),
        "autopilot_version_sw": _exact(),
        "autopilot_version_capabilities": _exact(),
        "accel_1p5_t50_s": _abs(0.06),
        "accel_1p5_peak_m_s2": _abs(0.1),
        "accel_1p5_peak_t_s": _abs(0.1),
        "accel_1p5_dv_m_s": _abs(0.06),
        "accel_20_t50_s": _abs(0.06),
        "accel_20_peak_m_s2": _abs(0.4),
        "accel_20_peak_t_s": _abs(0.1),
        "accel_20_dv_m_s": _abs(0.3),
        "accel_20_max_tilt_deg": _abs(1.5),
        "accel_20_climb_m": _abs(0.1),
        "accel_20_release_50pct_s": _abs(0.1),
        "pos_only_5m_dx_3s_m": _abs(0.35),
        "vel_only_2ms_v_end_m_s": _abs(0.15),
        "vel_only_2ms_v_1s_m_s": _abs(0.2),
        "mask0_hold_drift_m": _abs(0.35),
        "mask0_vel_dx_m": _abs(0.35),
        "mask0_vel_v_end_m_s": _abs(0.2),
        "partial_3391_dvx_m_s": _abs(0.15),
        "body_ned_dir_minus_heading_deg": _abs(10.0),
        "gcs_loiter_dx_m": _abs(0.3),
        "failsafe_delay_last_s": _abs(0.05),
        "loss_descent_m_s": _abs(0.2),
        "loss_landing_after_last_setpoint_s": _abs(3.0),
    },
    2: {
        "failsafe_delay_first_s": _abs(0.05),
        "preflight_disarm_after_arming_s": _abs(1.5),
    },
    3: {},  # filled by compare(): one delay per failsafe of the recording
}
SEQUENCES = ("ACK per command", "HEARTBEAT states", "STATUSTEXT sequence")
# Measured, shown, but not held against the built-in vehicle; docs/sitl-fidelity.md says why.
DELIBERATE = {
    (1, "accel_20_climb_m"): "SIH's thrust model climbs at 45° of tilt; the model holds height",
}
MEASURE = {1: measure_1, 2: measure_2, 3: measure_3}


@dataclass(frozen=True)
class Fact:
    recording: int
    name: str
    real: float | str
    builtin: float | str
    tolerance: str
    ok: bool


def compare(n: int, tlog: Path | None = None, cfg: VehicleConfig | None = None) -> list[Fact]:
    """Every fact of recording n: real value, built-in value, tolerance, verdict."""
    records = read_tlog(tlog or tlog_path(n))
    ins, real = inputs(records), real_outputs(records)
    ours = replay(records, cfg)
    facts: list[Fact] = []
    for name, f in zip(SEQUENCES, (acks, heartbeat_sequence, text_sequence), strict=True):
        a = f(ins, real) if f is acks else f(real)
        b = f(ins, ours) if f is acks else f(ours)
        if f is text_sequence:
            b = _drop_lost_texts(ours)
        facts.append(Fact(n, name, str(a), str(b), "identical", a == b))
    rm, om = MEASURE[n](ins, real), MEASURE[n](ins, ours)
    tolerances = dict(TOLERANCES[n])
    if n == 3:
        tolerances = {k: _abs(0.05) for k in rm}
    for name, (desc, check) in tolerances.items():
        a, b = rm.get(name, math.nan), om.get(name, math.nan)
        if (n, name) in DELIBERATE:
            desc, ok = f"deliberate: {DELIBERATE[n, name]}", True
        else:
            ok = bool(check(a, b))
        facts.append(Fact(n, name, round(a, 3), round(b, 3), desc, ok))
    return facts


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    bad = 0
    for n in [int(a) for a in args] or [1, 2, 3]:
        facts = compare(n)
        print(f"\n## Recording {n}\n")
        print("| Fact | PX4 1.17 | Built-in | Tolerance | OK |\n|---|---|---|---|---|")
        for f in facts:
            print(
                f"| {f.name} | {f.real} | {f.builtin} | {f.tolerance} | {'yes' if f.ok else 'NO'} |"
            )
        bad += sum(not f.ok for f in facts)
        print(f"\n{sum(f.ok for f in facts)}/{len(facts)} facts within tolerance")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
