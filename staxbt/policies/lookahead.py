"""One move ahead on predicted frames: the shelf after a move, and what a move makes possible.

A move's predicted frame is MCTSSS's outcome 2 (the object's estimate reprojected at its new
place, its old pixels showing the empty shelf); the planning scene after it moves the object's
prisms and reads every object's columns off that frame. REVEAL looks two moves ahead on them;
DARSS breaks a tie where no move reduces anything by what each move would free.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from staxbt.actions.generate import ActionSet, generate_actions
from staxbt.actions.planning import PlanningObject, PlanningScene
from staxbt.actions.prediction import View
from staxbt.config import Config
from staxbt.policies.base import Reach
from staxbt.policies.mctsss import Node, label_columns, predicted_images
from staxbt.render.camera import Camera
from staxbt.world.action import Action
from staxbt.world.objects import FLOOR


def after_move(node: Node, label: int, before: PlanningObject,
               action: Action | None = None) -> Node:
    """The predicted frame after ``action`` moves the object (``None``: taken away); its old
    pixels show the empty shelf."""
    problem = node.problem
    moved = None if action is None else before.inner.shifted(action.dx, action.dy, action.dz)
    depth, seg = predicted_images(node.depth, node.segmentation, label, moved, 2,
                                  problem.camera, problem.background)
    cols = np.flatnonzero((depth != node.depth).any(axis=0))
    view = node.model.changed_view(node.view, depth, cols)
    name = action.object_id if action else str(label)
    return Node(problem, node.model, depth, seg, view, node.moved | {name}, node,
                (cols, before.inner, moved))


def moved_scene(scene: PlanningScene, action: Action, node: Node) -> PlanningScene:
    """The planning scene after ``action``, as the predicted frame ``node`` shows it."""
    by_id = {o.id: o for o in scene.objects}
    o = by_id[action.object_id]
    support = action.support if action.is_suction else FLOOR
    below = () if support == FLOOR else (by_id[support].inner.area, *by_id[support].below_areas)
    # What it rests on, or may rest on, holds nothing up once it is gone, unless another
    # object rests or may rest there too.
    under = {o.support, *o.may_rest_on} - {None, FLOOR}
    freed = {u for u in under if not any(q.support == u or u in q.may_rest_on
                                         for q in scene.objects if q.id != o.id)}
    objects = []
    for p in scene.objects:
        if p.id == o.id:
            d = (action.dx, action.dy, action.dz)
            p = replace(p, outer=p.outer.shifted(*d), inner=p.inner.shifted(*d),
                        support=support, below_areas=below, may_rest_on=())
        elif p.id == support:
            p = replace(p, is_top=False)
        elif p.id in freed:
            p = replace(p, is_top=True)
        objects.append(replace(p, columns=None if p.label is None
                               else label_columns(node.segmentation, p.label)))
    return replace(scene, objects=tuple(objects), view=View(node.depth, node.segmentation))


def blocked_objects(scene: PlanningScene, actions: list[Action]) -> set[str]:
    """The seen objects nothing rests on that have no candidate among ``actions``."""
    return {o.id for o in scene.objects if o.is_top and o.label is not None} - \
        {a.object_id for a in actions}


def freed_by(scene: PlanningScene, action: Action, node: Node, config: Config, camera: Camera,
             kinds: ActionSet, blocked: set[str],
             reach: Reach | None) -> tuple[PlanningScene, list[Action]]:
    """The planning scene after ``action`` (``node``: its predicted frame) and the actions it
    makes possible for the objects of ``blocked`` (those with no candidate now), that the arm
    can make there."""
    after = moved_scene(scene, action, node)
    freed = generate_actions(after, config, camera, kinds, only=blocked)
    return after, (freed if reach is None or not freed else reach(after, freed))
