"""Engagement: the flavor's steps (POLICIES[...].engage_steps) and COMMAND_LONGs awaiting ACKs.

Pure and time-driven: `start(now)`, `on_ack(...)`, `on_status(...)` and `poll(now)` return
`CommandOut`s for the core to encode and send, `Log`s, and at most once an outcome event
(ENGAGED, or COMMAND_REJECTED with the autopilot's reason). Each step waits for its effect:

    PRESTREAM          engage.prestream_s of hold setpoints (the core streams them)
    SET_OFFBOARD_MODE  DO_SET_MODE to the offboard mode, then the HEARTBEAT showing it
    ARM                arm, resent every engage.arm_retry_period_s while refused, until
                       engage.timeout_s; then the HEARTBEAT showing it armed
    TAKEOFF_COMMAND    NAV_TAKEOFF to the take-off altitude (accepted = done)

Every command is resent after engage.command_timeout_s without an ACK, at most
engage.command_retries times; IN_PROGRESS ACKs are not answers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from genex_companion.mavlink.autopilot import EngageStep, FlavorPolicy
from genex_companion.runtime.config import EngageConfig
from genex_companion.runtime.outputs import Log
from genex_companion.runtime.statemachine import Event
from genex_companion.runtime.telemetry import AutopilotStatus

MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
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
STATUS_WAIT_S = 5.0  # a command's effect must show in the HEARTBEAT within this
# Autopilots send the STATUSTEXT that explains a refusal just after its COMMAND_ACK: a refusal
# is judged this long after its ACK, so that its reason names the autopilot's text.
REASON_GRACE_S = 0.1


@dataclass(frozen=True, slots=True)
class CommandOut:
    """A COMMAND_LONG to send: command id, its used params, confirmation (the attempt)."""

    command: int
    params: tuple[float, ...]
    confirmation: int = 0


class PendingCommand:
    """One command until its ACK: resent after timeout_s, `retries` times (time passed in)."""

    def __init__(
        self, command: int, params: tuple[float, ...], name: str, retries: int, timeout_s: float
    ) -> None:
        self.command = command
        self.params = params
        self.name = name
        self.retries = retries
        self.timeout_s = timeout_s
        self.attempt = -1
        self.deadline_s = 0.0
        self.result: int | None = None
        self.failure: str | None = None

    @property
    def done(self) -> bool:
        return self.result is not None or self.failure is not None

    def send(self, now_s: float) -> CommandOut:
        self.attempt += 1
        self.deadline_s = now_s + self.timeout_s
        return CommandOut(self.command, self.params, self.attempt)

    def on_ack(self, command: int, result: int) -> bool:
        """True when this ACK answers the command (IN_PROGRESS is no answer)."""
        if self.done or command != self.command or result == MAV_RESULT_IN_PROGRESS:
            return False
        self.result = result
        return True

    def poll(self, now_s: float) -> CommandOut | None:
        """The resend due now, if any; sets `failure` after the last attempt timed out."""
        if self.done or now_s < self.deadline_s:
            return None
        if self.attempt >= self.retries:
            self.failure = f"{self.name}: no COMMAND_ACK after {self.retries + 1} attempts"
            return None
        return self.send(now_s)


class Engagement:
    """The steps of one engagement; its outcome is returned once, as (event, reason)."""

    def __init__(
        self,
        policy: FlavorPolicy,
        cfg: EngageConfig,
        steps: tuple[EngageStep, ...],
        *,
        climb_m: Callable[[], float],
        last_text: Callable[[], str | None],
        announce: bool = True,
    ) -> None:
        self.policy = policy
        self.cfg = cfg
        self.steps = steps
        self.climb_m = climb_m  # NAV_TAKEOFF param7 (above home) when that step comes
        self.last_text = last_text  # the autopilot's latest STATUSTEXT, for refusals
        self.announce = announce  # auto engagement: ENGAGED at the end (operator: nothing)
        self.done_steps: list[EngageStep] = []
        self.status: AutopilotStatus | None = None
        self.takeoff_commanded = False
        self.outcome: tuple[Event, str] | None = None
        self._k = -1
        self._step_start_s = 0.0
        self._start_s = 0.0
        self._cmd: PendingCommand | None = None
        self._await: Callable[[AutopilotStatus], bool] | None = None
        self._await_what = ""
        self._await_deadline_s = 0.0
        self._retry_at_s: float | None = None
        self._refused: tuple[PendingCommand, float] | None = None  # (command, ACK time)

    # ------------------------------------------------------------------ progress
    @property
    def mode_confirmed(self) -> bool:
        return EngageStep.SET_OFFBOARD_MODE in self.done_steps

    @property
    def armed_confirmed(self) -> bool:
        return EngageStep.ARM in self.done_steps

    @property
    def finished(self) -> bool:
        return self.outcome is not None or self._k >= len(self.steps)

    def start(self, now_s: float) -> list:
        self._start_s = now_s
        return self._next_step(now_s)

    def on_status(self, status: AutopilotStatus, now_s: float) -> list:
        self.status = status
        return self.poll(now_s)

    def on_ack(self, command: int, result: int, now_s: float) -> list:
        cmd = self._cmd
        if cmd is None or not cmd.on_ack(command, result):
            return []
        return self._answered(cmd, now_s)

    def poll(self, now_s: float) -> list:
        if self.finished:
            return []
        out: list = []
        if self._refused is not None:
            cmd, at_s = self._refused
            if now_s - at_s < REASON_GRACE_S:
                return out
            self._refused = None
            return self._refusal(cmd, now_s)
        if self._retry_at_s is not None:
            if now_s >= self._retry_at_s:
                self._retry_at_s = None
                out.append(self._command_now(self._arm_command(), now_s))
            return out
        if self._cmd is not None:
            resend = self._cmd.poll(now_s)
            if resend is not None:
                out.append(resend)
            elif self._cmd.failure is not None:
                return self._fail(self._cmd.failure)
            return out
        step = self.steps[self._k]
        if step is EngageStep.PRESTREAM:
            if now_s - self._step_start_s >= self.cfg.prestream_s:
                return self._complete(now_s)
            return out
        if self._await is not None:
            if self.status is not None and self._await(self.status):
                return self._complete(now_s)
            if now_s > self._await_deadline_s:
                return self._fail(
                    f"the HEARTBEAT did not show {self._await_what} within {STATUS_WAIT_S:g} s"
                )
        return out

    # ------------------------------------------------------------------ steps
    def _next_step(self, now_s: float) -> list:
        self._k += 1
        self._await = None
        if self._k >= len(self.steps):
            if self.announce:
                offboard = self.policy.offboard_mode
                tail = ", taking off" if EngageStep.TAKEOFF_COMMAND in self.steps else ""
                self.outcome = (Event.ENGAGED, f"armed in {offboard}{tail}")
            return []
        self._step_start_s = now_s
        step = self.steps[self._k]
        if step is EngageStep.PRESTREAM:
            return self.poll(now_s)
        if step is EngageStep.SET_OFFBOARD_MODE:
            armed = bool(self.status and self.status.armed)
            mode = self.policy.offboard_mode
            params = self.policy.set_mode_params(mode, armed=armed)[:3]
            cmd = PendingCommand(MAV_CMD_DO_SET_MODE, params, f"set mode {mode}", *self._retry())
            return [self._command_now(cmd, now_s)]
        if step is EngageStep.ARM:
            return [self._command_now(self._arm_command(), now_s)]
        climb = self.climb_m()
        self.takeoff_commanded = True
        cmd = PendingCommand(
            MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, climb), "takeoff", *self._retry()
        )
        return [self._command_now(cmd, now_s)]

    def _retry(self) -> tuple[int, float]:
        return self.cfg.command_retries, self.cfg.command_timeout_s

    def _arm_command(self) -> PendingCommand:
        return PendingCommand(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm", *self._retry())

    def _command_now(self, cmd: PendingCommand, now_s: float) -> CommandOut:
        self._cmd = cmd
        return cmd.send(now_s)

    def _answered(self, cmd: PendingCommand, now_s: float) -> list:
        self._cmd = None
        step = self.steps[self._k]
        result = cmd.result
        if result == MAV_RESULT_ACCEPTED:
            if step is EngageStep.SET_OFFBOARD_MODE:
                mode = self.policy.offboard_mode
                return self._wait_for(lambda s: s.mode == mode, mode, now_s)
            if step is EngageStep.ARM:
                return self._wait_for(lambda s: s.armed, "armed", now_s)
            return self._complete(now_s)
        self._refused = (cmd, now_s)
        return []

    def _refusal(self, cmd: PendingCommand, now_s: float) -> list:
        step = self.steps[self._k]
        reason = self.result_text(cmd.result)
        if step is EngageStep.ARM:
            deadline = self._start_s + self.cfg.timeout_s
            period = self.cfg.arm_retry_period_s
            if now_s + period > deadline:
                return self._fail(f"arming refused for {self.cfg.timeout_s:g} s: {reason}")
            self._retry_at_s = now_s + period
            return [Log("arm_refused", {"reason": reason, "retry_s": period})]
        if step is EngageStep.SET_OFFBOARD_MODE:
            return self._fail(f"set mode {self.policy.offboard_mode} refused: {reason}")
        return self._fail(f"takeoff refused: {reason}")

    def _wait_for(self, predicate, what: str, now_s: float) -> list:
        self._await = predicate
        self._await_what = what
        self._await_deadline_s = now_s + STATUS_WAIT_S
        return self.poll(now_s)

    def _complete(self, now_s: float) -> list:
        self.done_steps.append(self.steps[self._k])
        return self._next_step(now_s)

    def _fail(self, reason: str) -> list:
        self._cmd = None
        self.outcome = (Event.COMMAND_REJECTED, reason)
        return []

    def result_text(self, result: int | None) -> str:
        return result_text(result, self.last_text())


def result_text(result: int | None, last_text: str | None) -> str:
    """A MAV_RESULT by name, with the autopilot's latest STATUSTEXT (its reason) when there."""
    text = MAV_RESULT_NAMES.get(result, str(result)) if result is not None else "no result"
    if last_text:
        text += f" ({last_text})"
    return text
