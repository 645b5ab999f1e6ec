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


def label_means(labels: np.ndarray, planes: np.ndarray, n: int) -> np.ndarray:
    """(n, C) mean of each label 0..n-1 (0 where a label is absent) of ``planes``: the values
    as (C, H*W) contiguous float64 (:func:`planes_of`), which bincount reads without copying."""
    flat = labels.ravel().astype(np.intp, copy=False)  # once, not once per bincount
    sums = np.stack([np.bincount(flat, plane, n) for plane in planes], axis=1)
    return sums / np.maximum(np.bincount(flat, minlength=n), 1)[:, None]


def planes_of(values: np.ndarray) -> np.ndarray:
    """(H, W, C) values as (C, H*W) contiguous float64 planes, for :func:`label_means`."""
    return np.ascontiguousarray(values.reshape(-1, values.shape[-1]).T, dtype=np.float64)


def median(values: np.ndarray) -> float:
    """``np.median`` of finite values, to the bit, without its overhead (most of its time on
    the few hundred values of one segment's face or column)."""
    v = np.sort(values, axis=None)
    n = len(v)
    if not n:
        return float("nan")
    return float((v[(n - 1) // 2] + v[n // 2]) / 2)


def channel_norm(x: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(x, axis=-1)`` of three channels, to the bit, summed channel by channel:
    an order of magnitude faster on images than a reduction over a short last axis."""
    a, b, c = x[..., 0], x[..., 1], x[..., 2]
    return np.sqrt(a * a + b * b + c * c)

