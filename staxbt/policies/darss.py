"""DARSS (paper §4.4, Eq. 2) and the ablations that share its score: DAR, DAR (destacked),
DARSS(-stack), DARSS(-destack).

The support of object i is sigma_t(i) = sum of P'_t over the columns [l_i, r_i] of its mask;
an action's score is the reduction sigma_t(i) - sigma_{t+1}(i), with sigma_{t+1} over the
columns of the object's predicted mask after the action. Scores may be negative (moving an
object into the distribution). Actions are ranked by decreasing score; ties keep the
episode's seeded random order (see PolicyBase.ties).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from staxbt.actions.generate import DAR, FULL, NO_DESTACK, NO_STACK, ActionSet, generate_actions
from staxbt.actions.planning import PlanningScene, scene_from_belief, scene_from_state
from staxbt.actions.prediction import predicted_mask
from staxbt.perception.belief import Belief
from staxbt.perception.occupancy import occupancy_model
from staxbt.policies.base import PolicyBase, register
from staxbt.policies.lookahead import after_move, blocked_objects, freed_by
from staxbt.policies.mctsss import root_node
from staxbt.policies.scoring import column_support, prefix_sums, rank_by
from staxbt.render.camera import Camera
from staxbt.render.renderer import target_visibility
from staxbt.world.action import Action
from staxbt.world.first_order import apply_action
from staxbt.world.geometry import Prism
from staxbt.world.state import ShelfState


def support_reduction(belief: Belief, actions: list[Action],
                      scene: PlanningScene | None = None) -> np.ndarray:
    """Delta sigma of every action (Eq. 2); ``scene``: the belief's planning scene, when the
    caller has it (sigma_t reads its objects' columns)."""
    scene = scene_from_belief(belief) if scene is None else scene
    prefix = prefix_sums(belief.p_target)
    now = {o.id: column_support(prefix, o.columns) for o in scene.objects}
    return np.array([now[a.object_id] - column_support(prefix, a.columns) for a in actions])


def seen_covered(belief: Belief, actions: list[Action], scene: PlanningScene,
                 camera: Camera) -> np.ndarray:
    """The seen target's pixels each action may hide: those the predicted mask of its
    object's outer prism covers (an estimate's inner prism is smaller than the object; on a
    noisy frame it let a box be put before the seen part). P' counts only the target's
    hidden pixels, so Eq. 2 alone scores a move in front of the seen part as if that part
    were empty shelf."""
    out = np.zeros(len(actions))
    if scene.view is None or not belief.target_mask.any():
        return out
    objects = {o.id: o for o in scene.objects}
    for i, a in enumerate(actions):
        o = objects[a.object_id]
        shown = predicted_mask(scene.view, o.label, o.outer.shifted(a.dx, a.dy, a.dz), camera)
        if shown is not None:
            (r0, r1, c0, c1), mask = shown
            out[i] = np.count_nonzero(mask & belief.target_mask[r0:r1, c0:c1])
    return out


_CLEARING = 1e-6  # an enabling score below any real one: clearing the way is the fallback


@register
class Darss(PolicyBase):
    """Distribution Area Reduction for Stacked Shelves."""

    name = "darss"
    kinds: ActionSet = FULL
    PARAMS: ClassVar[dict] = {
        "enabling": (int, 0, "1: where no move reduces anything, a move that makes one possible "
                   "first", (0, 1)),
        "seen": (int, 0, "1: a move loses the pixels of the seen target it may hide", (0, 1)),
    }

    def rank(self, belief: Belief) -> list[Action]:
        scene = scene_from_belief(belief)
        generated = generate_actions(scene, self.config, self.camera, self.kinds)
        actions, dropped = self.split_by_reach(belief, generated)
        score = self._score(belief, actions, scene)
        if self.param("enabling") and len(actions) and score.max() <= 1e-9:
            held = self._held_back(belief, dropped, scene)
            enabling = self._enabling(belief, scene, actions, score, held)
            return _by_enabling(actions, score, enabling, self.ties())
        return rank_by(actions, score, self.ties())

    def _score(self, belief: Belief, actions: list[Action], scene: PlanningScene) -> np.ndarray:
        """Eq. 2, less the seen target's pixels a move may hide (``seen=1``)."""
        score = support_reduction(belief, actions, scene)
        if self.param("seen") and len(actions):
            score = score - seen_covered(belief, actions, scene, self.camera)
        return score

    def _held_back(self, belief: Belief, dropped: list[Action],
                   scene: PlanningScene) -> set[str]:
        """The objects with a move the arm cannot make (``dropped``) that would reduce
        support."""
        if not dropped:
            return set()
        score = self._score(belief, dropped, scene)
        return {a.object_id for a, s in zip(dropped, score, strict=True) if s > 1e-9}

    def _enabling(self, belief: Belief, scene: PlanningScene, actions: list[Action],
                  score: np.ndarray, held: set[str]) -> np.ndarray:
        """For each action tied at the best score: the most support a move then possible, of
        an object that cannot be moved now or only in ways that reduce nothing (``held``: its
        reducing moves are beyond the arm), would reduce on the predicted shelf (0 for the
        rest). An object the arm cannot reach behind another is the usual case: moving the
        other one first is what Eq. 2's ties would leave to chance."""
        out = np.zeros(len(actions))
        blocked = blocked_objects(scene, actions) | held
        if not blocked:
            return out
        root = root_node(belief, actions, self.camera, occupancy_model(self.config, self.camera))
        objects = {o.id: o for o in scene.objects}
        tied = np.flatnonzero(score >= score.max() - 1e-9)
        for i in tied:
            a = actions[i]
            o = objects[a.object_id]
            after, freed = freed_by(scene, a, after_move(root, o.label, o, a), self.config,
                                    self.camera, self.kinds, blocked, self.reach)
            if freed:
                out[i] = max(0.0, float(self._score(belief, freed, after).max()))
        if out.max() <= 1e-9:
            out = _CLEARING * self._clearing(belief, scene, actions, tied, held | blocked)
        return out

    def _clearing(self, belief: Belief, scene: PlanningScene, actions: list[Action],
                  tied: np.ndarray, waiting: set[str]) -> np.ndarray:
        """1 for each action of ``tied`` (those at the best score) that takes an object from
        before one of ``waiting`` (objects that cannot be moved, or only beyond the arm) that
        hides some of the target's distribution, to where it stands before none of them; 0
        for the rest.
        Where no one move makes a reducing one possible, the order was chance: on the Fetch
        it moved boxes to and fro for 12 steps while the box before the target waited for
        the boxes in front of it to go."""
        prefix = prefix_sums(belief.p_target)
        objects = {o.id: o for o in scene.objects}
        hiding = [objects[w].outer for w in waiting
                  if w in objects and column_support(prefix, objects[w].columns) > 1e-9]
        out = np.zeros(len(actions))
        if not hiding:
            return out
        margin = self.config.actions.tool_width / 2  # the arm comes in over the tool's width
        for i in tied:
            a = actions[i]
            p = objects[a.object_id].outer
            moved = p.shifted(a.dx, a.dy, a.dz)
            onto_waiting = a.is_suction and a.support in waiting  # it would hold one down
            if any(_before(p, w, margin) for w in hiding) and not onto_waiting and \
                    not any(_before(moved, w, margin) for w in hiding):
                out[i] = 1.0
        return out


def _before(p: Prism, w: Prism, margin: float) -> bool:
    """Whether ``p`` stands between ``w`` and the opening, over ``w``'s width and ``margin``
    on either side."""
    return p.y1 > w.y1 and min(p.x1, w.x1 + margin) - max(p.x0, w.x0 - margin) > 0


def _by_enabling(actions: list[Action], score: np.ndarray, enabling: np.ndarray,
                 rng: np.random.Generator) -> list[Action]:
    """Best score first, then the most a move makes possible, then the episode's order."""
    tie = rng.permutation(len(actions))
    order = np.lexsort((tie, -np.round(enabling, 9), -np.round(score, 9)))
    return [actions[i] for i in order]


@register
class DarssNoStack(Darss):
    """DARSS without stacking actions (paper §5.4)."""

    name = "darss-no-stack"
    kinds = NO_STACK


@register
class DarssNoDestack(Darss):
    """DARSS without destacking actions (paper §5.4)."""

    name = "darss-no-destack"
    kinds = NO_DESTACK


@register
class Dar(Darss):
    """DAR (Huang et al. 2020): pushes and rearrangements only."""

    name = "dar"
    kinds = DAR


@register
class DarDestacked(Dar):
    """DAR on a shelf first destacked while floor space allows (paper §5.4)."""

    name = "dar-destacked"

    def preprocess(self, state: ShelfState) -> ShelfState:
        return destack_all(state, self)


DESTACKS_ONLY = ActionSet(push=False, rearrange=False, stack=False)


def destack_all(state: ShelfState, policy: PolicyBase) -> ShelfState:
    """Move every stack top to the floor, top down, until no stack or no floor space is left.

    Each top goes to the first generated floor placement that keeps the target fully hidden
    (the preprocessing must not do the search's work), or else the first one that fits.
    """
    config, camera = policy.config, policy.camera
    while True:
        actions = generate_actions(scene_from_state(state), config, camera, DESTACKS_ONLY)
        if not actions:
            return state
        moved = None
        for action in actions:
            result = apply_action(state, action, config.actions)
            if result.status != "done":
                continue
            if target_visibility(result.state, camera) == 0.0:
                moved = result.state
                break
            moved = moved or result.state
        if moved is None:
            return state
        state = moved
