"""systemd's notify/watchdog protocol and a heartbeat file for container health checks.

systemd (``Type=notify``) passes the path of an AF_UNIX datagram socket in ``$NOTIFY_SOCKET``
(a leading ``@`` means the Linux abstract namespace). A state change is one datagram of
newline-separated ``KEY=VALUE`` fields: ``READY=1``, ``STATUS=...``, ``WATCHDOG=1``, ``STOPPING=1``.
With ``WatchdogSec=`` set, systemd also passes ``$WATCHDOG_USEC`` (and ``$WATCHDOG_PID``); a
service that does not send ``WATCHDOG=1`` within that interval is killed and, with
``Restart=on-failure``, restarted. Outside systemd every call is a no-op returning False.

Docker has no notify socket, so the same pings can also refresh a heartbeat file
(``$GENEX_HEALTH_FILE``) whose age ``python -m genex_companion.runtime.sdnotify --check FILE``
tests from a HEALTHCHECK. The daemon calls :meth:`Notifier.watchdog` from its guidance loop on
every tick: a hung loop stops both the watchdog pings and the heartbeat file, so it never looks
alive.

Standard library only; the clock is passed in (``now_s``, monotonic seconds).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import socket
import sys
import time
from collections.abc import Mapping

#: Environment variable naming the heartbeat file (Docker HEALTHCHECK); unset = no file.
HEALTH_FILE_ENV = "GENEX_HEALTH_FILE"

#: Heartbeat-file refresh period when systemd gives no watchdog interval.
DEFAULT_HEALTH_PERIOD_S = 1.0


def _socket_address(notify_socket: str) -> str | None:
    """Address for sendto(): a filesystem path, or '\\0name' for an abstract '@name' socket."""
    if notify_socket.startswith("@") and len(notify_socket) > 1:
        return "\0" + notify_socket[1:]
    if notify_socket.startswith("/"):
        return notify_socket
    return None  # vsock: and other forms are not used by a local service


def _message(fields: tuple[str, ...]) -> bytes:
    if not fields:
        raise ValueError("notify() needs at least one KEY=VALUE field")
    for field in fields:
        key, sep, _ = field.partition("=")
        if not sep or not key or "\n" in field:
            raise ValueError(f"notify field {field!r}: expected one line of KEY=VALUE")
    return "\n".join(fields).encode()


def notify(*fields: str, env: Mapping[str, str] | None = None) -> bool:
    """Send ``fields`` (e.g. ``"READY=1"``, ``"STATUS=flying"``) to systemd as one datagram.

    Returns True when the datagram was sent, False when there is no (usable) ``$NOTIFY_SOCKET``
    or the send failed: a missing supervisor never stops the daemon. Raises ValueError for a
    field that is not one line of ``KEY=VALUE`` (a programming error).
    """
    payload = _message(fields)
    address = _socket_address((os.environ if env is None else env).get("NOTIFY_SOCKET", ""))
    if address is None:
        return False
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as sock:
            sock.sendto(payload, address)
    except OSError:
        return False
    return True


def watchdog_interval_s(
    env: Mapping[str, str] | None = None, pid: int | None = None
) -> float | None:
    """The watchdog interval systemd asks for, in seconds, or None when there is none.

    None when ``$WATCHDOG_USEC`` is absent, not a positive integer, or ``$WATCHDOG_PID`` names
    another process (the variables leaked into a child). Ping at least twice per interval.
    """
    env = os.environ if env is None else env
    usec = env.get("WATCHDOG_USEC", "")
    if not usec.isdigit() or int(usec) <= 0:
        return None
    watchdog_pid = env.get("WATCHDOG_PID", "")
    if watchdog_pid:
        if not watchdog_pid.isdigit():
            return None
        if int(watchdog_pid) != (os.getpid() if pid is None else pid):
            return None
    return int(usec) / 1e6


class Notifier:
    """Notify socket and heartbeat file for one daemon; rate-limits the watchdog pings.

    Parameters
    ----------
    notify_socket:
        ``$NOTIFY_SOCKET`` value (path or ``@abstract``); None or "" for no systemd.
    watchdog_s:
        systemd's watchdog interval (s); pings go out every ``watchdog_s / 2``. None: no watchdog.
    health_file:
        Heartbeat file refreshed with each ping (at least every ``DEFAULT_HEALTH_PERIOD_S``).
    """

    def __init__(
        self,
        notify_socket: str | None = None,
        watchdog_s: float | None = None,
        health_file: str | None = None,
    ) -> None:
        self._address = _socket_address(notify_socket or "")
        self.watchdog_s = watchdog_s if self._address is not None else None
        self.health_file = health_file or None
        periods = [DEFAULT_HEALTH_PERIOD_S] if self.health_file else []
        if self.watchdog_s is not None:
            periods.append(self.watchdog_s / 2.0)
        #: Seconds between two pings, or None when nobody listens.
        self.ping_period_s: float | None = min(periods) if periods else None
        self._next_ping_s = float("-inf")
        self._sock: socket.socket | None = None
        self.sent = 0
        self.failed = 0

    @classmethod
    def from_env(cls, env: Mapping[str, str] | None = None) -> Notifier:
        """Configured from ``$NOTIFY_SOCKET``, ``$WATCHDOG_USEC``/``$WATCHDOG_PID`` and
        ``$GENEX_HEALTH_FILE``."""
        env = os.environ if env is None else env
        return cls(env.get("NOTIFY_SOCKET"), watchdog_interval_s(env), env.get(HEALTH_FILE_ENV))

    @property
    def active(self) -> bool:
        """True when systemd listens (a notify socket is configured)."""
        return self._address is not None

    def notify(self, *fields: str) -> bool:
        """Like :func:`notify`, over a socket kept open for the daemon's lifetime."""
        payload = _message(fields)
        if self._address is None:
            return False
        try:
            if self._sock is None:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            self._sock.sendto(payload, self._address)
        except OSError:
            self.failed += 1
            return False
        self.sent += 1
        return True

    def watchdog(self, now_s: float) -> bool:
        """Call on every guidance tick; pings systemd and the heartbeat file when one is due.

        Returns True when a ping went out on this call.
        """
        if self.ping_period_s is None or now_s < self._next_ping_s:
            return False
        self._next_ping_s = now_s + self.ping_period_s
        if self.health_file:
            touch_health_file(self.health_file)
        if self.watchdog_s is not None:
            self.notify("WATCHDOG=1")
        return True

    def stopping(self, status: str | None = None) -> bool:
        """Tell systemd we are shutting down and remove the heartbeat file."""
        if self.health_file:
            with contextlib.suppress(OSError):
                os.unlink(self.health_file)
        fields = ["STOPPING=1"] + ([f"STATUS={_one_line(status)}"] if status else [])
        return self.notify(*fields)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def status_field(text: str) -> str:
    """``STATUS=...`` field for free text (newlines flattened; systemd shows one line)."""
    return f"STATUS={_one_line(text)}"


def _one_line(text: str) -> str:
    return " ".join(text.split())


def touch_health_file(path: str, unix_s: float | None = None) -> None:
    """Create or refresh the heartbeat file; its mtime is the last sign of a live loop."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC, 0o644)
        os.close(fd)
        t = time.time() if unix_s is None else unix_s
        os.utime(path, (t, t))
    except OSError:
        pass  # a read-only or missing directory must not stop the daemon; the check will fail


def health_file_age_s(path: str, unix_s: float | None = None) -> float | None:
    """Seconds since the heartbeat file was refreshed, or None when it does not exist."""
    try:
        mtime = os.stat(path).st_mtime
    except OSError:
        return None
    return (time.time() if unix_s is None else unix_s) - mtime


def check_health(path: str, max_age_s: float, unix_s: float | None = None) -> tuple[bool, str]:
    """(healthy, one-line reason) for a heartbeat file that must be younger than ``max_age_s``."""
    age_s = health_file_age_s(path, unix_s)
    if age_s is None:
        return False, f"unhealthy: heartbeat file {path} does not exist (daemon not running yet?)"
    if age_s > max_age_s:
        return False, f"unhealthy: heartbeat file {path} is {age_s:.1f} s old (> {max_age_s:g} s)"
    return True, f"healthy: heartbeat {age_s:.1f} s old"


def main(argv: list[str] | None = None) -> int:
    """``python -m genex_companion.runtime.sdnotify --check FILE``: exit 0 healthy, 1 not."""
    parser = argparse.ArgumentParser(
        prog="python -m genex_companion.runtime.sdnotify",
        description="Health check: is the daemon's heartbeat file fresh? Exit 0 yes, 1 no.",
    )
    parser.add_argument(
        "--check",
        metavar="FILE",
        default=os.environ.get(HEALTH_FILE_ENV),
        help=f"heartbeat file (default ${HEALTH_FILE_ENV})",
    )
    parser.add_argument("--max-age-s", type=float, default=5.0, help="oldest healthy age (s)")
    args = parser.parse_args(argv)
    if not args.check:
        print(f"unhealthy: no heartbeat file given (--check or ${HEALTH_FILE_ENV})")
        return 1
    healthy, reason = check_health(args.check, args.max_age_s)
    print(reason)
    return 0 if healthy else 1


if __name__ == "__main__":
    sys.exit(main())
