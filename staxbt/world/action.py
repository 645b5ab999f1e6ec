"""Actions: what a policy asks the robot to do to one object (paper §3.2, §4.3).

A push slides an object standing on the floor along ±x by ``dx``. A suction action lifts a
stack top (or a lone object) by its top face, pulls it out of the shelf along +y, translates it
in x and z, pushes it in at the destination and lowers it onto ``support``. The displacement
(dx, dy, dz) is that of the object's bottom centre (metres); ``lift_height`` and
``place_height`` are the absolute heights of the object's bottom while it is pulled out and
pushed in, chosen so that it passes over what stands in front of it. ``q`` is the bluction
tool's first contact point in the shelf frame: the centre of the top face for suction, the
middle of the side face for a push.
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
    lift_height: float = 0.0
    place_height: float = 0.0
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
