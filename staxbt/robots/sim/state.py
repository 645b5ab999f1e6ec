"""The true state of the ``sim`` robot, rebuilt from the physics poses after every step.

:func:`reconstruct`: an upright object (tilted less than :data:`UPRIGHT_TILT`, and a cuboid
turned less than that off a quarter turn) is snapped to its axis-aligned pose (width and depth
swapped for an odd quarter turn); any other is represented by its axis-aligned bounding box as
a cuboid, which holds all of it, so the renderer and the first-order model keep working and
never take a corner for free space. Bottoms are snapped onto what they rest on, found from
heights and footprints. An object that moved less than :data:`DEADBAND` keeps its previous
pose, so an untouched shelf stays exactly the scene.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from staxbt.world.geometry import footprints_overlap
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.state import ShelfState

# State reconstruction: snapping away the physics' sub-millimetre jitter
UPRIGHT_TILT = math.radians(5.0)  # tilted less than this: snapped upright
DEADBAND = 1e-3  # m: an object moved less than this keeps its previous pose
SUPPORT_GAP = 0.01  # m: a bottom this close above a top (or the floor) rests on it


def tilt(pose: np.ndarray) -> float:
    """Angle (rad) between a body's up axis and the world's +z."""
    return math.acos(float(np.clip(pose[2, 2], -1.0, 1.0)))


def _settled_object(obj: ShelfObject, pose: np.ndarray,
                    bounds: tuple[np.ndarray, np.ndarray]) -> ShelfObject:
    """``obj`` where the physics put it: upright and axis-aligned, or (tilted, or a cuboid
    turned off the shelf's axes) its bounding box, which holds all of it."""
    quarters = 0
    if obj.shape == "cuboid":
        yaw = math.atan2(pose[1, 0], pose[0, 0])
        quarters = round(yaw / (math.pi / 2))
        turned = abs(yaw - quarters * math.pi / 2) >= UPRIGHT_TILT
    if tilt(pose) >= UPRIGHT_TILT or (obj.shape == "cuboid" and turned):
        lo, hi = bounds
        size = tuple(float(v) for v in hi - lo)
        centre = (lo + hi) / 2
        return replace(obj, shape="cuboid", size=size,
                       position=(float(centre[0]), float(centre[1]), float(lo[2])))
    w, d, h = obj.size
    if quarters % 2:
        w, d = d, w
    x, y, z = pose[:3, 3]
    return replace(obj, size=(w, d, h), position=(float(x), float(y), float(z - h / 2)))


def reconstruct(previous: ShelfState, scene_objects: dict[str, ShelfObject],
                poses: dict[str, np.ndarray],
                bounds: dict[str, tuple[np.ndarray, np.ndarray]]) -> ShelfState:
    """A :class:`ShelfState` from the physics poses (module docstring): ``scene_objects`` are
    the objects as built (their true shapes), ``previous`` the last state reported."""
    settled = {}
    for oid, obj in scene_objects.items():
        now = _settled_object(obj, poses[oid], bounds[oid])
        before = previous.get(oid)
        same_shape = (now.shape, now.size) == (before.shape, before.size)
        if same_shape and np.linalg.norm(np.subtract(now.position, before.position)) < DEADBAND:
            now = before
        settled[oid] = now
    support, placed = _support_tree(settled)
    objects = tuple(placed[o.id] for o in previous.objects)
    return ShelfState(previous.shelf, objects, placed[previous.target.id], support)


def _support_tree(objects: dict[str, ShelfObject]) -> tuple[dict[str, str],
                                                            dict[str, ShelfObject]]:
    """What each object rests on, bottom up, and the objects with their bottoms snapped onto
    it: the floor when the bottom is within SUPPORT_GAP of it, else the object below whose
    top is nearest under the bottom among those whose footprints overlap."""
    support: dict[str, str] = {}
    placed: dict[str, ShelfObject] = {}
    for obj in sorted(objects.values(), key=lambda o: (o.bottom, o.id)):
        below = [p for p in placed.values()
                 if p.top <= obj.bottom + SUPPORT_GAP and footprints_overlap(p.prism, obj.prism,
                                                                            0.0)]
        if obj.bottom < -SUPPORT_GAP:
            # Fallen off the shelf (onto the ground or the stand): left where it lies, in the
            # floor's tree, so that the state breaks a rule rather than claim it on the shelf.
            support[obj.id], z = FLOOR, obj.bottom
        elif obj.bottom <= SUPPORT_GAP or not below:
            support[obj.id], z = FLOOR, 0.0
        else:
            base = max(below, key=lambda p: p.top)
            support[obj.id], z = base.id, base.top
        x, y, _ = obj.position
        placed[obj.id] = obj if obj.bottom == z else obj.moved_to((x, y, z))
    return support, placed


