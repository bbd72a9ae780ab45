"""The companion daemon: one asyncio task group around the pure pieces.

    link task       opens the URL, reopens it after a loss (stream links) every reconnect_period_s
    tick task       the fixed-rate tick on absolute deadlines (clock.TickSchedule, phase-locked
                    half a period away from the telemetry): link and telemetry supervision,
                    state timers, the setpoint stream's floor, watchdog, and our HEARTBEAT
                    (MAV_TYPE_ONBOARD_CONTROLLER) every heartbeat_period_s
    engage task     the flavor's engagement sequence (commands and their COMMAND_ACKs)

Setpoints are computed the moment a fresh LOCAL_POSITION_NED arrives (latency = compute time),
and by the tick when no setpoint left since its previous deadline (the stream never drops below
the tick rate while the state is fresh). The state machine (statemachine.py) decides what is
streamed; the per-tick logic is control.FlightController. Time is the monotonic clock.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import math
import signal
import time
from collections import deque
from typing import Any

import structlog

from genex_companion.mavlink.autopilot import (
    FLAVOR_MODES,
    MAV_FRAME_LOCAL_NED,
    Autopilot,
    set_mode_params,
)
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mavlink.transport import Link, open_link, parse_url
from genex_companion.mission import Mission
from genex_companion.runtime.clock import PhaseLock, Samples, TickSchedule
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import HOLD_SETPOINT, FlightController, Setpoint
from genex_companion.runtime.flightplan import FlightPlan, FlightPlanError, prepare_flight
from genex_companion.runtime.keepout import KeepoutError, resolve_keepout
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
from genex_companion.runtime.tlog import TlogWriter

try:  # written by the ops helper; the daemon runs without it
    from genex_companion.runtime.sdnotify import Notifier, status_field
except ImportError:  # pragma: no cover
    Notifier = None  # type: ignore[assignment,misc]

    def status_field(text: str) -> str:  # type: ignore[misc]
        return f"STATUS={text}"


# MAVLink constants used here (pymavlink common dialect values).
MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}
MAV_LANDED_STATE_ON_GROUND = 1
MSG_LOCAL_POSITION_NED = 32
MSG_ATTITUDE = 30
MSG_EXTENDED_SYS_STATE = 245

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2


class CommandFailed(Exception):
    """A command was refused (or never acknowledged); str() is the reason."""


class Daemon:
    """Fly one mission over one MAVLink link. `await run()` returns the exit status."""

    def __init__(
        self,
        mission: Mission,
        cfg: CompanionConfig,
        *,
        tlog_path: str | None = None,
        clock=time.monotonic,
        log=None,
    ) -> None:
        self.mission = mission  # the mission flown (its obstacles resolved at each plan)
        self.mission_file = mission  # as loaded; keepout.resolve_keepout starts from it
        self._listeners: list = []  # extra receivers (keep-out start-up: origin, fence)
        self.cfg = cfg
        self.clock = clock
        self.log = log or structlog.get_logger("genex.daemon")
        c = cfg.connection
        self.codec = MavCodec(c.system_id, c.component_id, signing_key=c.signing_key)
        self.endpoint = parse_url(c.url)
        self.sup = Supervisor(State.CONNECTING, clock())
        self.filter = TelemetryFilter(cfg.telemetry, c.target_system_id, c.target_component_id)
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        self.notifier = Notifier.from_env() if Notifier is not None else None
        self.t_boot = clock()
        self._cpu0 = time.process_time()
        self._cpu_mark: tuple[float, float] | None = None
        self._cpu_engaged_s = 0.0
        self._wall_engaged_s = 0.0

        self.link: Link | None = None
        self.status: AutopilotStatus | None = None
        self.flavor: Autopilot | None = None
        self.heard_s: float | None = None  # last autopilot HEARTBEAT
        self.link_up = False
        self.landed_state: int | None = None
        self.yaw_deg: float | None = None  # ATTITUDE, for the status line
        self.statustexts: deque[str] = deque(maxlen=5)
        self.foreign_heartbeats = 0

        self.plan: FlightPlan | None = None
        self.controller: FlightController | None = None
        self.planning = False
        self.auto_used = False  # `engage: auto` engages once per process, never again by itself
        self.offboard_seen = False
        self.armed_seen = False
        self.pilot_ready_edge = False  # operator: saw the vehicle NOT armed+offboard while waiting
        self.takeoff_commanded = False

        self.last_setpoint_s = -math.inf
        self.setpoints_sent = 0
        self.latency_s = Samples()
        self.latency_cpu_s = Samples()  # CPU time of the same path (the rest is waiting)
        self._rx_cpu0 = 0.0
        self.lateness_s = Samples()
        self.period_err_s = Samples()
        self.tick_cpu_s = Samples()
        self.wake_late_s = Samples()  # asyncio sleep return after its target (OS + loop)
        self.ticks = 0
        self.guidance_errors = 0

        self._acks: dict[int, asyncio.Future] = {}
        self._engage_task: asyncio.Task | None = None
        self._bg: set[asyncio.Task] = set()
        self._done = asyncio.Event()
        self._link_closed = asyncio.Event()
        self._next_status_s = 0.0
        self._status_ticks = 0
        self._status_setpoints = 0
        self._final_action: Action | None = None
        self._sched: TickSchedule | None = None
        self._next_heartbeat_s = -math.inf
        self._phase: PhaseLock | None = None
        self.internal_error: str | None = None
        self._crash: Exception | None = None  # an exception in the receive callback
        self.summary: dict[str, Any] = {}

    # ===================================================================== lifecycle

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, self._on_signal, sig)
        self.log.info(
            "daemon_start",
            mission=self.mission.name,
            url=str(self.endpoint),
            engage=self.cfg.engage.mode,
            tick_rate_hz=self.cfg.tick.rate_hz,
            system_id=self.cfg.connection.system_id,
            component_id=self.cfg.connection.component_id,
        )
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(self._link_loop()),
                    tg.create_task(self._tick_loop()),
                ]
                await self._done.wait()
                if self._crash is not None:
                    raise self._crash
                await self._finish()
                for t in tasks:
                    t.cancel()
                for t in list(self._bg):
                    t.cancel()
        except* Exception as group:
            # A bug in the runtime itself: never leave the vehicle on the last setpoint.
            self.internal_error = repr(group.exceptions[0])
            self.log.error(
                "internal_error", error=self.internal_error, exc_info=group.exceptions[0]
            )
            if self.sup.engaged and self.link is not None and self._in_our_mode():
                hold = FLAVOR_MODES[self.flavor].hold
                armed = bool(self.status and self.status.armed)
                self._send_command(
                    MAV_CMD_DO_SET_MODE, *set_mode_params(self.flavor, hold, armed=armed)[:3]
                )
        finally:
            for sig in (signal.SIGTERM, signal.SIGINT):
                with contextlib.suppress(Exception):
                    loop.remove_signal_handler(sig)
            if self.link is not None:
                self.link.close()
            if self.tlog is not None:
                self.tlog.close()
            if self.notifier is not None:
                self.notifier.stopping(self._exit_reason())
                self.notifier.close()
        code = self._exit_code()
        self.summary = self._summary(code)
        self.log.info("summary", **self.summary)
        return code

    def _on_signal(self, sig: int) -> None:
        name = signal.Signals(sig).name
        self._event(Event.SHUTDOWN, f"{name} received")

    async def _finish(self) -> None:
        """Carry out the terminal transition's action (HOLD: the autopilot's hold mode)."""
        if self._engage_task is not None:
            self._engage_task.cancel()
        if self._final_action is Action.HOLD and self.flavor is not None and self.link_up:
            hold = FLAVOR_MODES[self.flavor].hold
            for attempt in range(2):
                # Checked before every attempt: once the pilot, a GCS or a failsafe has switched
                # mode (or the vehicle never was in ours), a hold request would fight them.
                if not self._in_our_mode():
                    mode = self.status.mode if self.status else None
                    self.log.info("hold_mode_skipped", mode=mode, reason="not in our mode")
                    return
                try:
                    await self._set_mode(hold, retries=0)
                    self.log.info("hold_mode_set", mode=hold)
                    return
                except CommandFailed as exc:
                    if attempt:
                        self.log.warning("hold_mode_failed", mode=hold, reason=str(exc))

    def _in_our_mode(self) -> bool:
        """The autopilot's last HEARTBEAT shows OFFBOARD (PX4) / GUIDED (ArduPilot)."""
        return (
            self.flavor is not None
            and self.status is not None
            and self.status.mode == FLAVOR_MODES[self.flavor].offboard
        )

    # ===================================================================== state machine

    def _event(self, event: Event, reason: str) -> Transition | None:
        now = self.clock()
        tr = self.sup.handle(event, reason, now)
        if tr is None:
            return None
        self.log.info(
            "state",
            source=tr.source.value,
            target=tr.target.value,
            trigger=tr.event.value,
            reason=reason,
            action=tr.action.value,
        )
        if self.notifier is not None:
            self.notifier.notify(status_field(f"{tr.target.value}: {reason}"))
        target = tr.target
        engaged_now = target in ENGAGED
        if engaged_now and tr.source not in ENGAGED:
            self._cpu_mark = (time.process_time(), now)
        elif not engaged_now and tr.source in ENGAGED and self._cpu_mark is not None:
            self._cpu_engaged_s += time.process_time() - self._cpu_mark[0]
            self._wall_engaged_s += now - self._cpu_mark[1]
            self._cpu_mark = None
        if self._engage_task is not None and (
            tr.source is State.ENGAGING or not engaged_now
        ):  # no command resent (a NAV_TAKEOFF retry) once the vehicle is no longer ours
            self._engage_task.cancel()
            self._engage_task = None
        if target is State.WAITING_ENGAGE:
            self.pilot_ready_edge = False
            # Start-up garbage (imports, planning) out of the collector's way: a full
            # collection mid-flight would stall the loop for milliseconds.
            gc.collect()
            gc.freeze()
            if self.notifier is not None:
                self.notifier.notify("READY=1")
        elif target is State.ENGAGING:
            self._new_engagement()
            self._engage_task = self._spawn(self._engage_auto())
        elif target is State.TAKING_OFF and tr.source is State.WAITING_ENGAGE:
            self._new_engagement()
            self.offboard_seen = self.armed_seen = True  # the pilot's engagement
            self._engage_task = self._spawn(self._operator_takeoff())
        elif target is State.LINK_LOST:
            self.link_up = False
            self.controller = None
        elif target is State.CONNECTING and tr.source is State.LINK_LOST:
            self.plan = None  # re-plan from wherever the vehicle is now
        if target in (State.COMPLETE, State.ABORTED, State.STOPPED):
            self._final_action = tr.action
            self._done.set()
        return tr

    def _new_engagement(self) -> None:
        assert self.plan is not None
        self.controller = FlightController(self.mission, self.plan, self.cfg)
        self.offboard_seen = self.armed_seen = False
        self.takeoff_commanded = False

    # ===================================================================== link

    async def _link_loop(self) -> None:
        period = self.cfg.connection.reconnect_period_s
        failures = 0
        while not self._done.is_set():
            self._link_closed.clear()
            try:
                self.link = await open_link(self.endpoint, self._on_data, self._on_lost)
            except OSError as exc:
                if failures == 0:
                    self.log.warning(
                        "link_open_failed", url=str(self.endpoint), error=str(exc), retry_s=period
                    )
                failures += 1
                await asyncio.sleep(period)
                continue
            if failures:
                self.log.info("link_open", url=str(self.endpoint), after_attempts=failures + 1)
            else:
                self.log.info("link_open", url=str(self.endpoint), local_port=self.link.local_port)
            failures = 0
            await self._link_closed.wait()
            if self.link is not None:
                self.link.close()
            self.link = None
            await asyncio.sleep(period)

    def _on_lost(self, reason: str) -> None:
        self.log.warning("link_closed", reason=reason)
        self._link_lost(f"link closed: {reason}")
        self._link_closed.set()

    def _link_lost(self, reason: str) -> None:
        if self.link_up or self.sup.state is not State.LINK_LOST:
            self.link_up = False
            self.heard_s = None
            self._event(Event.LINK_LOST, reason)
        for fut in self._acks.values():
            if not fut.done():
                fut.set_exception(CommandFailed("link lost"))

    def _send(self, msg) -> None:
        link = self.link
        buf = self.codec.encode(msg)
        if link is not None:
            link.send(buf)
        if self.tlog is not None:
            self.tlog.write(buf)

    def _heartbeat(self, now: float) -> None:
        """Our HEARTBEAT, on absolute 1 s deadlines, sent from the tick after its timed work
        (a separate task would land on the same deadlines as the tick and delay it; and a
        stuck tick loop then stops the heartbeat too: a dead daemon does not look alive)."""
        if now < self._next_heartbeat_s:
            return
        period = self.cfg.connection.heartbeat_period_s
        self._send(
            self.codec.heartbeat_encode(
                MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE
            )
        )
        self._next_heartbeat_s += period
        if self._next_heartbeat_s <= now:
            self._next_heartbeat_s = now + period

    # ===================================================================== receive

    def _on_data(self, data: bytes, _source: object) -> None:
        try:
            self._receive(data)
        except Exception as exc:
            # The event loop would log and swallow it, and the daemon would go on without
            # seeing mode changes or disarms: a bug here ends the run like one in the tick.
            self._crash = self._crash or exc
            self._done.set()

    def _receive(self, data: bytes) -> None:
        now = self.clock()
        self._rx_cpu0 = time.thread_time()
        for msg in self.codec.decode(data):
            if self.tlog is not None:
                self.tlog.write(msg.get_msgbuf())
            for listener in tuple(self._listeners):
                listener(msg)
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                self._on_position(msg, now)
            elif kind == "HEARTBEAT":
                self._on_heartbeat(msg, now)
            elif kind == "COMMAND_ACK":
                self._on_ack(msg)
            elif kind == "ATTITUDE":
                if self._is_target(msg) and math.isfinite(msg.yaw):
                    self.yaw_deg = math.degrees(msg.yaw)
            elif kind == "EXTENDED_SYS_STATE":
                self._on_extended_state(msg)
            elif kind == "STATUSTEXT":
                text = msg.text.rstrip("\x00") if isinstance(msg.text, str) else str(msg.text)
                self.statustexts.append(text)
                self.log.info("autopilot_text", severity=int(msg.severity), text=text)

    def _is_target(self, msg) -> bool:
        c = self.cfg.connection
        return (
            msg.get_srcSystem() == c.target_system_id
            and msg.get_srcComponent() == c.target_component_id
        )

    def _on_heartbeat(self, msg, now: float) -> None:
        if not self._is_target(msg):
            self.foreign_heartbeats += 1
            return
        st = status_from_heartbeat(
            msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status, now
        )
        if st is None:
            self.foreign_heartbeats += 1
            return
        prev = self.status
        self.status, self.heard_s = st, now
        if self.flavor is None:
            self.flavor = st.autopilot
            self.log.info(
                "autopilot_found",
                autopilot=st.autopilot.value,
                mode=st.mode,
                armed=st.armed,
                system_id=msg.get_srcSystem(),
            )
        if not self.link_up:
            self.link_up = True
            self.filter.reset()
            self._request_streams()
            self._event(
                Event.LINK_UP,
                f"HEARTBEAT from {msg.get_srcSystem()}/"
                f"{msg.get_srcComponent()} ({st.autopilot.value}, {st.mode})",
            )
        if prev is None or prev.mode != st.mode or prev.armed != st.armed:
            self.log.info(
                "vehicle_mode",
                mode=st.mode,
                armed=st.armed,
                previous_mode=prev.mode if prev else None,
            )
        self._check_authority(st)

    def _check_authority(self, st: AutopilotStatus) -> None:
        """Who is in charge: a pilot's engagement, or someone taking the vehicle away."""
        offboard = FLAVOR_MODES[st.autopilot].offboard
        in_offboard = st.mode == offboard
        state = self.sup.state
        if state is State.WAITING_ENGAGE and self._operator_engagement():
            if not (st.armed and in_offboard):
                self.pilot_ready_edge = True
            elif self.pilot_ready_edge:
                self._event(Event.PILOT_ENGAGED, f"operator armed and switched to {offboard}")
            return
        if state not in ENGAGED:
            return
        if in_offboard:
            self.offboard_seen = True
        elif self.offboard_seen:
            self._event(
                Event.MODE_TAKEN,
                f"mode changed to {st.mode} by someone else (pilot, GCS "
                "or the autopilot's failsafe); not commanding any more",
            )
            return
        if st.armed:
            self.armed_seen = True
        elif self.armed_seen:
            self._event(Event.DISARMED, "the vehicle disarmed")

    def _operator_engagement(self) -> bool:
        return self.cfg.engage.mode == "operator" or self.auto_used

    def _on_extended_state(self, msg) -> None:
        if not self._is_target(msg):
            return
        self.landed_state = int(msg.landed_state)
        if self.sup.state in FLYING and self.landed_state == MAV_LANDED_STATE_ON_GROUND:
            self._event(Event.LANDED, "the vehicle reports it is on the ground")

    def _on_ack(self, msg) -> None:
        c = self.cfg.connection
        if msg.target_system not in (0, c.system_id) or not self._is_target(msg):
            return
        fut = self._acks.get(int(msg.command))
        if fut is not None and not fut.done() and msg.result != MAV_RESULT_IN_PROGRESS:
            fut.set_result(int(msg.result))

    def _on_position(self, msg, now: float) -> None:
        st = self.filter.offer(
            msg.get_srcSystem(),
            msg.get_srcComponent(),
            msg.time_boot_ms,
            (msg.x, msg.y, msg.z),
            (msg.vx, msg.vy, msg.vz),
            now,
        )
        if st is None:
            return
        if self._sched is not None and self._phase is not None:
            self._phase.arrival(now, self._sched)
        if self._control(now, st) and self.sup.engaged:
            self.latency_s.add(self.clock() - now)
            self.latency_cpu_s.add(time.thread_time() - self._rx_cpu0)

    def _request_streams(self) -> None:
        rate = self.cfg.telemetry.rate_hz or self.cfg.tick.rate_hz
        for msg_id, hz in (
            (MSG_LOCAL_POSITION_NED, rate),
            (MSG_ATTITUDE, 4.0),
            (MSG_EXTENDED_SYS_STATE, 2.0),
        ):
            self._send_command(MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    # ===================================================================== tick

    async def _tick_loop(self) -> None:
        period = self.cfg.tick.period_s
        spin = self.cfg.tick.spin_s
        max_sleep = self.cfg.tick.max_sleep_s
        clock = self.clock
        sched = self._sched = TickSchedule(period, clock())
        lock = self._phase = PhaseLock(period)
        prev_start: float | None = None
        while not self._done.is_set():
            deadline = sched.deadline_s
            wake_target = deadline - spin
            delay = wake_target - clock()
            if delay > 0.0:
                # Sleep in pieces of at most max_sleep_s: on a virtual machine a long-idle CPU
                # takes milliseconds to be woken (measured: docs/benchmarks.md#daemon).
                while delay > max_sleep:
                    await asyncio.sleep(max_sleep)
                    delay = wake_target - clock()
                await asyncio.sleep(max(delay, 0.0))
                if self.sup.engaged:
                    self.wake_late_s.add(clock() - wake_target)
            # The last spin_s: asyncio timers are ms-granular, and a process that sleeps waits
            # for the scheduler to hand the core back (up to ~1 ms when the core is busy), so
            # the tick keeps its core and spins. The loop is blocked for at most spin_s.
            while clock() < deadline:
                pass
            start = clock()
            if self._done.is_set():
                return
            # Timing is sampled while the vehicle is commanded (what the targets are about).
            measure = self.sup.engaged
            if measure:
                self.lateness_s.add(start - deadline)
                if prev_start is not None:
                    self.period_err_s.add(abs(start - prev_start - period))
            cpu0 = time.thread_time()
            self._tick(start)
            if measure:
                self.tick_cpu_s.add(time.thread_time() - cpu0)
            self._heartbeat(start)
            self.ticks += 1
            self._status_ticks += 1
            missed = sched.missed
            sched.advance(clock())
            sched.shift(lock.slew(sched))
            # a skipped deadline is counted in `missed`, not as a huge period error
            prev_start = start if sched.missed == missed else None

    def _tick(self, now: float) -> None:
        timeout = self.cfg.connection.link_timeout_s
        if self.link_up and self.heard_s is not None and now - self.heard_s > timeout:
            self._link_lost(f"no HEARTBEAT from the autopilot for {timeout:g} s")
            if self.endpoint.kind in ("tcp", "serial"):
                self._link_closed.set()  # reopen: a hung TCP peer or a re-plugged serial device
        state = self.sup.state
        fresh = self.filter.fresh(now)
        if state is State.CONNECTING:
            self._maybe_plan(fresh)
        elif state is State.WAITING_ENGAGE:
            if self.cfg.engage.mode == "auto" and not self.auto_used and fresh is not None:
                self.auto_used = True
                self._event(Event.START_AUTO, "engage: auto")
        elif state in ENGAGED:
            if fresh is None:
                self._event(Event.TELEMETRY_STALE, self._stale_reason(now))
            elif state in (State.ENGAGING, State.TAKING_OFF) and self.sup.time_in_state_s(
                now
            ) > self._phase_timeout(state):
                self._event(
                    Event.ENGAGE_TIMEOUT,
                    f"{state.value} took longer than {self._phase_timeout(state):g} s",
                )
        state = self.sup.state
        if (
            fresh is not None
            and (self._streams(state) or state is State.TAKING_OFF)
            and now - self.last_setpoint_s >= 0.999 * self.cfg.tick.period_s
        ):
            ext = VehicleState(fresh.extrapolated(now), fresh.velocity_m_s, now, fresh.time_boot_ms)
            self._control(now, ext)
        if self.notifier is not None:
            self.notifier.watchdog(now)
        if now >= self._next_status_s:
            self._status(now)

    def _phase_timeout(self, state: State) -> float:
        """Backstop of the engagement and climb: the engage task's own deadlines (arming
        retries, ACK timeouts) come first and give the specific reason."""
        if state is State.TAKING_OFF:
            return self.cfg.takeoff.timeout_s
        e = self.cfg.engage
        return e.timeout_s + e.prestream_s + 3.0 * e.command_timeout_s * (e.command_retries + 1)

    def _stale_reason(self, now: float) -> str:
        last = self.filter.last
        age = "never received" if last is None else f"{now - last.received_s:.2f} s old"
        rejected = dict(self.filter.rejected)
        return (
            f"telemetry stale (LOCAL_POSITION_NED {age}, limit "
            f"{self.cfg.telemetry.stale_s:g} s; rejected {rejected}); holding"
        )

    def _streams(self, state: State) -> bool:
        """Whether the state streams setpoints on this flavor."""
        if state in FLYING:
            return True
        if self.flavor is Autopilot.PX4:
            # PX4 accepts OFFBOARD only after > 1 s of setpoints: stream a hold meanwhile.
            if state is State.ENGAGING:
                return True
            if state is State.WAITING_ENGAGE and self._operator_engagement():
                # Only once the vehicle was seen NOT armed in OFFBOARD: one already flown in
                # OFFBOARD by another program must not get our velocity-zero stream.
                return self.pilot_ready_edge
            return state is State.TAKING_OFF
        # ArduPilot: NAV_TAKEOFF climbs on its own; only a pilot's airborne engagement climbs
        # with setpoints.
        return state is State.TAKING_OFF and not self.takeoff_commanded and self._airborne()

    def _airborne(self) -> bool:
        """In the air by EXTENDED_SYS_STATE, or (without it) more than 1 m up."""
        if self.landed_state is not None:
            return self.landed_state != MAV_LANDED_STATE_ON_GROUND
        last = self.filter.last
        return last is not None and last.position_m[2] > 1.0

    def _control(self, now: float, state: VehicleState) -> bool:
        """Run this state's per-tick logic and send its setpoint; True when one was sent."""
        phase = self.sup.state
        if self.link is None:
            return False
        streams = self._streams(phase)
        ctrl = self.controller
        if phase in (State.WAITING_ENGAGE, State.ENGAGING) or ctrl is None:
            if streams:
                self._send_setpoint(HOLD_SETPOINT)
            return streams
        if phase is not State.TAKING_OFF and phase not in FLYING:
            return False
        try:
            result = ctrl.step(phase, now, state)
        except Exception as exc:  # never a silent stream of the last setpoint
            self.guidance_errors += 1
            self.log.exception("guidance_error", error=repr(exc))
            self._event(Event.GUIDANCE_ERROR, f"exception in guidance: {exc!r}; holding")
            return False
        sent = streams and result.setpoint is not None
        if sent:
            self._send_setpoint(result.setpoint)
        if result.event is not None:
            self._event(result.event, result.reason)
        return sent

    def _send_setpoint(self, sp: Setpoint) -> None:
        c = self.cfg.connection
        x = sp.value_ned
        t_ms = int((self.clock() - self.t_boot) * 1000) & 0xFFFFFFFF
        if sp.kind == "accel":
            vals = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, x[0], x[1], x[2])
        elif sp.kind == "pva":
            vals = (*x, *sp.velocity_ned, *sp.accel_ned)
        else:
            vals = (0.0, 0.0, 0.0, x[0], x[1], x[2], 0.0, 0.0, 0.0)
        self._send(
            self.codec.set_position_target_local_ned_encode(
                t_ms,
                c.target_system_id,
                c.target_component_id,
                MAV_FRAME_LOCAL_NED,
                sp.type_mask,
                *vals,
                0.0,
                0.0,
            )
        )
        self.last_setpoint_s = self.clock()
        self.setpoints_sent += 1
        self._status_setpoints += 1

    def _status(self, now: float) -> None:
        period = self.cfg.tick.status_period_s
        elapsed = period if self._next_status_s == 0.0 else now - (self._next_status_s - period)
        self._next_status_s = now + period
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
            fields["telemetry_age_s"] = round(now - last.received_s, 3)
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
        self.log.info("status", **fields)

    # ===================================================================== planning

    def _maybe_plan(self, fresh: VehicleState | None) -> None:
        if self.planning or not self.link_up or fresh is None:
            return
        if self.plan is not None:
            self._event(Event.READY, "autopilot, telemetry and flight plan ready")
            return
        self.planning = True
        self._spawn(self._plan(fresh))

    async def _plan(self, fresh: VehicleState) -> None:
        try:
            t0 = time.perf_counter()
            self.mission = await self._keepout()
            plan = await asyncio.to_thread(prepare_flight, self.mission, fresh.position_m, self.cfg)
            dt = time.perf_counter() - t0
        except (FlightPlanError, KeepoutError) as exc:
            self._event(Event.PLAN_FAILED, str(exc))
            return
        except Exception as exc:
            self.log.exception("plan_error", error=repr(exc))
            self._event(Event.PLAN_FAILED, f"planning failed: {exc!r}")
            return
        finally:
            self.planning = False
        self.plan = plan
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
            plan_time_s=round(dt, 3),
        )
        if plan.speed_limited:
            self.log.warning(
                "speed_limited",
                reason="the mission's speed does not fit the "
                "vehicle's acceleration limit; flying slower",
                **fields,
            )
        else:
            self.log.info("flight_plan", **fields)
        if self.sup.state is State.CONNECTING and self.filter.fresh(self.clock()) is not None:
            self._event(Event.READY, "autopilot, telemetry and flight plan ready")

    async def _keepout(self) -> Mission:
        """The mission with the obstacles `keepout.obstacles_from` asks for (runtime/keepout.py):
        the vehicle's fence and/or geodetic fields placed about its own origin; logged."""
        k, c = self.cfg.keepout, self.cfg.connection
        assert self.flavor is not None

        def send(data: bytes) -> None:
            if self.link is not None:
                self.link.send(data)
            if self.tlog is not None:
                self.tlog.write(data)

        def subscribe(callback):
            self._listeners.append(callback)
            return lambda: self._listeners.remove(callback)

        mission, lines = await resolve_keepout(
            self.mission_file,
            obstacles_from=k.obstacles_from,
            autopilot=self.flavor.value,
            send=send,
            subscribe=subscribe,
            codec=self.codec,
            target_system=c.target_system_id,
            target_component=c.target_component_id,
            origin_timeout_s=k.origin_timeout_s,
            fence_timeout_s=k.fence_timeout_s,
            fence_retries=k.fence_retries,
            clock=self.clock,
        )
        for line in lines:
            self.log.info("keepout", obstacles_from=k.obstacles_from, detail=line)
        return mission

    # ===================================================================== commands

    def _spawn(self, coro) -> asyncio.Task:
        task = asyncio.get_running_loop().create_task(coro)
        self._bg.add(task)
        task.add_done_callback(self._bg.discard)
        return task

    def _params(self, *given: float) -> tuple[float, ...]:
        fill = math.nan if self.flavor is Autopilot.PX4 else 0.0
        return tuple(given) + (fill,) * (7 - len(given))

    def _send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        c = self.cfg.connection
        self._send(
            self.codec.command_long_encode(
                c.target_system_id,
                c.target_component_id,
                command,
                confirmation,
                *self._params(*params),
            )
        )

    async def _command(
        self, command: int, *params: float, retries: int | None = None, name: str = ""
    ) -> int:
        """Send a COMMAND_LONG until acknowledged; the MAV_RESULT. Raises CommandFailed when
        there is no ACK after the retries."""
        e = self.cfg.engage
        retries = e.command_retries if retries is None else retries
        for attempt in range(retries + 1):
            fut = asyncio.get_running_loop().create_future()
            self._acks[command] = fut
            self._send_command(command, *params, confirmation=attempt)
            try:
                return await asyncio.wait_for(fut, e.command_timeout_s)
            except TimeoutError:
                continue
            finally:
                self._acks.pop(command, None)
        raise CommandFailed(f"{name or command}: no COMMAND_ACK after {retries + 1} attempts")

    async def _set_mode(self, mode: str, retries: int | None = None) -> None:
        assert self.flavor is not None
        armed = bool(self.status and self.status.armed)
        result = await self._command(
            MAV_CMD_DO_SET_MODE,
            *set_mode_params(self.flavor, mode, armed=armed)[:3],
            retries=retries,
            name=f"set mode {mode}",
        )
        if result != MAV_RESULT_ACCEPTED:
            raise CommandFailed(f"set mode {mode} refused: {self._result(result)}")

    def _result(self, result: int) -> str:
        text = MAV_RESULT_NAMES.get(result, str(result))
        if self.statustexts:
            text += f" ({self.statustexts[-1]})"
        return text

    async def _arm(self) -> None:
        deadline = self.clock() + self.cfg.engage.timeout_s
        while True:
            result = await self._command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, name="arm")
            if result == MAV_RESULT_ACCEPTED:
                return
            reason = self._result(result)
            if self.clock() + self.cfg.engage.arm_retry_period_s > deadline:
                raise CommandFailed(f"arming refused for {self.cfg.engage.timeout_s:g} s: {reason}")
            self.log.info("arm_refused", reason=reason, retry_s=self.cfg.engage.arm_retry_period_s)
            await asyncio.sleep(self.cfg.engage.arm_retry_period_s)

    async def _wait_status(self, predicate, what: str, timeout_s: float = 5.0) -> None:
        deadline = self.clock() + timeout_s
        while not (self.status is not None and predicate(self.status)):
            if self.clock() > deadline:
                raise CommandFailed(f"the HEARTBEAT did not show {what} within {timeout_s:g} s")
            await asyncio.sleep(0.02)

    async def _engage_auto(self) -> None:
        """engage: auto. PX4: prestream, OFFBOARD, arm. ArduPilot: GUIDED, arm, NAV_TAKEOFF."""
        assert self.flavor is not None and self.plan is not None
        offboard = FLAVOR_MODES[self.flavor].offboard
        try:
            if self.flavor is Autopilot.PX4:
                await asyncio.sleep(self.cfg.engage.prestream_s)  # the tick streams a hold
                await self._set_mode(offboard)
                await self._wait_status(lambda s: s.mode == offboard, offboard)
                await self._arm()
                await self._wait_status(lambda s: s.armed, "armed")
                self._event(Event.ENGAGED, f"armed in {offboard}")
            else:
                await self._set_mode(offboard)
                await self._wait_status(lambda s: s.mode == offboard, offboard)
                await self._arm()
                await self._wait_status(lambda s: s.armed, "armed")
                await self._takeoff_command()
                self._event(Event.ENGAGED, f"armed in {offboard}, taking off")
        except CommandFailed as exc:
            self._event(Event.COMMAND_REJECTED, str(exc))

    async def _operator_takeoff(self) -> None:
        """After a pilot's engagement: ArduPilot on the ground takes off with NAV_TAKEOFF."""
        if self.flavor is not Autopilot.ARDUPILOT or self._airborne():
            return
        try:
            await self._takeoff_command()
        except CommandFailed as exc:
            self._event(Event.COMMAND_REJECTED, str(exc))

    async def _takeoff_command(self) -> None:
        assert self.plan is not None
        last = self.filter.last
        z = last.position_m[2] if last is not None else 0.0
        climb = max(1.0, self.plan.takeoff_altitude_m - z)  # NAV_TAKEOFF: above home [m]
        self.takeoff_commanded = True
        result = await self._command(MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, climb, name="takeoff")
        if result != MAV_RESULT_ACCEPTED:
            raise CommandFailed(f"takeoff refused: {self._result(result)}")

    # ===================================================================== results

    def _exit_code(self) -> int:
        final = self.sup.final
        if self.internal_error is not None or final is None:
            return EXIT_FAILURE
        if final.target is State.STOPPED:
            return EXIT_OK
        if final.target is State.COMPLETE:
            return EXIT_OK if self._reached() else EXIT_FAILURE
        return EXIT_USAGE if final.event is Event.PLAN_FAILED else EXIT_FAILURE

    def _reached(self) -> bool:
        ctrl = self.controller
        return bool(
            ctrl
            and ctrl.record.arrived_s is not None
            and ctrl.record.miss_distance_m <= self.cfg.control.reach_tolerance_m
            and not ctrl.monitor.breached  # never "complete" inside an obstacle's margin
        )

    def _exit_reason(self) -> str:
        final = self.sup.final
        if self.internal_error is not None:
            return f"internal error: {self.internal_error}; asked the autopilot to hold"
        if final is None:
            return "stopped without a final state"
        if final.target is State.COMPLETE and not self._reached():
            miss = self.controller.record.miss_distance_m if self.controller else math.nan
            return (
                f"destination passed {miss:.2f} m away (> reach_tolerance_m "
                f"{self.cfg.control.reach_tolerance_m:g} m)"
            )
        return final.reason

    def _summary(self, code: int) -> dict[str, Any]:
        final = self.sup.final
        out: dict[str, Any] = {
            "exit_code": code,
            "final_state": self.sup.state.value,
            "reason": self._exit_reason(),
            "reached": self._reached(),
        }
        ctrl = self.controller
        if ctrl is not None:
            rec = ctrl.record
            if rec.accelerating_started_s is not None and rec.arrived_s is not None:
                out["time_s"] = round(rec.arrived_s - rec.accelerating_started_s, 2)
            if rec.guiding_started_s is not None and rec.arrived_s is not None:
                out["guided_time_s"] = round(rec.arrived_s - rec.guiding_started_s, 2)
            out["miss_distance_m"] = _r(rec.miss_distance_m)
            out["final_heading_error_deg"] = _r(rec.final_heading_error_deg)
            if ctrl.plan.dim == 3:
                out["final_pitch_error_deg"] = _r(rec.final_pitch_error_deg)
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
        out["missed_deadlines"] = self._sched.missed if self._sched is not None else 0
        out["setpoints_sent"] = self.setpoints_sent
        out["tick_lateness_ms"] = self.lateness_s.summary(1e3)
        out["tick_period_error_ms"] = self.period_err_s.summary(1e3)
        out["tick_wake_late_ms"] = self.wake_late_s.summary(1e3)
        out["latency_ms"] = self.latency_s.summary(1e3)
        out["latency_cpu_ms"] = self.latency_cpu_s.summary(1e3)
        out["tick_cpu_us"] = self.tick_cpu_s.summary(1e6, 1)
        cpu = time.process_time() - self._cpu0
        out["process_cpu_s"] = round(cpu, 3)
        # CPU of the whole process (receive, tick, heartbeat, logging) while commanding
        n = self.tick_cpu_s.count
        out["engaged_cpu_per_tick_us"] = round(self._cpu_engaged_s / max(n, 1) * 1e6, 1)
        out["engaged_cpu_percent"] = round(
            100.0 * self._cpu_engaged_s / max(self._wall_engaged_s, 1e-9), 2
        )
        out["telemetry_accepted"] = self.filter.accepted
        out["telemetry_rejected"] = dict(self.filter.rejected)
        out["foreign_heartbeats"] = self.foreign_heartbeats
        out["codec"] = self.codec.counters.as_dict()
        out["guidance_errors"] = self.guidance_errors
        if final is not None:
            out["final_event"] = final.event.value
        out["transitions"] = [f"{t.source.value}->{t.target.value}" for t in self.sup.history]
        return out


def _r(x: float | None, digits: int = 3) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return round(x, digits)
