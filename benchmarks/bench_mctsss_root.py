"""How MCTSSS chooses at the root: is its first action the one most likely to reveal the
target now, and does its choice settle as the rollouts grow?

    python benchmarks/bench_mctsss_root.py

On the first frame of 8 generated shelves per object count: p1 (Eq. 3) of the root action
MCTSSS(2, M) ranks first, as a share of the best p1 among the root actions, and how often five
searches with different rollout seeds agree on that action, for M = 500 and 5000.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.perception.occupancy import occupancy_model
from staxbt.policies.base import make_policy
from staxbt.policies.mctsss import outcome_probabilities, root_node, search_scores
from staxbt.policies.scoring import prefix_sums
from staxbt.render.camera import Camera
from staxbt.render.renderer import visibility_for
from staxbt.robots.foss import FossRobot
from staxbt.world.generate import generate_scenes

SHELVES, SEEDS = 8, 5


def main() -> None:
    camera = Camera.from_config(DEFAULT.camera)
    model = occupancy_model(DEFAULT, camera)
    settings = make_policy("mctsss:k=2,m=500", DEFAULT, camera).settings()
    print("| objects | M | root actions | p1 of the top action / best p1 | same top action "
          "across seeds |")
    print("|---|---|---|---|---|")
    for n in (6, 12, 16):
        beliefs = [perceive(FossRobot(DEFAULT, s).observe(), DEFAULT)
                   for s in generate_scenes(n, SHELVES, 0, DEFAULT, visibility_for(DEFAULT))]
        for m in (500, 5000):
            share, same, count = [], [], []
            for b in beliefs:
                actions = generate_actions(scene_from_belief(b), DEFAULT, camera)
                prefixes = {r: prefix_sums(h) for r, h in b.history.items()}
                p1 = np.array([outcome_probabilities(prefixes, a.columns, b.target_ratio)[0]
                               for a in actions])
                tops = [int(np.argmax(search_scores(
                    root_node(b, actions, camera, model), replace(settings, rollouts=m),
                    np.random.default_rng([seed, 0])))) for seed in range(SEEDS)]
                count.append(len(actions))
                share += [p1[t] / p1.max() for t in tops if p1.max() > 0]
                same.append(np.mean([t == tops[0] for t in tops[1:]]))
            print(f"| {n} | {m} | {np.mean(count):.0f} | {np.mean(share):.2f} | "
                  f"{100 * np.mean(same):.0f} % |", flush=True)


if __name__ == "__main__":
    main()
