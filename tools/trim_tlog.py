"""Cut a PX4 SIH recording down to what the fidelity replay measures (tests/data/ copies).

    python -m tools.trim_tlog SRC DST [--full-s 9] [--lpn-every 1]

Kept verbatim (same timestamps, same packet bytes): every record of the first `--full-s`
seconds (the default-stream rates are counted there) and, after that, every message the
companion or the GCS sent, every HEARTBEAT, COMMAND_ACK, STATUSTEXT, PARAM_VALUE,
AUTOPILOT_VERSION, HOME_POSITION, EXTENDED_SYS_STATE and LOCAL_POSITION_NED of the vehicle,
every 4th ATTITUDE and every 5th POSITION_TARGET_LOCAL_NED (and every `--lpn-every`th
LOCAL_POSITION_NED: recordings 2 and 3 are cut with 3, their facts need 10 Hz). Dropped: the
high-rate streams the replay does not read (ODOMETRY, HIGHRES_IMU, ATTITUDE_QUATERNION,
GLOBAL_POSITION_INT, ...), which are 70-80 % of the bytes. The original recordings are in
shared/reference/traces/.
"""

from __future__ import annotations

import argparse
import struct
from pathlib import Path

from genex_sitl.tlog import read_tlog

KEEP = frozenset(
    {
        "HEARTBEAT",
        "COMMAND_ACK",
        "STATUSTEXT",
        "PARAM_VALUE",
        "AUTOPILOT_VERSION",
        "HOME_POSITION",
        "EXTENDED_SYS_STATE",
        "LOCAL_POSITION_NED",
        "SYS_STATUS",
    }
)
DECIMATE = {"ATTITUDE": 4, "POSITION_TARGET_LOCAL_NED": 5}
# What the companion (1/191) and the GCS (255/190) send; the vehicle is 1/1.
INPUT_IDS = frozenset({(1, 191), (255, 190)})


def trim(src: Path, dst: Path, full_s: float, lpn_every: int = 1) -> tuple[int, int]:
    """Write the trimmed copy; returns (records kept, records read)."""
    records = read_tlog(src)
    t0 = records[0].t_s
    decimate = {**DECIMATE, "LOCAL_POSITION_NED": lpn_every}
    seen: dict[str, int] = {}
    out = bytearray()
    kept = 0
    for r in records:
        kind = r.msg.get_type()
        ids = (r.msg.get_srcSystem(), r.msg.get_srcComponent())
        keep = r.t_s - t0 < full_s or ids in INPUT_IDS or kind in KEEP - decimate.keys()
        if not keep and kind in decimate:
            seen[kind] = seen.get(kind, -1) + 1
            keep = seen[kind] % decimate[kind] == 0
        if keep:
            out += struct.pack(">Q", round(r.t_s * 1e6)) + r.raw
            kept += 1
    dst.write_bytes(bytes(out))
    return kept, len(records)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="trim_tlog", description=__doc__)
    p.add_argument("src", type=Path)
    p.add_argument("dst", type=Path)
    p.add_argument("--full-s", type=float, default=9.0)
    p.add_argument("--lpn-every", type=int, default=1)
    a = p.parse_args(argv)
    kept, total = trim(a.src, a.dst, a.full_s, a.lpn_every)
    print(f"{a.dst}: kept {kept} of {total} records, {a.dst.stat().st_size} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
