"""Planning: from the live state to a flight plan, with one deadline for all of it (pure).

    ORIGIN  the vehicle's EKF origin (keepout.OriginRequest), when the fence or a geodetic
            mission needs it
    FENCE   the autopilot's fence (mavlink.fence.FenceDownload), when obstacles_from asks for it
    ROUTE   the keep-out result placed (keepout.mission_for_vehicle) and the route planned
            (flightplan.prepare_flight) in the runner's worker: a StartPlanning job

`planning.timeout_s` bounds the whole; past it the job is cancelled and the outcome is
PLAN_TIMEOUT. The runner's worker can be cancelled at any time (CancelPlanning) and a stale
job's result is ignored. The outcome is one (event, reason): READY (the plan is in `plan`),
PLAN_FAILED, PLAN_TIMEOUT, or TELEMETRY_IMPLAUSIBLE (the live start is outside the placed
mission's area).
"""

from __future__ import annotations

import itertools

from genex_companion.mavlink.fence import FenceDownload
from genex_companion.mission import Mission
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.flightplan import FlightPlan, FlightPlanError, prepare_flight
from genex_companion.runtime.keepout import (
    KeepoutError,
    OriginRequest,
    mission_for_vehicle,
    needs_vehicle,
)
from genex_companion.runtime.obstacles import mission_area
from genex_companion.runtime.outputs import CancelPlanning, Log, Send, StartPlanning
from genex_companion.runtime.statemachine import Event

_job_ids = itertools.count(1)


def plan_job(mission: Mission, position_m: tuple[float, ...], cfg: CompanionConfig) -> FlightPlan:
    """The worker's job (a plain function so that a process worker can run it)."""
    return prepare_flight(mission, position_m, cfg)


class Planning:
    """One planning attempt from `position_m` (math frame); time passed in."""

    def __init__(
        self,
        mission_file: Mission,
        cfg: CompanionConfig,
        codec,
        autopilot: str,
        position_m: tuple[float, float, float],
        *,
        target: tuple[int, int],
    ) -> None:
        self.mission_file = mission_file
        self.cfg = cfg
        self.codec = codec
        self.autopilot = autopilot
        self.position_m = position_m
        self.target = target  # the autopilot's (system, component)
        self.mission: Mission | None = None  # the mission flown (keep-out result)
        self.plan: FlightPlan | None = None
        self.outcome: tuple[Event, str] | None = None
        self.job_id: int | None = None
        self.stage = "idle"
        self._origin: OriginRequest | None = None
        self._fence: FenceDownload | None = None
        self._frame = None
        self._deadline_s = 0.0
        self._start_s = 0.0

    @property
    def running(self) -> bool:
        return self.outcome is None and self.stage != "idle"

    def start(self, now_s: float) -> list:
        self._start_s = now_s
        self._deadline_s = now_s + self.cfg.planning.timeout_s
        k = self.cfg.keepout
        if not needs_vehicle(self.mission_file, k.obstacles_from):
            self.stage = "route"
            return self._route(self.mission_file, [], now_s)
        self.stage = "origin"
        self._origin = OriginRequest(self.codec, *self.target, timeout_s=k.origin_timeout_s)
        return [Send(b) for b in self._origin.start(now_s)]

    def handle(self, msg, now_s: float) -> list:
        """A decoded message from the autopilot (origin and fence answers)."""
        if self.stage == "origin" and self._origin is not None:
            self._origin.handle(msg, now_s)
            return self._after_origin(now_s)
        if self.stage == "fence" and self._fence is not None:
            out = [Send(b) for b in self._fence.handle(msg, now_s)]
            return out + self._after_fence(now_s)
        return []

    def poll(self, now_s: float) -> list:
        if not self.running:
            return []
        if now_s >= self._deadline_s:
            out: list = []
            if self.job_id is not None:
                out.append(CancelPlanning(self.job_id))
            self.outcome = (
                Event.PLAN_TIMEOUT,
                f"planning took longer than planning.timeout_s = "
                f"{self.cfg.planning.timeout_s:g} s (stage {self.stage}); cancelled",
            )
            return out
        if self.stage == "origin" and self._origin is not None:
            out = [Send(b) for b in self._origin.poll(now_s)]
            return out + self._after_origin(now_s)
        if self.stage == "fence" and self._fence is not None:
            out = [Send(b) for b in self._fence.poll(now_s)]
            return out + self._after_fence(now_s)
        return []

    def cancel(self) -> list:
        """Stop now (link lost, shutdown): the worker is stopped, no outcome."""
        out: list = []
        if self.job_id is not None and self.plan is None and self.outcome is None:
            out.append(CancelPlanning(self.job_id))
        self.stage = "idle"
        self.job_id = None
        return out

    def planned(self, job_id: int, plan: FlightPlan | None, error: BaseException | None) -> list:
        """The worker's answer; ignored unless it is the current job's."""
        if job_id != self.job_id or self.outcome is not None:
            return []
        self.job_id = None
        if error is not None:
            if isinstance(error, FlightPlanError):
                self.outcome = (Event.PLAN_FAILED, str(error))
                return []
            self.outcome = (Event.PLAN_FAILED, f"planning failed: {error!r}")
            return [Log("plan_error", {"error": repr(error)}, level="error")]
        self.plan = plan
        self.stage = "done"
        self.outcome = (Event.READY, "autopilot, telemetry and flight plan ready")
        return []

    # ------------------------------------------------------------------ stages
    def _after_origin(self, now_s: float) -> list:
        req = self._origin
        if req is None or not req.finished:
            return []
        if req.origin is None:
            return self._fail(req.error or "no vehicle origin")
        k = self.cfg.keepout
        self._frame = req.origin.frame(self.autopilot)
        o = req.origin
        line = (
            f"vehicle origin from {o.source}: {o.point.lat_deg:.7f}, {o.point.lon_deg:.7f}, "
            f"{o.point.alt_m:.1f} m ({self._frame.model} projection)"
        )
        if k.obstacles_from in ("fence", "both"):
            self.stage = "fence"
            self._fence = FenceDownload(
                self.codec,
                *self.target,
                timeout_s=k.fence_timeout_s,
                max_retries=k.fence_retries,
            )
            return [self._keepout_log(line)] + [Send(b) for b in self._fence.start(now_s)]
        return self._place(None, [line], now_s)

    def _after_fence(self, now_s: float) -> list:
        f = self._fence
        if f is None or not f.finished:
            return []
        if f.result is None:
            return self._fail(f"fence download failed: {f.error}")
        return self._place(f.result, [], now_s)

    def _place(self, fence, lines: list[str], now_s: float) -> list:
        try:
            mission, more = mission_for_vehicle(
                self.mission_file,
                obstacles_from=self.cfg.keepout.obstacles_from,
                frame=self._frame,
                fence=fence,
            )
        except KeepoutError as exc:
            return self._fail(str(exc))
        return self._route(mission, lines + more, now_s)

    def _route(self, mission: Mission, lines: list[str], now_s: float) -> list:
        if not lines:
            lines = [f"{len(mission.obstacles)} obstacle(s) from the mission"]
        out: list = [self._keepout_log(line) for line in lines]
        self.mission = mission
        area = mission_area(mission, self.cfg.telemetry.area_margin_m)
        if not area.contains(self.position_m):
            self.outcome = (
                Event.TELEMETRY_IMPLAUSIBLE,
                f"the vehicle at {_fmt(self.position_m)} m is "
                f"{area.distance_m(self.position_m):.0f} m outside the mission's area "
                f"(telemetry.area_margin_m = {self.cfg.telemetry.area_margin_m:g} m); not planning",
            )
            return out
        self.stage = "route"
        self.job_id = next(_job_ids)
        out.append(StartPlanning(self.job_id, plan_job, (mission, self.position_m, self.cfg)))
        return out

    def _fail(self, reason: str) -> list:
        self.outcome = (Event.PLAN_FAILED, reason)
        return []

    def _keepout_log(self, line: str) -> Log:
        return Log("keepout", {"obstacles_from": self.cfg.keepout.obstacles_from, "detail": line})


def _fmt(p) -> str:
    return "(" + ", ".join(f"{x:.1f}" for x in p) + ")"
