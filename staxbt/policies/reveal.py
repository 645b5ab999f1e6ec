"""REVEAL: rank actions by how much of the target's possible poses they would show, now and
through the move they make possible next, over exact predicted observations.

DARSS scores an object by the 1-D distribution P' over the image columns it covers; a column
says nothing of depth, so taking away the front object of a row "reduces" columns the object
behind it still hides, and a move that only makes room for the one that reveals scores
nothing (the paper's sec. 6 failure mode). REVEAL works on the pose grid of the occupancy
instead (:mod:`staxbt.perception.occupancy`), with the poses possible in every frame of the
episode so far (the target never moves). For every generated action it predicts the next frame
as MCTSSS's outcome 2 does (the object's estimate reprojected at its new place, its old pixels
showing the empty shelf) and counts the possible poses that frame would show: under a uniform
prior over them, the probability that the move brings the target into view, which is also the
share of the hypotheses it settles. One move deeper it adds ``gamma`` times the most a second
move would then show of what the first left hidden: a move of another object that can be
moved now (from the same predictions), or of an object that cannot be moved now and can after
the first move (its actions generated on the predicted shelf, its removal predicted from
there). Between equal scores DARSS's support reduction decides, then the episode's seeded
order. Once the target is partly seen the poses left all explain it and what counts is how
much more of it a move uncovers: DARSS's support reduction over the collapsed P', plus
``gamma`` times the best second move's, where a move that frees an object of a row standing
before the target counts that object's support (the sec. 6 multi-blockage: the row's front
object overlaps the target's distribution least), and a move that lifts an object off a stack
counts the most support of an object beneath it, gamma once more per level further down (the
bottom box of a stack that stands before the target is moved once the boxes above it are off).
It reads the belief alone.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import numpy as np

from staxbt.actions.generate import FULL
from staxbt.actions.planning import PlanningObject, PlanningScene, scene_from_belief
from staxbt.perception.belief import Belief
from staxbt.perception.occupancy import occupancy_model
from staxbt.policies.base import PolicyBase, register
from staxbt.policies.darss import support_reduction
from staxbt.policies.lookahead import after_move, blocked_objects, freed_by
from staxbt.policies.mctsss import Node, root_node
from staxbt.policies.scoring import column_support, prefix_sums
from staxbt.render.raycast import cast_prism
from staxbt.world.action import Action
from staxbt.world.geometry import Prism
from staxbt.world.state import ShelfState


def shown(alive: np.ndarray, node: Node, ratio: float) -> np.ndarray:
    """The poses of ``alive`` that ``node``'s frame shows (a column of them is seen)."""
    return alive & (node.tables(ratio).bad > 0)


_ENABLING = 8  # objects whose best move is checked for the blocked objects it would free


@register
class Reveal(PolicyBase):
    """Exposure of the target's possible poses, two moves ahead."""

    name = "reveal"
    PARAMS: ClassVar[dict] = {
        "gamma": (float, 0.9, "weight of the second move's exposure", (0.0, 1.0)),
    }

    def reset(self, truth: Callable[[], ShelfState] | None = None, seed: int = 0) -> None:
        super().reset(truth, seed)
        self._alive: np.ndarray | None = None
        self._remembered: dict[str, Prism] = {}
        self._promised: np.ndarray | None = None  # what the last best move was to show
        self._futile: np.ndarray | None = None

    def _behind(self, belief: Belief, background: np.ndarray) -> np.ndarray:
        """The empty shelf's depth with the objects seen earlier and hidden now drawn in:
        what a moved object's old pixels show (objects stay where they were seen unless the
        robot moves them). Without it a move that uncovers a known object is predicted to
        show the shelf behind it, and the policy moves the object back and forth."""
        seen = {o.id: o.inner for o in belief.objects}
        hidden = {k: v for k, v in self._remembered.items() if k not in seen}
        self._remembered.update(seen)
        depth = background.copy()
        for prism in hidden.values():
            hit = cast_prism(prism, self.camera)
            if hit is not None:
                rows, cols = slice(hit.r0, hit.r1), slice(hit.c0, hit.c1)
                depth[rows, cols] = np.minimum(depth[rows, cols], hit.depth)
        return depth

    def _possible(self, root: Node, ratio: float) -> np.ndarray:
        """The poses possible in every frame of the episode so far, or in this one alone if
        the frames agree on none (a noisy frame ruled the true pose out)."""
        now = root.tables(ratio).possible
        alive = now if self._alive is None or self._alive.shape != now.shape else \
            self._alive & now
        self._alive = alive if alive.any() else now
        return self._alive

    def _countable(self, alive: np.ndarray) -> np.ndarray:
        """The possible poses a prediction may count on: not those the last best move was
        predicted to show and did not (something unseen stands before them, which no move
        the belief knows of takes away; counting them moves one object back and forth)."""
        if self._promised is not None and self._promised.shape == alive.shape:
            missed = self._promised & alive
            self._futile = missed if self._futile is None else self._futile | missed
        return alive if self._futile is None else alive & ~self._futile

    def rank(self, belief: Belief) -> list[Action]:
        scene = scene_from_belief(belief)
        actions = self.candidates(belief, scene=scene)
        if not actions:
            return []
        root = root_node(belief, actions, self.camera,
                         occupancy_model(self.config, self.camera))
        root.problem.background = self._behind(belief, root.problem.background)
        ratio = belief.target_ratio
        alive = self._countable(self._possible(root, ratio))
        darss = support_reduction(belief, actions, scene)
        shows = None
        if belief.target_seen:
            score = self._uncovering(scene, actions, darss, root, belief)
        else:
            score, shows = self._values(scene, actions, darss, root, alive, ratio)
        tie = self.ties().permutation(len(actions))
        order = np.lexsort((tie, -np.round(darss, 9), -np.round(score, 9)))
        self._promised = None if shows is None else shows[order[0]] > 0
        return [actions[i] for i in order]

    def _values(self, scene: PlanningScene, actions: list[Action], darss: np.ndarray,
                root: Node, alive: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
        """Each action's exposure plus gamma times the best a second move then adds, as
        shares of the possible poses, and the poses each action shows (actions x poses)."""
        objects = {o.id: o for o in scene.objects}
        shows = np.array([shown(alive, after_move(root, objects[a.object_id].label,
                                                  objects[a.object_id], a), ratio)
                          for a in actions], np.float32)
        first = shows.sum(axis=1)
        # second[b, a]: what action b shows of what action a left hidden.
        second = first[:, None] - shows @ shows.T
        ids = np.array([a.object_id for a in actions])
        second[ids[:, None] == ids[None, :]] = 0.0  # a second move of another object
        best = second.max(axis=0)
        for i, node, freed in self._freeing(scene, actions, first + 1e-6 * darss, root):
            rest = alive & (shows[i] == 0)
            best[i] = max([best[i], *(shown(rest, after_move(node, p.label, p), ratio).sum()
                                      for p in freed)])
        return (first + self.param("gamma") * best) / max(int(alive.sum()), 1), shows

    def _uncovering(self, scene: PlanningScene, actions: list[Action], darss: np.ndarray,
                    root: Node, belief: Belief) -> np.ndarray:
        """Once the target is partly seen the poses left all explain it, and what counts is
        how much more of it a move uncovers: DARSS's support reduction over the collapsed P',
        plus gamma times the best second move's. A move that frees an object standing in a
        row before the target counts that object's support (the sec. 6 multi-blockage: the
        front object of the row overlaps the target's distribution least)."""
        ids = np.array([a.object_id for a in actions])
        best_of = {oid: float(darss[ids == oid].max()) for oid in set(ids)}
        second = np.array([max([0.0, *(v for o, v in best_of.items() if o != oid)])
                           for oid in ids])
        prefix = prefix_sums(belief.p_target)
        for i, _node, freed in self._freeing(scene, actions, darss, root):
            for p in freed:
                second[i] = max(second[i], column_support(prefix, p.columns))
        under = self._under(scene, prefix)
        for i, a in enumerate(actions):
            if a.kind in ("destack", "stack"):  # it takes the object off what it rests on
                second[i] = max(second[i], under.get(a.object_id, 0.0))
        return darss + self.param("gamma") * second

    def _under(self, scene: PlanningScene, prefix: np.ndarray) -> dict[str, float]:
        """Per stacked object: the most support an object beneath it has, gamma once more for
        each level further down (the moves that free it one by one), so that a stack whose
        bottom stands before the target is taken apart from the top."""
        objects = {o.id: o for o in scene.objects}
        gamma = self.param("gamma")
        out: dict[str, float] = {}
        for o in scene.objects:
            best, weight, below = 0.0, 1.0, objects.get(o.support or "")
            while below is not None and below.id != o.id:
                if below.columns is not None:
                    best = max(best, weight * column_support(prefix, below.columns))
                weight *= gamma
                below = objects.get(below.support or "")
            if best > 0:
                out[o.id] = best
        return out

    def _freeing(self, scene: PlanningScene, actions: list[Action], order: np.ndarray,
                 root: Node) -> list[tuple[int, Node, list[PlanningObject]]]:
        """For the best action of each of the ``_ENABLING`` best objects (by ``order``): its
        index, its predicted frame, and the objects that cannot be moved now and can after
        it (as they stand in that frame)."""
        blocked = blocked_objects(scene, actions)
        if not blocked:
            return []
        firsts: dict[str, int] = {}
        for i in np.argsort(-order, kind="stable"):
            firsts.setdefault(actions[i].object_id, int(i))
        objects = {o.id: o for o in scene.objects}
        out = []
        for i in list(firsts.values())[:_ENABLING]:
            action = actions[i]
            o = objects[action.object_id]
            node = after_move(root, o.label, o, action)
            after, moves = freed_by(scene, action, node, self.config, self.camera, FULL,
                                    blocked, self.reach)
            freed = {a.object_id for a in moves}
            out.append((i, node, [p for p in after.objects if p.id in freed]))
        return out
