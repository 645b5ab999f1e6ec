"""The default trial on `sim` with the Fetch's head camera where it looks from, nudged as the
wire's timing nudges it: how often the target is revealed, off the wire and in minutes.

    python benchmarks/bench_fetch_pose.py                       # 18 poses, the default tree
    python benchmarks/bench_fetch_pose.py --policy reveal --workers 2

Over the wire (``benchmarks/bench_wire_trials.py``, about a minute a trial) the base's last
millimetre and so every frame differ from run to run. Here each trial is ``python -m
staxbt.run --robot sim`` on the default shelf, the camera at the Fetch's observation pose
(``[sensor] position = [0.02, 1.1324, 0.495]``, ``tilt = 15.86``: "The real Fetch" in the
README) moved by up to 1 mm along the shelf's y, 0.5 mm along x and 0.03 degrees of tilt, with
the ``carmine`` model and RGB-D segmentation, horizon 20 as on the Fetch. It prints one line
per pose and a Markdown table.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from _common import revealed, trial_verdict

X, Y, Z, TILT = 0.02, 1.1324, 0.495, 15.86  # the Fetch's observation pose (README)
DY = (0.0, -0.0004, 0.0003, 0.0007, -0.0007, 0.001)
DX_TILT = ((0.0, 0.0), (0.0005, 0.03), (-0.0005, -0.03))
HORIZON = 20
TRIAL_TIMEOUT_S = 900


def poses() -> list[tuple[float, float, float]]:
    """(x, y, tilt) of every trial."""
    return [(X + dx, Y + dy, TILT + dt) for dy in DY for dx, dt in DX_TILT]


def one_trial(pose: tuple[float, float, float], policy: str | None, tmp: Path,
              index: int) -> dict:
    x, y, tilt = pose
    config = tmp / f"pose{index}.toml"
    config.write_text(f'[perception]\nsegmentation = "rgbd"\n\n[sensor]\nmodel = "carmine"\n'
                      f"position = [{x:.6f}, {y:.6f}, {Z}]\ntilt = {tilt:.4f}\n")
    cmd = [sys.executable, "-m", "staxbt.run", "--config", str(config),
           "--max-steps", str(HORIZON), *(["--policy", policy] if policy else [])]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=TRIAL_TIMEOUT_S)
    success, verdict, steps = trial_verdict(out.stdout, out.stderr, out.returncode)
    return {"pose": pose, "success": success, "verdict": verdict, "steps": steps}


def table(rows: list[dict]) -> str:
    return "\n".join((
        "| poses | revealed | median steps (revealed) | steps, all trials |",
        "|---|---|---|---|",
        f"{revealed(rows)} {sum(r['steps'] for r in rows)} |"))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--policy", help="every SelectAction's policy (default: the tree's)")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_fetch_pose_") as tmp, \
            ThreadPoolExecutor(args.workers) as pool:
        jobs = [pool.submit(one_trial, pose, args.policy, Path(tmp), k)
                for k, pose in enumerate(poses())]
        rows = []
        for k, job in enumerate(jobs):
            row = job.result()
            rows.append(row)
            x, y, tilt = row["pose"]
            print(f"pose {k + 1}: x={x:.4f} y={y:.4f} tilt={tilt:.2f}: {row['verdict'][:50]}"
                  f"  ({row['steps']} steps)", flush=True)
    print()
    print(table(rows))


if __name__ == "__main__":
    main()
