"""Predicted segmentation masks: how a moved object would look from the camera.

The moved object's estimate is ray cast in its new place and z-tested against the current
depth image: it shows wherever it would be nearer than what is observed there now, except
where the observation shows the object itself (that view is freed by the move). DARSS's
sigma_{t+1} and the baseline's overlap both read this mask, and sigma_t reads the current
mask, so both sides of Eq. 2 measure the same thing: the columns the object visibly covers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from staxbt.render.camera import Camera
from staxbt.render.projection import column_span
from staxbt.render.raycast import cast_prism
from staxbt.world.geometry import Prism


@dataclass(frozen=True)
class View:
    """The observation the predictions are made against."""

    depth: np.ndarray  # (H, W) metres
    segmentation: np.ndarray  # (H, W) labels


def predicted_mask(view: View | None, label: int | None, moved: Prism, camera: Camera,
                   ) -> tuple[tuple[int, int, int, int], np.ndarray] | None:
    """Window (r0, r1, c0, c1) and mask of ``moved``'s visible pixels (None: none visible)."""
    hit = cast_prism(moved, camera)
    if hit is None:
        return None
    shows = np.isfinite(hit.depth)
    if view is not None:
        rows, cols = slice(hit.r0, hit.r1), slice(hit.c0, hit.c1)
        itself = view.segmentation[rows, cols] == label
        shows &= itself | (hit.depth < view.depth[rows, cols])
    if not shows.any():
        return None
    return (hit.r0, hit.r1, hit.c0, hit.c1), shows


def mask_columns(prediction: tuple[tuple[int, int, int, int], np.ndarray] | None,
                 ) -> tuple[int, int] | None:
    """First and last column of a predicted mask."""
    if prediction is None:
        return None
    (_, _, c0, _), mask = prediction
    cols = np.flatnonzero(mask.any(axis=0))
    return (c0 + int(cols[0]), c0 + int(cols[-1]))


def predicted_columns(view: View | None, label: int | None, moved: Prism, camera: Camera,
                      ) -> tuple[int, int] | None:
    """Column span of the visible mask after a move (the silhouette's without a view)."""
    if view is None:
        return column_span(moved, camera)
    return mask_columns(predicted_mask(view, label, moved, camera))
