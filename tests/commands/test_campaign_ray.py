"""`genex-companion campaign --ray ADDRESS` on a real one-node Ray cluster started here.

Ray's in-process local mode is gone from current Ray (2.61: "`local_mode` is no longer
supported"), so the test starts the cluster the way a user does (`ray start --head`) in its own
process group and removes it after.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from genex_companion.cli import main
from genex_companion.commands.campaign import CampaignOptions, run_campaign
from genex_companion.core.scenarios import MapSpec

RAY = Path(sys.executable).with_name("ray")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def ray_head(tmp_path_factory):
    """A Ray head node on 127.0.0.1 with 2 CPUs: its address; killed with its process group."""
    assert RAY.exists(), "the test extra installs ray"
    port = _free_port()
    # Ray's session directory holds unix sockets, whose paths must stay under 107 bytes
    temp = Path("/tmp") / f"genex-ray-{os.getpid()}"
    log = tmp_path_factory.mktemp("ray") / "head.log"
    cmd = [str(RAY), "start", "--head", f"--port={port}", "--node-ip-address=127.0.0.1",
           "--num-cpus=2", "--include-dashboard=false", "--disable-usage-stats",
           f"--temp-dir={temp}", "--block"]  # fmt: skip
    with log.open("wb") as out:
        proc = subprocess.Popen(
            cmd,
            stdout=out,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 120.0
        while b"--block" not in log.read_bytes():  # printed once the node is up
            assert proc.poll() is None, log.read_text()
            assert time.monotonic() < deadline, "the Ray head did not start in 120 s"
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        for sig, wait_s in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(wait_s)
                time.sleep(1.0)  # its children leave with it
            except subprocess.TimeoutExpired:
                continue
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # raylet and gcs ignore SIGTERM for a while
        shutil.rmtree(temp, ignore_errors=True)


def test_campaign_on_a_ray_cluster_gives_the_flights_of_one_process(ray_head, tmp_path, capsys):
    # GIVEN a running Ray cluster / WHEN a 2D and 3D campaign of 4 maps is fanned out on it
    js = tmp_path / "ray.json"
    code = main(["campaign", "--maps", "4", "--dim", "both", "--ray", ray_head, "--no-progress",
                 "--json", str(js)])  # fmt: skip
    out = capsys.readouterr()
    assert "maps 4:" in out.out, out.err
    flights = json.loads(js.read_text())["flights"]
    # THEN every flight came back, the same as flown here, one by one
    opts = {
        d: CampaignOptions(MapSpec(dim=d), "kinematic", 0.0, 0.0, 0.0, 0.0, 0.0, 30.0)
        for d in (2, 3)
    }
    here = run_campaign([(opts[2], 0), (opts[2], 1), (opts[3], 0), (opts[3], 1)], 1, False)
    drop = ("plan_s", "fly_s", "path", "obstacle_list")
    assert [{k: v for k, v in r.items() if k not in drop} for r in here] == [
        {k: v for k, v in r.items() if k not in drop} for r in flights
    ]
    c = json.loads(js.read_text())["summary"]["counts"]
    assert code == (0 if c["unsafe"] == 0 and c["refused_open"] == 0 else 1)


def test_ray_address_where_no_cluster_answers_is_one_line_and_exit_1(capsys):
    # GIVEN an address nothing listens on / WHEN the campaign is asked to use it
    code = main(["campaign", "--maps", "2", "--ray", f"127.0.0.1:{_free_port()}"])
    # THEN it says so in one line, without waiting for Ray's own endless retry
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert "no Ray cluster answers there" in err and len(err.splitlines()) == 1
