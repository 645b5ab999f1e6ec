"""Depth, instance segmentation and RGB images of a shelf, and target visibility.

Depth is metres along the optical axis (float32); segmentation is the object's label per pixel
with 0 for the shelf; RGB is Lambert-shaded flat colour. Visibility follows DESIGN.md §2:
visible target pixels over the pixels of the target rendered alone on the empty shelf.
Every function takes any camera pose (the ray caster's); the task measures visibility in the
level view (:func:`visibility_for`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from staxbt.config import Config, ShelfConfig
from staxbt.render.camera import Camera
from staxbt.render.raycast import FACE_SIDE, Hit, cast_prism, image_window, shelf_interior
from staxbt.world.objects import ShelfObject
from staxbt.world.state import ShelfState

SHELF_LABEL = 0  # segmentation label of the shelf (and of anything not an object)
_FACE_NORMALS = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1],
                          [0, 0, 0]], dtype=float)
LIGHT = np.array([0.25, 1.0, 0.7]) / np.linalg.norm([0.25, 1.0, 0.7])
FRONT_PANEL = np.array([90, 80, 70], dtype=float)


@dataclass(frozen=True)
class Rendering:
    """Images of one view: depth (H, W) float32 m, segmentation (H, W) int32, rgb (H, W, 3)."""

    depth: np.ndarray
    segmentation: np.ndarray
    rgb: np.ndarray | None


def state_labels(state: ShelfState) -> dict[str, int]:
    """Segmentation label of each object: 1..N in scene order, N + 1 for the target."""
    labels = {o.id: i + 1 for i, o in enumerate(state.objects)}
    labels[state.target.id] = len(state.objects) + 1
    return labels


def render_state(state: ShelfState, camera: Camera, with_rgb: bool = True) -> Rendering:
    """Render every object of ``state`` (target included) with :func:`state_labels`."""
    labels = state_labels(state)
    objects = list(state.all_objects())
    return render(objects, [labels[o.id] for o in objects], camera, state.shelf, with_rgb)


@lru_cache(maxsize=8)
def _background(camera: Camera, width: float, depth: float, height: float,
                color: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray]:
    bg_depth, face, inside = shelf_interior(camera, width, depth, height)
    shade = _shade(_FACE_NORMALS[face])
    rgb = np.where(inside[..., None], np.asarray(color, float) * shade[..., None], FRONT_PANEL)
    bg_depth.setflags(write=False)
    rgb = rgb.astype(np.uint8)
    rgb.setflags(write=False)
    return bg_depth, rgb


def shelf_background(camera: Camera, shelf: ShelfConfig) -> tuple[np.ndarray, np.ndarray]:
    """Depth (float64) and RGB of the empty shelf (read-only, cached)."""
    return _background(camera, shelf.width, shelf.depth, shelf.height, tuple(shelf.color))


def _shade(normals: np.ndarray) -> np.ndarray:
    return 0.45 + 0.55 * np.clip(normals @ LIGHT, 0.0, 1.0)


def render(objects: Sequence[ShelfObject], labels: Sequence[int], camera: Camera,
           shelf: ShelfConfig, with_rgb: bool = True) -> Rendering:
    """Z-buffer the exact ray hits of ``objects`` over the empty shelf."""
    bg_depth, bg_rgb = shelf_background(camera, shelf)
    depth = bg_depth.copy()
    seg = np.full(depth.shape, SHELF_LABEL, np.int32)
    rgb = bg_rgb.copy() if with_rgb else None
    for obj, label in zip(objects, labels, strict=True):
        hit = cast_prism(obj.prism, camera)
        if hit is None:
            continue
        window = (slice(hit.r0, hit.r1), slice(hit.c0, hit.c1))
        nearer = hit.depth < depth[window]
        if not nearer.any():
            continue
        depth[window] = np.where(nearer, hit.depth, depth[window])
        seg[window] = np.where(nearer, label, seg[window])
        if rgb is not None:
            colour = np.asarray(obj.color, float) * _hit_shade(hit)[..., None]
            rgb[window] = np.where(nearer[..., None], colour.astype(np.uint8), rgb[window])
    return Rendering(depth.astype(np.float32), seg, rgb)


def _hit_shade(hit: Hit) -> np.ndarray:
    normals = _FACE_NORMALS[hit.face]
    if hit.normal_x is not None:
        side = hit.face == FACE_SIDE
        normals = normals.copy()
        normals[..., 0] = np.where(side, hit.normal_x, normals[..., 0])
        normals[..., 1] = np.where(side, hit.normal_y, normals[..., 1])
    return _shade(normals)


def silhouette(obj: ShelfObject, camera: Camera) -> tuple[tuple[int, int, int, int], np.ndarray]:
    """The object's pixels when rendered alone: its window and a boolean mask of it."""
    hit = cast_prism(obj.prism, camera)
    if hit is None:
        return (0, 0, 0, 0), np.zeros((0, 0), bool)
    return (hit.r0, hit.r1, hit.c0, hit.c1), np.isfinite(hit.depth)


@dataclass(frozen=True)
class TargetAlone:
    """The target rendered alone on the empty shelf: its hit, its image window and which
    pixels of that window show it (visibility's denominator is ``alone.sum()``)."""

    hit: Hit
    window: tuple[int, int, int, int]
    alone: np.ndarray


def target_alone(state: ShelfState, camera: Camera) -> TargetAlone | None:
    """The target rendered alone (None when it is out of view)."""
    hit = cast_prism(state.target.prism, camera)
    if hit is None:
        return None
    bg_depth, _ = shelf_background(camera, state.shelf)
    window = (hit.r0, hit.r1, hit.c0, hit.c1)
    return TargetAlone(hit, window, hit.depth < bg_depth[hit.r0:hit.r1, hit.c0:hit.c1])


def occluder_hits(state: ShelfState, camera: Camera,
                  window: tuple[int, int, int, int]) -> Iterator[tuple[ShelfObject, Hit]]:
    """Each object of ``state`` (not the target) that some ray of ``window`` hits, with its
    hit inside that window."""
    for obj in state.objects:
        own = image_window(obj.prism, camera)
        if own is None or not _windows_meet(own, window):
            continue
        hit = cast_prism(obj.prism, camera, window=window)
        if hit is not None:
            yield obj, hit


def target_pixel_count(state: ShelfState, camera: Camera) -> int:
    """Pixels of the target rendered alone on the empty shelf (visibility's denominator)."""
    target = target_alone(state, camera)
    return 0 if target is None else int(target.alone.sum())


def target_visibility(state: ShelfState, camera: Camera) -> float:
    """Fraction of the target's pixels (rendered alone) that the other objects leave visible."""
    target = target_alone(state, camera)
    if target is None:
        return 0.0
    total = int(target.alone.sum())
    if total == 0:
        return 0.0
    nearest = np.full(target.hit.depth.shape, np.inf)
    for _, hit in occluder_hits(state, camera, target.window):
        nearest = np.minimum(nearest, hit.depth)
    visible = target.alone & (target.hit.depth < nearest)
    return float(visible.sum()) / total


def visibility_for(config: Config) -> Callable[[ShelfState], float]:
    """Target visibility from the configured camera, as a function of the state (what the
    scene generator wants)."""
    camera = Camera.from_config(config.camera)
    return lambda state: target_visibility(state, camera)


def _windows_meet(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> bool:
    return a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3]
