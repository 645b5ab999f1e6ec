"""The oracle: full state, the shortest action sequence to reveal the target (paper §5.1).

It searches the first-order model with the shared action generator on the true state by A*,
ordered by moves made plus a lower bound on the moves left, so the first plan found is a
shortest one:

* **the lower bound**: every action moves one object, and an object that is not moved keeps
  hiding the target pixels it hides now. So at least as many moves remain as the smallest set
  R of objects whose removal would leave V of the target visible, where R also holds
  everything stacked on a member (stacks come apart top first).
* **a tight budget**: when the moves made plus the bound reach ``max_depth``, every move left
  must move a member of such an R, so only those objects' actions are expanded.

States reached before with as few moves are not expanded again. A shelf that would need more
than ``oracle_max_expansions`` states to prove a shortest plan gets a weighted-A* plan instead
(faster, possibly longer); the oracle's ``optimal`` says which.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from staxbt.actions.generate import FULL, ActionSet, generate_actions
from staxbt.actions.planning import scene_from_state
from staxbt.config import Config
from staxbt.perception.belief import Belief
from staxbt.policies.base import PolicyBase, register
from staxbt.render.camera import Camera
from staxbt.render.renderer import occluder_hits, target_alone
from staxbt.world.action import Action
from staxbt.world.first_order import apply_action
from staxbt.world.state import ShelfState

_EXACT_LIMIT = 12  # occluders up to which the lower bound is computed exactly
_FALLBACK_WEIGHT = 3.0  # weighted A* when the exact search runs out of expansions


@dataclass(frozen=True)
class Bound:
    """The lower bound on the moves left, and the objects a tight branch may move."""

    moves: int
    movable: frozenset[str]


def state_key(state: ShelfState) -> tuple:
    """Identity of a state up to 0.1 mm."""
    return tuple(sorted((o.id, round(o.position[0], 4), round(o.position[1], 4),
                         round(o.position[2], 4), state.support[o.id]) for o in state.objects))


def coverage(state: ShelfState, camera: Camera) -> tuple[int, dict[str, int]]:
    """Target pixel count alone, and per object the bitmask of target pixels it hides."""
    target = target_alone(state, camera)
    if target is None:
        return 0, {}
    flat = target.alone.ravel()
    out = {}
    for obj, hit in occluder_hits(state, camera, target.window):
        hides = ((hit.depth < target.hit.depth).ravel() & flat)[flat]
        if hides.any():
            out[obj.id] = int.from_bytes(np.packbits(hides, bitorder="little").tobytes(),
                                         "little")
    return int(flat.sum()), out


def lower_bound(state: ShelfState, camera: Camera, threshold: float) -> Bound:
    """The fewest objects that must move before V of the target can show (see module doc)."""
    total, hides = coverage(state, camera)
    if total == 0:
        return Bound(0, frozenset())
    need = total - int(np.ceil(threshold * total - 1e-9))  # pixels that may stay hidden
    occluders = list(hides)

    def hidden_by(kept: list[str]) -> int:
        mask = 0
        for oid in kept:
            mask |= hides[oid]
        return mask.bit_count()

    if hidden_by(occluders) <= need:
        return Bound(0, frozenset())
    closure = {oid: _with_above(state, oid) for oid in occluders}
    if len(occluders) > _EXACT_LIMIT:  # sound but weaker: one object at least
        return Bound(1, frozenset(occluders).union(*closure.values()))
    best, movable = None, set()
    for size in range(1, len(occluders) + 1):
        for removed in itertools.combinations(occluders, size):
            moved = set().union(*(closure[o] for o in removed))
            if best is not None and len(moved) > best:
                continue
            kept = [o for o in occluders if o not in moved]
            if hidden_by(kept) <= need:
                if best is None or len(moved) < best:
                    best, movable = len(moved), set(moved)
                elif len(moved) == best:
                    movable |= moved
        if best is not None and size >= best:
            break
    return Bound(best, frozenset(movable))


def _with_above(state: ShelfState, oid: str) -> set[str]:
    """The object and everything stacked on it."""
    out, todo = {oid}, [oid]
    while todo:
        for above in state.resting_on(todo.pop()):
            out.add(above)
            todo.append(above)
    return out


class Planner:
    """A* over first-order states: a shortest plan, since the lower bound never overestimates.

    States are expanded in order of moves made plus the lower bound; states reached before
    with as few moves are skipped. ``max_expansions`` bounds the work on a hopeless shelf.
    """

    def __init__(self, config: Config, camera: Camera, kinds: ActionSet = FULL,
                 max_depth: int | None = None, prune: bool = True,
                 max_expansions: int | None = None) -> None:
        self.config = config
        self.camera = camera
        self.kinds = kinds
        self.max_depth = config.policy.oracle_max_depth if max_depth is None else max_depth
        self.max_expansions = (config.policy.oracle_max_expansions if max_expansions is None
                               else max_expansions)
        self.prune = prune
        self.threshold = config.episode.visibility_threshold
        self.expanded = 0
        self.exhausted = False  # the last search stopped at max_expansions

    def _bound(self, state: ShelfState) -> Bound:
        bound = lower_bound(state, self.camera, self.threshold)
        if self.prune or bound.moves == 0:
            return bound
        return Bound(1, bound.movable)  # without pruning: only "solved or not"

    def plan(self, state: ShelfState, weight: float = 1.0) -> list[Action] | None:
        """A shortest action sequence that reveals the target (None: none found).

        ``weight`` > 1 inflates the bound (weighted A*): plans come faster but may be longer.
        """
        self.expanded, self.exhausted = 0, False
        root = self._bound(state)
        tick = itertools.count()
        frontier = [(weight * root.moves, 0, next(tick), state, root, ())]
        best_g = {state_key(state): 0}
        while frontier:
            _, neg_g, _, current, bound, path = heapq.heappop(frontier)
            g = -neg_g
            if bound.moves == 0:
                return list(path)
            if g >= self.max_depth or g + bound.moves > self.max_depth:
                continue
            if self.expanded >= self.max_expansions:
                self.exhausted = True
                return None
            self.expanded += 1
            # With the moves left pinned to the bound by max_depth, every one of them must move
            # a member of a smallest set R (see the module doc): expand only those objects.
            tight = self.prune and g + bound.moves == self.max_depth
            only = set(bound.movable) if tight else None
            for action in generate_actions(scene_from_state(current), self.config,
                                           self.camera, self.kinds, only):
                result = apply_action(current, action, self.config.actions)
                if not result.moved:
                    continue
                key = state_key(result.state)
                if best_g.get(key, self.max_depth + 1) <= g + 1:
                    continue
                best_g[key] = g + 1
                child = self._bound(result.state)
                heapq.heappush(frontier, (g + 1 + weight * child.moves, -(g + 1), next(tick),
                                          result.state, child, (*path, action)))
        return None


@register
class Oracle(PolicyBase):
    """Reads the true state and follows a shortest plan, replanning if the world deviates."""

    name = "oracle"
    PARAMS: ClassVar[dict] = {
        "depth": (int, None, "deepest plan searched (default [policy] oracle_max_depth)",
                  (1, 50))}

    def reset(self, truth: Callable[[], ShelfState] | None = None, seed: int = 0) -> None:
        super().reset(truth, seed)
        self._truth = truth
        self._plan: list[tuple[Action, tuple]] = []
        self._expected: tuple | None = None

    def rank(self, belief: Belief) -> list[Action]:
        if self._truth is None:
            raise RuntimeError("the oracle needs the true state: reset(truth=robot.true_state)")
        state = self._truth()
        if not self._plan or state_key(state) != self._expected:
            self._plan = self._make_plan(state)
        if not self._plan:
            return []
        action, after = self._plan.pop(0)
        self._expected = after
        return [action]

    def _make_plan(self, state: ShelfState) -> list[tuple[Action, tuple]]:
        planner = Planner(self.config, self.camera, max_depth=self.param("depth"))
        actions = planner.plan(state)
        self.optimal = actions is not None
        if actions is None and planner.exhausted:
            # Too deep to prove a shortest plan: settle for a good one (weighted A*).
            actions = planner.plan(state, weight=_FALLBACK_WEIGHT)
        actions = actions or []
        out, current = [], state
        for action in actions:
            current = apply_action(current, action, self.config.actions).state
            out.append((action, state_key(current)))
        return out
