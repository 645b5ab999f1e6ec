"""Target visibility from an observation (DESIGN.md §2).

The target's pixels come from the segmentation in simulation and from an HSV colour threshold
on real RGB images, as the paper does; visibility is their count over the pixels of the target
rendered alone. A simulator supplies that denominator exactly; otherwise it is estimated as the
mean silhouette size of the target poses that explain the visible pixels.
"""

from __future__ import annotations

import cv2
import numpy as np

from staxbt.config import TargetConfig
from staxbt.render.observation import Observation


def hsv_mask(rgb: np.ndarray, low: tuple[int, int, int], high: tuple[int, int, int]) -> np.ndarray:
    """Pixels whose HSV (OpenCV's ranges: H 0-179, S and V 0-255) lies in [low, high]."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb, dtype=np.uint8), cv2.COLOR_RGB2HSV)
    return cv2.inRange(hsv, np.asarray(low, np.uint8), np.asarray(high, np.uint8)) > 0


def _without_specks(mask: np.ndarray, smallest: int) -> np.ndarray:
    """The mask less its connected pieces under ``smallest`` pixels (noise, not the target)."""
    if smallest <= 1 or not mask.any():
        return mask
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = np.zeros(n, bool)
    keep[1:] = stats[1:, cv2.CC_STAT_AREA] >= smallest
    return keep[labels]


def target_mask(obs: Observation, target: TargetConfig) -> np.ndarray:
    """Visible target pixels: the segment in simulation, the HSV window otherwise."""
    if obs.target_label is not None:
        return obs.segmentation == obs.target_label
    return _without_specks(hsv_mask(obs.rgb, target.hsv_low, target.hsv_high),
                           target.smallest_patch)


def target_segments(obs: Observation, mask: np.ndarray) -> set[int]:
    """Labels of the segments that are mostly target-coloured (the target, not an object)."""
    if obs.target_label is not None:
        return {obs.target_label}
    if not mask.any():
        return set()
    seg = obs.segmentation.ravel()
    total = np.bincount(seg)
    green = np.bincount(seg[mask.ravel()], minlength=len(total))
    return {int(label) for label in np.flatnonzero(green * 2 > np.maximum(total, 1))}


def visibility(mask: np.ndarray, pixels_alone: float | None) -> float:
    """Visible target pixels over the pixels of the target alone (0 when unknown)."""
    visible = int(mask.sum())
    if visible == 0 or not pixels_alone:
        return 0.0
    return min(visible / float(pixels_alone), 1.0)
