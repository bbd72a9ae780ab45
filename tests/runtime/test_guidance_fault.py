"""An exception inside the guidance computation: hold, logged, never the last setpoint again.

The daemon runs in this process (so the fault can be injected into its guidance) against the
built-in vehicle as a real process over loopback UDP.
"""

from __future__ import annotations

import asyncio
import io
import json
import subprocess

import pytest

from genex_companion import flightlog
from genex_companion.mission import parse_mission_text
from genex_companion.runtime import logs
from genex_companion.runtime.config import CompanionConfig
from genex_companion.runtime.control import FlightController
from genex_companion.runtime.daemon import Daemon
from tests.runtime.harness import tlog_messages
from tools.loopback import LOW_MISSION, Procs, free_port, sitl_args, wait_for

pytestmark = pytest.mark.loopback


def test_exception_in_guidance_holds_and_stops_streaming(tmp_path, monkeypatch):
    # GIVEN guidance whose path-tracking computation (the default setpoint mode) raises on its
    # 25th tick
    calls = {"n": 0}
    real = FlightController._ref_setpoint

    def faulty(self, now_s, state, s_m):
        calls["n"] += 1
        if calls["n"] == 25:
            raise ZeroDivisionError("injected fault")
        return real(self, now_s, state, s_m)

    monkeypatch.setattr(FlightController, "_ref_setpoint", faulty)
    port = free_port()
    out = io.StringIO()
    logs.configure(json=True, stream=out)
    cfg = CompanionConfig().with_overrides(url=f"udpin:127.0.0.1:{port}", engage="auto")
    mission = parse_mission_text(LOW_MISSION, "low.yaml")
    tlog = tmp_path / "d.tlog"
    truth = tmp_path / "truth.csv"
    with Procs() as procs:
        procs.start("sitl", sitl_args("px4", port, truth), stdout=subprocess.DEVNULL,
                    stderr=subprocess.STDOUT)  # fmt: skip
        daemon = Daemon(mission, cfg, tlog_path=str(tlog))
        # WHEN it flies
        code = asyncio.run(asyncio.wait_for(daemon.run(), 90))
        # THEN it stops with exit 1, the exception logged with its traceback
        assert code == 1
        assert daemon.summary["final_event"] == "guidance_error"
        assert "injected fault" in daemon.summary["reason"]
        records = [json.loads(x) for x in out.getvalue().splitlines() if x.startswith("{")]
        err = next(r for r in records if r["event"] == "guidance_error")
        assert "ZeroDivisionError" in err["exception"]
        # AND it asked for the hold mode and streamed nothing after the fault
        msgs = tlog_messages(tlog)
        k = next(i for i, m in enumerate(msgs) if m.get_type() == "COMMAND_LONG"
                 and m.command == 176 and m.get_srcComponent() == 191
                 and m.param2 == 4 and m.param3 == 3)  # fmt: skip
        assert not [m for m in msgs[k:] if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
        assert wait_for(lambda: flightlog.read_truth_csv(truth).mode[-1] == "AUTO.LOITER", 3.0)
    logs.configure()
