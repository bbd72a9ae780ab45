"""Signals end the real process the same way in every phase: hold when commanding, summary, exit.

Real `genex-companion run` and `genex-sitl` processes over loopback (the runner's handlers are
what is tested here; the core's decision in every phase is tested in memory in
test_companion_faults.py), and one in-process run whose planner never returns.
"""

from __future__ import annotations

import asyncio
import multiprocessing
import os
import signal
import subprocess
import time

import pytest

from genex_companion.mission import parse_mission_text
from genex_companion.runtime import planning
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.daemon import Daemon
from tests.runtime.harness import Flight, states, tlog_messages
from tools.loopback import LOW_MISSION, Procs, free_port, sitl_args

pytestmark = pytest.mark.loopback


def _flight(tmp_path) -> Flight:
    (tmp_path / "mission.yaml").write_text(LOW_MISSION)
    return Flight(tmp_path, "px4", tmp_path / "mission.yaml")


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT, signal.SIGINT])
def test_a_signal_while_waiting_for_the_pilot_stops_cleanly(tmp_path, sig):
    # GIVEN the daemon ready and waiting for the pilot (operator engagement)
    f = _flight(tmp_path)
    try:
        f.start_vehicle()
        d = f.start_daemon(engage="operator")
        assert f.wait_state("waiting_pilot", 30), states(f.log)
        # WHEN it gets the signal
        d.send_signal(sig)
        # THEN it exits 0 with the signal as the reason and writes its summary
        assert f.wait_exit(10) == 0
        s = f.summary()
        assert s["final_state"] == "stopped" and s["reason"] == f"{sig.name} received"
    finally:
        f.close()


def test_sigquit_mid_flight_holds_and_exits_0(tmp_path):
    # GIVEN a PX4 flight in GENEX guidance
    f = _flight(tmp_path)
    try:
        f.start_vehicle()
        d = f.start_daemon()
        assert f.wait_state("guiding", 60), states(f.log)
        # WHEN the daemon gets SIGQUIT (by default a core dump: here the same stop as SIGTERM)
        d.send_signal(signal.SIGQUIT)
        # THEN it asks for the hold mode and exits 0
        assert f.wait_exit(10) == 0
        msgs = tlog_messages(f.tlog)
        holds = [m for m in msgs if m.get_type() == "COMMAND_LONG" and m.command == 176
                 and m.get_srcComponent() == 191 and m.param2 == 4 and m.param3 == 3]  # fmt: skip
        assert holds and f.summary()["reason"] == "SIGQUIT received"
    finally:
        f.close()


def _never_returns(*_args):
    while True:
        time.sleep(1.0)


def test_sighup_during_planning_ends_the_process_and_its_worker(tmp_path, monkeypatch):
    # GIVEN a daemon whose planner never returns (the job runs in a forked worker)
    monkeypatch.setattr(planning, "plan_job", _never_returns)
    port = free_port()
    cfg = CompanionConfig().with_overrides(url=f"udpin:127.0.0.1:{port}", engage="auto")
    mission = parse_mission_text(LOW_MISSION, "low.yaml")
    with Procs() as procs:
        procs.start("sitl", sitl_args("px4", port), stdout=subprocess.DEVNULL,
                    stderr=subprocess.STDOUT)  # fmt: skip
        daemon = Daemon(mission, cfg)

        async def scenario() -> tuple[int, float]:
            run = asyncio.create_task(daemon.run())
            for _ in range(300):
                await asyncio.sleep(0.05)
                if daemon.core.sup.state.value == "planning":
                    break
            assert daemon.core.sup.state.value == "planning"
            assert multiprocessing.active_children()  # the worker is running
            # WHEN SIGHUP arrives
            t0 = time.monotonic()
            os.kill(os.getpid(), signal.SIGHUP)
            code = await asyncio.wait_for(run, 10)
            return code, time.monotonic() - t0

        code, took_s = asyncio.run(scenario())
    # THEN the run ends at once (exit 0, the signal as the reason) and no worker is left
    assert code == 0 and took_s < 2.0
    assert daemon.summary["reason"] == "SIGHUP received"
    assert not multiprocessing.active_children()
