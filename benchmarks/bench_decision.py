"""Decision time per step of DARSS, MCTSSS(2, 500) and REVEAL against object count (the paper's
Fig. 4).

    python benchmarks/bench_decision.py [--scenes 10] [--out docs/decision_time.png]

One core. A decision is what a step costs before the robot moves: the belief update
(perception and occupancy) plus the policy's ranking, measured on each scene's first
observation. Goals at 16 objects: DARSS <= 50 ms; MCTSSS <= 1 s and <= 5x DARSS; REVEAL
<= 0.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core

one_core()

from staxbt.bench import count_axis, plain_log_axis  # noqa: E402
from staxbt.config import DEFAULT  # noqa: E402
from staxbt.perception.belief import perceive  # noqa: E402
from staxbt.policies import make_policy  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.observation import observe_state  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.world.generate import generate_scenes  # noqa: E402

POLICIES = ("darss", "mctsss:k=2,m=500", "reveal")


def decision_seconds(policy: str, observation, camera: Camera) -> float:
    agent = make_policy(policy, DEFAULT, camera)
    agent.reset(seed=1)
    start = time.perf_counter()
    agent.rank(perceive(observation, DEFAULT))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--objects", default="6,8,10,12,14,16")
    parser.add_argument("--out", type=Path, default=None, help="write the figure here")
    args = parser.parse_args()
    camera = Camera.from_config(DEFAULT.camera)
    counts = [int(n) for n in args.objects.split(",")]
    table = {p: [] for p in POLICIES}
    for n in counts:
        scenes = generate_scenes(n, args.scenes, 11, DEFAULT,
                                 visibility_for(DEFAULT))
        observations = [observe_state(s.state, camera) for s in scenes]
        for policy in POLICIES:
            times = [decision_seconds(policy, o, camera) for o in observations]
            table[policy].append(statistics.mean(times))
    print(f"mean decision time per step, one core, {args.scenes} scenes per count")
    print("| objects | " + " | ".join(POLICIES) + " | MCTSSS / DARSS |")
    print("|---|---|---|---|---|")
    for k, n in enumerate(counts):
        times = [table[p][k] for p in POLICIES]
        print(f"| {n} | " + " | ".join(f"{1000 * t:.0f} ms" for t in times)
              + f" | {times[1] / times[0]:.1f}x |")
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.5))
        for policy in POLICIES:
            ax.plot(counts, [1000 * t for t in table[policy]], marker="o", label=policy)
        ax.set(ylabel="decision time per step (ms)")
        plain_log_axis(ax)
        count_axis(ax, counts)
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        args.out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.out, dpi=110)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
