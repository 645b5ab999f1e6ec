"""The hand: the links whose place the tool centre point alone decides.

Every motion keeps the tool in the working orientation (:mod:`staxbt.motion.tool`), so the links
rigidly fixed to it — ``wrist_roll_link``, ``gripper_link`` (the palm, 14 cm wide) and the tool
itself — stand at the same offsets from the TCP whatever joints the IK chooses, and so does
``wrist_flex_link``: its capsule lies along the wrist-roll axis, so turning that joint leaves it
in place. Whether these links meet the shelf or an object along a tool path is therefore a
question about the path alone, answered without any IK: the cheap check a policy's actions can
be filtered with before ranking (:func:`staxbt.robots.reach.reach_filter`), exact at the same
places the planner checks (IK knots every ``[motion] ik_step``).

In the working orientation every box of these links is axis-aligned in the shelf frame (the
rotation is a signed permutation), so each check is spheres and boxes against boxes.

Units: metres; positions in the shelf frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from staxbt.motion.collision import LinkGeometry, ShelfBox
from staxbt.motion.path import Segment

HAND_LINKS = ("wrist_flex_link", "wrist_roll_link", "gripper_link", "bluction_link")


@dataclass(frozen=True)
class Hand:
    """The hand's primitives as offsets from the TCP in the working orientation: spheres
    (centre offsets (N, 3), radii (N,)) and axis-aligned boxes (lo, hi offsets (M, 3)), each
    with the index of its link in ``links``."""

    links: tuple[str, ...]
    sphere_offsets: np.ndarray
    sphere_radii: np.ndarray
    sphere_link: np.ndarray
    box_lo: np.ndarray
    box_hi: np.ndarray
    box_link: np.ndarray

    @classmethod
    def from_links(cls, geometries: Sequence[LinkGeometry],
                   link_in_tcp: Sequence[np.ndarray], rotation: np.ndarray) -> Hand:
        """The hand from its links' geometry and their poses in the TCP frame; ``rotation``
        is the TCP frame's in the shelf frame (the working orientation)."""
        offsets, radii, sphere_link, lo, hi, box_link = [], [], [], [], [], []
        for i, (g, pose) in enumerate(zip(geometries, link_in_tcp, strict=True)):
            for centre, radius in zip(g.sphere_centres, g.sphere_radii, strict=True):
                offsets.append(rotation @ (pose[:3, :3] @ centre + pose[:3, 3]))
                radii.append(radius)
                sphere_link.append(i)
            for box_pose, half in zip(g.box_poses, g.box_half_sizes, strict=True):
                frame = pose @ box_pose
                centre = rotation @ frame[:3, 3]
                # The box's extent along the shelf's axes (exact when it is axis-aligned).
                extent = np.abs(rotation @ frame[:3, :3]) @ half
                lo.append(centre - extent)
                hi.append(centre + extent)
                box_link.append(i)
        return cls(tuple(g.link for g in geometries), np.array(offsets).reshape(-1, 3),
                   np.array(radii, dtype=float), np.array(sphere_link, dtype=int),
                   np.array(lo).reshape(-1, 3), np.array(hi).reshape(-1, 3),
                   np.array(box_link, dtype=int))

    def first_hit(self, tcps: np.ndarray, boxes: Sequence[ShelfBox], margin: float,
                  skip: set[tuple[str, str]] | None = None) -> tuple[int, str, str] | None:
        """(sample index, link, box name) of the first TCP position in ``tcps`` (S, 3) at which
        a hand link comes within ``margin`` of a box, or None. ``skip`` holds (link, box)
        pairs not to check."""
        if len(boxes) == 0 or len(tcps) == 0:
            return None
        lo = np.array([b.lo for b in boxes], dtype=float)
        hi = np.array([b.hi for b in boxes], dtype=float)
        names = [b.name for b in boxes]
        allowed = self._allowed(names, skip)
        centres = tcps[:, None, :] + self.sphere_offsets[None]  # (S, N, 3)
        gap = np.maximum(lo[None, None] - centres[:, :, None], 0.0)
        gap += np.maximum(centres[:, :, None] - hi[None, None], 0.0)
        spheres = np.linalg.norm(gap, axis=3) < (self.sphere_radii + margin)[None, :, None]
        spheres &= allowed[0][None]
        b_lo = tcps[:, None, :] + self.box_lo[None]  # (S, M, 3)
        b_hi = tcps[:, None, :] + self.box_hi[None]
        apart = (b_lo[:, :, None] > hi[None, None] + margin) | \
                (b_hi[:, :, None] < lo[None, None] - margin)
        boxes_hit = ~apart.any(axis=3) & allowed[1][None]
        first = _first(spheres, self.sphere_link), _first(boxes_hit, self.box_link)
        hits = [h for h in first if h is not None]
        if not hits:
            return None
        sample, link, box = min(hits)
        return sample, self.links[link], names[box]

    def _allowed(self, names: list[str],
                 skip: set[tuple[str, str]] | None) -> tuple[np.ndarray, np.ndarray]:
        """Which (primitive, box) pairs are checked: (N, K) for spheres, (M, K) for boxes."""
        spheres = np.ones((len(self.sphere_radii), len(names)), dtype=bool)
        boxes = np.ones((len(self.box_lo), len(names)), dtype=bool)
        for link, box in skip or ():
            if link in self.links and box in names:
                i, k = self.links.index(link), names.index(box)
                spheres[self.sphere_link == i, k] = False
                boxes[self.box_link == i, k] = False
        return spheres, boxes


def _first(hit: np.ndarray, owner: np.ndarray) -> tuple[int, int, int] | None:
    """(sample, link index, box) of the earliest hit in ``hit`` (S, P, K)."""
    if not hit.any():
        return None
    s, p, k = np.argwhere(hit)[0]
    return int(s), int(owner[p]), int(k)


def path_samples(segments: Sequence[Segment], step: float) -> tuple[np.ndarray, list[str]]:
    """TCP positions along ``segments`` every ``step`` of path length (each segment's ends
    included; the planner's ``[motion] ik_step``), and the segment each lies in."""
    points, names = [], []
    for segment in segments:
        start, end = np.array(segment.start), np.array(segment.end)
        n = max(1, math.ceil(segment.length / step))
        s = np.linspace(0.0, 1.0, n + 1)
        points.append(start + np.outer(s, end - start))
        names += [segment.name] * len(s)
    return np.concatenate(points), names
