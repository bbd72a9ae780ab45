"""systemd notify/watchdog protocol against a real AF_UNIX datagram socket the test owns."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import uuid

import pytest

from genex_companion.runtime import sdnotify
from genex_companion.runtime.sdnotify import Notifier, check_health, notify, watchdog_interval_s


@pytest.fixture
def listener():
    """A bound datagram socket standing in for systemd's notify socket (path form)."""
    # AF_UNIX paths are limited to 108 bytes: pytest's tmp_path can be longer.
    directory = tempfile.mkdtemp(prefix="sdn-")
    path = os.path.join(directory, "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(path)
    sock.settimeout(2.0)
    yield sock, path
    sock.close()
    os.unlink(path)
    os.rmdir(directory)


def test_notify_sends_all_fields_as_one_datagram(listener):
    # GIVEN systemd's socket in NOTIFY_SOCKET
    sock, path = listener
    # WHEN the daemon reports ready with a status
    sent = notify("READY=1", "STATUS=link up, mission loaded", env={"NOTIFY_SOCKET": path})
    # THEN exactly one datagram with newline-separated fields arrives
    assert sent is True
    assert sock.recv(4096) == b"READY=1\nSTATUS=link up, mission loaded"
    sock.setblocking(False)
    with pytest.raises(BlockingIOError):
        sock.recv(4096)


def test_notify_reaches_an_abstract_namespace_socket():
    # GIVEN an abstract socket, written '@name' in NOTIFY_SOCKET as systemd does
    name = f"genex-test-{uuid.uuid4().hex}"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as sock:
        sock.bind("\0" + name)
        sock.settimeout(2.0)
        # WHEN notifying
        assert notify("STOPPING=1", env={"NOTIFY_SOCKET": "@" + name}) is True
        # THEN the datagram arrives there
        assert sock.recv(4096) == b"STOPPING=1"


@pytest.mark.parametrize("value", [None, "", "vsock:2:1234", "relative/path"])
def test_notify_without_a_usable_socket_is_a_no_op(value):
    # GIVEN no (or an unusable) NOTIFY_SOCKET  WHEN notifying  THEN nothing is sent, no error
    env = {} if value is None else {"NOTIFY_SOCKET": value}
    assert notify("READY=1", env=env) is False


def test_notify_to_a_socket_nobody_listens_on_returns_false():
    # GIVEN a path where no socket exists (systemd gone)  THEN the daemon is not disturbed
    assert notify("WATCHDOG=1", env={"NOTIFY_SOCKET": "/nonexistent/notify"}) is False


@pytest.mark.parametrize("bad", ["READY", "=1", "STATUS=a\nREADY=1"])
def test_malformed_fields_are_a_programming_error(bad, listener):
    _, path = listener
    with pytest.raises(ValueError, match="KEY=VALUE"):
        notify(bad, env={"NOTIFY_SOCKET": path})


def test_a_child_process_notifies_through_the_inherited_environment(listener):
    # GIVEN a real separate process started with NOTIFY_SOCKET, as systemd starts the service
    sock, path = listener
    code = "from genex_companion.runtime.sdnotify import notify; notify('READY=1', 'STATUS=up')"
    env = {**os.environ, "NOTIFY_SOCKET": path}
    # WHEN it runs
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=30)
    # THEN its datagram reaches the supervisor's socket
    assert sock.recv(4096) == b"READY=1\nSTATUS=up"


def test_watchdog_interval_from_environment():
    # GIVEN systemd's WatchdogSec=3 for this process
    env = {"WATCHDOG_USEC": "3000000", "WATCHDOG_PID": str(os.getpid())}
    # THEN the interval is 3 s; for another pid, or without/with junk values, there is none
    assert watchdog_interval_s(env) == pytest.approx(3.0)
    assert watchdog_interval_s({"WATCHDOG_USEC": "500000"}) == pytest.approx(0.5)
    assert watchdog_interval_s({**env, "WATCHDOG_PID": str(os.getpid() + 1)}) is None
    assert watchdog_interval_s({}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "0"}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "-5"}) is None
    assert watchdog_interval_s({"WATCHDOG_USEC": "3s"}) is None


def test_notifier_pings_the_watchdog_at_half_the_interval(listener):
    # GIVEN a daemon under WatchdogSec=2 calling watchdog() on every 50 Hz tick for 3 s
    sock, path = listener
    notifier = Notifier.from_env(
        {"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}
    )
    pings = [t / 50 for t in range(150) if notifier.watchdog(now_s=100.0 + t / 50)]
    notifier.close()
    # THEN it pings at t = 0, 1, 2 s (every interval/2), each one a WATCHDOG=1 datagram
    assert pings == pytest.approx([0.0, 1.0, 2.0])
    assert [sock.recv(64) for _ in pings] == [b"WATCHDOG=1"] * 3
    assert notifier.sent == 3


def test_notifier_outside_systemd_sends_nothing_and_never_fails():
    # GIVEN no systemd and no heartbeat file
    notifier = Notifier.from_env({})
    # THEN nothing is due and notify is a no-op
    assert notifier.active is False
    assert notifier.ping_period_s is None
    assert notifier.watchdog(0.0) is False
    assert notifier.notify("READY=1") is False


def test_heartbeat_file_tracks_the_loop_and_the_health_check_sees_a_hang(tmp_path):
    # GIVEN a container (no systemd) with GENEX_HEALTH_FILE set
    health = tmp_path / "health"
    notifier = Notifier.from_env({sdnotify.HEALTH_FILE_ENV: str(health)})
    assert notifier.ping_period_s == pytest.approx(sdnotify.DEFAULT_HEALTH_PERIOD_S)
    # WHEN the loop ticks once
    assert notifier.watchdog(0.0) is True
    # THEN the file exists and is fresh...
    assert check_health(str(health), max_age_s=5.0)[0] is True
    # ...and once the loop has hung for 10 s the check reports its age
    os.utime(health, (os.stat(health).st_mtime - 10,) * 2)
    healthy, reason = check_health(str(health), max_age_s=5.0)
    assert healthy is False
    assert "s old" in reason
    # WHEN the daemon stops  THEN the file is gone and the check says so
    notifier.stopping("mission complete")
    assert check_health(str(health), max_age_s=5.0) == (
        False,
        f"unhealthy: heartbeat file {health} does not exist (daemon not running yet?)",
    )


def test_health_check_command_exit_codes(tmp_path):
    # GIVEN the HEALTHCHECK command line of the Dockerfile, run as a real process
    health = tmp_path / "health"
    cmd = [sys.executable, "-m", "genex_companion.runtime.sdnotify", "--check", str(health)]
    # WHEN there is no heartbeat  THEN exit 1
    missing = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    assert missing.returncode == 1
    assert "does not exist" in missing.stdout
    # WHEN the heartbeat is fresh  THEN exit 0
    sdnotify.touch_health_file(str(health))
    fresh = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    assert fresh.returncode == 0, fresh.stdout
