"""The companion core: decoded MAVLink messages and the time in, frames and records out (pure).

    handle(msg, now)       one decoded message from the link
    tick(now)              the fixed-rate tick: supervision, timers, the setpoint floor, HEARTBEAT
    link_closed(why, now)  the transport lost the link
    stop(signal, now)      a signal: the same hold + summary path in every phase
    planned(job, ...)      the worker's answer to a StartPlanning

Each returns a list of outputs (runtime/outputs.py) for the runner. The state machine is
runtime/statemachine.py's table; the per-tick flight logic is runtime/control.FlightController;
authority, engagement and planning are the pure parts beside this module. Setpoints are computed
the moment a trusted LOCAL_POSITION_NED is handled, and by the tick when none left since its
previous deadline. Time is the runner's monotonic clock, passed in.
"""

from __future__ import annotations

import math
import traceback
from collections import deque
from typing import Any

from genex_companion.core.arrival import FIT_MAX_AFTER_S, FIT_MAX_BEFORE_S, Arrival, ArrivalTrack
from genex_companion.mavlink.autopilot import (
    MAV_FRAME_LOCAL_NED,
    POLICIES,
    Autopilot,
    EngageStep,
    FlavorPolicy,
)
from genex_companion.mission import Mission
from genex_companion.runtime.authority import authority_event
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import HOLD_SETPOINT, FlightController, Setpoint
from genex_companion.runtime.engagement import (
    MAV_CMD_DO_SET_MODE,
    MAV_RESULT_ACCEPTED,
    CommandOut,
    Engagement,
    PendingCommand,
    result_text,
)
from genex_companion.runtime.flightplan import FlightPlan
from genex_companion.runtime.loss import MAV_PARAM_TYPE_REAL32, LossBehaviour, ParamRead, ParamWrite
from genex_companion.runtime.obstacles import ObstacleSource, mission_area
from genex_companion.runtime.outputs import (
    Entered,
    Finished,
    Log,
    ReopenLink,
    Send,
)
from genex_companion.runtime.planning import Planning
from genex_companion.runtime.statemachine import (
    ENGAGED,
    FLYING,
    Action,
    Event,
    State,
    Supervisor,
    Transition,
)
from genex_companion.runtime.telemetry import (
    AutopilotStatus,
    TelemetryFilter,
    VehicleState,
    status_from_heartbeat,
)

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_LANDED_STATE_ON_GROUND = 1
MSG_LOCAL_POSITION_NED = 32
MSG_ATTITUDE = 30
MSG_EXTENDED_SYS_STATE = 245

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2

# Every message type `handle` reads, itself or through planning (the origin request and the
# fence download): the runner's codec unpacks only these. A type read anywhere in the core
# must be listed here, or it never arrives.
HANDLED_MESSAGES = frozenset(
    {
        "HEARTBEAT", "LOCAL_POSITION_NED", "COMMAND_ACK", "ATTITUDE", "EXTENDED_SYS_STATE",
        "PARAM_VALUE", "STATUSTEXT",
        "GPS_GLOBAL_ORIGIN", "HOME_POSITION",  # planning: the origin
        "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK",  # planning: the fence
    }
)  # fmt: skip


def _arrival_track(cfg: CompanionConfig) -> ArrivalTrack:
    """The flight's last positions, as many as core/arrival.py's longest fit takes."""
    return ArrivalTrack(
        keep_s=cfg.monitor.arrival_window_s + FIT_MAX_BEFORE_S + 0.5, after_s=FIT_MAX_AFTER_S
    )


class Companion:
    """One mission flown over one MAVLink link, without I/O. `codec` is the shared MavCodec
    (it only encodes and decodes)."""

    def __init__(self, mission: Mission, cfg: CompanionConfig, codec, now_s: float) -> None:
        self.mission_file = mission  # as loaded; the keep-out set-up starts from it
        self.mission = mission  # the mission flown (after keep-out placement)
        self.cfg = cfg
        self.codec = codec
        c = cfg.connection
        # target_system_id: auto -> None until the first autopilot HEARTBEAT names it
        sysid = None if c.target_system_id == "auto" else c.target_system_id
        self.target: tuple[int | None, int] = (sysid, c.target_component_id)
        self.t_boot = now_s
        self.sup = Supervisor(State.CONNECTING, now_s)
        # A geodetic mission has no local positions before it is placed about the origin.
        area = None
        if getattr(mission, "geodetic", None) is None:
            area = mission_area(mission, cfg.telemetry.area_margin_m)
        self.filter = TelemetryFilter(cfg.telemetry, *self.target, area=area)

        self.status: AutopilotStatus | None = None
        self.flavor: Autopilot | None = None
        self.heard_s: float | None = None  # last autopilot HEARTBEAT; None: the link is down
        self.landed_state: int | None = None
        self.yaw_deg: float | None = None
        self.statustexts: deque[str] = deque(maxlen=5)
        self.foreign_heartbeats = 0
        self.foreign_autopilots: set[tuple[int, int]] = set()  # heard, not the target
        self.loss: LossBehaviour | None = None

        self.plan: FlightPlan | None = None
        self.controller: FlightController | None = None
        self.obstacles: ObstacleSource | None = None
        self.planning: Planning | None = None
        self.engagement: Engagement | None = None

        self.last_setpoint_s = -math.inf
        self.setpoints_sent = 0
        self.ticks = 0
        self.guidance_errors = 0
        self._untrusted_since_s: float | None = None
        self._untrusted_said_s: float | None = None
        self._next_heartbeat_s = -math.inf
        self._next_status_s = 0.0
        self._status_ticks = 0
        self._status_setpoints = 0
        self._hold: PendingCommand | None = None
        self._hold_attempt = 0
        self.finished: Finished | None = None
        self._out: list = []
        # the flight's last positions: its arrival heading is judged from the track
        self._track = _arrival_track(cfg)
        self._arrival: Arrival | None = None

    # ================================================================== inputs

    def handle(self, msg, now_s: float) -> list:
        """One decoded message; the outputs it causes."""
        out = self._out = []
        if self.planning is not None and self.planning.running:
            out += self.planning.handle(msg, now_s)
            self._planning_outcome(now_s)
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            self._on_position(msg, now_s)
        elif kind == "HEARTBEAT":
            self._on_heartbeat(msg, now_s)
        elif kind == "COMMAND_ACK":
            self._on_ack(msg, now_s)
        elif kind == "ATTITUDE":
            if self._is_target(msg) and math.isfinite(msg.yaw):
                self.yaw_deg = math.degrees(msg.yaw)
        elif kind == "EXTENDED_SYS_STATE":
            if self._is_target(msg):
                self.landed_state = int(msg.landed_state)
                if self.sup.state in FLYING and self.landed_state == MAV_LANDED_STATE_ON_GROUND:
                    self._event(Event.LANDED, "the vehicle reports it is on the ground", now_s)
        elif kind == "PARAM_VALUE":
            if self.loss is not None and self._is_target(msg):
                out += self.loss.handle(msg.param_id, msg.param_value, msg.param_type)
                self._loss_report()
        elif kind == "STATUSTEXT":
            text = msg.text.rstrip("\x00") if isinstance(msg.text, str) else str(msg.text)
            self.statustexts.append(text)
            out.append(Log("autopilot_text", {"severity": int(msg.severity), "text": text}))
        return out

    def tick(self, now_s: float) -> list:
        """The fixed-rate tick at now_s."""
        out = self._out = []
        self.ticks += 1
        self._status_ticks += 1
        timeout = self.cfg.connection.link_timeout_s
        if self.heard_s is not None and now_s - self.heard_s > timeout:
            reason = f"no HEARTBEAT from the autopilot for {timeout:g} s"
            self._link_lost(reason, now_s)
            out.append(ReopenLink(reason))
        if self._hold is not None:
            self._hold_poll(now_s)
        if self.loss is not None and not self.loss.known:
            self._loss_out(self.loss.poll(now_s))
        state = self.sup.state
        fresh = self.filter.fresh(now_s)
        if state is State.CONNECTING:
            self._connecting(fresh, now_s)
        elif state is State.PLANNING:
            if self.planning is not None:
                out += self.planning.poll(now_s)
            self._planning_outcome(now_s)
        elif state is State.WAITING_ENGAGE:
            if self.cfg.engage.mode == "auto" and not self._auto_used() and fresh is not None:
                self._event(Event.START_AUTO, "engage: auto", now_s)
        elif state in ENGAGED:
            if fresh is None:
                self._event(Event.TELEMETRY_STALE, self._stale_reason(now_s), now_s)
            else:
                if self.engagement is not None:
                    self._engagement_out(self.engagement.poll(now_s), now_s)
                state = self.sup.state
                limit = self._phase_timeout(state)
                if state in (State.ENGAGING, State.TAKING_OFF) and (
                    self.sup.time_in_state_s(now_s) > limit
                ):
                    self._event(
                        Event.ENGAGE_TIMEOUT, f"{state.value} took longer than {limit:g} s", now_s
                    )
        state = self.sup.state
        if (
            fresh is not None
            and (self._streams(state) or state is State.TAKING_OFF)
            and now_s - self.last_setpoint_s >= 0.999 * self.cfg.tick.period_s
        ):
            ext = VehicleState(
                fresh.extrapolated(now_s), fresh.velocity_m_s, now_s, fresh.time_boot_ms
            )
            self._control(now_s, ext)
        self._heartbeat(now_s)
        if now_s >= self._next_status_s:
            self._status(now_s)
        return out

    def link_closed(self, reason: str, now_s: float) -> list:
        """The transport closed the link (TCP reset, serial unplugged)."""
        out = self._out = []
        self._link_lost(f"link closed: {reason}", now_s)
        return out

    def stop(self, signal_name: str, now_s: float) -> list:
        """SIGTERM, SIGINT, SIGHUP or SIGQUIT: hold if commanding, summary, exit."""
        out = self._out = []
        self._event(Event.SHUTDOWN, f"{signal_name} received", now_s)
        return out

    def planned(
        self,
        job_id: int,
        plan: FlightPlan | None,
        error: BaseException | None,
        now_s: float,
    ) -> list:
        """The worker's answer to StartPlanning(job_id): a plan or the exception it raised."""
        out = self._out = []
        if self.planning is not None:
            out += self.planning.planned(job_id, plan, error)
            self._planning_outcome(now_s)
        return out

    def emergency_hold(self) -> list[bytes]:
        """Frames asking for the hold mode, for the runner when the core itself failed."""
        if not (self.sup.engaged and self._in_our_mode()):
            return []
        policy = self._policy()
        armed = bool(self.status and self.status.armed)
        params = policy.set_mode_params(policy.hold_mode, armed=armed)[:3]
        return [self._command_frame(CommandOut(MAV_CMD_DO_SET_MODE, params))]

    # ================================================================== state machine

    def _event(self, event: Event, reason: str, now_s: float) -> Transition | None:
        tr = self.sup.handle(event, reason, now_s)
        if tr is None:
            return None
        out = self._out
        out.append(
            Log(
                "state",
                {
                    "source": tr.source.value,
                    "target": tr.target.value,
                    "trigger": tr.event.value,
                    "reason": reason,
                    "action": tr.action.value,
                },
            )
        )
        out.append(Entered(tr))
        target = tr.target
        if target not in ENGAGED:
            self.engagement = None  # no command is resent once the vehicle is not ours
        if target is State.ENGAGING:
            self._new_controller()
            self.engagement = Engagement(
                self._policy(),
                self.cfg.engage,
                self._policy().engage_steps,
                climb_m=self._climb_m,
                last_text=self._last_text,
            )
            self._engagement_out(self.engagement.start(now_s), now_s)
        elif target is State.TAKING_OFF and tr.source is State.WAITING_PILOT:
            self._new_controller()
            policy = self._policy()
            # After a pilot's engagement a vehicle on the ground that climbs by command gets it
            steps = (EngageStep.TAKEOFF_COMMAND,)
            if not policy.takeoff_by_command or self._airborne():
                steps = ()
            self.engagement = Engagement(
                policy,
                self.cfg.engage,
                steps,
                climb_m=self._climb_m,
                last_text=self._last_text,
                announce=False,
            )
            self._engagement_out(self.engagement.start(now_s), now_s)
        elif target is State.LINK_LOST:
            self.heard_s = None
            self.controller = None
            self._cancel_planning()
        elif target is State.CONNECTING and tr.source is State.LINK_LOST:
            self.plan = None  # re-plan from wherever the vehicle is now
        if self.sup.terminal:
            self._cancel_planning()
            self._begin_finish(tr, now_s)
        return tr

    def _auto_used(self) -> bool:
        """`engage: auto` engages once per process, never again by itself."""
        return any(t.event is Event.START_AUTO for t in self.sup.history)

    def _operator(self) -> bool:
        return self.cfg.engage.mode == "operator" or self._auto_used()

    def _new_controller(self) -> None:
        assert self.plan is not None
        self.controller = FlightController(self.mission, self.plan, self.cfg)
        self._track = _arrival_track(self.cfg)
        self._arrival = None

    # ================================================================== connecting, planning

    def _connecting(self, fresh: VehicleState | None, now_s: float) -> None:
        if self.heard_s is None or self.flavor is None:
            return
        if fresh is None:
            since = self._untrusted_since_s
            limit = self.cfg.telemetry.trust_timeout_s
            if since is None:
                return
            if now_s - since > limit:
                self._event(Event.TELEMETRY_IMPLAUSIBLE, self._untrusted_reason(limit), now_s)
            elif now_s - since > 1.0 and self._untrusted_said_s != since:
                # said once per episode, long before the deadline: the operator sees why
                self._untrusted_said_s = since
                text = self._untrusted_reason(now_s - since).replace("; not planning", "")
                self._out.append(
                    Log("telemetry_untrusted", {"reason": text, "deadline_s": limit}, "warning")
                )
            return
        self._event(Event.PLAN_START, f"telemetry trusted at {_fmt(fresh.position_m)} m", now_s)
        self.planning = Planning(
            self.mission_file,
            self.cfg,
            self.codec,
            self.flavor.value,
            fresh.position_m,
            target=self.target,
        )
        self._out += self.planning.start(now_s)
        self._planning_outcome(now_s)

    def _planning_outcome(self, now_s: float) -> None:
        p = self.planning
        if p is None or p.outcome is None or self.sup.state is not State.PLANNING:
            return
        event, reason = p.outcome
        if event is Event.READY:
            if self.plan is None:
                assert p.plan is not None and p.mission is not None
                self.plan = p.plan
                self.mission = p.mission
                self.obstacles = ObstacleSource(p.plan.obstacles)
                if self.filter.area is None:
                    self.filter.area = mission_area(p.mission, self.cfg.telemetry.area_margin_m)
                self._out.append(self._plan_log(p.plan))
                self._loss_report()
            if self.filter.fresh(now_s) is None:
                return  # ready once the telemetry is fresh again
        self._event(event, reason, now_s)

    def _cancel_planning(self) -> None:
        if self.planning is not None:
            self._out += self.planning.cancel()
            self.planning = None

    def _plan_log(self, plan: FlightPlan) -> Log:
        fields = dict(
            cruise_speed_m_s=round(plan.cruise_speed_m_s, 2),
            mission_speed_m_s=plan.mission_speed_m_s,
            fitted_speed_m_s=round(plan.fitted_speed_m_s, 2),
            guidance_accel_budget_m_s2=self.cfg.speed.guidance_accel_budget_m_s2,
            predicted_peak_accel_m_s2=round(plan.predicted_peak_accel_m_s2, 2),
            predicted_min_clearance_m=round(plan.predicted_min_clearance_m, 2),
            gates=[list(g) for g in plan.gates],
            start_m=[round(x, 2) for x in plan.start_position_m],
            handover_m=[round(x, 2) for x in plan.handover_position_m],
            takeoff_altitude_m=plan.takeoff_altitude_m,
            obstacles=len(plan.obstacles),
        )
        if plan.speed_limited:
            fields["reason"] = (
                "the mission's speed does not fit the vehicle's acceleration limit; flying slower"
            )
            return Log("speed_limited", fields, level="warning")
        return Log("flight_plan", fields)

    def _untrusted_reason(self, limit_s: float) -> str:
        f = self.filter
        text = (
            f"no trusted LOCAL_POSITION_NED for {limit_s:.3g} s while samples arrive "
            f"(rejected {dict(f.rejected)})"
        )
        bad = f.last_rejected
        if bad is not None and f.area is not None and not f.area.contains(bad.position_m):
            text += (
                f"; the latest refused sample at {_fmt(bad.position_m)} m is "
                f"{f.area.distance_m(bad.position_m):.3g} m outside the mission's area"
            )
        return text + "; not planning"

    # ================================================================== receive

    def is_target(self, msg) -> bool:
        """The message comes from the autopilot we fly (its system and component id)."""
        return (msg.get_srcSystem(), msg.get_srcComponent()) == self.target

    _is_target = is_target

    def _on_position(self, msg, now_s: float) -> None:
        st = self.filter.offer(
            msg.get_srcSystem(),
            msg.get_srcComponent(),
            msg.time_boot_ms,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            now_s,
        )
        if st is None:
            untrusted = self._is_target(msg) and self.filter.fresh(now_s) is None
            if untrusted and self._untrusted_since_s is None:
                self._untrusted_since_s = now_s
            return
        self._untrusted_since_s = None
        if self.sup.state in FLYING:
            self._track.add(st.time_boot_ms / 1000.0, st.position_m)
        self._control(now_s, st)

    def _on_heartbeat(self, msg, now_s: float) -> None:
        if self.target[0] is None:
            self._auto_target(msg)
        if not self._is_target(msg):
            self.foreign_heartbeats += 1
            self._foreign_autopilot(msg)
            return
        st = status_from_heartbeat(
            msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status, now_s
        )
        if st is None:
            self.foreign_heartbeats += 1
            return
        out = self._out
        prev = self.status
        link_was_down = self.heard_s is None
        self.status, self.heard_s = st, now_s
        if self.flavor is None:
            self.flavor = st.autopilot
            out.append(
                Log(
                    "autopilot_found",
                    {
                        "autopilot": st.autopilot.value,
                        "mode": st.mode,
                        "armed": st.armed,
                        "system_id": msg.get_srcSystem(),
                    },
                )
            )
        if link_was_down:
            self.filter.reset()
            self._untrusted_since_s = None
            self._request_streams()
            if self.loss is None:
                self.loss = LossBehaviour(
                    POLICIES[st.autopilot], self.cfg.connection.setpoint_loss_timeout_s
                )
                self._loss_out(self.loss.start(now_s))
            self._event(
                Event.LINK_UP,
                f"HEARTBEAT from {msg.get_srcSystem()}/"
                f"{msg.get_srcComponent()} ({st.autopilot.value}, {st.mode})",
                now_s,
            )
        if prev is None or prev.mode != st.mode or prev.armed != st.armed:
            out.append(
                Log(
                    "vehicle_mode",
                    {
                        "mode": st.mode,
                        "armed": st.armed,
                        "previous_mode": prev.mode if prev else None,
                    },
                )
            )
        eng = self.engagement
        engaging = self.sup.state is State.ENGAGING and eng is not None
        found = authority_event(
            self.sup.state,
            st,
            POLICIES[st.autopilot],
            operator=self._operator(),
            mode_confirmed=not engaging or eng.mode_confirmed,
            armed_confirmed=not engaging or eng.armed_confirmed,
        )
        if found is not None:
            self._event(*found, now_s)
        if self.engagement is not None:
            self._engagement_out(self.engagement.on_status(st, now_s), now_s)

    def _auto_target(self, msg) -> None:
        """target_system_id: auto: the first PX4/ArduPilot HEARTBEAT from the target component."""
        st = status_from_heartbeat(msg.autopilot, msg.base_mode, msg.custom_mode, 0, 0.0)
        if st is None or msg.get_srcComponent() != self.target[1]:
            return
        sysid = msg.get_srcSystem()
        self.target = (sysid, self.target[1])
        self.filter.system_id = sysid
        self._out.append(
            Log(
                "autopilot_selected",
                {
                    "system_id": sysid,
                    "component_id": self.target[1],
                    "autopilot": st.autopilot.value,
                    "reason": "connection.target_system_id: auto (the first autopilot heard)",
                },
            )
        )

    def _foreign_autopilot(self, msg) -> None:
        """An autopilot that is not the target: say so at once while ours is not heard."""
        st = status_from_heartbeat(msg.autopilot, msg.base_mode, msg.custom_mode, 0, 0.0)
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if st is None or src in self.foreign_autopilots:
            return
        self.foreign_autopilots.add(src)
        if self.status is not None:
            return  # ours is heard: another vehicle on the link is none of our business
        fields = {
            "heard_system_id": src[0],
            "heard_component_id": src[1],
            "autopilot": st.autopilot.value,
            "configured_system_id": self.target[0],
            "configured_component_id": self.target[1],
        }
        if len(self.foreign_autopilots) == 1:
            fields["hint"] = (
                f"the only autopilot on the link is {src[0]}/{src[1]}: set "
                f"connection.target_system_id: {src[0]} (or auto)"
            )
        else:
            fields["hint"] = f"{len(self.foreign_autopilots)} autopilots heard, none the target"
        self._out.append(Log("autopilot_id_mismatch", fields, "warning"))

    def _loss_out(self, outs: list) -> None:
        sysid, compid = self.target
        for o in outs:
            if isinstance(o, ParamRead):
                msg = self.codec.param_request_read_encode(sysid, compid, o.name.encode(), -1)
            elif isinstance(o, ParamWrite):
                msg = self.codec.param_set_encode(
                    sysid, compid, o.name.encode(), o.value, MAV_PARAM_TYPE_REAL32
                )
            else:
                self._out.append(o)
                continue
            self._out.append(Send(self.codec.encode(msg)))

    def _loss_report(self) -> None:
        if self.loss is None or self.plan is None:
            return
        rec = self.loss.report(
            self.plan.cruise_speed_m_s, self.cfg.vehicle.max_accel_horizontal_m_s2
        )
        if rec is not None:
            self._out.append(rec)

    def _on_ack(self, msg, now_s: float) -> None:
        if msg.target_system not in (0, self.codec.system_id) or not self._is_target(msg):
            return
        command, result = int(msg.command), int(msg.result)
        if self.engagement is not None:
            self._engagement_out(self.engagement.on_ack(command, result, now_s), now_s)
        hold = self._hold
        if hold is not None and hold.on_ack(command, result):
            self._hold_answered(now_s)

    def _request_streams(self) -> None:
        rate = self.cfg.telemetry.rate_hz or self.cfg.tick.rate_hz
        for msg_id, hz in (
            (MSG_LOCAL_POSITION_NED, rate),
            (MSG_ATTITUDE, 4.0),
            (MSG_EXTENDED_SYS_STATE, 2.0),
        ):
            self._send_command(CommandOut(MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, 1e6 / hz)))

    def _link_lost(self, reason: str, now_s: float) -> None:
        if self._hold is not None:
            self._hold = None
            self._out.append(Log("hold_mode_failed", {"reason": "link lost"}, level="warning"))
            self._finish()
        if self.heard_s is not None or self.sup.state is not State.LINK_LOST:
            self.heard_s = None
            self._event(Event.LINK_LOST, reason, now_s)

    # ================================================================== engagement

    def _engagement_out(self, outs: list, now_s: float) -> None:
        for o in outs:
            if isinstance(o, CommandOut):
                self._send_command(o)
            else:
                self._out.append(o)
        eng = self.engagement
        if eng is not None and eng.outcome is not None:
            event, reason = eng.outcome
            eng.outcome = None
            self._event(event, reason, now_s)

    def _climb_m(self) -> float:
        assert self.plan is not None
        last = self.filter.last
        z = last.position_m[2] if last is not None else 0.0
        return max(1.0, self.plan.takeoff_altitude_m - z)  # NAV_TAKEOFF: above home [m]

    def _last_text(self) -> str | None:
        return self.statustexts[-1] if self.statustexts else None

    def _phase_timeout(self, state: State) -> float:
        """Backstop of the engagement and climb: the engagement's own deadlines (arming
        retries, ACK timeouts) come first and give the specific reason."""
        if state is State.TAKING_OFF:
            return self.cfg.takeoff.timeout_s
        e = self.cfg.engage
        return e.timeout_s + e.prestream_s + 3.0 * e.command_timeout_s * (e.command_retries + 1)

    def _stale_reason(self, now_s: float) -> str:
        last = self.filter.last
        age = "never received" if last is None else f"{now_s - last.received_s:.2f} s old"
        return (
            f"telemetry stale (LOCAL_POSITION_NED {age}, limit "
            f"{self.cfg.telemetry.stale_s:g} s; rejected {dict(self.filter.rejected)}); holding"
        )

    # ================================================================== the end

    def _in_our_mode(self) -> bool:
        return (
            self.flavor is not None
            and self.status is not None
            and self.status.mode == POLICIES[self.flavor].offboard_mode
        )

    def _begin_finish(self, tr: Transition, now_s: float) -> None:
        if tr.action is Action.HOLD and self.flavor is not None and self.heard_s is not None:
            self._hold_attempt = 0
            self._hold_try(now_s)
        else:
            self._finish()

    def _hold_try(self, now_s: float) -> None:
        # Checked before every attempt: once the pilot, a GCS or a failsafe has switched mode
        # (or the vehicle never was in ours), a hold request would fight them.
        if not self._in_our_mode():
            mode = self.status.mode if self.status else None
            self._out.append(Log("hold_mode_skipped", {"mode": mode, "reason": "not in our mode"}))
            self._finish()
            return
        policy = self._policy()
        armed = bool(self.status and self.status.armed)
        params = policy.set_mode_params(policy.hold_mode, armed=armed)[:3]
        name = f"set mode {policy.hold_mode}"
        self._hold = PendingCommand(
            MAV_CMD_DO_SET_MODE, params, name, 0, self.cfg.engage.command_timeout_s
        )
        self._send_command(self._hold.send(now_s))

    def _hold_poll(self, now_s: float) -> None:
        hold = self._hold
        assert hold is not None
        resend = hold.poll(now_s)
        if resend is not None:
            self._send_command(resend)
        elif hold.failure is not None:
            self._hold_failed(hold.failure, now_s)

    def _hold_answered(self, now_s: float) -> None:
        hold = self._hold
        assert hold is not None
        policy = self._policy()
        if hold.result == MAV_RESULT_ACCEPTED:
            self._hold = None
            self._out.append(Log("hold_mode_set", {"mode": policy.hold_mode}))
            self._finish()
            return
        text = result_text(hold.result, self._last_text())
        self._hold_failed(f"set mode {policy.hold_mode} refused: {text}", now_s)

    def _hold_failed(self, reason: str, now_s: float) -> None:
        self._hold = None
        if self._hold_attempt == 0:
            self._hold_attempt = 1
            self._hold_try(now_s)
            return
        mode = self._policy().hold_mode
        self._out.append(Log("hold_mode_failed", {"mode": mode, "reason": reason}, "warning"))
        self._finish()

    def _finish(self) -> None:
        if self.finished is None:
            arrival = self.arrival()
            if arrival is not None and self.controller is not None:
                bound = self.cfg.monitor.max_arrival_heading_error_deg
                off = not arrival.worst_error_deg <= bound
                fields: dict[str, Any] = {
                    "heading_error_deg": _r(math.degrees(arrival.heading_error_rad), 2),
                    "bound_deg": bound,
                    "miss_m": _r(arrival.miss_m),
                    "judged_from": f"the track over {self.cfg.monitor.arrival_window_s:g} s "
                    "before the pass",
                    "se_deg": _r(arrival.error_se_deg, 2),
                    "fit_span_s": list(arrival.fit_span_s),
                }
                if self.controller.plan.dim == 3:
                    fields["pitch_error_deg"] = _r(math.degrees(arrival.pitch_error_rad), 2)
                self._out.append(Log("arrival", fields, "warning" if off else "info"))
            self.finished = Finished(self.exit_code(), self.exit_reason())
            self._out.append(self.finished)

    def arrival(self) -> Arrival | None:
        """How the flight arrived, judged from its track (None: it never passed the
        destination, or too few samples)."""
        ctrl = self.controller
        if ctrl is None or ctrl.record.arrived_s is None or self._track.arrived_s is None:
            return None
        if self._arrival is not None:
            return self._arrival
        dest = ctrl.plan.waypoints[-1]
        m = self.cfg.monitor
        arrival = self._track.arrival(
            dest.position_m, dest.direction, m.arrival_window_s, m.arrival_max_se_deg
        )
        if self._track.closed:  # kept once no sample after the pass can come any more
            self._arrival = arrival
        return arrival

    def _arrival_off(self) -> str | None:
        """Why the arrival's direction fails monitor.max_arrival_heading_error_deg (None:
        within it)."""
        bound = self.cfg.monitor.max_arrival_heading_error_deg
        a = self.arrival()
        if a is None:
            return "the arrival heading could not be judged from the track (too few positions)"
        if a.worst_error_deg <= bound:
            return None
        what = f"heading {math.degrees(a.heading_error_rad):+.2f} deg"
        if self.controller is not None and self.controller.plan.dim == 3:
            what += f", pitch {math.degrees(a.pitch_error_rad):+.2f} deg"
        if math.isfinite(a.error_se_rad):
            what += f" (± {a.error_se_deg:.2f} deg, 1 s.e.)"
        return (
            f"arrived off the destination's direction: {what} (the track over "
            f"{self.cfg.monitor.arrival_window_s:g} s before the pass; bound "
            f"monitor.max_arrival_heading_error_deg {bound:g} deg)"
        )

    def exit_code(self, internal_error: str | None = None) -> int:
        final = self.sup.final
        if internal_error is not None or final is None:
            return EXIT_FAILURE
        if final.target is State.STOPPED:
            return EXIT_OK
        if final.target is State.COMPLETE:
            return EXIT_OK if self.reached() else EXIT_FAILURE
        # a mission that cannot be flown is bad input; a live state that cannot be planned
        # from (timeout, implausible telemetry) may be retried
        return EXIT_USAGE if final.event is Event.PLAN_FAILED else EXIT_FAILURE

    def reached(self) -> bool:
        ctrl = self.controller
        arrived = ctrl is not None and ctrl.record.arrived_s is not None
        return arrived and self._completion_failure() is None

    def _completion_failure(self) -> str | None:
        """Why a flight that passed the destination is not "complete" (None: it is): inside an
        obstacle's margin, the destination missed, or the track arriving off its direction."""
        ctrl = self.controller
        if ctrl is None:
            return "no flight"
        if ctrl.monitor.breached:  # never "complete" inside an obstacle's margin
            return f"came inside the flight's obstacle margin: {ctrl.monitor.clearance_line()}"
        miss = ctrl.record.miss_distance_m
        if not miss <= self.cfg.control.reach_tolerance_m:
            return (
                f"destination passed {miss:.2f} m away (> reach_tolerance_m "
                f"{self.cfg.control.reach_tolerance_m:g} m)"
            )
        return self._arrival_off()

    def exit_reason(self, internal_error: str | None = None) -> str:
        final = self.sup.final
        if internal_error is not None:
            return f"internal error: {internal_error}; asked the autopilot to hold"
        if final is None:
            return "stopped without a final state"
        if final.target is State.COMPLETE and not self.reached():
            return self._completion_failure() or final.reason
        return final.reason

    # ================================================================== setpoints

    def _policy(self) -> FlavorPolicy:
        assert self.flavor is not None
        return POLICIES[self.flavor]

    def _streams(self, state: State) -> bool:
        """Whether the state streams setpoints on this flavor."""
        if state in FLYING:
            return True
        if self.flavor is None:
            return False
        if self._policy().offboard_needs_setpoints:
            # PX4 accepts OFFBOARD only after > 1 s of setpoints: stream a hold meanwhile, but
            # only once the vehicle was seen NOT armed in OFFBOARD (WAITING_PILOT): one already
            # flown in OFFBOARD by another program must not get our velocity-zero stream.
            return state in (State.ENGAGING, State.WAITING_PILOT, State.TAKING_OFF)
        # Climb by command: only a pilot's airborne engagement climbs with setpoints.
        eng = self.engagement
        commanded = eng is not None and eng.takeoff_commanded
        return state is State.TAKING_OFF and not commanded and self._airborne()

    def _airborne(self) -> bool:
        """In the air by EXTENDED_SYS_STATE, or (without it) more than 1 m up."""
        if self.landed_state is not None:
            return self.landed_state != MAV_LANDED_STATE_ON_GROUND
        last = self.filter.last
        return last is not None and last.position_m[2] > 1.0

    def _control(self, now_s: float, state: VehicleState) -> None:
        """This state's per-tick logic on a trusted state, and its setpoint."""
        phase = self.sup.state
        if self.heard_s is None:
            return
        streams = self._streams(phase)
        ctrl = self.controller
        if phase in (State.WAITING_ENGAGE, State.WAITING_PILOT, State.ENGAGING) or ctrl is None:
            if streams:
                self._send_setpoint(HOLD_SETPOINT, now_s)
            return
        if phase is not State.TAKING_OFF and phase not in FLYING:
            return
        try:
            result = ctrl.step(phase, now_s, state)
        except Exception as exc:  # never a silent stream of the last setpoint
            self.guidance_errors += 1
            self._out.append(
                Log(
                    "guidance_error",
                    {"error": repr(exc), "exception": "".join(traceback.format_exception(exc))},
                    level="error",
                )
            )
            self._event(Event.GUIDANCE_ERROR, f"exception in guidance: {exc!r}; holding", now_s)
            return
        if streams and result.setpoint is not None:
            self._send_setpoint(result.setpoint, now_s)
        if result.event is Event.ARRIVED:
            self._track.arrived(state.time_boot_ms / 1000.0)
        event, reason = result.event, result.reason
        if event is Event.AT_REST:
            failed = self._completion_failure()
            if failed is not None:  # braked and holding, but not "complete"
                event, reason = Event.ARRIVED_OFF, failed + "; holding"
        if event is not None:
            self._event(event, reason, now_s)
        elif phase in FLYING and self.obstacles is not None:
            near = self.obstacles.nearest_tracked(state.position_m, now_s)
            margin = self.cfg.control.clearance_margin_m
            if near is not None and near[1] <= margin:
                ob, d = near
                self._event(
                    Event.OBSTACLE_NEAR,
                    f"tracked obstacle at {_fmt(ob.center_m)} m is {d:.2f} m away "
                    f"(margin {margin:g} m); holding",
                    now_s,
                )

    def _send_setpoint(self, sp: Setpoint, now_s: float) -> None:
        x = sp.value_ned
        t_ms = int((now_s - self.t_boot) * 1000) & 0xFFFFFFFF
        if sp.kind == "accel":
            vals = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, x[0], x[1], x[2])
        elif sp.kind == "pva":
            vals = (*x, *sp.velocity_ned, *sp.accel_ned)
        else:
            vals = (0.0, 0.0, 0.0, x[0], x[1], x[2], 0.0, 0.0, 0.0)
        msg = self.codec.set_position_target_local_ned_encode(
            t_ms, *self.target, MAV_FRAME_LOCAL_NED, sp.type_mask, *vals, 0.0, 0.0
        )
        self._out.append(Send(self.codec.encode(msg), setpoint=True))
        self.last_setpoint_s = now_s
        self.setpoints_sent += 1
        self._status_setpoints += 1

    def _command_frame(self, cmd: CommandOut) -> bytes:
        fill = POLICIES[self.flavor].unused_command_param if self.flavor else 0.0
        params = tuple(cmd.params) + (fill,) * (7 - len(cmd.params))
        msg = self.codec.command_long_encode(*self.target, cmd.command, cmd.confirmation, *params)
        return self.codec.encode(msg)

    def _send_command(self, cmd: CommandOut) -> None:
        self._out.append(Send(self._command_frame(cmd)))

    def _heartbeat(self, now_s: float) -> None:
        """Our HEARTBEAT on absolute deadlines, sent from the tick after its timed work: a
        stuck tick stops the heartbeat too, so a dead companion does not look alive."""
        if now_s < self._next_heartbeat_s:
            return
        period = self.cfg.connection.heartbeat_period_s
        msg = self.codec.heartbeat_encode(
            MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE
        )
        self._out.append(Send(self.codec.encode(msg)))
        self._next_heartbeat_s += period
        if self._next_heartbeat_s <= now_s:
            self._next_heartbeat_s = now_s + period

    # ================================================================== reports

    def _status(self, now_s: float) -> None:
        period = self.cfg.tick.status_period_s
        elapsed = period if self._next_status_s == 0.0 else now_s - (self._next_status_s - period)
        self._next_status_s = now_s + period
        fields: dict[str, Any] = {
            "state": self.sup.state.value,
            "tick_rate_hz": round(self._status_ticks / max(elapsed, 1e-3), 1),
            "setpoint_rate_hz": round(self._status_setpoints / max(elapsed, 1e-3), 1),
        }
        self._status_ticks = self._status_setpoints = 0
        last = self.filter.last
        if last is not None:
            fields["position_m"] = [round(x, 2) for x in last.position_m]
            fields["speed_m_s"] = round(last.speed_m_s, 2)
            fields["telemetry_age_s"] = round(now_s - last.received_s, 3)
        if self.yaw_deg is not None:
            fields["yaw_deg"] = round(self.yaw_deg, 1)
        if self.status is not None:
            fields["mode"] = self.status.mode
            fields["armed"] = self.status.armed
        ctrl = self.controller
        if ctrl is not None and self.sup.state in FLYING:
            rec = ctrl.record
            fields["distance_to_go_m"] = round(ctrl.distance_to_go_m, 2)
            k = rec.waypoint_index
            wps = ctrl.plan.waypoints
            if k < len(wps):
                gate = wps[k].gate
                fields["waypoint"] = f"{k + 1}/{len(wps)}"
                fields["gate"] = f"{gate.i + 1}-{gate.j + 1}" if gate else "destination"
            fields["min_clearance_m"] = round(rec.min_clearance_m, 2)
        if self.filter.rejected:
            fields["telemetry_rejected"] = dict(self.filter.rejected)
        self._out.append(Log("status", fields))

    def summary(self, internal_error: str | None = None) -> dict[str, Any]:
        """The flight's end summary (the runner adds its timing figures)."""
        final = self.sup.final
        out: dict[str, Any] = {
            "exit_code": self.exit_code(internal_error),
            "final_state": self.sup.state.value,
            "reason": self.exit_reason(internal_error),
            "reached": self.reached(),
        }
        ctrl = self.controller
        if ctrl is not None:
            rec = ctrl.record
            if rec.accelerating_started_s is not None and rec.arrived_s is not None:
                out["time_s"] = round(rec.arrived_s - rec.accelerating_started_s, 2)
            if rec.guiding_started_s is not None and rec.arrived_s is not None:
                out["guided_time_s"] = round(rec.arrived_s - rec.guiding_started_s, 2)
            out["miss_distance_m"] = _r(rec.miss_distance_m)
            # the arrival's direction from the track (what the bound judges); the reported
            # velocity's (bias-corrected) apart: an estimator's velocity can be rotated
            arrival = self.arrival()
            h = p = None
            if arrival is not None:
                h = math.degrees(arrival.heading_error_rad)
                p = math.degrees(arrival.pitch_error_rad)
            out["final_heading_error_deg"] = _r(h)
            if ctrl.plan.dim == 3:
                out["final_pitch_error_deg"] = _r(p)
            out["arrival_bound_deg"] = self.cfg.monitor.max_arrival_heading_error_deg
            out["final_heading_se_deg"] = _r(arrival.error_se_deg) if arrival is not None else None
            out["velocity_heading_error_deg"] = _r(rec.final_heading_error_deg)
            if ctrl.plan.dim == 3:
                out["velocity_pitch_error_deg"] = _r(rec.final_pitch_error_deg)
            out["min_clearance_m"] = _r(rec.min_clearance_m)
            out["peak_accel_m_s2"] = _r(rec.peak_accel_m_s2)
            out["saturated_ticks"] = rec.saturated_ticks
            out["cruise_speed_m_s"] = _r(ctrl.plan.cruise_speed_m_s)
            out.update(ctrl.summary_fields())
        plan = ctrl.plan if ctrl is not None else self.plan
        if plan is not None:
            out["route"] = [
                {
                    "position_m": [round(x, 3) for x in w.position_m],
                    "direction": [round(x, 6) for x in w.direction],
                    "gate": [w.gate.i + 1, w.gate.j + 1] if w.gate is not None else None,
                }
                for w in plan.waypoints
            ]
        out["tick_rate_hz"] = self.cfg.tick.rate_hz
        out["ticks"] = self.ticks
        out["setpoints_sent"] = self.setpoints_sent
        out["telemetry_accepted"] = self.filter.accepted
        out["telemetry_rejected"] = dict(self.filter.rejected)
        out["foreign_heartbeats"] = self.foreign_heartbeats
        out["codec"] = self.codec.counters.as_dict()
        out["guidance_errors"] = self.guidance_errors
        if final is not None:
            out["final_event"] = final.event.value
        out["transitions"] = [f"{t.source.value}->{t.target.value}" for t in self.sup.history]
        return out


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x:.1f}" for x in p) + ")"


def _r(x: float | None, digits: int = 3) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(x, digits)
