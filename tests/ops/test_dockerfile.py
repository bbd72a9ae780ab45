"""The Dockerfile: hadolint-clean, non-root, daemon entrypoint, and a HEALTHCHECK that works.

No Docker engine here: the image is not built. What can run is run: hadolint, the HEALTHCHECK's
command line against a fresh and a stale heartbeat file, and .dockerignore against the files the
Dockerfile copies.
"""

from __future__ import annotations

import fnmatch
import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "Dockerfile"
HADOLINT = Path(sys.executable).parent / "hadolint"


def instructions(text: str) -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) pairs with line continuations joined and comments dropped."""
    lines = [line for line in text.splitlines() if not line.lstrip().startswith("#")]
    joined = re.sub(r"\\\n", " ", "\n".join(lines))
    result = []
    for line in joined.splitlines():
        if line.strip():
            word, _, rest = line.strip().partition(" ")
            result.append((word.upper(), rest.strip()))
    return result


@pytest.fixture(scope="module")
def final_stage() -> list[tuple[str, str]]:
    steps = instructions(DOCKERFILE.read_text())
    last_from = max(i for i, (word, _) in enumerate(steps) if word == "FROM")
    return steps[last_from:]


def _one(stage: list[tuple[str, str]], word: str) -> str:
    (value,) = [args for w, args in stage if w == word]
    return value


def test_hadolint_is_clean():
    # GIVEN hadolint from PyPI (test extra)  WHEN it lints the Dockerfile at its strictest
    result = subprocess.run(
        [str(HADOLINT), "--no-color", "--failure-threshold", "style", str(DOCKERFILE)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    # THEN it reports nothing at all
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout.strip() == ""


def test_hadolint_catches_a_bad_dockerfile(tmp_path):
    # GIVEN a Dockerfile with the classic mistakes (the lint must be able to fail)
    bad = tmp_path / "Dockerfile"
    bad.write_text("FROM python:latest\nRUN pip install genex-companion\nCMD genex-companion run\n")
    result = subprocess.run(
        [str(HADOLINT), "--no-color", str(bad)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode != 0
    assert {"DL3007", "DL3013", "DL3042", "DL3025"} <= set(re.findall(r"DL\d{4}", result.stdout))


def test_slim_base_and_non_root_user(final_stage):
    assert _one(final_stage, "FROM") == "python:3.11-slim"
    user = _one(final_stage, "USER")
    assert user not in ("root", "0") and not user.startswith("0:")
    run_steps = " ".join(args for word, args in final_stage if word == "RUN")
    # the user is created with that uid and in group dialout (serial devices)
    assert re.search(rf"useradd .*--uid {re.escape(user)} .*--groups dialout", run_steps)


def test_entrypoint_is_the_daemon_with_etc_config_and_operator_engagement(final_stage):
    assert json.loads(_one(final_stage, "ENTRYPOINT")) == ["genex-companion"]
    cmd = json.loads(_one(final_stage, "CMD"))
    assert cmd[0] == "run"
    options = dict(zip(cmd[1::2], cmd[2::2], strict=True))
    assert options["--config"] == "/etc/genex-companion/companion.yaml"
    assert options["--mission"] == "/etc/genex-companion/mission.yaml"
    # a container restarted by --restart on-failure must wait for the pilot, whatever the config
    assert options["--engage"] == "operator"
    copied_to = [shlex.split(args)[-1] for word, args in final_stage if word == "COPY"]
    assert "/etc/genex-companion/companion.yaml" in copied_to


def test_default_command_without_a_mounted_mission_fails_once_with_one_line(final_stage):
    # GIVEN the image: example missions shipped, the default command's mission.yaml not (an
    # example flown where the operator expected their own would avoid the wrong obstacles)
    copied_to = [shlex.split(args)[-1] for word, args in final_stage if word == "COPY"]
    assert "/etc/genex-companion/missions" in copied_to
    assert "/etc/genex-companion/mission.yaml" not in copied_to
    # WHEN the default command runs without a mounted mission (the path does not exist here)
    cmd = json.loads(_one(final_stage, "CMD"))
    assert not Path("/etc/genex-companion/mission.yaml").exists()
    result = subprocess.run([str(Path(sys.executable).parent / "genex-companion"), *cmd],
                            capture_output=True, text=True, timeout=60)  # fmt: skip
    # THEN it exits 2 with one line saying what to mount, before any connection is tried
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        "genex-companion run: error: /etc/genex-companion/mission.yaml: cannot read the file "
        "(no such file): mount or install your mission there (examples: config/missions/, in the "
        "container image /etc/genex-companion/missions/)"
    ]


def _healthcheck(final_stage) -> tuple[list[str], str, str]:
    """(command argv, HEALTHCHECK options, the heartbeat file the image's ENV names)."""
    options, _, command = _one(final_stage, "HEALTHCHECK").partition(" CMD ")
    health_file = re.search(r"GENEX_HEALTH_FILE=(\S+)", _one(final_stage, "ENV")).group(1)
    return json.loads(command), options, health_file


def test_healthcheck_command_tells_a_live_loop_from_a_hung_one(final_stage, tmp_path):
    # GIVEN the HEALTHCHECK's exact command line, pointed at a heartbeat file the test owns
    argv, options, health_file = _healthcheck(final_stage)
    assert argv[0] == "python" and health_file in argv
    assert "--start-period" in options  # a daemon still connecting is "starting", not unhealthy
    heartbeat = tmp_path / "health"
    argv = [sys.executable, *argv[1:]]
    argv[argv.index(health_file)] = str(heartbeat)
    max_age_s = float(argv[argv.index("--max-age-s") + 1])

    def check() -> int:
        return subprocess.run(argv, capture_output=True, timeout=30).returncode

    # WHEN the daemon has not started  THEN unhealthy
    assert check() == 1
    # WHEN its loop refreshed the file just now  THEN healthy
    heartbeat.touch()
    assert check() == 0
    # WHEN the loop hung for longer than the allowed age  THEN unhealthy
    stale = os.stat(heartbeat).st_mtime - max_age_s - 2
    os.utime(heartbeat, (stale, stale))
    assert check() == 1


def _docker_ignored(path: str, patterns: list[str]) -> bool:
    """Docker's .dockerignore rule: the last matching pattern wins; a pattern matching a
    directory matches everything beneath it; `**` matches any number of directories."""
    ignored = False
    parts = path.split("/")
    prefixes = ["/".join(parts[: i + 1]) for i in range(len(parts))]
    for pattern in patterns:
        negate = pattern.startswith("!")
        pat = pattern.lstrip("!").rstrip("/")
        regex = re.escape(pat).replace(r"\*\*/", "(.*/)?").replace(r"\*\*", ".*")
        regex = regex.replace(r"\*", "[^/]*").replace(r"\?", "[^/]")
        if any(re.fullmatch(regex, p) for p in prefixes):
            ignored = not negate
    return ignored


def test_dockerignore_keeps_what_the_build_copies_and_drops_the_rest():
    patterns = [
        line.strip()
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]
    sources = []
    for word, args in instructions(DOCKERFILE.read_text()):
        if word == "COPY" and "--from" not in args:
            sources += shlex.split(args)[:-1]
    # GIVEN every file under the paths the Dockerfile copies
    needed = []
    for source in sources:
        top = ROOT / source
        files = [top] if top.is_file() else [p for p in top.rglob("*") if p.is_file()]
        needed += [
            str(p.relative_to(ROOT))
            for p in files
            if "__pycache__" not in p.parts and not fnmatch.fnmatch(p.name, "*.pyc")
        ]
    assert "genex_companion/cli.py" in needed and "pyproject.toml" in needed
    # THEN none is ignored, and the heavy or private things are
    assert [p for p in needed if _docker_ignored(p, patterns)] == []
    for private in (".venv/bin/python", ".git/config", "out/demo.png", "tests/ops/__init__.py",
                    "genex_companion/__pycache__/cli.cpython-311.pyc", "flight.tlog"):  # fmt: skip
        assert _docker_ignored(private, patterns), private
