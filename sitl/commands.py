"""The built-in vehicle's answers to commands and requests: COMMAND_LONG/INT (arming,
modes, take-off, streams), parameters, the fence mission protocol, PING and TIMESYNC.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    UnknownModeError,
)

from . import telemetry
from .config import FenceCircle
from .fence import FenceItem
from .flavors import (
    ATTITUDE,
    AUTOPILOT_VERSION,
    EXTENDED_SYS_STATE,
    GLOBAL_POSITION_INT,
    HOME_POSITION,
    LOCAL_POSITION_NED,
    STREAMABLE,
    SYS_STATUS,
)
from .outgoing import Out
from .params import from_wire, wire_value

M = mavlink2
Msg = mavlink2.MAVLink_message

FORCE_MAGIC = 21196.0  # COMPONENT_ARM_DISARM param2: force arm/disarm


# REQUEST_DATA_STREAM groups (ArduPilot's SRx_ streams), for MAVProxy-style clients.
_DATA_STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (SYS_STATUS, EXTENDED_SYS_STATE),
    M.MAV_DATA_STREAM_POSITION: (LOCAL_POSITION_NED, GLOBAL_POSITION_INT),
    M.MAV_DATA_STREAM_EXTRA1: (ATTITUDE,),
}
_DATA_STREAMS[M.MAV_DATA_STREAM_ALL] = tuple(x for v in _DATA_STREAMS.values() for x in v)


class Commands:
    """COMMAND_LONG/INT, parameters, fence missions, PING, TIMESYNC (mixed into Vehicle)."""

    def _for_us(self, msg: Msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, 1)

    def _on_heartbeat(self, msg, now_s, link, out) -> None:
        # ArduPilot routes other systems' HEARTBEATs to its other links (the GCS's, per trace).
        forward = self.flavor.forwards_heartbeats and msg.get_srcSystem() != self.system_id
        if forward and len(self.streams) > 1:
            out.append(Out(None, None, raw=bytes(msg.get_msgbuf()), exclude_link=link))

    def _on_command_long(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        params = (
            msg.param1,
            msg.param2,
            msg.param3,
            msg.param4,
            msg.param5,
            msg.param6,
            msg.param7,
        )
        self._command(msg, msg.command, params, now_s, link, out)

    def _on_command_int(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(msg, msg.command, params, now_s, link, out)

    def _command(self, msg, cmd: int, p: tuple[float, ...], now_s, link, out) -> None:
        f, t = self.flavor, self.flavor.texts
        ack = lambda result: self._ack(out, msg, link, cmd, result)  # noqa: E731
        text_link = link if f.refusal_text_to_sender else None
        accepted = M.MAV_RESULT_ACCEPTED
        if cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = math.isclose(_f(p[1]), FORCE_MAGIC)
            if _f(p[0]) == 1.0:
                result, text = self._arm(now_s, force)
                ack(result)
                if text:
                    self._text(M.MAV_SEVERITY_CRITICAL, text, text_link)
            elif _f(p[0]) == 0.0:
                if not self.armed:
                    ack(accepted)
                elif self.airborne and not force:
                    ack(f.arm_refused_result)
                    self._text(M.MAV_SEVERITY_CRITICAL, t.disarm_refused_flying)
                else:
                    self._disarm(now_s, "command")
                    ack(accepted)
            else:
                ack(M.MAV_RESULT_DENIED)
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            try:
                mode = f.policy.mode_from_set_mode_params(_f(p[0]), _f(p[1]), p[2])
            except (UnknownModeError, ValueError, OverflowError):
                ack(f.bad_mode_result)
                return
            result, refusal = self._request_mode(mode, now_s)
            if f.set_mode_early_ack is not None:
                ack(f.set_mode_early_ack)  # PX4: first ACCEPTED, then the real result
            ack(result)
            if refusal:
                self._text(f.mode_refusal_severity, refusal, link)
        elif cmd == M.MAV_CMD_NAV_TAKEOFF:
            self._cmd_takeoff(p, now_s, link, ack)
        elif cmd in (M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            mode = f.land_mode if cmd == M.MAV_CMD_NAV_LAND else f.rtl_mode
            result, _ = self._request_mode(mode, now_s)
            ack(accepted if result == accepted else M.MAV_RESULT_FAILED)
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._cmd_interval(p, now_s, link, ack)
        elif cmd == M.MAV_CMD_REQUEST_MESSAGE:
            self._cmd_request_message(_msg_id(p[0]), now_s, link, ack, out)
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            ack(accepted)
            out.append(Out(telemetry.build(self, AUTOPILOT_VERSION, now_s), link))
        elif cmd == M.MAV_CMD_GET_HOME_POSITION:
            ack(accepted)
            m = telemetry.build(self, HOME_POSITION, now_s)
            if m is not None:
                out.append(Out(m, link))
        else:
            ack(M.MAV_RESULT_UNSUPPORTED)

    def _cmd_takeoff(self, p, now_s, link, ack) -> None:
        f = self.flavor
        if f.takeoff_needs_offboard_mode:
            # Copter do_user_takeoff: GUIDED (or a takeoff-capable mode), armed, still landed;
            # param7 is the altitude above home.
            alt = _f(p[6])
            # inf would be a climb that never ends: refused like a negative altitude.
            ok = self.mode == f.offboard_mode and self.armed and not self.airborne
            ok = ok and math.isfinite(alt) and alt > 0
            if not ok:
                ack(M.MAV_RESULT_FAILED)
                return
            self._start_takeoff(now_s, alt)
            ack(M.MAV_RESULT_ACCEPTED)
            return
        # PX4: param7 is the AMSL altitude (NaN: MIS_TAKEOFF_ALT above home).
        alt_amsl = p[6]
        if alt_amsl is None or not math.isfinite(alt_amsl):
            rel = self._p("MIS_TAKEOFF_ALT")
        else:
            rel = alt_amsl - self.home[2] if f.takeoff_alt_amsl else alt_amsl
        if not self.ekf_ready:
            ack(M.MAV_RESULT_TEMPORARILY_REJECTED)
            return
        assert f.takeoff_mode is not None
        self._user_mode_change(f.takeoff_mode)
        self._enter_mode(f.takeoff_mode, now_s)
        self._start_takeoff(now_s, max(rel, 1.0))
        ack(M.MAV_RESULT_ACCEPTED)

    def _cmd_interval(self, p, now_s, link, ack) -> None:
        mid, interval_us = _msg_id(p[0]), _f(p[1])
        if mid not in STREAMABLE or mid in self.flavor.denied_streams:
            self._unknown_stream(mid, link, ack, self.flavor.unknown_interval_result)
            return
        table = self.streams.setdefault(link, {})
        if interval_us < 0:
            table.pop(mid, None)
        else:
            if interval_us == 0:
                hz = self.flavor.default_rate_hz.get(mid, 1.0)
                if hz <= 0:
                    table.pop(mid, None)
                    ack(M.MAV_RESULT_ACCEPTED)
                    return
                interval_s = 1.0 / hz
            else:
                interval_s = max(interval_us / 1e6, 1.0 / self.flavor.max_stream_hz)
            table[mid] = [interval_s, now_s]
        ack(M.MAV_RESULT_ACCEPTED)

    def _cmd_request_message(self, mid, now_s, link, ack, out) -> None:
        if mid == AUTOPILOT_VERSION or (
            mid in STREAMABLE and mid not in self.flavor.denied_streams
        ):
            ack(M.MAV_RESULT_ACCEPTED)
            m = telemetry.build(self, mid, now_s)
            if m is not None:  # HOME_POSITION before home is set: accepted, nothing sent (trace)
                out.append(Out(m, link))
            return
        if mid == 0:
            ack(M.MAV_RESULT_ACCEPTED)
            out.append(Out(self._heartbeat(now_s), link))
            return
        self._unknown_stream(mid, link, ack, M.MAV_RESULT_DENIED)

    def _unknown_stream(self, mid: int, link: int, ack, result: int) -> None:
        ack(result)
        text = self.flavor.texts.unknown_stream
        if text:
            self._text(M.MAV_SEVERITY_INFO, text.format(mid=mid), link)

    def _on_request_data_stream(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg) or msg.req_stream_id not in _DATA_STREAMS:
            return
        table = self.streams.setdefault(link, {})
        for mid in _DATA_STREAMS[msg.req_stream_id]:
            if msg.start_stop == 0 or msg.req_message_rate == 0:
                table.pop(mid, None)
            else:
                table[mid] = [1.0 / min(msg.req_message_rate, self.flavor.max_stream_hz), now_s]

    def _param_value(self, name: str, index: int) -> Msg:
        spec = self.params.specs[name]
        value = wire_value(self.params[name], spec.mav_type, bytewise=self.flavor.params_bytewise)
        return M.MAVLink_param_value_message(
            name.encode(), value, spec.mav_type, len(self.params.names), index
        )

    def _on_param_request_read(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        name = _name(msg.param_id)
        if msg.param_index >= 0:
            if msg.param_index >= len(self.params.names):
                return
            name = self.params.names[msg.param_index]
        if name not in self.params:
            return  # no reply at all (ArduCopter 4.7, per trace)
        by_name = msg.param_index < 0
        index = (
            65535
            if by_name and self.flavor.param_read_index_unknown
            else self.params.names.index(name)
        )
        out.append(Out(self._param_value(name, index), link))

    def _on_param_request_list(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        for i, name in enumerate(self.params.names):
            out.append(Out(self._param_value(name, i), link))

    def _on_param_set(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        name = _name(msg.param_id)
        if name not in self.params or name in ("MAV_SYSID", "MAV_SYS_ID", "FENCE_TOTAL"):
            if name in self.params:  # read-only here: answer with the unchanged value
                out.append(Out(self._param_value(name, self.params.names.index(name)), link))
            return
        spec = self.params.specs[name]
        value = from_wire(msg.param_value, spec.mav_type, bytewise=self.flavor.params_bytewise)
        self.params.set(name, value)
        # Both autopilots broadcast the new value on every link.
        out.append(Out(self._param_value(name, self.params.names.index(name))))

    @property
    def fence(self) -> list[FenceItem]:
        return self.fence_server.items

    def fence_circles(self) -> list[FenceCircle]:
        return self.fence_server.circles()

    def _sync_fence_param(self) -> None:
        if "FENCE_TOTAL" in self.params:
            self.params.values["FENCE_TOTAL"] = float(len(self.fence_server.items))

    def _on_mission(self, msg, now_s, link, out) -> None:
        if not self._for_us(msg):
            return
        event = self.fence_server.handle(msg, now_s, link, out)
        if event:
            self.events.append(event)
        self._sync_fence_param()

    def _on_ping(self, msg, now_s, link, out) -> None:
        if msg.target_system == 0:
            out.append(
                Out(
                    M.MAVLink_ping_message(
                        msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                    ),
                    link,
                )
            )

    def _on_timesync(self, msg, now_s, link, out) -> None:
        if msg.tc1 == 0:
            out.append(
                Out(M.MAVLink_timesync_message(int((now_s - self.boot_s) * 1e9), msg.ts1), link)
            )


def _f(value: float) -> float:
    """A command parameter as a float, NaN replaced by 0 (PX4 sends NaN for unused params)."""
    return 0.0 if value is None or value != value else float(value)


def _msg_id(value: float) -> int:
    """A message-id command parameter as an int; -1 (no such message) when it cannot be one.

    A peer may send inf or 1e38 here: the command must still get its DENIED ack.
    """
    v = _f(value)
    return int(v) if 0.0 <= v < 1 << 24 else -1


def _name(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode(errors="replace")
    return str(param_id).split("\x00", 1)[0]
