"""Target visibility from an observation (DESIGN.md §2).

The target's pixels come from the segmentation in simulation and from an HSV colour threshold
on real RGB images, as the paper does; visibility is their count over the pixels of the target
rendered alone. A simulator supplies that denominator exactly; otherwise it is estimated as the
mean silhouette size of the target poses that explain the visible pixels.
"""

from __future__ import annotations

import numpy as np

from staxbt.config import TargetConfig
from staxbt.render.observation import Observation


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """uint8 RGB (..., 3) to HSV in OpenCV's ranges: H 0-179, S and V 0-255."""
    c = rgb.astype(np.float64) / 255.0
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    v = c.max(axis=-1)
    spread = v - c.min(axis=-1)
    s = np.where(v > 0, spread / np.where(v > 0, v, 1), 0.0)
    safe = np.where(spread > 0, spread, 1.0)
    h = np.where(v == r, (g - b) / safe % 6, np.where(v == g, (b - r) / safe + 2,
                                                       (r - g) / safe + 4))
    h = np.where(spread > 0, h * 30.0, 0.0)  # 60 degrees per sector, halved for OpenCV
    return np.stack([h, s * 255.0, v * 255.0], axis=-1)


def hsv_mask(rgb: np.ndarray, low: tuple[int, int, int], high: tuple[int, int, int]) -> np.ndarray:
    """Pixels whose HSV lies inside [low, high] (inclusive, OpenCV ranges)."""
    hsv = rgb_to_hsv(rgb)
    return np.all((hsv >= np.asarray(low)) & (hsv <= np.asarray(high)), axis=-1)


def target_mask(obs: Observation, target: TargetConfig) -> np.ndarray:
    """Visible target pixels: the segment in simulation, the HSV window otherwise."""
    if obs.target_label is not None:
        return obs.segmentation == obs.target_label
    return hsv_mask(obs.rgb, target.hsv_low, target.hsv_high)


def visibility(mask: np.ndarray, pixels_alone: float | None) -> float:
    """Visible target pixels over the pixels of the target alone (0 when unknown)."""
    visible = int(mask.sum())
    if visible == 0 or not pixels_alone:
        return 0.0
    return min(visible / float(pixels_alone), 1.0)
