"""The true state of a shelf: its objects, the hidden target and the support tree.

The support tree (floor -> objects) is the single source of truth for what rests on what. The
stack rules of DESIGN.md §2 (paper §4.2) are checked by :meth:`ShelfState.violations` and
enforced on every change made through :meth:`ShelfState.with_moved`:

1. every object rests on the floor or on exactly one object, and touches what it rests on;
2. an upper object's footprint lies inside the footprint of the object beneath it;
3. its cross-section area is no larger than that of any object below it;
4. every object stays inside the shelf and every stack at least ``ceiling_margin`` below the
   ceiling; no two objects interpenetrate; nothing rests on the target.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

from staxbt.config import ShelfConfig
from staxbt.world.geometry import collide, footprint_contains
from staxbt.world.objects import FLOOR, ShelfObject

TOLERANCE = 1e-6  # metres: contact, not penetration; rounding of stored positions


class StackRuleError(ValueError):
    """A state breaks a rule; ``object_id`` and ``rule`` say which."""

    def __init__(self, object_id: str, rule: str, message: str) -> None:
        super().__init__(f"object {object_id!r}: {rule}: {message}")
        self.object_id = object_id
        self.rule = rule


@dataclass(frozen=True)
class ShelfState:
    """Objects (occluders, in scene order), the target, and ``support[id]`` = id or "floor"."""

    shelf: ShelfConfig
    objects: tuple[ShelfObject, ...]
    target: ShelfObject
    support: Mapping[str, str]
    _index: dict[str, ShelfObject] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        index = {o.id: o for o in self.objects}
        index[self.target.id] = self.target
        object.__setattr__(self, "_index", index)

    # --- queries ------------------------------------------------------------------------

    @property
    def ids(self) -> list[str]:
        return [o.id for o in self.objects]

    def all_objects(self) -> Iterator[ShelfObject]:
        """Occluders and the target."""
        yield from self.objects
        yield self.target

    def has(self, object_id: str) -> bool:
        """Whether an object (occluder or target) of that id is on the shelf."""
        return object_id in self._index

    def get(self, object_id: str) -> ShelfObject:
        try:
            return self._index[object_id]
        except KeyError:
            raise KeyError(f"no object {object_id!r} on the shelf") from None

    def resting_on(self, object_id: str) -> list[str]:
        """Ids of the objects that rest directly on ``object_id`` (or on the floor)."""
        return [i for i, s in self.support.items() if s == object_id]

    def is_top(self, object_id: str) -> bool:
        """Nothing rests on this object: it may be lifted (stacks come apart top first)."""
        return not any(s == object_id for s in self.support.values())

    def below(self, object_id: str) -> list[str]:
        """The objects beneath ``object_id``, nearest first, down to the floor object."""
        chain, current = [], self.support[object_id]
        while current != FLOOR:
            if current == object_id or current in chain:
                raise StackRuleError(object_id, "support", "the support tree has a cycle")
            chain.append(current)
            current = self.support[current]
        return chain

    def stack_tops(self) -> list[str]:
        """Objects with nothing on them that rest on another object."""
        return [o.id for o in self.objects if self.support[o.id] != FLOOR and self.is_top(o.id)]

    def stacks(self) -> list[list[str]]:
        """Every stack of two or more objects, bottom first (one chain per top)."""
        out = []
        for top in self.stack_tops():
            out.append([*reversed(self.below(top)), top])
        return out

    def level(self, object_id: str) -> int:
        """1 for an object on the floor, 2 for one on a floor object, ..."""
        return 1 + len(self.below(object_id))

    # --- changes ------------------------------------------------------------------------

    def with_moved(self, object_id: str, position: tuple[float, float, float],
                   support: str) -> ShelfState:
        """A new state with one object moved onto ``support``; raises StackRuleError."""
        if object_id == self.target.id:
            raise StackRuleError(object_id, "target", "the target is never moved")
        if not self.is_top(object_id):
            raise StackRuleError(object_id, "stack order",
                                 f"{', '.join(self.resting_on(object_id))} rests on it")
        moved = self.get(object_id).moved_to(position)
        objects = tuple(moved if o.id == object_id else o for o in self.objects)
        new_support = dict(self.support)
        new_support[object_id] = support
        state = ShelfState(self.shelf, objects, self.target, new_support)
        problems = state.violations(only=object_id)
        if problems:
            raise problems[0]
        return state

    # --- rules --------------------------------------------------------------------------

    def violations(self, only: str | None = None) -> list[StackRuleError]:
        """Every broken rule (for one object and its contacts when ``only`` is given)."""
        subjects = [self.get(only)] if only is not None else list(self.all_objects())
        problems: list[StackRuleError] = []
        for obj in subjects:
            problems.extend(self._object_violations(obj))
        problems.extend(self._collisions(subjects))
        return problems

    def _object_violations(self, obj: ShelfObject) -> Iterator[StackRuleError]:
        shelf, p, tol = self.shelf, obj.prism, TOLERANCE
        (xmin, xmax), (ymin, ymax) = shelf.x_range, shelf.y_range
        if p.x0 < xmin - tol or p.x1 > xmax + tol or p.y0 < ymin - tol or p.y1 > ymax + tol:
            yield StackRuleError(obj.id, "inside shelf", "its footprint leaves the shelf floor")
        if p.z1 > shelf.height + tol:
            yield StackRuleError(obj.id, "inside shelf", "it reaches above the ceiling")
        elif p.z1 > shelf.max_stack_top + tol:
            yield StackRuleError(obj.id, "ceiling margin",
                                 f"its top at {p.z1:.3f} m is less than "
                                 f"{shelf.ceiling_margin:.2f} m below the ceiling")
        support = self.support.get(obj.id)
        if support is None:
            yield StackRuleError(obj.id, "support", "it has no entry in the support tree")
            return
        if support == FLOOR:
            if abs(p.z0) > tol:
                yield StackRuleError(obj.id, "support",
                                     f"it rests on the floor but its bottom is at {p.z0:.4f} m")
            return
        yield from self._stack_violations(obj, support)

    def _stack_violations(self, obj: ShelfObject, support: str) -> Iterator[StackRuleError]:
        tol = TOLERANCE
        if support == obj.id or support not in self._index:
            yield StackRuleError(obj.id, "support", f"it rests on unknown object {support!r}")
            return
        if support == self.target.id or obj.id == self.target.id:
            yield StackRuleError(obj.id, "support", "the target rests on the floor and nothing "
                                 "rests on it")
            return
        try:
            chain = self.below(obj.id)
        except KeyError:
            yield StackRuleError(obj.id, "support", "the support tree does not reach the floor")
            return
        except StackRuleError as exc:
            yield exc
            return
        base = self.get(support)
        if abs(obj.bottom - base.top) > tol:
            yield StackRuleError(obj.id, "support",
                                 f"it floats: its bottom at {obj.bottom:.4f} m does not touch "
                                 f"the top of {support!r} at {base.top:.4f} m")
        if not footprint_contains(base.prism, obj.prism, tol):
            yield StackRuleError(obj.id, "footprint",
                                 f"its footprint is not inside that of {support!r} beneath it")
        for below_id in chain:
            if obj.area > self.get(below_id).area + tol:
                yield StackRuleError(obj.id, "cross-section",
                                     f"its area {obj.area * 1e4:.1f} cm^2 is larger than that "
                                     f"of {below_id!r} below it")
                break

    def _collisions(self, subjects: list[ShelfObject]) -> Iterator[StackRuleError]:
        everything = list(self.all_objects())
        seen: set[tuple[str, str]] = set()
        for a in subjects:
            for b in everything:
                key = (min(a.id, b.id), max(a.id, b.id))
                if a.id == b.id or key in seen:
                    continue
                seen.add(key)
                if collide(a.prism, b.prism, TOLERANCE):
                    yield StackRuleError(a.id, "overlap", f"it interpenetrates {b.id!r}")
