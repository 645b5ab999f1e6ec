"""Action generation (paper §4.3): the discrete action set every policy and the oracle rank.

For each object with nothing on it:

* **push** (objects on the floor): ±x by the largest collision-free distance;
* **rearrange** (floor objects) / **destack** (stack tops): suction into each of B x-bins on the
  floor, each placed as far back as a collision-free path allows;
* **stack**: suction onto every other object with nothing on it whose top holds the object's
  footprint and whose stack stays under the ceiling margin and obeys the area rule.

A suction action is generated only if the tool's arm can reach the top face; its ``lift_z``
and ``place_z`` are the lowest cup heights at which the object clears what stands in front of
it on the way out and in front of the destination on the way in. Collisions use the objects'
``outer`` prisms and stacking their ``inner`` ones, so an action is safe for every shelf
consistent with what was seen. There are at most (2 + B) N + N^2 actions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from staxbt.actions.planning import PlanningObject, PlanningScene
from staxbt.actions.prediction import predicted_columns
from staxbt.config import Config
from staxbt.render.camera import Camera
from staxbt.world.action import Action
from staxbt.world.first_order import push_free_distance
from staxbt.world.geometry import Prism, box, footprint_contains
from staxbt.world.objects import FLOOR


@dataclass(frozen=True)
class ActionSet:
    """Which kinds of action are generated; the ablations switch some off."""

    push: bool = True
    rearrange: bool = True
    destack: bool = True
    stack: bool = True

    @property
    def suction(self) -> bool:
        return self.rearrange or self.destack or self.stack


FULL = ActionSet()
NO_STACK = ActionSet(stack=False)  # DARSS(-stack)
NO_DESTACK = ActionSet(destack=False)  # DARSS(-destack)
DAR = ActionSet(stack=False, destack=False)  # DAR: pushes and rearrangements only
NO_SUCTION = ActionSet(rearrange=False, destack=False, stack=False)


def action_bound(n_objects: int, bins: int) -> int:
    """The paper's bound on the number of generated actions: (2 + B) N + N^2."""
    return (2 + bins) * n_objects + n_objects**2


class _Obstacles:
    """Every object's collision prism as arrays, for vectorised footprint queries."""

    def __init__(self, prisms: list[Prism], tol: float) -> None:
        a = np.array([(p.x0, p.x1, p.y0, p.y1, p.z0, p.z1) for p in prisms]).reshape(-1, 6)
        self.x0, self.x1, self.y0, self.y1, self.z0, self.z1 = a.T
        self.circle = np.array([p.circle for p in prisms], bool)
        self.cx, self.cy = (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2
        self.r = (self.x1 - self.x0) / 2
        self.tol = tol

    def overlapping(self, q: Prism) -> np.ndarray:
        """Obstacles whose footprint overlaps ``q``'s (any height)."""
        t = self.tol
        hit = (np.minimum(q.x1, self.x1) - np.maximum(q.x0, self.x0) > t) & (
            np.minimum(q.y1, self.y1) - np.maximum(q.y0, self.y0) > t)
        if q.circle:
            qx, qy = q.centre
            dx = np.maximum(np.maximum(self.x0 - qx, 0.0), qx - self.x1)
            dy = np.maximum(np.maximum(self.y0 - qy, 0.0), qy - self.y1)
            to_rect = np.hypot(dx, dy) < q.radius - t
            to_circle = np.hypot(self.cx - qx, self.cy - qy) < q.radius + self.r - t
            return hit & np.where(self.circle, to_circle, to_rect)
        dx = np.maximum(np.maximum(q.x0 - self.cx, 0.0), self.cx - q.x1)
        dy = np.maximum(np.maximum(q.y0 - self.cy, 0.0), self.cy - q.y1)
        return hit & (~self.circle | (np.hypot(dx, dy) < self.r - t))

    def colliding(self, q: Prism) -> np.ndarray:
        """Obstacles that interpenetrate ``q`` in 3-D."""
        z = np.minimum(q.z1, self.z1) - np.maximum(q.z0, self.z0) > self.tol
        return z & self.overlapping(q)

    def forbidden_y(self, q: Prism, x: float, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Open intervals of centre y where ``q``'s footprint, centred at x, comes within the
        tolerance of an obstacle's (among those ``keep`` selects). A spot at an interval's end
        keeps that gap: one that merely touched would, after rounding, overlap by the
        tolerance and stand against its neighbour, unable to be pushed."""
        t = -self.tol
        if q.circle:
            r = q.radius - t
            ex = np.maximum(np.maximum(self.x0 - x, 0.0), x - self.x1)
            reach_rect = np.sqrt(np.maximum(r**2 - ex**2, 0.0))
            lo_r, hi_r = self.y0 - reach_rect, self.y1 + reach_rect
            ok_r = ex < r
            big = q.radius + self.r - t
            dx = np.abs(x - self.cx)
            reach_c = np.sqrt(np.maximum(big**2 - dx**2, 0.0))
            lo_c, hi_c = self.cy - reach_c, self.cy + reach_c
            ok_c = dx < big
        else:
            a, b = (q.x1 - q.x0) / 2, (q.y1 - q.y0) / 2
            ok_r = np.minimum(x + a, self.x1) - np.maximum(x - a, self.x0) > t
            lo_r, hi_r = self.y0 - b + t, self.y1 + b - t
            ex = np.maximum(np.abs(self.cx - x) - a, 0.0)
            reach = np.sqrt(np.maximum((self.r - t) ** 2 - ex**2, 0.0))
            lo_c, hi_c = self.cy - b - reach, self.cy + b + reach
            ok_c = ex < self.r - t
        lo = np.where(self.circle, lo_c, lo_r)
        hi = np.where(self.circle, hi_c, hi_r)
        ok = np.where(self.circle, ok_c, ok_r) & keep
        return lo[ok], hi[ok]


class _Generator:
    """One call of :func:`generate_actions`: the scene, its obstacles and the parameters."""

    def __init__(self, scene: PlanningScene, config: Config, camera: Camera) -> None:
        self.scene = scene
        self.config = config
        self.camera = camera
        self.p = config.actions
        self.shelf = config.shelf
        # A move shorter than this changes nothing: a millimetre on the simulator's labels in
        # the level view; on a frame perception redrew (RGB-D segments, rectified) a spot "as
        # far back as free" wanders by millimetres from frame to frame, so a rearrangement
        # must move as far as a push at least.
        self.least = self.p.push_min_distance if scene.redrawn else 1e-3
        self.prisms = [o.outer for o in scene.objects] + list(scene.obstacles)
        self.ids = [o.id for o in scene.objects] + list(scene.obstacle_ids)
        self.index = {oid: i for i, oid in enumerate(self.ids)}
        self.all = _Obstacles(self.prisms, self.p.contact_tolerance)
        # What each obstacle certainly occupies: its front edge bounds where it can be.
        self.inner_front = np.array([o.inner.y1 for o in scene.objects]
                                    + [p.y1 for p in scene.obstacles])
        self.out_y = self.p.pull_out_y(self.shelf)

    def _columns(self, o: PlanningObject, dx: float, dy: float,
                 dz: float) -> tuple[int, int] | None:
        """Columns of the object's predicted visible mask after moving it by (dx, dy, dz)."""
        return predicted_columns(self.scene.view, o.label, o.inner.shifted(dx, dy, dz),
                                 self.camera)

    def others(self, oid: str) -> np.ndarray:
        keep = np.ones(len(self.ids), bool)
        keep[self.index[oid]] = False
        return keep

    # --- pushes ---------------------------------------------------------------------------

    def _push_free(self, o: PlanningObject, direction: int) -> float:
        """How far the object surely slides along ``direction`` before it could touch anything.

        Only the object's leading face sweeps new space, and it lies between the inner and
        the outer prism's faces on that side; what lies wholly behind the inner face (however
        far the outer box reaches back into it) stays beside or behind the object.
        """
        tol = self.p.contact_tolerance
        p, a = o.outer, o.inner
        if p.circle:  # fitted circles are tight: slide the whole of it
            lead = p
        elif direction > 0:
            lead = box(a.x1, p.x1, p.y0, p.y1, p.z0, p.z1)
        else:
            lead = box(p.x0, a.x0, p.y0, p.y1, p.z0, p.z1)
        ahead = [(i, q) for i, q in zip(self.ids, self.prisms, strict=True)
                 if i != o.id and self._lies_ahead(o, q, direction)]
        free, _ = push_free_distance(lead, ahead, self.shelf, direction, tol)
        return free

    def _lies_ahead(self, o: PlanningObject, q: Prism, direction: int) -> bool:
        """Whether ``q`` may stand in the way of pushing ``o``: beyond its certain face, or for
        a round object, whose contact may lie anywhere on its side, beyond its centre."""
        tol, a = self.p.contact_tolerance, o.inner
        if o.outer.circle:
            return (q.centre[0] - a.centre[0]) * direction > tol
        return q.x1 > a.x1 + tol if direction > 0 else q.x0 < a.x0 - tol

    def pushes(self, o: PlanningObject) -> list[Action]:
        out = []
        for direction in (1, -1):
            free = self._push_free(o, direction)
            if free < self.p.push_min_distance:
                continue
            dx = direction * free
            p = o.outer
            side = p.x0 if direction > 0 else p.x1
            q = (side, p.centre[1], p.z0 + self.p.push_height(o.height))
            out.append(Action("push", o.id, dx=dx, q=q, columns=self._columns(o, dx, 0.0, 0.0)))
        return out

    # --- suction --------------------------------------------------------------------------

    def _in_way(self, q: Prism, cup: tuple[float, float], others: np.ndarray,
                ) -> tuple[float, float]:
        """Highest tops in the corridor ``q``'s footprint sweeps out to the opening, and in the
        tool arm's corridor from the cup to the opening."""
        cy = q.centre[1]
        if q.circle:
            swept = [q, box(q.x0, q.x1, cy, self.out_y, 0.0, 0.0)]
        else:
            swept = [box(q.x0, q.x1, q.y0, self.out_y, 0.0, 0.0)]
        in_way = np.zeros(len(self.ids), bool)
        for part in swept:
            in_way |= self.all.overlapping(part)
        tw = self.p.tool_width
        arm = self.all.overlapping(box(cup[0] - tw / 2, cup[0] + tw / 2, cup[1], self.out_y,
                                       0.0, 0.0))
        body = float(self.all.z1[in_way & others].max(initial=0.0))
        above = float(self.all.z1[arm & others].max(initial=0.0))
        return body, above

    def _cup_height(self, o: PlanningObject, q: Prism, cup: tuple[float, float],
                    others: np.ndarray, top_out: float, top_in: float) -> float | None:
        """Lowest cup height that carries the object, however tall it may be, over all that
        stands between ``q`` and the opening, and clears its rest by ``lift_clearance``.

        ``top_in`` .. ``top_out`` is where the object's top is at rest. The tool's arm runs from
        the cup to the opening, so nothing in its corridor may stand above ``top_in``: the arm
        could neither grasp the object there nor lower it there. None: no such height fits
        under the ceiling.
        """
        clr, tol = self.p.lift_clearance, self.p.contact_tolerance
        body, arm = self._in_way(q, cup, others)
        if arm > top_in + tol:
            return None
        height = max(top_out + clr, body + clr + o.height, arm + clr)
        if height + self.p.tool_clearance > self.shelf.height + 1e-9:
            return None
        return height

    def _cup(self, o: PlanningObject) -> tuple[float, float]:
        """Where the cup meets the top face: the middle of its certain part, but no nearer
        its seen front than half the shallowest object the shelf holds (a top seen as a strip
        along its front edge, its depth unknown, is mostly behind that strip; its middle lies
        on the edge, where a cup finds no seal), and never behind the outer bound's middle."""
        x, y = o.inner.centre
        sizes = self.config.objects
        inset = min(sizes.cuboid_depth[0], 2 * sizes.cylinder_radius[0]) / 2
        front = o.inner.y1
        return x, max(min(y, front - inset), (front + o.outer.y0) / 2)

    def suction(self, o: PlanningObject, kinds: ActionSet) -> list[Action]:
        others = self.others(o.id)
        # An obstacle whose certain part ends behind this object's certain part stands wholly
        # behind it (objects never interpenetrate), so it is not in the way out.
        ahead = others & (self.inner_front > o.inner.y0 + self.p.contact_tolerance)
        lift = self._cup_height(o, o.outer, self._cup(o), ahead, o.outer.z1, o.inner.z1)
        if lift is None:
            return []
        out: list[Action] = []
        to_floor = kinds.rearrange if o.support == FLOOR else kinds.destack
        if to_floor and o.support is not None:
            out += self.to_floor(o, lift, others)
        if kinds.stack:
            out += self.to_stacks(o, lift, others)
        return out

    def _suction_action(self, kind: str, o: PlanningObject, moved: Prism, support: str,
                        dz: float, lift: float, place: float) -> Action:
        cx, cy = o.outer.centre
        mx, my = moved.centre
        cup = self._cup(o)
        dx, dy = mx - cx, my - cy
        return Action(kind, o.id, dx=dx, dy=dy, dz=dz, support=support, lift_z=lift,
                      place_z=place, q=(cup[0], cup[1], o.top),
                      columns=self._columns(o, dx, dy, dz))

    def to_floor(self, o: PlanningObject, lift: float, others: np.ndarray) -> list[Action]:
        p = o.outer
        half_w, half_d = (p.x1 - p.x0) / 2, (p.y1 - p.y0) / 2
        (xmin, xmax), (ymin, ymax) = self.shelf.x_range, self.shelf.y_range
        bins = self.p.bins
        kind = "rearrange" if o.support == FLOOR else "destack"
        out, seen = [], set()
        for k in range(bins):
            x = xmin + (k + 0.5) * (xmax - xmin) / bins
            x = min(max(x, xmin + half_w), xmax - half_w)
            found = self._farthest_back(o, x, others, ymin + half_d, ymax - half_d)
            if found is None:
                continue
            moved, place = found
            cx, cy = p.centre
            if abs(moved.centre[0] - cx) < self.least and abs(moved.centre[1] - cy) < self.least \
                    and o.support == FLOOR:
                continue  # already there
            key = (round(moved.centre[0], 4), round(moved.centre[1], 4))
            if key in seen:
                continue
            seen.add(key)
            out.append(self._suction_action(kind, o, moved, FLOOR, -o.bottom, lift, place))
        return out

    def _farthest_back(self, o: PlanningObject, x: float, others: np.ndarray, y_lo: float,
                       y_hi: float) -> tuple[Prism, float] | None:
        """The first free floor spot from the back at x, and the cup height to bring it in."""
        if y_lo > y_hi:
            return None
        q = o.outer
        cx, cy = q.centre
        cup_x, cup_y = self._cup(o)
        lo, hi = self.all.forbidden_y(q, x, others)
        candidates = np.sort(np.concatenate([[y_lo], hi[(hi >= y_lo) & (hi <= y_hi)]]))
        h_in = o.inner.z1 - o.inner.z0
        for y in candidates:
            if np.any((lo < y - 1e-9) & (y + 1e-9 < hi)):
                continue
            moved = q.shifted(x - cx, y - cy, -q.z0)
            cup = (cup_x + x - cx, cup_y + y - cy)
            place = self._cup_height(o, moved, cup, others, o.height, h_in)
            if place is not None:
                return moved, place
        return None

    def to_stacks(self, o: PlanningObject, lift: float, others: np.ndarray) -> list[Action]:
        out = []
        tol = self.p.contact_tolerance
        limit = self.shelf.max_stack_top
        area = o.outer.area
        h_in = o.inner.z1 - o.inner.z0
        for s in self.scene.objects:
            if s.id == o.id or not s.is_top or not s.top_known or s.id == o.support:
                continue
            if s.outer.z1 + o.height > limit + tol:
                continue
            if area > s.inner.area + tol or any(area > a + tol for a in s.below_areas):
                continue
            sx, sy = s.inner.centre
            cx, cy = o.outer.centre
            placed = o.outer.shifted(sx - cx, sy - cy, s.outer.z1 - o.outer.z0)
            if not footprint_contains(s.inner, placed, tol):
                continue
            if self._blocked_above(placed, s, others):
                continue
            cup = self._cup(o)
            cup = (cup[0] + sx - cx, cup[1] + sy - cy)
            place = self._cup_height(o, placed, cup, others, s.outer.z1 + o.height,
                                     s.top + h_in)
            if place is None:
                continue
            out.append(self._suction_action("stack", o, placed, s.id, s.top - o.bottom, lift,
                                            place))
        return out

    def _blocked_above(self, placed: Prism, support: PlanningObject, others: np.ndarray) -> bool:
        """Something other than the support occupies the column the object is lowered into."""
        over = self.all.overlapping(placed) & others
        over[self.index[support.id]] = False
        return bool(np.any(self.all.z1[over] > support.outer.z1 + self.p.contact_tolerance))


_SAME_SPOT = 0.01  # m: moves of one object to spots this close are the same move


def _same_move(a: Action, b: Action) -> bool:
    """``a`` repeats the blocked move ``b``: the same object, kind and support, its tool
    bound for the same spot; for a push, one the same way from the same spot, however far (a
    push is blocked only when its object cannot move at all: a longer or shorter one meets
    the same thing at once)."""
    if (a.object_id, a.kind, a.support) != (b.object_id, b.kind, b.support):
        return False
    if a.kind == "push":
        return (a.dx > 0) == (b.dx > 0) and abs(a.q[0] - b.q[0]) < _SAME_SPOT and \
            abs(a.q[1] - b.q[1]) < _SAME_SPOT
    return abs(a.q[0] + a.dx - b.q[0] - b.dx) < _SAME_SPOT and \
        abs(a.q[1] + a.dy - b.q[1] - b.dy) < _SAME_SPOT


def _same_grasp(a: Action, b: Action) -> bool:
    """``a`` grasps ``b``'s object where ``b``'s cup lost it (the same point of its top face,
    at the same height), wherever it takes it."""
    return a.is_suction and a.object_id == b.object_id and \
        all(abs(p - q) < _SAME_SPOT for p, q in zip(a.q, b.q, strict=True))


def _revisits(action: Action, moves: tuple[Action, ...], tolerance: float) -> bool:
    """Whether ``action`` puts the shelf back as it was after one of ``moves`` (the steps done
    as asked since the last that was not), or leaves it as it is: every object's displacement
    over the steps since then, the action's included, within ``tolerance`` of none."""
    net = {action.object_id: _displacement(action)}
    for step in (None, *reversed(moves)):
        if step is not None:
            net[step.object_id] = net.get(step.object_id, np.zeros(3)) + _displacement(step)
        if all(np.all(np.abs(d) <= tolerance) for d in net.values()):
            return True
    return False


def _displacement(action: Action) -> np.ndarray:
    return np.array((action.dx, action.dy, action.dz))


def generate_actions(scene: PlanningScene, config: Config, camera: Camera,
                     kinds: ActionSet = FULL, only: set[str] | None = None) -> list[Action]:
    """Every action of the enabled kinds: pushes, then suction moves, object by object
    (of the objects in ``only``, when given; the others are still obstacles)."""
    gen = _Generator(scene, config, camera)
    actions: list[Action] = []
    for o in scene.objects:
        if not o.is_top or (only is not None and o.id not in only):
            continue
        if kinds.push and o.support == FLOOR:
            actions += gen.pushes(o)
        if kinds.suction:
            actions += gen.suction(o, kinds)
    if scene.blocked:
        actions = [a for a in actions if not any(_same_move(a, b) for b in scene.blocked)]
    if scene.lost:
        actions = [a for a in actions if not any(_same_grasp(a, b) for b in scene.lost)]
    if config.actions.prune_revisits:
        tolerance = config.actions.revisit_tolerance
        actions = [a for a in actions if not _revisits(a, scene.moves, tolerance)]
    bound = action_bound(len(scene.objects), config.actions.bins)
    if len(actions) > bound:
        raise AssertionError(f"{len(actions)} actions exceed the bound (2 + B) N + N^2 = {bound}")
    return actions

