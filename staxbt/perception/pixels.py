"""Per-pixel helpers the segmenter and the rectification share."""

from __future__ import annotations

from typing import Any

import numpy as np


def shifted(image: np.ndarray, dr: int, dc: int, fill: Any) -> np.ndarray:
    """``image[r + dr, c + dc]`` at every pixel (r, c), ``fill`` beyond the border."""
    out = np.full_like(image, fill)
    h, w = image.shape[:2]
    out[max(-dr, 0):h - max(dr, 0), max(-dc, 0):w - max(dc, 0)] = \
        image[max(dr, 0):h - max(-dr, 0), max(dc, 0):w - max(-dc, 0)]
    return out


def label_means(labels: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """(n, C) mean of ``values`` (H, W, C) over each label 0..n-1 (0 where a label is absent)."""
    flat = labels.ravel()
    sums = np.stack([np.bincount(flat, values[..., c].ravel().astype(np.float64), n)
                     for c in range(values.shape[-1])], axis=1)
    return sums / np.maximum(np.bincount(flat, minlength=n), 1)[:, None]
