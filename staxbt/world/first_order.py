"""The first-order shelf model: an action applied to the true state as a rigid, checked move.

No dynamics: a push slides its object along x until the requested distance or the first contact
(with any object, hidden ones included, or a wall); a suction action is refused, leaving the
state unchanged, when the grasp, the tool or any part of the swept path collides, or when the
placement breaks a stack rule. Objects never leave the shelf. This is the model of the ``foss``
robot and of the oracle's search, so both see exactly the same world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from staxbt.config import ActionConfig, ShelfConfig
from staxbt.world.action import Action
from staxbt.world.geometry import Prism, box, collide, free_distance_x, sweep
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.state import ShelfState, StackRuleError

MoveStatus = Literal["done", "stopped", "refused"]


@dataclass(frozen=True)
class MoveResult:
    """The state after a move; ``status`` "stopped" is a push that ended at a contact."""

    state: ShelfState
    status: MoveStatus
    reason: str = ""
    blocked_by: str | None = None

    @property
    def moved(self) -> bool:
        return self.status != "refused"


def apply_action(state: ShelfState, action: Action, params: ActionConfig) -> MoveResult:
    """Apply ``action`` to ``state`` (never raises for a well-formed action)."""
    if not _is_finite(action):
        return MoveResult(state, "refused", "malformed action: a parameter is not finite")
    try:
        obj = state.get(action.object_id)
    except KeyError:
        return MoveResult(state, "refused", f"no object {action.object_id!r} on the shelf")
    if obj.id == state.target.id:
        return MoveResult(state, "refused", "the target is never moved")
    if not state.is_top(obj.id):
        on_it = ", ".join(state.resting_on(obj.id))
        return MoveResult(state, "refused", f"{on_it} rests on {obj.id}: stacks come apart top "
                          "first", blocked_by=state.resting_on(obj.id)[0])
    if action.kind == "push":
        return _push(state, obj, action, params)
    return _suction(state, obj, action, params)


def push_free_distance(state: ShelfState, obj: ShelfObject, direction: int,
                       params: ActionConfig) -> tuple[float, str]:
    """How far ``obj`` slides along ``direction`` before a contact, and what it touches."""
    p = obj.prism
    xmin, xmax = state.shelf.x_range
    best, by = (xmax - p.x1, "wall") if direction > 0 else (p.x0 - xmin, "wall")
    for other in state.all_objects():
        if other.id == obj.id:
            continue
        d = free_distance_x(p, other.prism, direction, params.contact_tolerance)
        if d < best:
            best, by = d, other.id
    return max(best, 0.0), by


def _push(state: ShelfState, obj: ShelfObject, action: Action,
          params: ActionConfig) -> MoveResult:
    if state.support[obj.id] != FLOOR:
        return MoveResult(state, "refused", f"{obj.id} is not on the floor: only floor objects "
                          "are pushed")
    if action.dx == 0.0:
        return MoveResult(state, "refused", "a push needs a non-zero dx")
    direction = 1 if action.dx > 0 else -1
    free, by = push_free_distance(state, obj, direction, params)
    distance = min(abs(action.dx), free)
    x, y, z = obj.position
    new_state = state.with_moved(obj.id, (x + direction * distance, y, z), FLOOR)
    if distance < abs(action.dx) - 1e-9:
        return MoveResult(new_state, "stopped", f"stopped after {distance:.3f} m by contact "
                          f"with {by}", blocked_by=by)
    return MoveResult(new_state, "done")


def suction_path(obj: ShelfObject, action: Action, shelf: ShelfConfig,
                 params: ActionConfig) -> list[tuple[str, Prism]]:
    """Every volume the object and the tool pass through, named by the motion it belongs to."""
    c, h, tw = params.tool_clearance, obj.height, params.tool_width
    out_y = shelf.depth / 2 + params.pull_out_margin
    start = obj.prism
    end = start.shifted(action.dx, action.dy, action.dz)
    lift, place = action.lift_height, action.place_height

    def corridor(p: Prism, z0: float, z1: float) -> Prism:
        cx, cy = p.centre
        return box(cx - tw / 2, cx + tw / 2, cy, out_y, z0, z1)

    path = [("grasp", corridor(start, start.z1, start.z1 + c))]
    path += [("lift", s) for s in sweep(start, dz=lift - start.z0)]
    path.append(("lift", corridor(start, start.z1, lift + h + c)))
    raised = start.with_z(lift, lift + h)
    path += [("pull out", s) for s in sweep(raised, dy=out_y - raised.y0)]
    path.append(("pull out", corridor(start, lift + h, lift + h + c)))
    entering = end.with_z(place, place + h)
    path += [("push in", s) for s in sweep(entering, dy=out_y - entering.y0)]
    path.append(("push in", corridor(end, place + h, place + h + c)))
    path += [("lower", s) for s in sweep(end, dz=place - end.z0)]
    path.append(("retract", corridor(end, end.z1, place + h + c)))
    return path


def _suction(state: ShelfState, obj: ShelfObject, action: Action,
             params: ActionConfig) -> MoveResult:
    shelf, tol = state.shelf, params.contact_tolerance
    final_bottom = obj.bottom + action.dz
    if action.lift_height < obj.bottom - tol or action.place_height < final_bottom - tol:
        return MoveResult(state, "refused", "malformed suction action: carry heights below the "
                          "object")
    headroom = max(obj.top, action.lift_height + obj.height,
                   action.place_height + obj.height) + params.tool_clearance
    if headroom > shelf.height + tol:
        return MoveResult(state, "refused", f"the tool needs {headroom:.3f} m of height, above "
                          f"the ceiling at {shelf.height:.2f} m")
    others = [o for o in state.all_objects() if o.id != obj.id]
    for motion, solid in suction_path(obj, action, shelf, params):
        for other in others:
            if collide(solid, other.prism, tol):
                return MoveResult(state, "refused", f"{motion}: collides with {other.id}",
                                  blocked_by=other.id)
    x, y, z = obj.position
    try:
        new_state = state.with_moved(obj.id, (x + action.dx, y + action.dy, z + action.dz),
                                     action.support)
    except StackRuleError as exc:
        return MoveResult(state, "refused", f"placement breaks a stack rule: {exc}")
    return MoveResult(new_state, "done")


def _is_finite(action: Action) -> bool:
    return all(math.isfinite(v) for v in (action.dx, action.dy, action.dz, action.lift_height,
                                          action.place_height))
