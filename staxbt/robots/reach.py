"""Reachability: which actions the Fetch arm can execute, one check shared by every robot.

The Fetch is a mobile manipulator. Its base stands at one of a few **stations** along the front of
the shelf (``SimConfig.base_stations``, metres along shelf x) and drives to another one when an
action cannot be planned from where it stands. From one spot the level bluction tool cannot follow
the lines that pass within about 0.29 m of the shoulder (the elbow folds to at most 129°,
assets/fetch/README.md); a station 0.2 m to the side moves that dead zone away from the lines in the
middle of the shelf. The share of the actions that the first-order model accepts which the arm can
execute, on 8 generated 10-object shelves (338 actions, scene seed 1):

| shelf floor | base | pushes | suction | all |
|---|---|---|---|---|
| 0.70 m | one spot, y = 0.90 | 0.80 | 0.12 | 0.27 |
| 0.55 m | one spot, y = 0.85 | 0.60 | 0.32 | 0.38 |
| **0.55 m** | **stations x = 0, ±0.2, y = 0.90** | 0.63 | 0.70 | **0.68** |

(Per-action torso heights gained at most 0.02; a floor at 0.60 m with the same stations gave
0.63, five stations at 0, ±0.15, ±0.3 m 0.70.) So staxbt uses a shelf floor 0.55 m above the
ground and three stations (the defaults of ``SimConfig``).

:func:`plan_action` tries the station the base stands at first, then the others quickest to
reach first, each from the arm's current joints (the arm keeps them while the base drives and
the torso moves: it is outside the shelf between actions). A station is a base x and a torso
height (``SimConfig.base_torsos``): the torso is chosen per action with the base, not by the IK.
:func:`reachable` is the same search from home at the first station, for robots without an
arm state (``foss``).

:func:`staxbt.robots.guarded.guarded_move` turns an action into the move the robot really
makes; planning that move, not the requested one, keeps ``foss`` and ``sim`` on the same paths.

From the belief (never hidden truth): :func:`believed_obstacles` are the other objects' outer
prisms, which the planner keeps every link but the tool off; :func:`estimate` is the belief's
object as the planner's; :class:`ReachFilter` drops, before a policy ranks them, the actions
whose hand (wrist, palm, tool: placed by the path alone) would meet the shelf or a believed
object — what the arm cannot make whatever its joints — on the belief, or on the shelf a
policy predicts after a move (its planning scene), and cuts a push to where its tool would meet
a believed object.

Units: metres, seconds, radians; positions in the shelf frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from staxbt.actions.planning import PlanningScene
from staxbt.actions.prediction import View, predicted_columns
from staxbt.config import Config
from staxbt.motion.collision import ShelfBox, shelf_boxes
from staxbt.motion.hand import path_samples
from staxbt.motion.kinematics import BasePlacement, FetchArm, torso_move
from staxbt.motion.path import tool_path
from staxbt.motion.planner import KinematicFailure, MotionPlan, plan
from staxbt.motion.timing import Timing
from staxbt.perception.belief import Belief
from staxbt.render.camera import Camera
from staxbt.robots.guarded import push_tool_contact, push_tool_length
from staxbt.world.action import Action
from staxbt.world.geometry import Prism
from staxbt.world.objects import ShelfObject


@dataclass(frozen=True)
class StationPlan:
    """A motion planned from station ``station`` (an index into ``SimConfig.base_stations``)."""

    station: int
    plan: MotionPlan


class Stations:
    """The Fetch arm at every station (a base x of ``SimConfig.base_stations`` and a torso
    height of ``SimConfig.base_torsos``: :meth:`BasePlacement.stations`), for one
    configuration (build through :func:`stations`: the arms are loaded once per process and
    configuration)."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.placements = BasePlacement.stations(config.sim)
        self.arms = tuple(FetchArm(config, p) for p in self.placements)

    def __len__(self) -> int:
        return len(self.arms)

    @property
    def home(self) -> np.ndarray:
        """Home joints at the first station, where the base starts (rad)."""
        return self.arms[0].home

    def order(self, current: int) -> list[int]:
        """Stations to try: ``current`` first, then the others quickest to reach first."""
        return sorted(range(len(self)), key=lambda i: (self.move_time(current, i), i))

    def drive_time(self, a: int, b: int) -> float:
        """Seconds the base takes to drive from station ``a`` to station ``b``."""
        return abs(self.placements[a].x - self.placements[b].x) / self.config.sim.base_speed

    def torso_move(self, a: int, b: int) -> Timing:
        """The torso's move from station ``a``'s height to station ``b``'s (ruckig)."""
        return torso_move(self.placements[a].torso, self.placements[b].torso,
                          self.config.motion.sample_period)

    def move_time(self, a: int, b: int) -> float:
        """Seconds from station ``a`` to station ``b``: the base drives while the torso
        moves."""
        return max(self.drive_time(a, b), self.torso_move(a, b).duration)


@functools.lru_cache(maxsize=4)
def stations(config: Config) -> Stations:
    """The cached :class:`Stations` for ``config``."""
    return Stations(config)


def plan_action(action: Action, obj: ShelfObject, config: Config, station: int = 0,
                current_q: np.ndarray | None = None,
                obstacles: tuple[ShelfBox, ...] = ()) -> StationPlan | KinematicFailure:
    """The motion of ``action`` on ``obj`` from the first station that can do it, trying
    ``station`` first, its links clear of ``obstacles`` (the other objects as believed); the
    failure at ``station`` when none can."""
    arms = stations(config)
    first: KinematicFailure | None = None
    for index in arms.order(station):
        result = plan(action, obj, arms.arms[index], config, current_q, obstacles)
        if isinstance(result, MotionPlan):
            return StationPlan(index, result)
        if first is None:
            first = result
    assert first is not None
    return first


def reachable(action: Action, obj: ShelfObject, config: Config,
              obstacles: tuple[ShelfBox, ...] = ()) -> KinematicFailure | None:
    """None when the arm can execute ``action`` on ``obj`` (from home, any station), else why
    not. ``obj`` is the object the action moves, as it stands before the action."""
    result = plan_action(action, obj, config, obstacles=obstacles)
    return result if isinstance(result, KinematicFailure) else None


# --- from the belief ----------------------------------------------------------------------


def estimate(belief: Belief, object_id: str) -> ShelfObject | None:
    """The belief's outer prism of an object as the planner's object (None if unknown), up to
    the best estimate of its top, not the outer prism's (which the estimate's noise raises):
    the cup goes down to it, the bellows takes up the rest."""
    if not belief.has(object_id):
        return None
    o = belief.object(object_id)
    return _planners_object(object_id, o.outer, o.top, o.shape == "cylinder")


def _planners_object(object_id: str, p: Prism, top: float, cylinder: bool) -> ShelfObject:
    size = (p.x1 - p.x0, p.y1 - p.y0, max(top, p.z0 + 1e-3) - p.z0)
    centre = ((p.x0 + p.x1) / 2, (p.y0 + p.y1) / 2, p.z0)
    if cylinder:
        return ShelfObject.make_cylinder(object_id, size[0] / 2, size[2], centre)
    return ShelfObject.cuboid(object_id, size, centre)


def believed_obstacles(belief: Belief | None, moved: str) -> tuple[ShelfBox, ...]:
    """Every believed object but ``moved``, as its outer prism: what the arm must not touch."""
    if belief is None:
        return ()
    return tuple(b for oid, b in _boxes(belief).items() if oid != moved)


class ReachFilter:
    """Drops the actions whose hand (:mod:`staxbt.motion.hand`: the wrist, palm and tool,
    placed by the tool's path alone) would meet the shelf or a believed object, from the
    belief and without IK: the check a policy's candidates pass before ranking, so that no
    decision is spent on an action the arm cannot make. A push is cut to where its tool
    meets a believed object (:meth:`tool_push`). The ranking's order of the rest is the
    policy's."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.camera = Camera.from_config(config.camera)  # a planning scene's: the policies'
        self.hand = stations(config).arms[0].hand
        self.shelf = tuple(shelf_boxes(config.shelf, config.sim.shelf_elevation))
        self._shelf_parts = frozenset(b.name for b in self.shelf)

    def __call__(self, source: Belief | PlanningScene, actions: list[Action]) -> list[Action]:
        """The actions the hand can make, on a belief or on a planning scene (a policy's
        prediction of the shelf after a move: its objects' outer prisms and tops), each push
        as far as its tool can go before it meets a believed solid (:meth:`tool_push`)."""
        return self.split(source, actions)[0]

    def split(self, source: Belief | PlanningScene,
              actions: list[Action]) -> tuple[list[Action], list[Action]]:
        """What :meth:`__call__` returns, and those of ``actions`` the hand cannot make at
        all. A push it cuts is in neither list as generated: its cut is in the first, so a
        caller that asks which moves are out of reach must not take a set difference."""
        if isinstance(source, Belief):
            planners = {o.id: estimate(source, o.id) for o in source.objects}
            known = ([source.target_bound] if source.target_bound else []) + list(source.felt)
            obs = source.observation
            view, camera = View(obs.depth, obs.segmentation), obs.camera
        else:
            # A planning object's inner prism rises to the estimate's top, as the belief's does.
            planners = {o.id: _planners_object(o.id, o.outer, o.inner.z1, o.outer.circle)
                        for o in source.objects}
            known = list(source.obstacles)
            view, camera = source.view, self.camera
        boxes = _boxes(source)
        by_id = {o.id: o for o in source.objects}
        solids = [(o.id, o.outer) for o in source.objects]
        solids += [(f"(obstacle {k + 1})", p) for k, p in enumerate(known)]
        out: dict[Action, None] = {}  # ordered, and two pushes cut to one length are one
        dropped: list[Action] = []
        for action in actions:
            obj = planners.get(action.object_id)
            if obj is None:
                dropped.append(action)
                continue
            o = by_id[action.object_id]
            made = self.tool_push(obj, action, solids, o.inner)
            if made is None or self._why_not(obj, made, boxes) is not None:
                dropped.append(action)
                continue
            if made is not action:  # the object's silhouette where the cut push leaves it
                made = replace(made, columns=predicted_columns(
                    view, o.label, o.inner.shifted(made.dx, 0.0, 0.0), camera))
            out[made] = None
        return list(out), dropped

    def tool_push(self, obj: ShelfObject, action: Action, solids: list[tuple[str, Prism]],
                  inner: Prism | None = None) -> Action | None:
        """A push as far as its tool (blade and shaft) can go before it meets one of the
        believed ``solids`` (the robot's guarded move:
        :func:`staxbt.robots.guarded.push_tool_contact`), None when that is less than the
        shortest push the generator proposes; other actions unchanged. ``obj`` is the outer
        estimate; with its ``inner`` prism the push is shorter by as much as the true face the
        tool starts at may lie further in the push's direction. Without this the arm was
        asked, step after step, for the whole push, and stopped where the belief could have
        said."""
        if action.kind != "push":
            return action
        others = [(oid, p) for oid, p in solids if oid != action.object_id]
        length = push_tool_length(push_tool_contact(action, obj, others, self.config),
                                  self.config)
        if inner is not None:
            p = obj.prism
            length -= max(0.0, inner.x0 - p.x0 if action.dx > 0 else p.x1 - inner.x1)
        if length >= abs(action.dx) - 1e-9:
            return action
        if length < self.config.actions.push_min_distance:
            return None
        return replace(action, dx=math.copysign(float(np.round(length, 6)), action.dx))

    def why_not(self, belief: Belief, action: Action,
                boxes: dict[str, ShelfBox] | None = None) -> str | None:
        """Why the hand cannot make ``action`` (None: it can, as far as the hand goes);
        ``boxes``: the belief's objects as boxes, when the caller has them."""
        obj = estimate(belief, action.object_id)
        if obj is None:
            return f"{action.object_id} is not in the belief"
        return self._why_not(obj, action, _boxes(belief) if boxes is None else boxes)

    def _why_not(self, obj: ShelfObject, action: Action,
                 boxes: dict[str, ShelfBox]) -> str | None:
        try:
            segments = tool_path(action, obj, self.config)
        except ValueError as exc:
            return str(exc)
        tcps, names = path_samples(segments, self.config.motion.ik_step)
        objects = tuple(b for oid, b in boxes.items() if oid != action.object_id)
        tool = {("bluction_link", b.name) for b in objects}
        hit = self.hand.first_hit(tcps, self.shelf + objects, self.config.motion.collision_margin,
                                  skip=tool)
        if hit is None:
            return None
        sample, link, part = hit
        where = "the shelf's " + part if part in self._shelf_parts else part
        return f"{link} would hit {where} in {names[sample]}"


def _boxes(source: Belief | PlanningScene) -> dict[str, ShelfBox]:
    """Every believed (or planned) object's outer prism as a box, by id."""
    return {o.id: ShelfBox.of_prism(o.id, o.outer) for o in source.objects}
