"""The arm against the shelf: the shelf as boxes, the links as spheres and boxes.

The shelf is its walls, floor, ceiling, back, the front frame around the opening and the stand
beneath, each an axis-aligned box in the shelf frame (metres). A link is what its URDF
collision shapes say: spheres stay spheres, a long cylinder (half length > radius, the arm's
capsules) becomes a chain of spheres along its axis, closed by a sphere at each end (so it is
read as the capsule it stands for), and boxes and blunt cylinders (the base, the suction cup)
become oriented boxes. A sphere chain spaced at a quarter of its radius undercuts the capsule by
under 1 % of the radius, which the collision margin covers.

Objects on the shelf are not checked here: the first-order model checks the carried object's
swept path and the tool's corridor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from staxbt.config import ShelfConfig
from staxbt.world.geometry import Prism


@dataclass(frozen=True)
class ShelfBox:
    """One axis-aligned part of the shelf: ``lo``/``hi`` corners in the shelf frame (m)."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    @classmethod
    def of_prism(cls, name: str, p: Prism) -> ShelfBox:
        """A prism's bounding box (a cylinder's too), named ``name``."""
        return cls(name, (p.x0, p.y0, p.z0), (p.x1, p.y1, p.z1))


def shelf_boxes(shelf: ShelfConfig, elevation: float) -> list[ShelfBox]:
    """The shelf's solid parts; ``elevation`` is the floor's height above the ground (m)."""
    x0, x1 = shelf.x_range
    y0, y1 = shelf.y_range
    h, t = shelf.height, shelf.wall_thickness
    f, fd = shelf.frame_width, shelf.frame_depth
    return [
        ShelfBox("floor", (x0 - t, y0 - t, -t), (x1 + t, y1, 0.0)),
        ShelfBox("ceiling", (x0 - t, y0 - t, h), (x1 + t, y1, h + t)),
        ShelfBox("left wall", (x0 - t, y0 - t, -t), (x0, y1, h + t)),
        ShelfBox("right wall", (x1, y0 - t, -t), (x1 + t, y1, h + t)),
        ShelfBox("back wall", (x0 - t, y0 - t, -t), (x1 + t, y0, h + t)),
        ShelfBox("front frame, left", (x0 - f, y1, -f), (x0, y1 + fd, h + f)),
        ShelfBox("front frame, right", (x1, y1, -f), (x1 + f, y1 + fd, h + f)),
        ShelfBox("front frame, top", (x0 - f, y1, h), (x1 + f, y1 + fd, h + f)),
        ShelfBox("front frame, bottom", (x0 - f, y1, -f), (x1 + f, y1 + fd, 0.0)),
        ShelfBox("stand", (x0 - f, y0 - t, -elevation), (x1 + f, y1 + fd, -f)),
    ]


@dataclass(frozen=True)
class LinkGeometry:
    """A link's collision primitives in its own frame: spheres (N) and oriented boxes (M)."""

    link: str
    sphere_centres: np.ndarray  # (N, 3) m
    sphere_radii: np.ndarray  # (N,) m
    box_poses: np.ndarray  # (M, 4, 4) box centre frames
    box_half_sizes: np.ndarray  # (M, 3) m


class PrimitiveBuilder:
    """Collects one link's primitives; cylinders become capsules or boxes (module docstring)."""

    def __init__(self, link: str) -> None:
        self.link = link
        self._centres: list[np.ndarray] = []
        self._radii: list[float] = []
        self._boxes: list[np.ndarray] = []
        self._halves: list[np.ndarray] = []

    def sphere(self, pose: np.ndarray, radius: float) -> None:
        self._centres.append(pose[:3, 3].copy())
        self._radii.append(radius)

    def box(self, pose: np.ndarray, half_size: Sequence[float]) -> None:
        self._boxes.append(pose.copy())
        self._halves.append(np.asarray(half_size, dtype=float))

    def cylinder(self, pose: np.ndarray, radius: float, half_length: float, axis: int) -> None:
        """A cylinder along its frame's ``axis`` (0, 1 or 2), centred on the frame's origin."""
        if half_length <= radius:
            half = np.full(3, radius)
            half[axis] = half_length
            self.box(pose, half)
            return
        direction = pose[:3, axis]
        n = int(np.ceil(2 * half_length / (radius / 4))) + 1
        for s in np.linspace(-half_length, half_length, n):
            self._centres.append(pose[:3, 3] + s * direction)
            self._radii.append(radius)

    def build(self) -> LinkGeometry:
        return LinkGeometry(
            self.link,
            np.array(self._centres, dtype=float).reshape(-1, 3),
            np.array(self._radii, dtype=float),
            np.array(self._boxes, dtype=float).reshape(-1, 4, 4),
            np.array(self._halves, dtype=float).reshape(-1, 3),
        )


class ShelfCollider:
    """Tests a set of links, posed in the shelf frame, against the shelf's boxes."""

    def __init__(self, links: Sequence[LinkGeometry], boxes: Sequence[ShelfBox],
                 margin: float) -> None:
        self.link_names = [g.link for g in links]
        self.box_names = [b.name for b in boxes]
        self.margin = margin
        self._lo = np.array([b.lo for b in boxes], dtype=float)
        self._hi = np.array([b.hi for b in boxes], dtype=float)
        self._box_centre = (self._lo + self._hi) / 2
        self._box_half = (self._hi - self._lo) / 2
        self._sphere_link = np.concatenate(
            [np.full(len(g.sphere_radii), i) for i, g in enumerate(links)]).astype(int)
        self._sphere_centres = np.concatenate([g.sphere_centres for g in links])
        self._sphere_radii = np.concatenate([g.sphere_radii for g in links])
        # Each link's spheres inside one bounding sphere (link frame): a box no link's bound
        # reaches meets none of its spheres, and most of a plan's tests end there.
        self._bound_centres = np.zeros((len(links), 3))
        self._bound_radii = np.full(len(links), -np.inf)
        for i, g in enumerate(links):
            if len(g.sphere_radii):
                c = g.sphere_centres.mean(axis=0)
                self._bound_centres[i] = c
                self._bound_radii[i] = float(np.max(_lengths(g.sphere_centres - c)
                                                    + g.sphere_radii)) + 1e-9
        self._obb_link = np.concatenate(
            [np.full(len(g.box_half_sizes), i) for i, g in enumerate(links)]).astype(int)
        self._obb_poses = np.concatenate([g.box_poses for g in links])
        self._obb_half = np.concatenate([g.box_half_sizes for g in links])
        self._obb_bound = np.linalg.norm(self._obb_half, axis=1)[:, None] + margin

    def first_hit(self, link_poses: np.ndarray) -> tuple[str, str] | None:
        """(link, shelf part) of a contact, or None; ``link_poses`` (L, 4, 4) in link order."""
        hit = self._sphere_hit(link_poses)
        if hit is None:
            hit = self._box_hit(link_poses)
        return hit

    def _sphere_hit(self, link_poses: np.ndarray) -> tuple[str, str] | None:
        if len(self._sphere_radii) == 0:
            return None
        near = self._near_bounds(link_poses)  # (L, B)
        links, boxes = near.any(axis=1), near.any(axis=0)
        if not links.any():
            return None
        spheres = links[self._sphere_link]
        owner = self._sphere_link[spheres]
        frames = link_poses[owner]
        centres = np.einsum("nij,nj->ni", frames[:, :3, :3], self._sphere_centres[spheres])
        centres += frames[:, :3, 3]
        distance = _box_distances(centres, self._lo[boxes], self._hi[boxes])
        touching = distance < self._sphere_radii[spheres][:, None] + self.margin
        if not touching.any():
            return None
        i, k = np.argwhere(touching)[0]  # the first sphere, then box, as over all of them
        return self.link_names[owner[i]], self.box_names[np.flatnonzero(boxes)[k]]

    def _near_bounds(self, link_poses: np.ndarray) -> np.ndarray:
        """(L, B): whether link l's bounding sphere reaches box b."""
        centres = np.einsum("lij,lj->li", link_poses[:, :3, :3], self._bound_centres)
        centres += link_poses[:, :3, 3]
        reach = self._bound_radii[:, None] + self.margin
        return _box_distances(centres, self._lo, self._hi) < reach

    def _box_hit(self, link_poses: np.ndarray) -> tuple[str, str] | None:
        if len(self._obb_half) == 0:
            return None
        frames = link_poses[self._obb_link] @ self._obb_poses
        rot, centre = frames[:, :3, :3], frames[:, :3, 3]
        # Broad phase: only pairs whose bounding spheres touch go through the exact test.
        near = np.argwhere(_box_distances(centre, self._lo, self._hi) < self._obb_bound)
        if len(near) == 0:
            return None
        m, k = near[:, 0], near[:, 1]
        axes = _separating_axes(rot[m])  # (P, 15, 3), unit or zero
        r_obb = _obb_radius(axes, rot[m], self._obb_half[m])  # (P, 15)
        r_box = np.abs(axes) @ self._box_half[k][:, :, None]  # (P, 15, 1)
        offset = centre[m] - self._box_centre[k]  # (P, 3)
        dist = np.abs(np.einsum("pak,pk->pa", axes, offset))  # (P, 15)
        valid = np.linalg.norm(axes, axis=2) > 0.5  # parallel edges give no cross axis
        separated = (dist > r_box[:, :, 0] + r_obb + self.margin) & valid
        touching = ~separated.any(axis=1)
        if not touching.any():
            return None
        i = int(np.argmax(touching))
        return self.link_names[self._obb_link[m[i]]], self.box_names[k[i]]


def _box_distances(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, B): each point's distance to each axis-aligned box (0 inside it)."""
    gap = np.maximum(lo[None] - points[:, None], 0.0)
    gap += np.maximum(points[:, None] - hi[None], 0.0)
    return _lengths(gap)


def _lengths(v: np.ndarray) -> np.ndarray:
    """Lengths along the last axis: ``np.linalg.norm(v, axis=-1)``'s arithmetic (to the bit)
    without its checks."""
    return np.sqrt(np.add.reduce(v * v, axis=-1))


def _obb_radius(axes: np.ndarray, rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Half extent of each oriented box projected on each of its axes: (M, 15)."""
    along = np.abs(np.einsum("mak,mkj->maj", axes, rot))  # |axis · box axis j|
    return np.einsum("maj,mj->ma", along, half)


def _separating_axes(rot: np.ndarray) -> np.ndarray:
    """The 15 candidate axes of the box-vs-box separating-axis test, normalised (M, 15, 3)."""
    m = rot.shape[0]
    world = np.broadcast_to(np.eye(3), (m, 3, 3))
    own = np.swapaxes(rot, 1, 2)  # rows are the box's axes
    cross = np.cross(world[:, :, None, :], own[:, None, :, :]).reshape(m, 9, 3)
    norm = np.linalg.norm(cross, axis=2, keepdims=True)
    cross = np.where(norm > 1e-9, cross / np.maximum(norm, 1e-12), 0.0)
    return np.concatenate([world, own, cross], axis=1)
