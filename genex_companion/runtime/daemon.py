"""The companion daemon: the thin asyncio runner around the sans-I/O core (runtime/companion.py).

    link task    opens the URL, reopens it after a loss (stream links) every reconnect_period_s
    tick task    on absolute deadlines (clock.TickSchedule): first the link is drained (UDP and
                 serial, tick.receive: tick, the default: every datagram queued since the last
                 tick goes to Companion.handle in arrival order, so the process wakes once per
                 tick, not once per datagram), then Companion.tick. The ticks are phase-locked a
                 quarter period after the telemetry's kernel receive times. It sleeps, never
                 spins: on Linux a timerfd armed for the deadline wakes the event loop's epoll
                 on the kernel's high-resolution timer (tick.timer: timerfd, the default);
                 elsewhere an asyncio timer to within tick.precise_sleep_s of the deadline,
                 then one OS sleep. With tick.receive: arrival (and always on TCP) the link's
                 reader hands each message to Companion.handle the moment it arrives and the
                 ticks keep half a period away from the telemetry
    planning     a forked worker process per StartPlanning job, killed on CancelPlanning or at
                 the end: a planner that never returns cannot keep the process alive

The runner owns what the core must not: sockets, the clock, signals (SIGTERM, SIGINT, SIGHUP,
SIGQUIT all go to Companion.stop), the tlog, sd_notify, the logs and the timing statistics.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import signal
import time
from typing import Any

import structlog

from genex_companion.mavlink.codec import MavCodec, RejectReport
from genex_companion.mavlink.transport import MAX_DATAGRAMS_PER_POLL, Link, open_link, parse_url
from genex_companion.mission import Mission
from genex_companion.runtime.clock import PhaseLock, Samples, TickSchedule
from genex_companion.runtime.companion import HANDLED_MESSAGES, Companion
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
from genex_companion.runtime.sdnotify import Notifier, status_field
from genex_companion.runtime.statemachine import ENGAGED, State
from genex_companion.runtime.timerfd import TimerFd
from genex_companion.runtime.tlog import TlogWriter
from genex_companion.runtime.worker import SIGNALS, PlanWorker

EXIT_FAILURE = 1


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
        self.cfg = cfg
        self.clock = clock
        self.log = log or structlog.get_logger("genex.daemon")
        c = cfg.connection
        self.endpoint = parse_url(c.url)
        self.tlog = TlogWriter(tlog_path) if tlog_path else None
        # only the types the core reads are unpacked; the tlog still gets every frame
        self.codec = MavCodec(
            c.system_id, c.component_id, signing_key=c.signing_key,
            datagrams=self.endpoint.datagrams, accept=HANDLED_MESSAGES,
            on_ignored=self._tlog_rx if self.tlog is not None else None,
        )  # fmt: skip
        # Read the link at each tick (UDP, serial) instead of waking for every datagram.
        self.polled = cfg.tick.receive == "tick" and self.endpoint.pollable
        self._rx_unix_s: float | None = None  # kernel receive time of the datagram in hand
        self._rejects = RejectReport()  # junk and refused frames: one log line per 5 s at most
        self.core = Companion(mission, cfg, self.codec, clock())
        self.notifier = Notifier.from_env()
        self.link: Link | None = None
        self.internal_error: str | None = None
        self.summary: dict[str, Any] = {}
        self._workers: dict[int, PlanWorker] = {}
        self._done = asyncio.Event()
        self._link_closed = asyncio.Event()
        self._crash: BaseException | None = None
        self._sched: TickSchedule | None = None
        self.timer_kind = "sleep"  # what the tick waits on: timerfd or sleep
        self._timer: TimerFd | None = None  # the running timerfd, if the tick waits on one
        self._timer_next_s = 0.0  # the timerfd's next expiry (monotonic s)
        self._phase: PhaseLock | None = None
        self._unix_minus_mono = 0.0  # time.time() - time.monotonic() at the last drain
        self._overflow_logged = 0  # rx_overflow at the last link_input_overflow line
        self._overflow_next_s = float("-inf")
        # timing, sampled while the vehicle is commanded (what the targets are about)
        self._cpu0 = time.process_time()
        self._cpu_mark: tuple[float, float] | None = None
        self._cpu_engaged_s = 0.0
        self._wall_engaged_s = 0.0
        self.latency_s = Samples()
        self.latency_cpu_s = Samples()
        self.lateness_s = Samples()
        self.period_err_s = Samples()
        self.tick_cpu_s = Samples()
        self.wake_late_s = Samples()

    # ===================================================================== lifecycle

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in SIGNALS:
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, self._on_signal, sig)
        self.log.info(
            "daemon_start",
            mission=self.core.mission_file.name,
            url=str(self.endpoint),
            engage=self.cfg.engage.mode,
            tick_rate_hz=self.cfg.tick.rate_hz,
            system_id=self.cfg.connection.system_id,
            component_id=self.cfg.connection.component_id,
        )
        try:
            async with asyncio.TaskGroup() as tg:
                tasks = [tg.create_task(self._link_loop()), tg.create_task(self._tick_loop())]
                await self._done.wait()
                if self._crash is not None:
                    raise self._crash
                for t in tasks:
                    t.cancel()
        except* Exception as group:
            # A bug in the runner or the core: never leave the vehicle on the last setpoint.
            self.internal_error = repr(group.exceptions[0])
            self.log.error(
                "internal_error", error=self.internal_error, exc_info=group.exceptions[0]
            )
            if self.link is not None:
                with contextlib.suppress(Exception):
                    for data in self.core.emergency_hold():
                        self._send(data)
        finally:
            for worker in self._workers.values():
                worker.cancel()
            self._workers.clear()
            for sig in SIGNALS:
                with contextlib.suppress(Exception):
                    loop.remove_signal_handler(sig)
            if self.link is not None:
                self.link.close()
            if self.tlog is not None:
                self.tlog.close()
            self.notifier.stopping(self.core.exit_reason(self.internal_error))
            self.notifier.close()
        self.summary = self._summary()
        self.log.info("summary", **self.summary)
        return self.summary["exit_code"]

    def _on_signal(self, sig: int) -> None:
        self._guarded(lambda: self.core.stop(signal.Signals(sig).name, self.clock()))

    # ===================================================================== outputs

    def _apply(self, outputs: list) -> None:
        """Carry out what the core returned, in order."""
        for o in outputs:
            if isinstance(o, Send):
                self._send(o.data)
            elif isinstance(o, Log):
                getattr(self.log, o.level)(o.event, **o.fields)
            elif isinstance(o, Entered):
                self._entered(o)
            elif isinstance(o, StartPlanning):
                self._workers[o.job_id] = PlanWorker(o, self._planned)
            elif isinstance(o, CancelPlanning):
                worker = self._workers.pop(o.job_id, None)
                if worker is not None:
                    worker.cancel()
            elif isinstance(o, ReopenLink):
                if self.endpoint.kind in ("tcp", "serial"):
                    self._link_closed.set()  # a hung TCP peer or a re-plugged serial device
            elif isinstance(o, Finished):
                self._done.set()

    def _entered(self, o: Entered) -> None:
        tr = o.transition
        now = tr.at_s
        self.notifier.notify(status_field(f"{tr.target.value}: {tr.reason}"))
        engaged_now = tr.target in ENGAGED
        if engaged_now and tr.source not in ENGAGED:
            self._cpu_mark = (time.process_time(), now)
        elif not engaged_now and tr.source in ENGAGED and self._cpu_mark is not None:
            self._cpu_engaged_s += time.process_time() - self._cpu_mark[0]
            self._wall_engaged_s += now - self._cpu_mark[1]
            self._cpu_mark = None
        if tr.target is State.WAITING_ENGAGE:
            # Start-up garbage (imports, planning) out of the collector's way: a full
            # collection mid-flight would stall the loop for milliseconds.
            gc.collect()
            gc.freeze()
            self.notifier.notify("READY=1")

    def _planned(self, job_id: int, plan, error: BaseException | None) -> None:
        self._workers.pop(job_id, None)
        self._guarded(lambda: self.core.planned(job_id, plan, error, self.clock()))

    def _guarded(self, call) -> None:
        """A call into the core from a loop callback: a bug ends the run like one in the tick
        (the loop would log and swallow it, and the daemon would go on blind)."""
        try:
            self._apply(call())
        except Exception as exc:
            self._crash = self._crash or exc
            self._done.set()

    def _send(self, data: bytes) -> None:
        if self.link is not None:
            self.link.send(data)
        if self.tlog is not None:
            self.tlog.write(data)

    # ===================================================================== link

    async def _link_loop(self) -> None:
        period = self.cfg.connection.reconnect_period_s
        failures = 0
        while not self._done.is_set():
            self._link_closed.clear()
            try:
                self.link = await open_link(
                    self.endpoint, self._on_polled if self.polled else self._on_data,
                    self._on_lost, allow=self.cfg.connection.allow_from,
                    peer_timeout_s=self.cfg.connection.link_timeout_s, polled=self.polled,
                )  # fmt: skip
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
        self._guarded(lambda: self.core.link_closed(reason, self.clock()))
        self._link_closed.set()

    def _on_data(self, data: bytes, source: object) -> None:
        try:
            timer = self._timer
            if timer is not None and self.clock() >= self._sched.deadline_s:
                # The deadline passed while this datagram waited: the tick first (its timerfd
                # callback may come after this one in the same loop pass).
                self._timer_fired(timer)
            self._receive(data, source)
        except Exception as exc:
            self._crash = self._crash or exc
            self._done.set()

    def _on_polled(self, data: bytes, source: object) -> None:
        """A datagram (or serial chunk) read by the tick's drain of a polled link."""
        link = self.link
        stamp = link.rx_unix_s if link is not None else None
        arrived = None
        if stamp is not None and self.clock is time.monotonic:
            arrived = stamp - self._unix_minus_mono  # the kernel's receive time, monotonic
        self._receive(data, source, arrived, stamp)

    def _tlog_rx(self, packet: bytes) -> None:
        self.tlog.write(packet, self._rx_unix_s)  # type: ignore[union-attr]

    def _receive(
        self,
        data: bytes,
        source: object = None,
        arrived_s: float | None = None,
        arrived_unix_s: float | None = None,
    ) -> None:
        """Decode and hand to the core. arrived_s / arrived_unix_s: the kernel's receive time
        (monotonic / UNIX s) where the link gives it: the phase lock, the latency and the tlog
        use it; the core is given the time it is handed the message (the drain's)."""
        now = self.clock()
        cpu0 = time.thread_time()
        core = self.core
        self._rx_unix_s = arrived_unix_s
        since = now if arrived_s is None else arrived_s
        for msg in self.codec.decode(data, source):
            if self.tlog is not None:
                self.tlog.write(msg.get_msgbuf(), arrived_unix_s)
            outputs = core.handle(msg, now)
            kind = msg.get_type()
            if kind == "LOCAL_POSITION_NED":
                # a polled link without receive times gives no phase to lock to
                if self._sched is not None and (arrived_s is not None or not self.polled):
                    self._phase.arrival(since, self._sched)
            elif kind == "HEARTBEAT" and self.link is not None and core.is_target(msg):
                self.link.bind_peer(source)  # udpin: answer the autopilot only
            self._apply(outputs)
            if core.sup.engaged and any(isinstance(o, Send) and o.setpoint for o in outputs):
                self.latency_s.add(self.clock() - since)
                self.latency_cpu_s.add(time.thread_time() - cpu0)

    # ===================================================================== tick

    def _tick_timer(self) -> TimerFd | None:
        """The timerfd of tick.timer: timerfd, or None for the portable sleep scheme (asked
        for, no timerfd on this system, or an injected clock that is not CLOCK_MONOTONIC)."""
        if self.cfg.tick.timer != "timerfd" or self.clock is not time.monotonic:
            return None
        try:
            return TimerFd(asyncio.get_running_loop())
        except (OSError, AttributeError) as exc:
            self.log.warning("tick_timer_fallback", timer="sleep", reason=f"no timerfd: {exc}")
            return None

    async def _tick_loop(self) -> None:
        t = self.cfg.tick
        period, precise, max_sleep = t.period_s, t.precise_sleep_s, t.max_sleep_s
        clock = self.clock
        self._sched = TickSchedule(period, clock())
        # Drained at the tick: just after the telemetry, the freshest state at each tick and
        # room for its arrival jitter. Read on arrival: half a period away, so a tick does
        # not wait behind a telemetry callback.
        self._phase = PhaseLock(period, offset=0.25 if self.polled else 0.5)
        self._prev_start = None
        timer = self._tick_timer()
        if timer is not None:
            # The tick runs in the timerfd's reader callback, the moment epoll returns for the
            # kernel's hrtimer: no millisecond rounding, no extra loop pass to wake a task.
            self.timer_kind = "timerfd"
            self._timer = timer
            self._timer_next_s = self._sched.deadline_s
            try:
                timer.start(self._sched.deadline_s, self._timer_fired, self._sched.period_s)
                await self._done.wait()
            finally:
                self._timer = None
                timer.close()
            return
        while not self._done.is_set():
            deadline = self._sched.deadline_s
            await self._sleep_until(deadline, precise, max_sleep)
            if self._done.is_set():
                return
            self._tick(deadline)

    def _timer_fired(self, timer: TimerFd) -> None:
        try:
            if self._done.is_set():
                return
            sched = self._sched
            deadline = sched.deadline_s
            now = self.clock()
            if now < deadline:  # not ours yet (an expiry of a deadline moved by the phase lock)
                timer.arm(deadline, sched.period_s)
                self._timer_next_s = deadline
                return
            if self.core.sup.engaged:
                self.wake_late_s.add(now - deadline)
            self._tick(deadline)
            if not self._done.is_set():
                # The timer is periodic: re-armed only when the next deadline is not its next
                # expiry (a phase-lock slew, skipped deadlines), not once per tick.
                expected = self._timer_next_s + sched.period_s
                nxt = sched.deadline_s
                if abs(nxt - expected) > 1e-6:
                    timer.arm(nxt, sched.period_s)
                    expected = nxt
                self._timer_next_s = expected
        except Exception as exc:  # a bug ends the run like one in a task would
            self._crash = self._crash or exc
            self._done.set()

    def _tick(self, deadline: float) -> None:
        """One tick for `deadline` (now reached): the drain of a polled link, the core's tick,
        its timing, the next one."""
        clock, sched = self.clock, self._sched
        start = clock()
        measure = self.core.sup.engaged
        if measure:
            self.lateness_s.add(start - deadline)
            if self._prev_start is not None:
                self.period_err_s.add(abs(start - self._prev_start - sched.period_s))
        link = self.link
        if link is not None and link.polled:
            self._drain(link, start)
            if self._done.is_set():  # a message it handled ended the run
                return
        now = clock()
        cpu0 = time.thread_time()
        self._apply(self.core.tick(now))
        # junk and refused frames, at most one line per 5 s (checked here, not per datagram)
        if (rejected := self._rejects.due(start, self.codec.counters)) is not None:
            self.log.warning("link_input_rejected", **rejected)
        if measure:
            self.tick_cpu_s.add(time.thread_time() - cpu0)
        self.notifier.watchdog(start)
        missed = sched.missed
        sched.advance(clock())
        sched.shift(self._phase.slew(sched))
        # a skipped deadline is counted in `missed`, not as a huge period error
        self._prev_start = start if sched.missed == missed else None

    def _drain(self, link: Link, now: float) -> None:
        """Every message queued on the link since the last tick, in arrival order, each to the
        core; bounded (MAX_DATAGRAMS_PER_POLL, half a period of wall time) so a flood cannot
        hold the tick up: the rest waits for the next tick (stats.rx_backlog), the kernel drops
        what its buffer cannot hold (stats.rx_overflow, logged)."""
        self._unix_minus_mono = time.time() - time.monotonic()
        link.poll(MAX_DATAGRAMS_PER_POLL, 0.5 * self._sched.period_s)
        overflow = link.stats.rx_overflow
        if overflow != self._overflow_logged and now >= self._overflow_next_s:
            self.log.warning(
                "link_input_overflow", dropped=overflow - self._overflow_logged,
                rx_overflow=overflow, rx_backlog=link.stats.rx_backlog,
            )  # fmt: skip
            self._overflow_logged = overflow
            self._overflow_next_s = now + 5.0

    async def _sleep_until(self, deadline: float, precise: float, max_sleep: float) -> None:
        """The portable wait: asyncio's timers wake on whole milliseconds, so the asyncio sleep
        ends `precise` s early and one OS sleep with a high-resolution timer covers the rest
        (the loop waits at most `precise`, the CPU idles; the phase lock keeps the telemetry
        away from this moment)."""
        clock = self.clock
        wake_target = deadline - precise
        delay = wake_target - clock()
        if delay > 0.0:
            while delay > max_sleep:
                await asyncio.sleep(max_sleep)
                delay = wake_target - clock()
            await asyncio.sleep(max(delay, 0.0))
            if self.core.sup.engaged:
                self.wake_late_s.add(clock() - wake_target)
        rest = deadline - clock()
        if rest > 0.0:
            time.sleep(rest)

    # ===================================================================== results

    def _summary(self) -> dict[str, Any]:
        out = self.core.summary(self.internal_error)
        out["missed_deadlines"] = self._sched.missed if self._sched is not None else 0
        out["tick_lateness_ms"] = self.lateness_s.summary(1e3)
        out["tick_period_error_ms"] = self.period_err_s.summary(1e3)
        out["tick_timer"] = self.timer_kind
        out["tick_wake_late_ms"] = self.wake_late_s.summary(1e3)
        out["latency_ms"] = self.latency_s.summary(1e3)
        out["latency_cpu_ms"] = self.latency_cpu_s.summary(1e3)
        out["tick_cpu_us"] = self.tick_cpu_s.summary(1e6, 1)
        if self.link is not None:
            out["link"] = dict(self.link.stats.__dict__)
        out["process_cpu_s"] = round(time.process_time() - self._cpu0, 3)
        # CPU of the whole process (receive, tick, heartbeat, logging) while commanding
        n = self.tick_cpu_s.count
        out["engaged_cpu_per_tick_us"] = round(self._cpu_engaged_s / max(n, 1) * 1e6, 1)
        out["engaged_cpu_percent"] = round(
            100.0 * self._cpu_engaged_s / max(self._wall_engaged_s, 1e-9), 2
        )
        return out
