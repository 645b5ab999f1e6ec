"""The planning scene: what action generation knows about the shelf.

The same generator serves every policy and the oracle, so it reads one neutral description:
each object's collision prism (``outer``: certainly contains the object), the prism it offers
for stacking (``inner``: certainly inside it), where it rests and what rests on it. A belief
gives estimates (outer and inner differ); the true state gives exact prisms (they coincide).
"""

from __future__ import annotations

from dataclasses import dataclass

from staxbt.actions.prediction import View, predicted_columns
from staxbt.perception.belief import Belief
from staxbt.perception.objects import ObservedObject
from staxbt.world.action import Action
from staxbt.world.geometry import Prism
from staxbt.world.objects import FLOOR
from staxbt.world.state import ShelfState


@dataclass(frozen=True)
class PlanningObject:
    """One object as the action generator sees it (shelf frame, metres)."""

    id: str
    outer: Prism  # collision geometry, bottom at the object's bottom
    inner: Prism  # a footprint certainly inside the object, for stacking onto it
    support: str | None  # "floor", an object id, or None (rests on something unseen)
    is_top: bool  # nothing is known to rest on it
    top_known: bool  # its top height is known, so things can be placed on it
    below_areas: tuple[float, ...]  # cross-section areas of the objects beneath it
    columns: tuple[int, int] | None  # the image columns it covers now (DARSS's sigma_t)
    label: int | None = None  # its segmentation label, when it comes from an observation
    may_rest_on: tuple[str, ...] = ()  # what it may rest on instead of ``support`` (hidden)

    @property
    def height(self) -> float:
        return self.outer.z1 - self.outer.z0

    @property
    def bottom(self) -> float:
        return self.outer.z0

    @property
    def top(self) -> float:
        """The height to place things at: the top of what was certainly seen."""
        return self.inner.z1


@dataclass(frozen=True)
class PlanningScene:
    """Objects that may be moved or stacked onto, plus obstacles that are neither."""

    objects: tuple[PlanningObject, ...]
    obstacles: tuple[Prism, ...] = ()
    obstacle_ids: tuple[str, ...] = ()
    view: View | None = None  # the observation masks are predicted against
    redrawn: bool = False  # from a frame perception drew itself (Belief.redrawn)
    blocked: tuple[Action, ...] = ()  # moves that met something (Belief.blocked)
    lost: tuple[Action, ...] = ()  # suction moves that lost their object (Belief.lost)
    moves: tuple[Action, ...] = ()  # the steps done as asked since the last that was not


def scene_from_belief(belief: Belief) -> PlanningScene:
    """Estimates of the visible objects, and as obstacles the seen target's bound and what the
    tool felt; hidden objects are unknown to it."""
    obs = belief.observation
    view = View(obs.depth, obs.segmentation)
    by_label = {o.label: o for o in belief.objects}
    ids = {o.label: o.id for o in belief.objects}
    # An object is a stack top only if nothing seen rests, or may rest, on it.
    resting = {o.support for o in belief.objects if isinstance(o.support, int)}
    resting |= {m for o in belief.objects for m in o.might_rest_on}
    out = []
    for o in belief.objects:
        support = ids.get(o.support) if isinstance(o.support, int) else o.support
        if support == FLOOR and o.might_rest_on:
            support = None  # maybe on the floor, maybe on one of those: do not push it
        below, current = [], o.support
        while isinstance(current, int) and current in by_label and len(below) < len(by_label):
            below.append(by_label[current].inner.area)
            current = by_label[current].support
        # Resting on the floor or on something lower down, it may reach as low as the floor:
        # the cup must carry all of that over what stands in front.
        outer = o.outer if o.outer.z0 <= o.bottom else o.outer.with_z(o.bottom, o.outer.z1)
        out.append(PlanningObject(o.id, outer, o.inner, support, o.label not in resting,
                                  o.top_known and o.shape != "unknown", tuple(below),
                                  _standing(belief, o, view), o.label,
                                  tuple(ids[m] for m in o.might_rest_on if m in ids)))
    # What certainly stands where nothing seen can be moved: the seen target, and whatever the
    # tool has met that no estimate explains (a hidden object it was blocked by).
    bound = belief.target_bound
    known = ([bound] if bound else []) + list(belief.felt)
    names = (["(target)"] if bound else []) + [f"(felt {k + 1})" for k in range(len(belief.felt))]
    return PlanningScene(tuple(out), tuple(known), tuple(names),
                         view=view, redrawn=belief.redrawn,
                         blocked=belief.blocked, lost=belief.lost, moves=belief.moves)


def _standing(belief: Belief, o: ObservedObject, view: View) -> tuple[int, int] | None:
    """The columns a policy takes ``o`` to cover where it stands: those it is seen in, or on a
    frame perception redrew, those its certain part is predicted in, as a move's are (the
    seen mask is wider than the certain part, so measured against the mask even a move of
    nothing would free columns)."""
    if not belief.redrawn:
        return o.columns
    return predicted_columns(view, o.label, o.inner, belief.observation.camera)


def scene_from_state(state: ShelfState, columns: dict[str, tuple[int, int]] | None = None,
                     ) -> PlanningScene:
    """The exact scene (for the oracle); the target is an obstacle, never moved or used."""
    out = []
    for o in state.objects:
        below = tuple(state.get(b).area for b in state.below(o.id))
        out.append(PlanningObject(o.id, o.prism, o.prism, state.support[o.id], state.is_top(o.id),
                                  True, below, (columns or {}).get(o.id)))
    return PlanningScene(tuple(out), (state.target.prism,), (state.target.id,))

