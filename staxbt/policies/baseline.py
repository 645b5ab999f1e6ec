"""The baseline (paper Eq. 6): the largest reduction of segmentation-mask overlap.

For object i with visible mask M_i and predicted (visible) mask after action a, M^_i(a), the
score is
|M_i| - |M^_i(a) intersected with the union of the other objects' masks|: it prefers moving
large objects to where they overlap nothing, ignoring the camera's perspective and the search
history (which is why it does worse, as the paper observes).
"""

from __future__ import annotations

import numpy as np

from staxbt.actions.prediction import View, predicted_mask
from staxbt.perception.belief import Belief
from staxbt.policies.base import PolicyBase, register
from staxbt.policies.scoring import rank_by
from staxbt.world.action import Action


@register
class Baseline(PolicyBase):
    """Segmentation-mask overlap reduction."""

    name = "baseline"

    def rank(self, belief: Belief) -> list[Action]:
        actions = self.candidates(belief)
        return rank_by(actions, self.scores(belief, actions), self.ties())

    def scores(self, belief: Belief, actions: list[Action]) -> np.ndarray:
        seg = belief.observation.segmentation
        objects = (seg > 0) & ~belief.target_mask  # the target's pixels are no occluder's
        out = np.empty(len(actions))
        view = View(belief.observation.depth, seg)
        for k, action in enumerate(actions):
            obj = belief.object(action.object_id)
            moved = obj.estimate.shifted(action.dx, action.dy, action.dz)
            prediction = predicted_mask(view, obj.label, moved, self.camera)
            overlap = 0
            if prediction is not None:
                (r0, r1, c0, c1), mask = prediction
                window = (slice(r0, r1), slice(c0, c1))
                others = objects[window] & (seg[window] != obj.label)
                overlap = int((mask & others).sum())
            out[k] = obj.pixels - overlap
        return out
