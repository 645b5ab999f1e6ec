"""What a robot's camera returns: one RGB-D frame with instance segmentation.

The same :class:`Observation` comes from the first-order simulator, SAPIEN and the real Fetch,
so perception runs unchanged on any of them (the ManiSkill habit).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace

import numpy as np

from staxbt.render.camera import Camera
from staxbt.render.renderer import SHELF_LABEL, render_state, state_labels, target_pixel_count
from staxbt.world.state import ShelfState


@dataclass(frozen=True)
class Observation:
    """One frame.

    rgb (H, W, 3) uint8; depth (H, W) float32 metres along the optical axis; segmentation
    (H, W) int32 with 0 for the shelf; ``labels`` names the object behind each label (the
    segmenter's track id in simulation); ``target_label`` is the target's label when the
    segmenter knows it (simulation), else None (real images: use the HSV threshold);
    ``target_pixels_alone`` is the pixel count of the target rendered alone on the empty
    shelf, which only a simulator knows (perception estimates it otherwise).
    """

    rgb: np.ndarray
    depth: np.ndarray
    segmentation: np.ndarray
    camera: Camera
    labels: dict[int, str] = field(default_factory=dict)
    target_label: int | None = None
    target_pixels_alone: int | None = None


def observe_state(state: ShelfState, camera: Camera) -> Observation:
    """Render a simulated observation of ``state``."""
    rendering = render_state(state, camera)
    labels = state_labels(state)
    return Observation(rendering.rgb, rendering.depth, rendering.segmentation, camera,
                       {label: oid for oid, label in labels.items()}, labels[state.target.id],
                       target_pixel_count(state, camera))


def without_segmentation(obs: Observation) -> Observation:
    """The frame as a real camera gives it: no labels, no target label or pixel count (the
    segmentation image is all shelf)."""
    return replace(obs, segmentation=np.zeros(obs.depth.shape, np.int32), labels={},
                   target_label=None, target_pixels_alone=None)


def segments(segmentation: np.ndarray) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """Each object label of a segmentation image (not the shelf's) with its pixels' rows and
    columns, the pixels in raster order (row by row, columns ascending), labels ascending."""
    flat = segmentation.ravel()
    # Only the objects' pixels are sorted: the shelf is most of a frame, and no caller
    # wants its pixels.
    at = np.flatnonzero(flat != SHELF_LABEL)
    if not len(at):
        return
    order = at[stable_order(flat[at])]
    bounds = np.flatnonzero(np.diff(flat[order])) + 1
    for chunk in np.split(order, bounds):
        rows, cols = np.divmod(chunk, segmentation.shape[1])
        yield int(flat[chunk[0]]), rows, cols


def stable_order(keys: np.ndarray) -> np.ndarray:
    """``np.argsort(keys, kind="stable")`` of integer keys: ties in index order. Keys that
    fit 16 bits are sorted as such, by numpy's radix sort: several times faster than its
    merge sort of wider integers, on every frame's labels."""
    if len(keys) and keys.min() >= 0 and keys.max() < 1 << 16:
        keys = keys.astype(np.uint16)
    return np.argsort(keys, kind="stable")

