"""Measure the file loader on hostile and maximal inputs: time, and memory of a streamed CSV.

python -m bench.bench_files            # prints one line per measurement (docs/benchmarks.md)

- a 100 MB valid truth CSV read by flightlog.read_truth_csv in a fresh process: wall time and
  peak resident memory (ru_maxrss) against the same process before reading;
- parse time of a billion-laughs alias bomb, of 100 000-deep nesting, and of the largest mission
  the caps allow (MAX_NODES values), each refused or read by genex_companion.files.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from genex_companion.files import FileError
from genex_companion.files.yaml12 import MAX_NODES, parse_yaml

ROOT = Path(__file__).resolve().parents[1]
HEADER = "t_s,north_m,east_m,down_m,vn_m_s,ve_m_s,vd_m_s,mode,armed\n"
_CHILD = """
import resource, sys, time
from genex_companion import flightlog
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
log = flightlog.read_truth_csv(sys.argv[1])
dt = time.perf_counter() - t0
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(len(log), dt, before, after)
"""


def write_truth_csv(path: Path, megabytes: int) -> int:
    """A truth CSV of about `megabytes` MB shaped like the vehicle's (200 Hz rows); rows."""
    target = megabytes * 1_000_000
    rows = 0
    with path.open("w", encoding="utf-8") as f:
        f.write(HEADER)
        size = len(HEADER)
        block = []
        while size < target:
            t = rows / 200.0
            line = (f"{t:.3f},{t * 1.5:.4f},{t * 0.5:.4f},-10.0000,1.5000,0.5000,0.0000,"
                    f"OFFBOARD,1\n")  # fmt: skip
            block.append(line)
            size += len(line)
            rows += 1
            if len(block) == 10_000:
                f.write("".join(block))
                block.clear()
        f.write("".join(block))
    return rows


def streamed_csv(megabytes: int) -> tuple[int, float, float, float]:
    """(rows, seconds, MB resident before reading, MB resident at the peak)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "truth.csv"
        write_truth_csv(path, megabytes)
        out = subprocess.run([sys.executable, "-c", _CHILD, str(path)], capture_output=True,
                             text=True, check=True, cwd=ROOT, timeout=600)  # fmt: skip
    n, dt, before_kb, after_kb = out.stdout.split()
    return int(n), float(dt), int(before_kb) / 1024, int(after_kb) / 1024


def refusal_time(text: str) -> tuple[float, str]:
    t0 = time.perf_counter()
    try:
        parse_yaml(text, "x.yaml")
        outcome = "read"
    except FileError as exc:
        outcome = str(exc).split("expected valid YAML, ")[-1][:60]
    return time.perf_counter() - t0, outcome


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--csv-mb", type=int, default=100)
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    sum(range(100))
    print(f"reference sum(range(100)): {(time.perf_counter() - t0) * 1e6:.2f} us")

    rows, dt, before, peak = streamed_csv(args.csv_mb)
    print(f"truth CSV {args.csv_mb} MB, {rows} rows: {dt:.2f} s, resident {before:.0f} MB before "
          f"-> {peak:.0f} MB peak (+{peak - before:.0f} MB, {(peak - before) * 2**20 / rows:.0f} "
          "bytes/row)")  # fmt: skip

    bomb = "a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 10)}]\n"
        for i in range(8)
    )
    deep = "x: " + "[" * 100_000 + "]" * 100_000 + "\n"
    values = ", ".join(str(k % 10) for k in range(MAX_NODES - 20))
    largest = f"name: big\ndescription: [{values}]\n"
    for label, text in (("alias bomb (10^9 values)", bomb), ("100 000-deep nesting", deep),
                        (f"largest accepted: {len(largest) / 1024:.0f} KiB, "
                         f"{MAX_NODES - 20} values", largest)):  # fmt: skip
        dt, outcome = refusal_time(text)
        print(f"{label}: {dt * 1000:.0f} ms ({outcome})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
