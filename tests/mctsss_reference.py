"""A straightforward MCTSSS, kept as the reference the fast implementation must equal.

It follows the paper's description literally: every tree node re-renders its predicted depth
image and re-runs the whole occupancy model, and nothing is shared between rollouts.
"""

from __future__ import annotations

import numpy as np

from staxbt.perception.occupancy import occupancy_model
from staxbt.policies.mctsss import (
    SearchSettings,
    label_columns,
    outcome_probabilities,
    predicted_images,
    prefix_sums,
)
from staxbt.render.renderer import shelf_background


def reference_scores(belief, actions, config, camera, settings: SearchSettings,
                     rng: np.random.Generator) -> np.ndarray:
    model = occupancy_model(config, camera)
    background = shelf_background(camera, config.shelf)[0]
    labels = {o.id: o.label for o in belief.objects}
    obs = belief.observation
    root = {"depth": obs.depth.astype(np.float64), "seg": obs.segmentation,
            "history": dict(belief.history), "obstacles": {o.id: o.inner for o in belief.objects},
            "moved": frozenset()}
    scores = np.zeros(len(actions))
    if not actions:
        return scores
    draws = rng.random((settings.rollouts, 2 * settings.depth))
    for m in range(settings.rollouts):
        node, first = root, None
        for d in range(settings.depth):
            options = [i for i, a in enumerate(actions) if a.object_id not in node["moved"]]
            if not options:
                break
            index = _choose(node, options, actions, labels, belief.target_ratio, d, m,
                            draws[m, 2 * d], settings)
            first = index if first is None else first
            action = actions[index]
            columns = label_columns(node["seg"], labels[action.object_id])
            prefixes = {r: prefix_sums(h) for r, h in node["history"].items()}
            p1, p2, _ = outcome_probabilities(prefixes, columns, belief.target_ratio)
            u = draws[m, 2 * d + 1]
            if u < p1:
                scores[first] += settings.gamma ** (d + 1)
                break
            if d + 1 == settings.depth:
                break
            node = _child(node, action, 2 if u < p1 + p2 else 3, labels, model, camera,
                          background, belief.target_mask)
    return scores


def _choose(node, options, actions, labels, target, depth, rollout, u, settings):
    if depth == 0 and settings.root_sampling == "stratified":
        return options[rollout % len(options)]
    if depth > 0 and settings.child_sampling == "support":
        p = node["history"][target]
        weights = []
        for i in options:
            cols = label_columns(node["seg"], labels[actions[i].object_id])
            weights.append(1e-9 + (p[cols[0]:cols[1] + 1].sum() if cols else 0.0))
        cum = np.cumsum(weights)
        return options[min(int(np.searchsorted(cum, u * cum[-1], side="right")),
                           len(options) - 1)]
    return options[min(int(u * len(options)), len(options) - 1)]


def _child(node, action, outcome, labels, model, camera, background, target_mask):
    inner = node["obstacles"][action.object_id]
    moved = inner.shifted(action.dx, action.dy, action.dz)
    depth, seg = predicted_images(node["depth"], node["seg"], labels[action.object_id], moved,
                                  outcome, camera, background)
    obstacles = dict(node["obstacles"])
    obstacles[action.object_id] = moved
    occupancy = model.compute(depth, list(obstacles.values()), target_mask)
    history = {r: np.minimum(occupancy[r].p1d, node["history"][r]) for r in occupancy}
    return {"depth": depth, "seg": seg, "history": history, "obstacles": obstacles,
            "moved": node["moved"] | {action.object_id}}
