"""Rectifying a frame from any camera pose into the design's level view.

Perception, the occupancy distributions and the policies reason in the level view of
DESIGN.md §2 (an image column is a vertical plane of the shelf). A camera elsewhere, the Fetch's
head camera tilted down at the shelf from 1.1 m, is brought into that view instead of
generalising every computation: each pixel with depth becomes a shelf-frame point (the camera's
pose), and the points are drawn into the level view with a z-buffer, carrying their colour and
their segment's label.

What the view then lacks: pixels no point lands on. A hole between samples of one surface (the
two views sample it at different rates) is filled from its neighbours; anything larger (what
the level view would see and the camera does not, and the camera's own dropouts) has no depth
and takes the label of its neighbour nearest in depth, so depth restoration redraws it from
that segment's fitted surfaces, as it does a dropout. ``benchmarks/bench_segmentation.py``
measures the share of the opening left without depth and the visibility error it costs.

A rectified frame is never exact: each point lands up to half a pixel from its pixel's centre
ray. :func:`effective_sensor` is the sensor model perception then assumes.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from staxbt.config import SensorConfig
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation
from staxbt.render.sensor import depth_metres

RESAMPLING_PX = 0.5  # the most a point lands from its pixel's centre ray
SAME_SURFACE = 0.02  # m: neighbours this close in depth fill the hole between them
_ROUNDS = 6  # rounds of label spreading into holes (pixels from a measured neighbour)


def needs_rectifying(camera: Camera, view: Camera) -> bool:
    """Whether frames of ``camera`` must be drawn into ``view`` first."""
    return camera != view


def effective_sensor(sensor: SensorConfig) -> SensorConfig:
    """The sensor model of a rectified frame: the camera's, with the resampling's half pixel
    of lateral error added. An exact frame, rectified, becomes a lidar's without noise or bias
    (the ``l515`` model's terms at zero) with that lateral error and half a millimetre per
    metre of depth error (a point off its ray on a slanted surface)."""
    if sensor.model == "carmine":
        return replace(sensor, carmine_lateral_px=float(np.hypot(sensor.carmine_lateral_px,
                                                                  RESAMPLING_PX)))
    if sensor.model == "l515":
        return replace(sensor, l515_lateral_px=float(np.hypot(sensor.l515_lateral_px,
                                                               RESAMPLING_PX)))
    return replace(sensor, model="l515", l515_noise_per_m=5e-4, l515_bias=0.0,
                   l515_lateral_px=RESAMPLING_PX, l515_flying_pixels=0.0, l515_edge_dropout=0.0,
                   quantum=1e-5)


def rectify(obs: Observation, segmentation: np.ndarray, view: Camera) -> Observation:
    """``obs`` (any camera) drawn into the level ``view``: depth float32 metres with NaN for
    no depth, RGB, and ``segmentation``'s labels carried along."""
    z = depth_metres(obs.depth)
    valid = np.isfinite(z)
    points = obs.camera.unproject(np.where(valid, z, 0.0))[valid]
    u, v, d = view.project(points)
    inside = (d > 0) & (u >= 0) & (u < view.width) & (v >= 0) & (v < view.height)
    col = np.floor(u[inside]).astype(np.int64)
    row = np.floor(v[inside]).astype(np.int64)
    d = d[inside]
    # The z-buffer: per view pixel, the nearest point (sorted by depth, first of each pixel).
    order = np.argsort(d, kind="stable")
    pixel = row[order] * view.width + col[order]
    pixel, first = np.unique(pixel, return_index=True)
    src = order[first]
    shape = (view.height, view.width)
    depth = np.full(view.height * view.width, np.nan)
    depth[pixel] = d[src]
    labels = np.zeros(view.height * view.width, np.int32)
    labels[pixel] = segmentation[valid][inside][src]
    rgb = np.zeros((view.height * view.width, 3), np.uint8)
    if obs.rgb is not None:
        rgb[pixel] = obs.rgb[valid][inside][src]
    depth, labels, rgb = _fill_gaps(depth.reshape(shape), labels.reshape(shape),
                                    rgb.reshape(*shape, 3))
    labels = _spread_labels(labels, depth)
    return Observation(rgb, depth.astype(np.float32), labels, view)


def _fill_gaps(depth: np.ndarray, labels: np.ndarray,
               rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixels between two samples of one surface (left and right, or above and below, close
    in depth and of one label) take their mean."""
    hole = np.isnan(depth)
    depth, labels, rgb = depth.copy(), labels.copy(), rgb.copy()
    for axis in (1, 0):
        a = [slice(None), slice(None)]
        b = [slice(None), slice(None)]
        m = [slice(None), slice(None)]
        a[axis], m[axis], b[axis] = slice(0, -2), slice(1, -1), slice(2, None)
        a, m, b = tuple(a), tuple(m), tuple(b)
        with np.errstate(invalid="ignore"):
            fill = hole[m] & (np.abs(depth[a] - depth[b]) < SAME_SURFACE) & \
                (labels[a] == labels[b])
        fill &= np.isnan(depth[m])
        depth[m] = np.where(fill, (depth[a] + depth[b]) / 2, depth[m])
        labels[m] = np.where(fill, labels[a], labels[m])
        mean = ((rgb[a].astype(np.uint16) + rgb[b]) // 2).astype(np.uint8)
        rgb[m] = np.where(fill[..., None], mean, rgb[m])
    return depth, labels, rgb


def _spread_labels(labels: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Pixels without depth take the label of the neighbour nearest in depth, round by round
    from the measured ones (the conservative choice: a hole beside an object is the object,
    so no target pose is ruled out by what was never seen)."""
    labels = labels.copy()
    known = ~np.isnan(depth)
    near = np.where(known, depth, np.inf)
    h, w = labels.shape
    for _ in range(_ROUNDS):
        todo = ~known
        if not todo.any():
            break
        best = np.full(labels.shape, np.inf)
        pick, got = labels.copy(), np.zeros(labels.shape, bool)
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            src_r = slice(max(dr, 0), h + min(dr, 0))
            dst_r = slice(max(-dr, 0), h - max(dr, 0))
            src_c = slice(max(dc, 0), w + min(dc, 0))
            dst_c = slice(max(-dc, 0), w - max(dc, 0))
            nk = np.zeros(labels.shape, bool)
            nk[dst_r, dst_c] = known[src_r, src_c]
            nd = np.full(labels.shape, np.inf)
            nd[dst_r, dst_c] = near[src_r, src_c]
            nl = np.zeros_like(labels)
            nl[dst_r, dst_c] = labels[src_r, src_c]
            better = todo & nk & (nd < best)
            best = np.where(better, nd, best)
            pick = np.where(better, nl, pick)
            got |= better
        labels = pick
        near = np.where(got, best, near)
        known = known | got
    return labels
