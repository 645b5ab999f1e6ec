"""The first-order shelf model: an action applied to the true state as a rigid, checked move.

No dynamics: a push slides its object along x until the requested distance or the first contact
(with any object, hidden ones included, or a wall). A move that meets something is made up to
the contact, as a robot's guarded move is, and is a step: a push that cannot move at all is
"blocked"; a suction move whose grasp, tool or swept path meets an object is aborted at that
segment and the object put back where it was (the way it came is free), "blocked" too, the
state unchanged. Either names what it met and the volume the tool felt (``felt``: part of the
obstacle, so a robot knows it is there from now on). "refused" is left for what is decided
before anything moves: the object is not a stack top or is the target, the cup misses its top
face, the cup heights or the ceiling do not allow the move, the placement breaks a stack rule.
Objects never leave the shelf. This is the model of the ``foss`` robot and of the oracle's
search, so both see exactly the same world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from staxbt.config import ActionConfig, ShelfConfig
from staxbt.world.action import Action
from staxbt.world.geometry import (
    Prism,
    box,
    collide,
    free_distance_x,
    holds_point,
    overlap,
    sweep,
)
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.state import ShelfState, StackRuleError

MoveStatus = Literal["done", "stopped", "blocked", "refused"]
_NO_MOTION = 1e-3  # m: a push blocked within this moved nothing
FEEL = 0.01  # m: how far into an obstacle beyond a blocked push's face the tool feels it


@dataclass(frozen=True)
class MoveResult:
    """The state after a move; ``status`` "stopped" is a push that ended at a contact,
    "blocked" a move that met something before its object moved (``felt``: where)."""

    state: ShelfState
    status: MoveStatus
    reason: str = ""
    blocked_by: str | None = None
    felt: Prism | None = None

    @property
    def moved(self) -> bool:
        """The object moved (the move was made and got somewhere)."""
        return self.status in ("done", "stopped")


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


def push_free_distance(prism: Prism, obstacles: list[tuple[str, Prism]], shelf: ShelfConfig,
                       direction: int, tol: float) -> tuple[float, str]:
    """How far ``prism`` slides along ``direction`` in x before a contact, and with what."""
    xmin, xmax = shelf.x_range
    best, by = (xmax - prism.x1, "wall") if direction > 0 else (prism.x0 - xmin, "wall")
    for oid, other in obstacles:
        d = free_distance_x(prism, other, direction, tol)
        if d < best:
            best, by = d, oid
    return max(best, 0.0), by


def _push(state: ShelfState, obj: ShelfObject, action: Action,
          params: ActionConfig) -> MoveResult:
    if state.support[obj.id] != FLOOR:
        return MoveResult(state, "refused", f"{obj.id} is not on the floor: only floor objects "
                          "are pushed", blocked_by=state.support[obj.id])
    if action.dx == 0.0:
        return MoveResult(state, "refused", "a push needs a non-zero dx")
    direction = 1 if action.dx > 0 else -1
    others = [(o.id, o.prism) for o in state.all_objects() if o.id != obj.id]
    free, by = push_free_distance(obj.prism, others, state.shelf, direction,
                                  params.contact_tolerance)
    if free < _NO_MOTION:
        felt = None if by == "wall" else _felt_by_push(obj.prism, state.get(by).prism,
                                                       direction)
        return MoveResult(state, "blocked", f"{obj.id} is already against {by}: it cannot be "
                          f"pushed {'+x' if direction > 0 else '-x'}", blocked_by=by, felt=felt)
    distance = min(abs(action.dx), free)
    x, y, z = obj.position
    try:
        new_state = state.with_moved(obj.id, (x + direction * distance, y, z), FLOOR)
    except StackRuleError as exc:  # a contact the sliding test missed: refuse, never raise
        return MoveResult(state, "refused", f"push ends in a collision: {exc}")
    if distance < abs(action.dx) - 1e-9:
        return MoveResult(new_state, "stopped", f"stopped after {distance:.3f} m by contact "
                          f"with {by}", blocked_by=by)
    return MoveResult(new_state, "done")


def _felt_by_push(p: Prism, other: Prism, direction: int) -> Prism:
    """Where a push of ``p`` that cannot move feels ``other``: a small box just inside
    ``other`` at the point of contact, clear of ``p`` itself (so a robot that later sees ``p``
    does not take the felt box for it)."""
    z0, z1 = max(p.z0, other.z0), min(p.z1, other.z1)
    if not p.circle and not other.circle:  # flat faces: the slab beyond the leading face
        x = p.x1 if direction > 0 else p.x0 - FEEL
        return overlap(box(x, x + FEEL, p.y0, p.y1, z0, z1), other)
    (px, py), (ox, oy) = p.centre, other.centre
    if other.circle:  # the contact lies on the line between the centres
        cx, cy = _towards(ox, oy, px, py, other.radius)
        nx, ny = _unit(ox - cx, oy - cy)
    else:  # a circle against a box: the box's point nearest the circle's centre
        cx, cy = min(max(px, other.x0), other.x1), min(max(py, other.y0), other.y1)
        nx, ny = _unit(cx - px, cy - py)
    mx, my, h = cx + nx * FEEL / 2, cy + ny * FEEL / 2, FEEL / 4
    return box(mx - h, mx + h, my - h, my + h, z0, z1)


def _towards(x: float, y: float, tx: float, ty: float, r: float) -> tuple[float, float]:
    ux, uy = _unit(tx - x, ty - y)
    return x + ux * r, y + uy * r


def _unit(x: float, y: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    return (x / n, y / n) if n > 0 else (0.0, 0.0)


def suction_path(obj: ShelfObject, action: Action, rest_bottom: float, shelf: ShelfConfig,
                 params: ActionConfig) -> list[tuple[str, Prism]]:
    """Every volume the object and the tool pass through, named by the motion it belongs to.

    The object hangs below the cup at (q_x, q_y); the tool's arm runs from the cup to the
    opening, ``tool_clearance`` thick. ``rest_bottom`` is where the object comes to rest:
    lowered until it meets its support.
    """
    c, h, tw = params.tool_clearance, obj.height, params.tool_width
    out_y = params.pull_out_y(shelf)
    start = obj.prism
    end = start.shifted(action.dx, action.dy, rest_bottom - start.z0)
    cup0 = (action.q[0], action.q[1])
    cup1 = (action.q[0] + action.dx, action.q[1] + action.dy)
    lift, place = action.lift_z, action.place_z

    def arm(cup: tuple[float, float], z0: float, z1: float) -> Prism:
        return box(cup[0] - tw / 2, cup[0] + tw / 2, cup[1], out_y, z0, z1)

    path = [("grasp", arm(cup0, start.z1, start.z1 + c))]
    path += [("lift", s) for s in sweep(start, dz=lift - start.z1)]
    path.append(("lift", arm(cup0, start.z1, lift + c)))
    raised = start.with_z(lift - h, lift)
    path += [("pull out", s) for s in sweep(raised, dy=out_y - raised.y0)]
    path.append(("pull out", arm(cup0, lift, lift + c)))
    entering = end.with_z(place - h, place)
    path += [("push in", s) for s in sweep(entering, dy=out_y - entering.y0)]
    path.append(("push in", arm(cup1, place, place + c)))
    path += [("lower", s) for s in sweep(end, dz=place - end.z1)]
    path.append(("lower", arm(cup1, end.z1, place + c)))  # the arm comes down too
    path.append(("retract", arm(cup1, end.z1, end.z1 + c)))
    return path


def _suction(state: ShelfState, obj: ShelfObject, action: Action,
             params: ActionConfig) -> MoveResult:
    shelf, tol = state.shelf, params.contact_tolerance
    if action.support != FLOOR and action.support not in state.ids:
        return MoveResult(state, "refused", f"no object {action.support!r} to place onto")
    if not holds_point(obj.prism, action.q[0], action.q[1]):
        return MoveResult(state, "refused", f"the suction cup misses the top face of {obj.id}")
    # Lowered until it meets its support: the true top, whatever height the action assumed.
    rest_bottom = 0.0 if action.support == FLOOR else state.get(action.support).top
    if action.lift_z < obj.top + tol or action.place_z < rest_bottom + obj.height + tol:
        return MoveResult(state, "refused", "the object would not clear what it rests on: the "
                          "cup heights are below its top")
    headroom = max(action.lift_z, action.place_z) + params.tool_clearance
    if headroom > shelf.height + tol:
        return MoveResult(state, "refused", f"the tool needs {headroom:.3f} m of height, above "
                          f"the ceiling at {shelf.height:.2f} m")
    others = [(o.id, o.prism) for o in state.all_objects() if o.id != obj.id]
    for motion, solid in suction_path(obj, action, rest_bottom, shelf, params):
        for oid, prism in others:
            if collide(solid, prism, tol):
                return MoveResult(state, "blocked", f"{motion}: met {oid}, aborted there and "
                                  f"{obj.id} put back", blocked_by=oid, felt=overlap(solid, prism))
    x, y, _ = obj.position
    try:
        new_state = state.with_moved(obj.id, (x + action.dx, y + action.dy, rest_bottom),
                                     action.support)
    except StackRuleError as exc:
        return MoveResult(state, "refused", f"placement breaks a stack rule: {exc}")
    return MoveResult(new_state, "done")


def _is_finite(action: Action) -> bool:
    return all(math.isfinite(v) for v in (action.dx, action.dy, action.dz, action.lift_z,
                                          action.place_z, *action.q))
