"""--instance N: the built-in vehicle opens the ports and uses the system id of real SITL
instance N (from the shared flavor table, genex_companion.mavlink.autopilot.POLICIES)."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from genex_companion.mavlink.autopilot import POLICIES, Autopilot
from genex_sitl.cli import _links, _system_id, build_parser, default_link

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("autopilot", "n", "url", "local", "sysid"),
    [
        ("px4", 0, "udpout:127.0.0.1:14540", 14580, 1),
        ("px4", 3, "udpout:127.0.0.1:14543", 14583, 4),
        ("ardupilot", 0, "tcpin:127.0.0.1:5760", None, 1),
        ("ardupilot", 2, "tcpin:127.0.0.1:5780", None, 1),
    ],
)
def test_instance_gives_the_real_sitl_ports_and_system_id(autopilot, n, url, local, sysid):
    # GIVEN genex-sitl --instance N  WHEN its links and id are built
    ap = Autopilot(autopilot)
    args = build_parser().parse_args(["--autopilot", autopilot, "--instance", str(n)])
    spec = _links(args, ap)[0]
    # THEN they are the stock start-up's for instance N (PX4: 14580+N -> 14540+N, sysid N+1;
    # ArduPilot: TCP 5760+10N, sysid 1), and they come from the shared table
    assert (spec.url, spec.local_port, _system_id(args, ap)) == (url, local, sysid)
    assert spec == default_link(ap, n) and sysid == POLICIES[ap].sitl_system_id(n)


def test_system_id_flag_overrides_the_instance_default():
    args = build_parser().parse_args(["--instance", "2", "--system-id", "1"])
    assert _system_id(args, Autopilot.PX4) == 1  # as in the PX4 recording (instance 2, id 1)


@pytest.mark.loopback
def test_px4_instance_process_sends_from_its_port_as_its_system_id():
    # GIVEN a listener where PX4 SITL instance 37 sends (127.0.0.1:14577)
    n = 37
    policy = POLICIES[Autopilot.PX4]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", policy.sitl_port(n)))
        sock.settimeout(10.0)
        # WHEN genex-sitl --instance 37 runs
        proc = subprocess.Popen(
            [sys.executable, "-m", "genex_sitl.cli", "--instance", str(n), "--quiet"],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            parser = mavlink2.MAVLink(None)
            hb, src = None, None
            end = time.monotonic() + 10.0
            while hb is None and time.monotonic() < end:
                data, src = sock.recvfrom(4096)
                for m in parser.parse_buffer(data) or []:
                    if m.get_type() == "HEARTBEAT":
                        hb = m
        finally:
            proc.terminate()
            proc.wait(5.0)
    # THEN its HEARTBEAT comes from local port 14617 with system id 38
    assert hb is not None
    assert src[1] == policy.sitl_source_port(n) == 14617
    assert hb.get_srcSystem() == 38 and hb.autopilot == mavlink2.MAV_AUTOPILOT_PX4
