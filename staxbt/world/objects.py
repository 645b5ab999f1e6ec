"""Objects on the shelf: axis-aligned cuboids and upright cylinders.

An object's ``position`` is the centre of its bottom face in the shelf frame (metres). A
cylinder's ``size`` is (2r, 2r, h), so every object has a footprint bounding box ``size[:2]``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from staxbt.world.geometry import Prism, box, cylinder

Shape = Literal["cuboid", "cylinder"]
SHAPES: tuple[Shape, ...] = ("cuboid", "cylinder")
FLOOR = "floor"


@dataclass(frozen=True, slots=True)
class ShelfObject:
    """One rigid object: id, shape, size (w, d, h), bottom-centre position, RGB colour."""

    id: str
    shape: Shape
    size: tuple[float, float, float]
    position: tuple[float, float, float]
    color: tuple[int, int, int]

    @classmethod
    def cuboid(cls, id: str, size: tuple[float, float, float],
               position: tuple[float, float, float],
               color: tuple[int, int, int] = (128, 128, 128)) -> ShelfObject:
        return cls(id, "cuboid", tuple(size), tuple(position), tuple(color))

    @classmethod
    def make_cylinder(cls, id: str, radius: float, height: float,
                      position: tuple[float, float, float],
                      color: tuple[int, int, int] = (128, 128, 128)) -> ShelfObject:
        return cls(id, "cylinder", (2 * radius, 2 * radius, height), tuple(position), tuple(color))

    @property
    def radius(self) -> float:
        """Cylinder radius (for a cuboid: half its width)."""
        return self.size[0] / 2

    @property
    def height(self) -> float:
        return self.size[2]

    @property
    def bottom(self) -> float:
        return self.position[2]

    @property
    def top(self) -> float:
        return self.position[2] + self.size[2]

    @property
    def prism(self) -> Prism:
        x, y, z = self.position
        w, d, h = self.size
        if self.shape == "cylinder":
            return cylinder(x, y, w / 2, z, z + h)
        return box(x - w / 2, x + w / 2, y - d / 2, y + d / 2, z, z + h)

    @property
    def area(self) -> float:
        return self.prism.area

    def moved_to(self, position: tuple[float, float, float]) -> ShelfObject:
        return replace(self, position=tuple(position))

    def moved_by(self, dx: float, dy: float, dz: float) -> ShelfObject:
        x, y, z = self.position
        return replace(self, position=(x + dx, y + dy, z + dz))
