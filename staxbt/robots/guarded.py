"""Guarded moves: what a robot with the bluction tool really does with an accepted action.

The first-order model moves only the object (its push blade is infinitely thin). The tool feels
its contacts, so the robot makes the guarded version of each move:

- a push that the first-order model stops at a contact ends there;
- the pushing tool itself, blade and shaft from the object's back out through the opening,
  stops at its first contact with another object (in front of the pushed one, say), and a push
  is not made when the tool cannot get in beside the object without touching something else;
- a suction move lowers its object until it meets its support, whatever height ``dz``
  estimated.

:func:`guarded_move` gives that move and the first-order prediction of it. ``sim`` plans,
executes and judges the guarded move; ``foss`` with ``MotionConfig.foss_reach`` executes it
too, so the two agree on what the tool does as well as on what the arm reaches.

Units: metres; positions in the shelf frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np

from staxbt.config import Config
from staxbt.motion.path import push_path
from staxbt.motion.tool import DEFAULT_TOOL
from staxbt.world.action import Action
from staxbt.world.first_order import FEEL, MoveResult, apply_action
from staxbt.world.geometry import Prism, box, collide, free_distance_x, overlap
from staxbt.world.objects import ShelfObject
from staxbt.world.state import ShelfState

NO_MOTION = 1e-3  # m: a push the tool cannot make this long is not made


def guarded_move(action: Action, before: ShelfState,
                 config: Config) -> tuple[Action, MoveResult]:
    """The move the robot makes for ``action`` on ``before`` and its first-order prediction.
    A refusal (of the model, or of the tool's way in) comes back as a refused result, the
    state unchanged."""
    result = apply_action(before, action, config.actions)
    if not result.moved:
        return action, result
    executed = as_executed(action, before, result)
    if action.kind != "push":
        return executed, result
    return _guard_push(executed, before, result, config)


def as_executed(action: Action, before: ShelfState, result: MoveResult) -> Action:
    """``action`` as the first-order ``result`` carries it out on ``before``: a push that stops
    at a contact ends there, and a suction move lowers its object exactly onto its support.
    Refused actions are returned unchanged."""
    if not result.moved:
        return action
    old = before.get(action.object_id).position
    new = result.state.get(action.object_id).position
    if action.kind == "push":
        return replace(action, dx=new[0] - old[0])
    return replace(action, dz=new[2] - old[2])


def push_tool_volumes(action: Action, obj: ShelfObject,
                      config: Config) -> tuple[Prism, list[Prism]]:
    """Where the pushing tool goes: its way in (the corridor from the opening to beside the
    object, where it stands when the push starts) and the parts of it, at that start, that
    stick out in front of and behind the object (they sweep along x with the push; the part
    beside the object only follows the face it pushes)."""
    segments = push_path(action, obj, config)
    contact = next(s.end for s in segments if s.name == "insert")
    lo, hi = DEFAULT_TOOL.extent(contact)
    front = config.shelf.depth / 2
    way_in = box(lo[0], hi[0], lo[1], max(hi[1], front), lo[2], hi[2])
    prism = obj.prism
    parts = []
    if hi[1] > prism.y1:
        parts.append(box(lo[0], hi[0], prism.y1, hi[1], lo[2], hi[2]))
    if lo[1] < prism.y0:
        parts.append(box(lo[0], hi[0], lo[1], prism.y0, lo[2], hi[2]))
    return way_in, parts


@dataclass(frozen=True)
class ToolContact:
    """Where the pushing tool first meets another solid: ``by`` names it, ``travel`` is how far
    the tool can go before touching (0 when its way in is blocked) and ``felt`` a volume just
    inside the solid at that contact."""

    by: str
    travel: float
    way_in: bool
    felt: Prism


def push_tool_contact(action: Action, obj: ShelfObject, solids: Iterable[tuple[str, Prism]],
                      config: Config) -> ToolContact | None:
    """The first contact of the tool pushing ``obj`` as ``action`` asks with any of ``solids``
    (id and prism; ``obj`` is not among them), None when it meets none of them: on the true
    state for the robot, on the believed prisms for the reach filter."""
    way_in, parts = push_tool_volumes(action, obj, config)
    tol = config.actions.contact_tolerance
    solids = list(solids)
    for oid, prism in solids:
        if collide(way_in, prism, tol):
            return ToolContact(oid, 0.0, True, overlap(way_in, prism))
    direction = 1 if action.dx > 0 else -1
    travel, met = math.inf, None
    for part in parts:
        for oid, prism in solids:
            d = free_distance_x(part, prism, direction, tol)
            if d < travel:
                travel, met = d, (oid, part, prism)
    if met is None:
        return None
    oid, part, prism = met
    return ToolContact(oid, travel, False,
                       overlap(part.shifted(direction * (travel + FEEL)), prism))


def push_tool_length(contact: ToolContact | None, config: Config) -> float:
    """How far the object moves before the tool meets ``contact`` (inf: nothing met). The tool
    starts ``push_gap`` from the face, so the object moves that much less than the tool."""
    if contact is None:
        return math.inf
    return 0.0 if contact.way_in else contact.travel - config.motion.push_gap


def _guard_push(action: Action, before: ShelfState, result: MoveResult,
                config: Config) -> tuple[Action, MoveResult]:
    obj = before.get(action.object_id)
    solids = [(o.id, o.prism) for o in before.all_objects() if o.id != obj.id]
    contact = push_tool_contact(action, obj, solids, config)
    distance = push_tool_length(contact, config)
    if distance >= abs(action.dx) - 1e-9:
        return action, result
    if contact.way_in:
        return action, MoveResult(before, "blocked", f"the tool's way in beside {obj.id} "
                                  f"is blocked by {contact.by}", blocked_by=contact.by,
                                  felt=contact.felt)
    if distance < NO_MOTION:
        return action, MoveResult(before, "blocked", f"pushing {obj.id}, the tool would push "
                                  f"{contact.by} along", blocked_by=contact.by,
                                  felt=contact.felt)
    direction = 1 if action.dx > 0 else -1
    shorter = replace(action, dx=direction * float(np.round(distance, 6)))
    moved = apply_action(before, shorter, config.actions)
    return shorter, MoveResult(moved.state, "stopped", f"stopped after {distance:.3f} m: the "
                               f"tool met {contact.by}", blocked_by=contact.by)
