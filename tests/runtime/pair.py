"""The companion core paired with the built-in vehicle in memory, on one injected clock.

Every frame goes through the shared codec both ways: the core's MavCodec encodes what it sends,
the vehicle's codec decodes it, the vehicle's answers are encoded and decoded again by the
core's codec. No sockets, no sleeping, no threads: `run(seconds)` advances the clock in
STEP_S steps, ticking the vehicle every step and the core at its tick rate. Planning jobs run
inline (or are held back to simulate a planner that never returns). A second link on the
vehicle plays a GCS or a pilot.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import Autopilot, set_mode_params
from genex_companion.mavlink.codec import MavCodec
from genex_companion.mission import Mission, load_mission
from genex_companion.runtime.companion import Companion
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.outputs import (
    CancelPlanning,
    Entered,
    Finished,
    Log,
    ReopenLink,
    Send,
    StartPlanning,
)
from genex_sitl.server import UNSIGNED_ALLOWED
from genex_sitl.vehicle import Vehicle
from tests.sitl.harness import config as vehicle_config

M = mavlink2
STEP_S = 0.01
LOW_MISSION = "config/missions/paper-2d-two.yaml"


def low_mission() -> Mission:
    """The paper's two-obstacle map flown at 3 m (a short climb)."""
    m = load_mission(LOW_MISSION)
    return replace(m, altitude_m=3.0)


def companion_config(mode: str = "auto", **sections) -> CompanionConfig:
    """Defaults with engage.mode and any section replaced: section=dict(field=value)."""
    cfg = CompanionConfig().with_overrides(engage=mode)
    for name, values in sections.items():
        cfg = replace(cfg, **{name: replace(getattr(cfg, name), **values)})
    return cfg


class CorePair:
    """A Companion core and a genex_sitl Vehicle on link 0; a GCS on link 1."""

    def __init__(
        self,
        autopilot: Autopilot,
        mission: Mission | None = None,
        cfg: CompanionConfig | None = None,
        *,
        vehicle_cfg=None,
        hold_planning: bool = False,
        vehicle_system_id: int = 1,
    ) -> None:
        self.autopilot = autopilot
        self.t = 0.0
        self.cfg = cfg or companion_config()
        self.vehicle = Vehicle(autopilot, vehicle_cfg or vehicle_config(), now_s=0.0)
        self.vehicle.add_link(0)
        self.vehicle.add_link(1)
        self.v_rx = MavCodec(1, 1, unsigned_allowed_ids=UNSIGNED_ALLOWED)
        # the vehicle's frames carry this system id (a stock PX4 instance 2 says 3)
        self.v_tx = MavCodec(vehicle_system_id, 1)
        c = self.cfg.connection
        self.codec = MavCodec(c.system_id, c.component_id)
        self.gcs = MavCodec(255, 190)
        self.core = Companion(mission or low_mission(), self.cfg, self.codec, 0.0)
        self.hold_planning = hold_planning
        self.held_jobs: list[StartPlanning] = []
        self.cancelled: list[int] = []
        self.logs: list[Log] = []
        self.sent: list[tuple[float, object]] = []  # (t, decoded message) the core sent
        self.gcs_inbox: list = []
        self.finished: Finished | None = None
        self.reopen: list[str] = []
        self.link_up = True  # False: nothing passes either way
        self.drop_to_core: set[str] = set()  # message types not delivered to the core
        self.gcs_streams = False  # True: the GCS streams velocity-zero setpoints at 20 Hz
        self._queue: deque = deque()
        self._next_tick_s = 0.0
        self.period_s = self.cfg.tick.period_s

    # ------------------------------------------------------------------ plumbing
    def _apply(self, outputs: list) -> None:
        for o in outputs:
            if isinstance(o, Send):
                for m in MavCodec(0, 0).decode(o.data):
                    self.sent.append((self.t, m))
                if self.link_up:
                    self._queue.append(("vehicle", o.data))
            elif isinstance(o, Log):
                self.logs.append(o)
            elif isinstance(o, StartPlanning):
                if self.hold_planning:
                    self.held_jobs.append(o)
                else:
                    self._run_job(o)
            elif isinstance(o, CancelPlanning):
                self.cancelled.append(o.job_id)
            elif isinstance(o, ReopenLink):
                self.reopen.append(o.reason)
            elif isinstance(o, Finished):
                self.finished = o
            elif isinstance(o, Entered):
                pass
        self._drain()

    def _run_job(self, job: StartPlanning) -> None:
        try:
            plan, error = job.job(*job.args), None
        except Exception as exc:
            plan, error = None, exc
        self._apply(self.core.planned(job.job_id, plan, error, self.t))

    def _drain(self) -> None:
        while self._queue:
            where, data = self._queue.popleft()
            if where == "vehicle":
                for m in self.v_rx.decode(data):
                    self._vehicle_out(self.vehicle.handle(m, self.t, 0))
            else:
                for m in self.codec.decode(data):
                    if where == "core" and m.get_type() in self.drop_to_core:
                        continue
                    self._apply(self.core.handle(m, self.t))

    def _vehicle_out(self, outs) -> None:
        for o in outs:
            targets = (0, 1) if o.link is None else (o.link,)
            for link in targets:
                if link == o.exclude_link:
                    continue
                data = o.raw if o.raw is not None else self.v_tx.encode(o.msg)
                if link == 0 and self.link_up:
                    self._queue.append(("core", data))
                elif link == 1:
                    self.gcs_inbox.extend(self.gcs.decode(data))

    def deliver(self, data: bytes) -> None:
        """Bytes the core receives as if from the link (forged or junk; never dropped)."""
        self._queue.append(("forged", data))
        self._drain()

    def close_link(self, reason: str = "connection reset by peer") -> None:
        """The transport closes the link (a stream link's peer went away)."""
        self.link_up = False
        self._apply(self.core.link_closed(reason, self.t))

    def release_planning(self) -> None:
        """Answer the held planning jobs now."""
        jobs, self.held_jobs = self.held_jobs, []
        for job in jobs:
            self._run_job(job)

    def run(self, seconds: float, until=None) -> bool:
        """Advance the clock; stop early when `until()` is true or the run finished."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = round(self.t + STEP_S, 6)
            if self.gcs_streams and round(self.t / STEP_S) % 5 == 0:
                self._gcs_setpoint()
            self._vehicle_out(self.vehicle.tick(self.t))
            self._drain()
            if self.t >= self._next_tick_s - 1e-9:
                self._next_tick_s += self.period_s
                self._apply(self.core.tick(self.t))
            if self.finished is not None or (until is not None and until()):
                return True
        return until is not None and until()

    def run_until_state(self, state: str, seconds: float) -> bool:
        return self.run(seconds, until=lambda: self.state == state)

    # ------------------------------------------------------------------ the operator's side
    def signal(self, name: str) -> None:
        self._apply(self.core.stop(name, self.t))

    def gcs_command(self, command: int, *params: float) -> None:
        fill = math.nan if self.autopilot is Autopilot.PX4 else 0.0
        p = list(params) + [fill] * (7 - len(params))
        data = self.gcs.encode(self.gcs.command_long_encode(1, 1, command, 0, *p))
        for m in self.v_rx.decode(data):
            self._vehicle_out(self.vehicle.handle(m, self.t, 1))
        self._drain()

    def _gcs_setpoint(self) -> None:
        msg = self.gcs.set_position_target_local_ned_encode(
            int(self.t * 1000), 1, 1, 1, 3527, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
        )
        for m in self.v_rx.decode(self.gcs.encode(msg)):
            self._vehicle_out(self.vehicle.handle(m, self.t, 1))

    def gcs_set_mode(self, mode: str) -> None:
        p = set_mode_params(self.autopilot, mode, armed=self.vehicle.armed)
        self.gcs_command(M.MAV_CMD_DO_SET_MODE, *p)

    # ------------------------------------------------------------------ what happened
    @property
    def state(self) -> str:
        return self.core.sup.state.value

    def states(self) -> list[str]:
        return [t.target.value for t in self.core.sup.history]

    def events(self, name: str) -> list[Log]:
        return [r for r in self.logs if r.event == name]

    def commands_sent(self, since_s: float = -1.0) -> list[int]:
        return [
            int(m.command)
            for t, m in self.sent
            if t >= since_s and m.get_type() == "COMMAND_LONG" and m.command != 511
        ]

    def setpoints_sent(self, since_s: float = -1.0) -> int:
        return sum(
            1
            for t, m in self.sent
            if t >= since_s and m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        )
