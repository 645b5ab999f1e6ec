"""MCTSSS(k_max, M): Monte Carlo tree search over predicted observations (paper §4.5).

Tree nodes are predicted observations: a depth image, a segmentation and the history-encoded
1-D occupancy P' of every aspect ratio. From a node an action is drawn from the node's action
set, then one of three outcomes with the probabilities of Eqs. 3-5, computed on the node's P'
over the moved object's image columns:

    p1 = P'_target over the object's columns / P'_target in all (the target is revealed),
    p2 = 1 - (sum over ratios of the same) / (sum over ratios of all) (the back wall shows),
    p3 = 1 - p1 - p2 (another object shows; p2 is clipped to 1 - p1 so that p3 >= 0).

Outcome 1 ends the rollout with reward gamma^d at depth d. Outcomes 2 and 3 lead to a child
node: the moved object is reprojected at its new place and its old pixels show the empty
shelf's depth (outcome 2) or an object halfway between the object's depth and the shelf's
(outcome 3); the child's occupancy is computed on that image and history-encoded against the
parent's. A rollout also ends at depth k_max. Root actions are ranked by their summed reward;
the episode executes the first feasible one.

Choices the paper leaves open (``[policy]`` in the config): root actions are drawn round-robin
("stratified", so every root action gets M/|A| rollouts) or uniformly; deeper actions
uniformly over the node's action set or in proportion to their object's support
(``mcts_child_sampling``). A node's action set is the root's generated set without the actions
of the objects already moved along the branch (their old parameters no longer apply).

The same seed gives the same scores. This implementation is fast without changing what it
computes: a child node's occupancy is updated only in the image columns the move changed (exact
integer bookkeeping), child nodes are shared between the rollouts that reach them, and a node
at the last level computes only what the reward needs (the target ratio's P'). The tests keep a
straightforward reference that recomputes every node from scratch and check equal scores.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from staxbt.config import LIMITS
from staxbt.perception.belief import Belief
from staxbt.perception.occupancy import DepthView, OccupancyModel, Tables, occupancy_model
from staxbt.policies.base import PolicyBase, register
from staxbt.policies.scoring import column_support, prefix_sums, rank_by
from staxbt.render.camera import Camera
from staxbt.render.raycast import cast_prism
from staxbt.render.renderer import shelf_background
from staxbt.world.action import Action
from staxbt.world.geometry import Prism
from staxbt.world.state import ShelfState

PHANTOM = -1  # segmentation label of the unknown object outcome 3 reveals


def outcome_probabilities(prefixes: dict[float, np.ndarray], columns: tuple[int, int] | None,
                          target_ratio: float) -> tuple[float, float, float]:
    """Eqs. 3-5 on the prefix sums of the 1-D distributions P'_j, for an object covering
    ``columns`` (see :func:`prefix_sums`)."""
    if columns is None:
        return 0.0, 1.0, 0.0

    def share(prefix: np.ndarray) -> tuple[float, float]:
        return column_support(prefix, columns), float(prefix[-1])

    under, total = share(prefixes[target_ratio])
    p1 = under / total if total > 0 else 0.0
    pooled = [share(p) for p in prefixes.values()]
    all_under, all_total = sum(u for u, _ in pooled), sum(t for _, t in pooled)
    p2 = 1.0 - all_under / all_total if all_total > 0 else 1.0
    p2 = min(p2, 1.0 - p1)
    return p1, p2, 1.0 - p1 - p2


def predicted_images(depth: np.ndarray, segmentation: np.ndarray, label: int,
                     moved: Prism | None, outcome: int, camera: Camera, background: np.ndarray,
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Depth and segmentation after moving object ``label`` to ``moved`` (outcome 2 or 3;
    ``None``: taken out of view)."""
    depth = depth.astype(np.float64, copy=True)
    seg = segmentation.copy()
    old = seg == label
    if outcome == 2:
        depth[old] = background[old]
        seg[old] = 0
    else:
        depth[old] = (depth[old] + background[old]) / 2
        seg[old] = PHANTOM
    hit = None if moved is None else cast_prism(moved, camera)
    if hit is not None:
        rows, cols = slice(hit.r0, hit.r1), slice(hit.c0, hit.c1)
        nearer = hit.depth < depth[rows, cols]
        depth[rows, cols] = np.where(nearer, hit.depth, depth[rows, cols])
        seg[rows, cols] = np.where(nearer, label, seg[rows, cols])
    return depth, seg


def label_columns(segmentation: np.ndarray, label: int) -> tuple[int, int] | None:
    cols = np.flatnonzero((segmentation == label).any(axis=0))
    return (int(cols[0]), int(cols[-1])) if len(cols) else None


@dataclass
class SearchProblem:
    """What every node of one search shares: the root belief's actions and objects."""

    actions: list[Action]
    labels: dict[str, int]  # object id -> segmentation label
    estimates: dict[str, Prism]  # object id -> its inner prism (what the target can't enter)
    target_ratio: float
    ratios: tuple[float, ...]
    camera: Camera
    background: np.ndarray

    def moved_prism(self, action: Action) -> Prism:
        return self.estimates[action.object_id].shifted(action.dx, action.dy, action.dz)


@dataclass
class Node:
    """A predicted observation; children are built incrementally and cached."""

    problem: SearchProblem
    model: OccupancyModel
    depth: np.ndarray
    segmentation: np.ndarray
    view: DepthView
    moved: frozenset[str]
    parent: Node | None = None
    change: tuple | None = None  # (columns, removed prism, added prism) from the parent
    _tables: dict[float, Tables] = field(default_factory=dict)
    _history: dict[float, np.ndarray] = field(default_factory=dict)
    _prefix: dict[float, np.ndarray] = field(default_factory=dict)
    _columns: dict[str, tuple[int, int] | None] = field(default_factory=dict)
    _children: dict[tuple[int, int], Node] = field(default_factory=dict)
    _actions: list[int] | None = None

    def tables(self, ratio: float) -> Tables:
        if ratio not in self._tables:
            cols, removed, added = self.change
            self._tables[ratio] = self.model.updated(self.parent.tables(ratio), self.view, cols,
                                                     removed, added)
        return self._tables[ratio]

    def history(self, ratio: float) -> np.ndarray:
        if ratio not in self._history:
            self._history[ratio] = np.minimum(self.tables(ratio).p1d,
                                              self.parent.history(ratio))
        return self._history[ratio]

    def prefix(self, ratio: float) -> np.ndarray:
        if ratio not in self._prefix:
            self._prefix[ratio] = prefix_sums(self.history(ratio))
        return self._prefix[ratio]

    def columns(self, object_id: str) -> tuple[int, int] | None:
        if object_id not in self._columns:
            self._columns[object_id] = label_columns(self.segmentation,
                                                     self.problem.labels[object_id])
        return self._columns[object_id]

    def actions(self) -> list[int]:
        """Indices (into the root's list) of the actions available here."""
        if self._actions is None:
            self._actions = [i for i, a in enumerate(self.problem.actions)
                             if a.object_id not in self.moved]
        return self._actions

    def probabilities(self, action: Action, need_p2: bool) -> tuple[float, float, float]:
        ratios = self.problem.ratios if need_p2 else (self.problem.target_ratio,)
        prefixes = {r: self.prefix(r) for r in ratios}
        p1, p2, p3 = outcome_probabilities(prefixes, self.columns(action.object_id),
                                           self.problem.target_ratio)
        return (p1, p2, p3) if need_p2 else (p1, 1.0 - p1, 0.0)

    def child(self, index: int, outcome: int) -> Node:
        key = (index, outcome)
        if key not in self._children:
            problem = self.problem
            action = problem.actions[index]
            label = problem.labels[action.object_id]
            moved = problem.moved_prism(action)
            depth, seg = predicted_images(self.depth, self.segmentation, label, moved, outcome,
                                          problem.camera, problem.background)
            cols = np.flatnonzero((depth != self.depth).any(axis=0))
            view = self.model.changed_view(self.view, depth, cols)
            removed = problem.estimates[action.object_id]
            self._children[key] = Node(problem, self.model, depth, seg, view,
                                       self.moved | {action.object_id}, self,
                                       (cols, removed, moved))
        return self._children[key]


def root_node(belief: Belief, actions: list[Action], camera: Camera,
              model: OccupancyModel) -> Node:
    obs = belief.observation
    problem = SearchProblem(actions, {o.id: o.label for o in belief.objects},
                            {o.id: o.inner for o in belief.objects}, belief.target_ratio,
                            tuple(belief.occupancy), camera,
                            shelf_background(camera, model.config.shelf)[0])
    occ = next(iter(belief.occupancy.values()))
    node = Node(problem, model, obs.depth.astype(np.float64), obs.segmentation, occ.view,
                frozenset())
    node._tables = {r: o.tables for r, o in belief.occupancy.items()}
    node._history = dict(belief.history)
    node._columns = {o.id: o.columns for o in belief.objects}
    return node


@dataclass(frozen=True)
class SearchSettings:
    depth: int  # k_max
    rollouts: int  # M
    gamma: float
    root_sampling: str  # "stratified" | "uniform"
    child_sampling: str  # "uniform" | "support"


def choose(node: Node, depth: int, rollout: int, u: float, settings: SearchSettings) -> int:
    """Index (into the root's list) of the action a rollout takes at a node."""
    options = node.actions()
    if depth == 0 and settings.root_sampling == "stratified":
        return options[rollout % len(options)]
    if depth > 0 and settings.child_sampling == "support":
        prefix = node.prefix(node.problem.target_ratio)
        weights = []
        for i in options:
            cols = node.columns(node.problem.actions[i].object_id)
            weights.append(1e-9 + column_support(prefix, cols))
        cum = np.cumsum(weights)
        return options[min(int(np.searchsorted(cum, u * cum[-1], side="right")),
                           len(options) - 1)]
    return options[min(int(u * len(options)), len(options) - 1)]


def search_scores(root: Node, settings: SearchSettings, rng: np.random.Generator) -> np.ndarray:
    """Summed rollout reward of every root action."""
    n = len(root.problem.actions)
    scores = np.zeros(n)
    if n == 0:
        return scores
    draws = rng.random((settings.rollouts, 2 * settings.depth))
    for m in range(settings.rollouts):
        node, first = root, None
        for d in range(settings.depth):
            if not node.actions():
                break
            index = choose(node, d, m, draws[m, 2 * d], settings)
            first = index if first is None else first
            last_level = d + 1 == settings.depth
            p1, p2, _ = node.probabilities(root.problem.actions[index], not last_level)
            u = draws[m, 2 * d + 1]
            if u < p1:
                scores[first] += settings.gamma ** (d + 1)
                break
            if last_level:
                break
            node = node.child(index, 2 if u < p1 + p2 else 3)
    return scores


@register
class Mctsss(PolicyBase):
    """Monte Carlo tree search over predicted observations."""

    name = "mctsss"
    PARAMS: ClassVar[dict] = {
        "k": (int, None, "k_max, the tree depth (default [policy] mcts_depth)",
              (1, LIMITS.mcts_depth)),
        "m": (int, None, "M, the number of rollouts (default [policy] mcts_rollouts)",
              (1, LIMITS.rollouts)),
        "gamma": (float, None, "discount (default [policy] mcts_gamma)", (0.0, 1.0)),
    }

    def reset(self, truth: Callable[[], ShelfState] | None = None, seed: int = 0) -> None:
        super().reset(truth, seed)
        self._seed, self._step = seed, 0

    def settings(self) -> SearchSettings:
        pc = self.config.policy
        return SearchSettings(self.param("k") or pc.mcts_depth, self.param("m") or pc.mcts_rollouts,
                              pc.mcts_gamma if self.param("gamma") is None else self.param("gamma"),
                              pc.mcts_root_sampling, pc.mcts_child_sampling)

    def rank(self, belief: Belief) -> list[Action]:
        actions = self.candidates(belief)
        model = occupancy_model(self.config, self.camera)
        rng = np.random.default_rng([self._seed, self._step])
        self._step += 1
        scores = search_scores(root_node(belief, actions, self.camera, model), self.settings(),
                               rng)
        return rank_by(actions, scores, self.ties())
