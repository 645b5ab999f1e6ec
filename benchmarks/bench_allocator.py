"""What keeping freed memory (``staxbt.memory``) is worth to perception: the whole belief update
of 16-object frames (RGB-D segmentation, ``carmine``, level and head poses; timed as in
``bench_segmentation.py``) with glibc's default malloc settings and with staxbt's, each in a
process of its own on one core, the two alternated ``--rounds`` times (the machine's speed
drifts over minutes).

    python benchmarks/bench_allocator.py
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

MODES = ("glibc defaults", "freed memory kept")


def child(keep: bool) -> None:
    from _common import one_core

    one_core(keep_memory=keep)
    import bench_segmentation as b

    print(json.dumps({pose: b.perceive_ms(b._config("carmine", pose))
                      for pose in ("level", "head")}))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--child", choices=("0", "1"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        child(args.child == "1")
        return
    print("| round | malloc | level: median, slowest frame (ms) | head: median, slowest (ms) |")
    print("|---|---|---|---|")
    for k in range(args.rounds):
        for keep, mode in enumerate(MODES):
            out = subprocess.run([sys.executable, __file__, "--child", str(keep)], check=True,
                                 capture_output=True, text=True).stdout
            got = json.loads(out.splitlines()[-1])
            cells = " | ".join(f"{got[p][0]:.1f}, {got[p][1]:.1f}" for p in ("level", "head"))
            print(f"| {k + 1} | {mode} | {cells} |", flush=True)


if __name__ == "__main__":
    main()
