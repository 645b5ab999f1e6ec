"""Actions: what a policy asks the robot to do to one object (paper §3.2, §4.3).

A push slides an object standing on the floor along ±x by ``dx``. A suction action lifts a
stack top (or a lone object) by its top face, pulls it out of the shelf along +y, translates it
in x and z, pushes it in at the destination and lowers it onto ``support``. The displacement
(dx, dy, dz) is that of the object (metres; dz as perception estimates it: the object is
lowered until it meets its support). ``q`` is the bluction tool's first contact point in the
shelf frame: where the suction cup meets the top face, or the middle of the face a push blade
meets. ``lift_z`` and ``place_z`` are the absolute heights of the suction cup while the object
is pulled out and pushed in, chosen so that the object hanging below passes over what stands in
front of it; the cup moves by (dx, dy) with the object.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from staxbt.world.objects import FLOOR

ActionKind = Literal["push", "rearrange", "destack", "stack"]
SUCTION_KINDS: tuple[ActionKind, ...] = ("rearrange", "destack", "stack")


@dataclass(frozen=True, slots=True)
class Action:
    """One parameterised action; ``columns`` is the predicted image column span after it."""

    kind: ActionKind
    object_id: str
    dx: float
    dy: float = 0.0
    dz: float = 0.0
    support: str = FLOOR
    lift_z: float = 0.0
    place_z: float = 0.0
    q: tuple[float, float, float] = (0.0, 0.0, 0.0)
    columns: tuple[int, int] | None = None  # [l, r] inclusive, of the moved object's silhouette

    @property
    def is_suction(self) -> bool:
        return self.kind in SUCTION_KINDS

    @property
    def key(self) -> tuple:
        """Identity of the move itself (predictions excluded), rounded to 0.1 mm."""
        return (self.kind, self.object_id, round(self.dx, 4), round(self.dy, 4),
                round(self.dz, 4), self.support)

    def describe(self) -> str:
        if self.kind == "push":
            return f"push {self.object_id} {'+x' if self.dx > 0 else '-x'} by {abs(self.dx):.3f} m"
        where = "the floor" if self.support == FLOOR else self.support
        return (f"{self.kind} {self.object_id} onto {where} "
                f"(dx={self.dx:+.3f}, dy={self.dy:+.3f}, dz={self.dz:+.3f} m)")
