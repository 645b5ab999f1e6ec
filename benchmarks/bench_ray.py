"""``--executor ray`` against the local pool: the same rows, and Ray's overhead.

    python benchmarks/bench_ray.py                  # Table 1 at 6 and 10 objects, 30 trials
    python benchmarks/bench_ray.py --trials 5       # quicker

Runs ``python -m staxbt.bench --preset table1 --objects 6,10 --trials N --workers 2`` once
with each executor into fresh folders (Ray: a local instance of 2 CPUs, started by the
command itself, its start-up included in the time), then compares the two ``trials.csv`` row
by row, ignoring the timing columns, and prints the wall time of each.
"""

from __future__ import annotations

import argparse
import csv
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TIMING = ("mean_decision_s", "max_decision_s", "wall_s")


def _rows(out: Path) -> dict[tuple, dict]:
    with (out / "trials.csv").open() as f:
        return {(r["policy"], r["n_objects"], r["scene_index"]):
                {k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(f)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trials", type=int, default=30)
    parser.add_argument("--objects", default="6,10")
    args = parser.parse_args()
    seconds, rows = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for executor in ("local", "ray"):
            out = Path(tmp) / executor
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "staxbt.bench", "--preset", "table1",
                                   "--objects", args.objects, "--trials", str(args.trials),
                                   "--workers", "2", "--executor", executor, "--out", str(out)],
                                  cwd=ROOT, capture_output=True, text=True)
            if done.returncode:
                sys.exit(f"{executor}: exit status {done.returncode}\n{done.stderr[-2000:]}")
            seconds[executor] = time.perf_counter() - start
            rows[executor] = _rows(out)
    local, ray = rows["local"], rows["ray"]
    differing = [k for k in local if local[k] != ray.get(k)]
    print(f"Table 1 at {args.objects} objects, {args.trials} trials per cell: "
          f"{len(local)} rows local, {len(ray)} rows Ray; rows differing (timings aside): "
          f"{len(differing)}{' ' + str(differing[:5]) if differing else ''}")
    print(f"wall time: local pool {seconds['local']:.1f} s, Ray {seconds['ray']:.1f} s "
          f"(overhead {100 * (seconds['ray'] / seconds['local'] - 1):+.1f} %, "
          f"{(seconds['ray'] - seconds['local']) / len(local) * 1000:+.0f} ms per trial)")


if __name__ == "__main__":
    main()
