"""What the companion core hands to its runner: frames to send and records of what happened.

The runner sends `Send.data` on the link (and to the tlog), logs `Log` records, tells systemd
about `Entered` transitions, runs `StartPlanning` jobs in a worker and stops them on
`CancelPlanning`, and ends the run on `Finished`. Frozen records, no behaviour.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from genex_companion.runtime.statemachine import Transition


@dataclass(frozen=True, slots=True)
class Send:
    """One encoded MAVLink frame. setpoint: it is a SET_POSITION_TARGET_LOCAL_NED."""

    data: bytes
    setpoint: bool = False


@dataclass(frozen=True, slots=True)
class Log:
    """A log record: event name, level (debug/info/warning/error) and fields."""

    event: str
    fields: Mapping[str, Any] = field(default_factory=dict)
    level: str = "info"


@dataclass(frozen=True, slots=True)
class Entered:
    """The state machine made this transition (already logged as a `state` Log)."""

    transition: Transition


@dataclass(frozen=True, slots=True)
class StartPlanning:
    """Run `job(*args)` in a worker and report its return value or exception with
    Companion.planned(job_id, ...). The core decides its deadline and its cancellation."""

    job_id: int
    job: Any
    args: tuple


@dataclass(frozen=True, slots=True)
class CancelPlanning:
    """Stop the worker of this job now; its result, if any, is no longer wanted."""

    job_id: int


@dataclass(frozen=True, slots=True)
class ReopenLink:
    """A stream link (TCP, serial) went silent: close it and open it again."""

    reason: str


@dataclass(frozen=True, slots=True)
class Finished:
    """The run is over (terminal state reached and its action carried out)."""

    exit_code: int
    reason: str


Output = Send | Log | Entered | StartPlanning | CancelPlanning | ReopenLink | Finished
