"""In-memory pairing of a companion-side codec with the built-in vehicle (injected clock).

Every message goes through the real codec both ways: the test's `MavCodec(255, 190)` encodes,
the vehicle-side `MavCodec(1, 1)` decodes, the vehicle answers, and the answers are encoded by
the vehicle's codec and decoded by the test's. No sockets, no sleeping: `run(seconds)` steps
the vehicle's clock.
"""

from __future__ import annotations

import math
from dataclasses import replace

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import (
    TYPE_MASK_ACCEL_ONLY,
    Autopilot,
    set_mode_params,
)
from genex_companion.mavlink.codec import MavCodec
from genex_sitl.config import VehicleConfig
from genex_sitl.server import UNSIGNED_ALLOWED
from genex_sitl.vehicle import Vehicle

M = mavlink2
STEP_S = 0.01


def config(**flavor_overrides) -> VehicleConfig:
    """Defaults with short, deterministic boot timings for tests."""
    cfg = VehicleConfig()
    return replace(
        cfg,
        px4=replace(cfg.px4, ekf_ready_s=1.0, attitude_ready_s=0.5, **flavor_overrides),
        ardupilot=replace(cfg.ardupilot, ekf_ready_s=2.0, attitude_ready_s=1.0, **flavor_overrides),
    )


class Pair:
    """A companion (sysid 255/190 by default) talking to a vehicle over link 0, in memory."""

    def __init__(
        self,
        autopilot: Autopilot,
        cfg: VehicleConfig | None = None,
        *,
        signing_key: bytes | None = None,
        companion_key: bytes | None = None,
        links: int = 1,
    ) -> None:
        self.autopilot = autopilot
        self.t = 0.0
        self.vehicle = Vehicle(autopilot, cfg or config(), now_s=0.0)
        # The same unsigned-allowed ids as the real runner (HEARTBEAT, RADIO_STATUS, ...).
        self.rx = [
            MavCodec(1, 1, signing_key=signing_key, unsigned_allowed_ids=UNSIGNED_ALLOWED,
                     datagrams=True)  # each send is one datagram, as over UDP
            for _ in range(links)
        ]
        self.tx = [MavCodec(1, 1, signing_key=signing_key) for _ in range(links)]
        self.gcs = [MavCodec(255, 190 - i, signing_key=companion_key) for i in range(links)]
        for i in range(links):
            self.vehicle.add_link(i)
        self.inbox: list[list[tuple[float, object]]] = [[] for _ in range(links)]

    # plumbing --------------------------------------------------------------------------
    def _deliver(self, outs) -> None:
        for o in outs:
            targets = range(len(self.tx)) if o.link is None else (o.link,)
            for j in targets:
                if j == o.exclude_link:
                    continue
                data = o.raw if o.raw is not None else self.tx[j].encode(o.msg)
                for m in self.gcs[j].decode(data):
                    self.inbox[j].append((self.t, m))

    def send(self, msg, link: int = 0) -> list:
        """Encode with the companion codec, decode at the vehicle, return what came back."""
        before = len(self.inbox[link])
        for m in self.rx[link].decode(self.gcs[link].encode(msg)):
            self._deliver(self.vehicle.handle(m, self.t, link))
        return [m for _, m in self.inbox[link][before:]]

    def send_bytes(self, data: bytes, link: int = 0) -> None:
        for m in self.rx[link].decode(data):
            self._deliver(self.vehicle.handle(m, self.t, link))

    def run(self, seconds: float, *, every=None) -> None:
        """Advance the clock; `every(t)` is called each step (to stream setpoints)."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = round(self.t + STEP_S, 6)
            if every is not None:
                every(self.t)
            self._deliver(self.vehicle.tick(self.t))

    def received(self, kind: str, link: int = 0, since: float = -1.0) -> list:
        return [m for t, m in self.inbox[link] if m.get_type() == kind and t >= since]

    def last(self, kind: str, link: int = 0):
        msgs = self.received(kind, link)
        return msgs[-1] if msgs else None

    @property
    def c(self) -> MavCodec:
        return self.gcs[0]

    # conveniences ----------------------------------------------------------------------
    def command(self, command: int, *params: float, link: int = 0):
        """COMMAND_LONG; returns the matching COMMAND_ACK (or None)."""
        p = list(params) + [0.0] * (7 - len(params))
        back = self.send(self.gcs[link].command_long_encode(1, 1, command, 0, *p), link)
        acks = [m for m in back if m.get_type() == "COMMAND_ACK" and m.command == command]
        return acks[0] if acks else None

    def set_mode(self, mode: str, link: int = 0):
        p = set_mode_params(self.autopilot, mode, armed=self.vehicle.armed)
        return self.command(M.MAV_CMD_DO_SET_MODE, *p, link=link)

    def arm(self):
        return self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def setpoint(
        self,
        *,
        mask: int = TYPE_MASK_ACCEL_ONLY,
        frame: int = 1,
        pos=(0.0, 0.0, 0.0),
        vel=(0.0, 0.0, 0.0),
        acc=(0.0, 0.0, 0.0),
        yaw: float = 0.0,
        yaw_rate: float = 0.0,
    ) -> None:
        self.send(
            self.c.set_position_target_local_ned_encode(
                int(self.t * 1000), 1, 1, frame, mask, *pos, *vel, *acc, yaw, yaw_rate
            )
        )

    def stream(self, seconds: float, rate_hz: float = 20.0, **setpoint) -> None:
        """Send the same setpoint at rate_hz for `seconds` while time runs."""
        period = 1.0 / rate_hz
        state = {"next": self.t}

        def every(t: float) -> None:
            if t >= state["next"] - 1e-9:
                self.setpoint(**setpoint)
                state["next"] += period

        self.run(seconds, every=every)

    def airborne(self, alt_m: float = 5.0) -> None:
        """Boot, arm and climb to alt_m the flavor's way, ready for setpoints."""
        self.run(2.5)
        if self.autopilot is Autopilot.ARDUPILOT:
            assert self.set_mode("GUIDED").result == 0
            assert self.arm().result == 0
            assert self.command(M.MAV_CMD_NAV_TAKEOFF, *[0.0] * 6, alt_m).result == 0
            self.run(15.0)
        else:
            self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            amsl = self.vehicle.home[2] + alt_m
            nan = math.nan
            assert (
                self.command(M.MAV_CMD_NAV_TAKEOFF, nan, nan, nan, nan, nan, nan, amsl).result == 0
            )
            self.run(10.0)
        assert abs(-self.vehicle.body.down_m - alt_m) < 0.3

    @property
    def body(self):
        return self.vehicle.body

    @property
    def mode(self) -> str:
        return self.vehicle.mode
