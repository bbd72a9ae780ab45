"""The systemd unit: `systemd-analyze verify`, its security exposure, and its hardening settings.

`systemd-analyze verify` checks that ExecStart's binary exists, so the unit is verified as a copy
whose ExecStart points at this checkout's installed console script (the shipped unit points at
/opt/genex-companion, where docs/deployment.md installs it).
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNIT = ROOT / "systemd" / "genex-companion.service"
INSTALLED = "/opt/genex-companion/bin/genex-companion"
CONSOLE_SCRIPT = Path(sys.executable).parent / "genex-companion"

needs_systemd_analyze = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None,
    reason="systemd-analyze not installed (.ci/run installs the systemd package)",
)


def parse_unit(text: str) -> dict[str, dict[str, list[str]]]:
    """systemd's syntax: sections, repeated keys (kept in order), comments, line continuations."""
    sections: dict[str, dict[str, list[str]]] = {}
    current: dict[str, list[str]] = {}
    text = re.sub(r"\\\n", " ", text)
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("["):
            current = sections.setdefault(line.strip("[]"), {})
            continue
        key, _, value = line.partition("=")
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


@pytest.fixture(scope="module")
def service() -> dict[str, list[str]]:
    return parse_unit(UNIT.read_text())["Service"]


def _verifiable_copy(tmp_path: Path, text: str | None = None) -> Path:
    text = UNIT.read_text() if text is None else text
    assert INSTALLED in text
    copy = tmp_path / "genex-companion.service"
    copy.write_text(text.replace(INSTALLED, str(CONSOLE_SCRIPT)))
    return copy


def _verify(unit: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["systemd-analyze", "verify", str(unit)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=unit.parent,
    )


@needs_systemd_analyze
def test_systemd_analyze_verify_is_clean(tmp_path):
    # GIVEN the shipped unit with ExecStart pointing at the installed console script
    assert CONSOLE_SCRIPT.exists()
    # WHEN systemd verifies it
    result = _verify(_verifiable_copy(tmp_path))
    # THEN it passes without a single warning about the unit
    ours = [line for line in result.stderr.splitlines() if "genex-companion" in line]
    assert result.returncode == 0, result.stderr
    assert ours == [], result.stderr


@needs_systemd_analyze
def test_verify_would_catch_a_broken_unit(tmp_path):
    # GIVEN the unit with a misspelt key and a bad watchdog value (the check must be able to fail)
    broken = UNIT.read_text().replace("WatchdogSec=3s", "WatchdogSec=three\nRestartt=always")
    # WHEN verified  THEN systemd names both lines
    result = _verify(_verifiable_copy(tmp_path, broken))
    assert "Unknown key 'Restartt'" in result.stderr
    assert "Failed to parse sec value" in result.stderr


@needs_systemd_analyze
def test_security_exposure_is_low(tmp_path):
    # GIVEN the unit  WHEN systemd scores its sandboxing (0 = locked down, 10 = unprotected)
    result = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", "--threshold=20", "--no-pager",
         str(_verifiable_copy(tmp_path))],
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
    )  # fmt: skip
    # THEN the overall exposure is at most 2.0 ("OK"); the serial ports and the network are the
    # only doors left open on purpose
    match = re.search(r"Overall exposure level for \S+: (\d+\.\d)", result.stdout)
    assert match, result.stdout + result.stderr
    assert float(match.group(1)) <= 2.0
    assert result.returncode == 0


def test_notify_and_watchdog_supervision(service):
    # THEN systemd waits for READY from the daemon itself and kills a loop that stops pinging
    assert service["Type"] == ["notify"]
    assert service["NotifyAccess"] == ["main"]
    (watchdog,) = service["WatchdogSec"]
    assert 2.0 <= float(watchdog.removesuffix("s")) <= 5.0
    assert service["Restart"] == ["on-failure"]
    # a bad mission/config (exit 2) is not retried in a loop
    assert service["RestartPreventExitStatus"] == ["2"]


def test_runs_as_a_dedicated_user_with_serial_access_only(service):
    assert service.get("DynamicUser") == ["yes"] or service.get("User", ["root"]) != ["root"]
    assert "dialout" in " ".join(service["SupplementaryGroups"]).split()
    assert service["DevicePolicy"] == ["closed"]
    allowed = {v.split()[0] for v in service["DeviceAllow"]}
    assert {"char-ttyACM", "char-ttyUSB", "char-ttyAMA"} <= allowed
    assert "PrivateDevices" not in service  # would hide the serial ports


def test_hardening_options(service):
    expected = {
        "NoNewPrivileges": "yes",
        "ProtectSystem": "strict",
        "ProtectHome": "yes",
        "PrivateTmp": "yes",
        "ProtectKernelTunables": "yes",
        "ProtectKernelModules": "yes",
        "ProtectKernelLogs": "yes",
        "ProtectControlGroups": "yes",
        "RestrictNamespaces": "yes",
        "RestrictSUIDSGID": "yes",
        "LockPersonality": "yes",
        "RestrictAddressFamilies": "AF_UNIX AF_INET AF_INET6",
        "CapabilityBoundingSet": "",
    }
    assert {key: service.get(key, ["<missing>"])[-1] for key in expected} == expected


def test_execstart_uses_etc_config_and_never_engages_by_itself(service):
    # GIVEN the command line systemd runs
    (exec_start,) = service["ExecStart"]
    argv = shlex.split(exec_start)
    # THEN it runs the daemon on the files under /etc/genex-companion ...
    assert argv[:2] == [INSTALLED, "run"]
    options = dict(zip(argv[2::2], argv[3::2], strict=True))
    assert options["--config"] == "/etc/genex-companion/companion.yaml"
    assert options["--mission"] == "/etc/genex-companion/mission.yaml"
    # ... and pins the engage mode to operator whatever the config says: a restarted daemon
    # waits for the pilot
    assert options["--engage"] == "operator"
    assert [a for a in argv if a.startswith("--engage")] == ["--engage"]


def test_execstart_is_a_command_line_the_daemon_accepts_and_pins_operator(service):
    # GIVEN the unit's ExecStart arguments, parsed by the real CLI
    from genex_companion.cli import build_parser
    from genex_companion.runtime.config import load_config

    (exec_start,) = service["ExecStart"]
    parser, _ = build_parser()
    args = parser.parse_args(shlex.split(exec_start)[1:])
    # THEN it runs the daemon with the engage mode pinned to operator (the CLI overrides the
    # config), and the shipped config's default is operator too: after any restart the daemon
    # waits for the pilot
    assert (args.command, args.engage) == ("run", "operator")
    assert load_config(ROOT / "config" / "companion.yaml").engage.mode == "operator"


def _seconds(value: str) -> float:
    return float(value.removesuffix("s"))


def test_a_repeating_failure_gives_up_but_waiting_for_the_vehicle_does_not():
    # GIVEN the unit's start limits, restart delay and start timeout
    unit = parse_unit(UNIT.read_text())
    limits, service = unit["Unit"], unit["Service"]
    burst = int(limits["StartLimitBurst"][-1])
    interval_s = _seconds(limits["StartLimitIntervalSec"][-1])
    restart_s = _seconds(service["RestartSec"][-1])
    start_timeout_s = _seconds(service["TimeoutStartSec"][-1])
    # THEN a daemon failing at once on every start (exit 1, crash) makes `burst` starts within
    # the interval, so systemd stops restarting it (start-limit-hit in the journal) ...
    assert interval_s > 0 and burst >= 2
    assert (burst - 1) * restart_s < interval_s
    # ... while a daemon waiting for an autopilot that is not powered yet (each start times out
    # after TimeoutStartSec) never makes `burst` starts within the interval: it retries for ever
    assert (burst - 1) * (start_timeout_s + restart_s) > interval_s


def test_memory_and_task_limits_leave_room_above_the_measured_peak(service):
    # GIVEN the resource limits  THEN they exist and leave a margin over the measured peak of
    # 65-70 MB and 3 threads (docs/deployment.md), so only a runaway is killed
    memory = service["MemoryMax"][-1]
    assert memory.endswith("M") and int(memory[:-1]) >= 4 * 70
    assert service["MemorySwapMax"] == ["0"]
    assert 16 <= int(service["TasksMax"][-1]) <= 256
