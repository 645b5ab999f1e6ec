"""Whole trials of the Fetch over the wire: how often the default trial reveals the target.

    python benchmarks/bench_wire_trials.py                    # 10 trials of the default shelf
    python benchmarks/bench_wire_trials.py --trials 4 --seed 3 --tree trees/stax_ray.xml

Each trial is ``python -m staxbt.run --robot fetch`` against a fresh peer
(``python -m staxbt.fetch peer --rate 10``, the tests' rate) in processes of their own, as a
user runs them: the same shelf every time, but where the base's drives end depends on the
wire's timing, and with it every frame, so the trials differ. It prints one line per trial and
a Markdown table: the trials revealed, the median steps of those that were, the suction moves
whose object came off the cup (``suction_lost``, from the recording's outcomes) and the wall
time. The client is pinned to one core and the peer to another where there are two.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_fetch_wire import CLIENT_CORE, _pin, peer_process

from staxbt.bt.recorder import read_recording

from _common import revealed, trial_verdict

RATE = 10.0  # simulated seconds per wall-clock second, as tests/fetch/fetch_wire.py
TRIAL_TIMEOUT_S = 900.0


def one_trial(objects: int, seed: int, extra: list[str], keep: Path | None = None) -> dict:
    """One recorded trial against a fresh peer (``extra``: more ``staxbt.run`` options): its
    verdict, steps and step outcomes; ``keep``: where to leave its output and recording."""
    with peer_process(RATE, objects, seed) as peer, \
            tempfile.TemporaryDirectory(prefix="bench_wire_trials_") as tmp:
        record = (keep or Path(tmp)) / "trial.mcap"
        cmd = [sys.executable, "-m", "staxbt.run", "--robot", "fetch", "--bridge", peer.bridge,
               "--can", peer.can, "--calibration", str(peer.calibration), "--record",
               str(record), *extra]
        start = time.monotonic()
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=TRIAL_TIMEOUT_S,
                             preexec_fn=_pin(CLIENT_CORE))
        wall = time.monotonic() - start
        if keep is not None:
            (keep / "run.txt").write_text(out.stdout + out.stderr)
            (keep / "peer.txt").write_text("\n".join(peer.log) + "\n")
        success, verdict, steps = trial_verdict(out.stdout, out.stderr, out.returncode)
        outcomes = [m.get("status") for m in read_recording(record).topic("/robot/outcome")]
        return {"success": success, "verdict": verdict, "steps": steps,
                "suction_lost": outcomes.count("suction_lost"), "wall": wall}


def table(rows: list[dict]) -> str:
    return "\n".join((
        "| trials | revealed | median steps (revealed) | suction lost / steps | wall s (median) |",
        "|---|---|---|---|---|",
        f"{revealed(rows)} "
        f"{sum(r['suction_lost'] for r in rows)} / {sum(r['steps'] for r in rows)} | "
        f"{statistics.median(r['wall'] for r in rows):.0f} |"))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--objects", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tree", help="the tree XML (default: the run's default tree)")
    parser.add_argument("--config", help="TOML file overriding the defaults, for the run")
    parser.add_argument("--keep", type=Path,
                        help="leave each trial's output and recording in KEEP/trial-N/")
    args = parser.parse_args(argv)
    extra = [*(["--tree", args.tree] if args.tree else []),
             *(["--config", args.config] if args.config else [])]
    rows = []
    for k in range(args.trials):
        keep = None
        if args.keep is not None:
            keep = args.keep / f"trial-{k + 1}"
            keep.mkdir(parents=True, exist_ok=True)
        row = one_trial(args.objects, args.seed, extra, keep)
        rows.append(row)
        print(f"trial {k + 1}: {row['verdict'][:60]}  ({row['steps']} steps, suction lost "
              f"{row['suction_lost']}, {row['wall']:.0f} s)", flush=True)
    print()
    print(table(rows))


if __name__ == "__main__":
    main()
