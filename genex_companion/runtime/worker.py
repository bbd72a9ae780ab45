"""The planning worker: one forked process per StartPlanning job (the runner's)."""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing
import signal

from genex_companion.runtime.outputs import StartPlanning

SIGNALS = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP, signal.SIGQUIT)


def _worker_main(conn, job, args) -> None:
    """In the forked child: no signal of the parent's is handled here (SIGTERM ends it)."""
    with contextlib.suppress(ValueError):
        signal.set_wakeup_fd(-1)
    for sig in SIGNALS:
        signal.signal(sig, signal.SIG_DFL)
    try:
        result = (True, job(*args))
    except BaseException as exc:  # sent back whole: the core judges it
        result = (False, exc)
    try:
        conn.send(result)
    except Exception as exc:  # an exception that does not pickle
        conn.send((False, RuntimeError(repr(exc))))
    conn.close()


class PlanWorker:
    """One StartPlanning job in a forked process; the answer comes back through a pipe read by
    the event loop. `cancel()` kills it at once."""

    def __init__(self, start: StartPlanning, on_done) -> None:
        ctx = multiprocessing.get_context("fork")
        self._recv, send = ctx.Pipe(duplex=False)
        self.job_id = start.job_id
        self._on_done = on_done
        self._proc = ctx.Process(
            target=_worker_main, args=(send, start.job, start.args), daemon=True
        )
        self._proc.start()
        send.close()
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(self._recv.fileno(), self._ready)

    def _ready(self) -> None:
        self._loop.remove_reader(self._recv.fileno())
        try:
            ok, value = self._recv.recv()
        except (EOFError, OSError):
            ok, value = False, RuntimeError(f"planning worker ended ({self._proc.exitcode})")
        self._recv.close()
        self._proc.join(1.0)
        if ok:
            self._on_done(self.job_id, value, None)
        else:
            self._on_done(self.job_id, None, value)

    def cancel(self) -> None:
        with contextlib.suppress(Exception):
            self._loop.remove_reader(self._recv.fileno())
        if self._proc.is_alive():
            self._proc.kill()
        self._proc.join(1.0)
        with contextlib.suppress(Exception):
            self._recv.close()
