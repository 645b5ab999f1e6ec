"""Solids of the shelf world and the tests between them.

Every solid is an upright prism: a footprint in the floor plane (an axis-aligned rectangle or a
circle) extruded over a height interval [z0, z1]. Cuboids, upright cylinders, the bluction tool
and the volume a carried object sweeps along an axis are all unions of such prisms, so three
footprint tests (overlap, containment, the free distance along x) decide every question the
first-order model and action generation ask.

Touching is not colliding: an overlap thinner than ``tol`` (metres) is contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class Prism:
    """An upright prism; ``circle`` prisms have a square bounding box (x0..x1 = diameter)."""

    x0: float
    x1: float
    y0: float
    y1: float
    z0: float
    z1: float
    circle: bool = False

    @property
    def centre(self) -> tuple[float, float]:
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    @property
    def radius(self) -> float:
        return (self.x1 - self.x0) / 2

    @property
    def area(self) -> float:
        """Cross-section area of the footprint (m^2)."""
        if self.circle:
            return math.pi * self.radius**2
        return (self.x1 - self.x0) * (self.y1 - self.y0)

    def shifted(self, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Prism:
        return Prism(self.x0 + dx, self.x1 + dx, self.y0 + dy, self.y1 + dy,
                     self.z0 + dz, self.z1 + dz, self.circle)

    def with_z(self, z0: float, z1: float) -> Prism:
        return Prism(self.x0, self.x1, self.y0, self.y1, z0, z1, self.circle)


def box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> Prism:
    return Prism(x0, x1, y0, y1, z0, z1, False)


def cylinder(cx: float, cy: float, r: float, z0: float, z1: float) -> Prism:
    return Prism(cx - r, cx + r, cy - r, cy + r, z0, z1, True)


def _rect_point_distance(rect: Prism, px: float, py: float) -> float:
    dx = max(rect.x0 - px, 0.0, px - rect.x1)
    dy = max(rect.y0 - py, 0.0, py - rect.y1)
    return math.hypot(dx, dy)


def point_distance(p: Prism, x: float, y: float, z: float) -> float:
    """Distance (m) from (x, y, z) to the solid ``p`` (0 inside it)."""
    dz = max(p.z0 - z, 0.0, z - p.z1)
    if p.circle:
        cx, cy = p.centre
        return math.hypot(max(math.hypot(x - cx, y - cy) - p.radius, 0.0), dz)
    return math.hypot(_rect_point_distance(p, x, y), dz)


def holds_point(p: Prism, x: float, y: float, tol: float = 0.0) -> bool:
    """Whether the footprint of ``p`` (a circle or a rectangle) holds (x, y), ``tol`` wider."""
    if p.circle:
        cx, cy = p.centre
        return (x - cx) ** 2 + (y - cy) ** 2 <= (p.radius + tol) ** 2
    return p.x0 - tol <= x <= p.x1 + tol and p.y0 - tol <= y <= p.y1 + tol


def footprints_overlap(a: Prism, b: Prism, tol: float) -> bool:
    """Whether the footprints of ``a`` and ``b`` overlap by more than ``tol``."""
    if a.x0 >= b.x1 - tol or b.x0 >= a.x1 - tol or a.y0 >= b.y1 - tol or b.y0 >= a.y1 - tol:
        return False  # bounding boxes apart: true for every pair of shapes
    if not a.circle and not b.circle:
        return True
    if a.circle and b.circle:
        (ax, ay), (bx, by) = a.centre, b.centre
        return math.hypot(ax - bx, ay - by) < a.radius + b.radius - tol
    circ, rect = (a, b) if a.circle else (b, a)
    cx, cy = circ.centre
    return _rect_point_distance(rect, cx, cy) < circ.radius - tol


def z_overlap(a: Prism, b: Prism, tol: float) -> bool:
    return min(a.z1, b.z1) - max(a.z0, b.z0) > tol


def collide(a: Prism, b: Prism, tol: float) -> bool:
    """3-D collision of two prisms (more than ``tol`` of interpenetration)."""
    return z_overlap(a, b, tol) and footprints_overlap(a, b, tol)


def overlap(a: Prism, b: Prism) -> Prism:
    """The box where the two prisms' bounding boxes meet (empty boxes have x1 < x0 etc.): a
    volume that, when they collide, holds part of each."""
    return box(max(a.x0, b.x0), min(a.x1, b.x1), max(a.y0, b.y0), min(a.y1, b.y1),
               max(a.z0, b.z0), min(a.z1, b.z1))


def footprint_contains(outer: Prism, inner: Prism, tol: float) -> bool:
    """Whether ``inner``'s footprint lies inside ``outer``'s (``tol`` of overhang allowed)."""
    if not outer.circle:
        return (inner.x0 >= outer.x0 - tol and inner.x1 <= outer.x1 + tol
                and inner.y0 >= outer.y0 - tol and inner.y1 <= outer.y1 + tol)
    ox, oy = outer.centre
    if inner.circle:
        ix, iy = inner.centre
        return math.hypot(ix - ox, iy - oy) + inner.radius <= outer.radius + tol
    corners = ((inner.x0, inner.y0), (inner.x0, inner.y1), (inner.x1, inner.y0),
               (inner.x1, inner.y1))
    return all(math.hypot(x - ox, y - oy) <= outer.radius + tol for x, y in corners)


def free_distance_x(moving: Prism, obstacle: Prism, direction: int, tol: float) -> float:
    """How far ``moving`` can slide along ``direction`` (+1 or -1) in x before it touches.

    Returns ``math.inf`` when the obstacle is not in the way (behind, beside or at another
    height) and 0 when the two already overlap.
    """
    if not z_overlap(moving, obstacle, tol):
        return math.inf
    if direction < 0:  # mirror x so that the slide is always towards +x
        moving, obstacle = _mirror_x(moving), _mirror_x(obstacle)
    if footprints_overlap(moving, obstacle, tol):
        return 0.0
    gap = _contact_gap(moving, obstacle, tol)
    if gap is None:
        return math.inf
    if gap < 0.0:  # touching (within tol) or behind: it blocks only if it lies ahead
        return 0.0 if obstacle.centre[0] > moving.centre[0] else math.inf
    return gap


def _mirror_x(p: Prism) -> Prism:
    return Prism(-p.x1, -p.x0, p.y0, p.y1, p.z0, p.z1, p.circle)


def _contact_gap(a: Prism, b: Prism, tol: float) -> float | None:
    """Translation of ``a`` along +x at which it first touches ``b`` (None: never)."""
    if not a.circle and not b.circle:
        if min(a.y1, b.y1) - max(a.y0, b.y0) <= tol:
            return None
        return b.x0 - a.x1
    # Shapes that pass within ``tol`` of each other slide by; the others stop at exact contact.
    if a.circle and b.circle:
        (ax, ay), (bx, by) = a.centre, b.centre
        reach = a.radius + b.radius
        dy = abs(ay - by)
        if dy >= reach - tol:
            return None
        return (bx - ax) - math.sqrt(reach**2 - dy**2)
    if a.circle:  # a circle sliding into a rectangle
        cx, cy = a.centre
        dy = max(b.y0 - cy, 0.0, cy - b.y1)
        r = a.radius
        if dy >= r - tol:
            return None
        return b.x0 - (cx + math.sqrt(r**2 - dy**2))
    cx, cy = b.centre  # a rectangle sliding into a circle
    dy = max(a.y0 - cy, 0.0, cy - a.y1)
    r = b.radius
    if dy >= r - tol:
        return None
    return (cx - math.sqrt(r**2 - dy**2)) - a.x1


def sweep(p: Prism, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> list[Prism]:
    """The volume ``p`` passes through on a straight move along one axis, as prisms."""
    if sum(1 for d in (dx, dy, dz) if d != 0.0) > 1:
        raise ValueError("sweep moves along one axis at a time")
    end = p.shifted(dx, dy, dz)
    if dz != 0.0 or (dx == 0.0 and dy == 0.0):
        return [p.with_z(min(p.z0, end.z0), max(p.z1, end.z1))]
    if not p.circle:
        return [box(min(p.x0, end.x0), max(p.x1, end.x1), min(p.y0, end.y0),
                    max(p.y1, end.y1), p.z0, p.z1)]
    cx, cy = p.centre
    r = p.radius
    if dx != 0.0:
        band = box(min(cx, cx + dx), max(cx, cx + dx), cy - r, cy + r, p.z0, p.z1)
    else:
        band = box(cx - r, cx + r, min(cy, cy + dy), max(cy, cy + dy), p.z0, p.z1)
    return [p, band, end]
