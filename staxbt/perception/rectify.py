"""Rectifying a frame from any camera pose into the design's level view.

Perception, the occupancy distributions and the policies reason in the level view of
DESIGN.md §2 (an image column is a vertical plane of the shelf). A camera elsewhere, the Fetch's
head camera tilted down at the shelf from 1.1 m, is brought into that view instead of
generalising every computation: each pixel with depth becomes a shelf-frame point (the camera's
pose), and the points are drawn into the level view with a z-buffer, carrying their colour and
their segment's label.

What the view then lacks: pixels no point lands on. A hole between samples of one surface (the
two views sample it at different rates) is looked up in the source image, and so is a pixel
that a point from behind such a surface landed on (a surface nearer on both sides of it: the
head camera samples a front face more sparsely than the level view, and the target behind the
face would show through); anything else (what the level view would see and the camera does
not, such a gap the source image does not fill, and the camera's own dropouts) has no depth
and takes the label of its neighbour nearest in depth, so depth restoration redraws it from
that segment's fitted surfaces, as it does a dropout. ``benchmarks/bench_segmentation.py``
measures the share of the opening left without depth and the visibility error it costs.

A rectified frame is never exact: each point lands up to half a pixel from its pixel's centre
ray. :func:`effective_sensor` is the sensor model perception then assumes.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
from scipy.ndimage import find_objects

from staxbt.config import SensorConfig
from staxbt.perception.pixels import median
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation
from staxbt.render.sensor import axial_sigma, depth_metres

RESAMPLING_PX = 0.5  # the most a point lands from its pixel's centre ray
STRAY = 0.003  # m: the least disagreement with its neighbours that drops a reading
TOP_BAND = 0.004  # m: how far below a segment's top its points count as its top face
EDGE_STEP = 0.012  # m: a neighbour this much nearer is another surface
NEAR_PX = 3  # the occupancy's conservative neighbourhood (pixels each way)
GAP_PX = 2  # a hole this many pixels from a sample is looked up in the source image
GAP_REACH = 4  # a point with a nearer surface this close on both sides may be in its gap
_TOP_PIXELS = 8  # a top face seen in fewer pixels bounds nothing
_ROUNDS = 6  # rounds of label spreading into holes (pixels from a measured neighbour)
_FOUR = ((0, 1), (0, -1), (1, 0), (-1, 0))  # 4-neighbour offsets (rows, columns)


def needs_rectifying(camera: Camera, view: Camera) -> bool:
    """Whether frames of ``camera`` must be drawn into ``view`` first."""
    return camera != view


def effective_sensor(sensor: SensorConfig, resampled: bool = True) -> SensorConfig:
    """The sensor model perception assumes for a frame that is no longer the camera's exact
    one: resampled (a rectified frame: the camera's model with the resampling's half pixel of
    lateral error added) or cut by RGB-D segmentation (a pixel's label may be its
    neighbour's). An exact frame is then taken for a ``carmine`` frame (the Fetch's camera):
    its tolerances, measured to hold on such frames, cover a segmenter's or a resampling's
    slips, which the exact-frame tolerances (tenths of a millimetre) do not."""
    if sensor.model == "ideal":
        sensor = replace(sensor, model="carmine")
    if not resampled:
        return sensor
    if sensor.model == "carmine":
        return replace(sensor, carmine_lateral_px=float(np.hypot(sensor.carmine_lateral_px,
                                                                  RESAMPLING_PX)))
    return replace(sensor, l515_lateral_px=float(np.hypot(sensor.l515_lateral_px,
                                                           RESAMPLING_PX)))


def rectify(obs: Observation, segmentation: np.ndarray, view: Camera,
            sensor: SensorConfig | None = None) -> Observation:
    """``obs`` (any camera) drawn into the level ``view``: depth float32 metres with NaN for
    no depth, RGB, and ``segmentation``'s labels carried along. ``sensor``: the camera's
    noise model, to leave out readings that disagree with their own segment around them."""
    z = depth_metres(obs.depth)
    # Strays, borrowed depths and faces turned away are objects' pixels (read with their own
    # segment's neighbours): they are looked for in the objects' box of the frame alone.
    box = _objects_box(segmentation)
    seg = segmentation[box]
    if sensor is not None and sensor.model != "ideal" and seg.size:
        z[box] = _without_strays(z[box], seg, sensor)
    measured = np.isfinite(z)
    if seg.size:
        z[box] = _borrowed_depth(z[box], seg)
    valid = np.isfinite(z)
    points = obs.camera.unproject(np.where(valid, z, 0.0))
    usable = valid.copy()
    if seg.size:
        usable[box] &= ~_faces_away(points[box], valid[box], seg, view)
    source = np.flatnonzero(usable.ravel())
    depth, src = _splat(_gather(points, source), view)
    hit = src >= 0
    src = np.where(hit, source[np.maximum(src, 0)], -1)
    gaps = _in_gaps(depth, view)
    nearest = _nearest_within(_image(np.where(gaps, np.nan, depth), view), GAP_PX)
    # A gap the source image does not show the nearer surface in stays a hole: what is behind
    # a surface on both sides is not taken for seen.
    src = _fill_from_source(nearest, np.where(gaps, -1, src), usable, points, obs.camera, view)
    have = src >= 0
    shape = (view.height, view.width)
    depth_out = np.full(view.height * view.width, np.nan)
    picked = src[have]
    chosen = _gather(points, picked)
    _, _, d = view.project(chosen)
    # On a top face the view's ray is what must meet the face's height: the chosen point is
    # up to half a pixel off it, which on a face seen at a grazing angle is centimetres of
    # depth and, read back along the ray, millimetres of height.
    rows = np.flatnonzero(have) // view.width
    slope = view.ray_slopes()[1][rows]
    flat = _horizontal(points).ravel()[picked] & (slope < -1e-3)
    with np.errstate(divide="ignore", invalid="ignore"):
        along = (chosen[:, 2] - view.position[2]) / slope
    d = np.where(flat & (along > 0), along, d)
    # A borrowed depth only places a pixel's colour and label; the view gets no depth there.
    depth_out[have] = np.where(measured.ravel()[picked], d, np.nan)
    labels = np.zeros(view.height * view.width, np.int32)
    labels[have] = segmentation.ravel()[picked]
    depth_out = depth_out.reshape(shape)
    labels = _spread_labels(labels.reshape(shape), depth_out, have.reshape(shape))
    return Observation(_colours(obs.rgb, have, picked, shape), depth_out.astype(np.float32),
                       labels, view)


def _colours(rgb: np.ndarray | None, have: np.ndarray, picked: np.ndarray,
             shape: tuple[int, int]) -> np.ndarray:
    """The view's RGB: source pixel ``picked`` at each ``have`` pixel, black elsewhere. Plane by
    plane: a masked write of (N, 3) rows runs several times slower."""
    planes = []
    for k in range(3):
        plane = np.zeros(have.shape, np.uint8)
        if rgb is not None:
            plane[have] = rgb[..., k].ravel()[picked]
        planes.append(plane.reshape(shape))
    return np.stack(planes, axis=-1)


def _objects_box(segmentation: np.ndarray) -> tuple[slice, slice]:
    """The bounding box of the objects' pixels (labels above 0) and one pixel round it; an
    empty box when there are none."""
    rows = np.flatnonzero(segmentation.any(axis=1))
    cols = np.flatnonzero(segmentation.any(axis=0))
    if not len(rows):
        return slice(0, 0), slice(0, 0)
    h, w = segmentation.shape
    return (slice(max(rows[0] - 1, 0), min(rows[-1] + 2, h)),
            slice(max(cols[0] - 1, 0), min(cols[-1] + 2, w)))


def _gather(points: np.ndarray, index: np.ndarray) -> np.ndarray:
    """The (N, 3) points at flat pixel ``index`` of (H, W, 3) ``points``, over three
    contiguous planes (as :meth:`Camera.unproject` gives them): projecting reads them channel
    by channel."""
    return np.stack([points[..., k].ravel()[index] for k in range(3)]).T


def seen_backs(obs: Observation, segmentation: np.ndarray,
               sensor: SensorConfig | None = None) -> dict[int, float]:
    """Per segment label: how far forward (shelf y) a box of that segment certainly ends, where
    ``obs``'s camera saw rays pass beyond its top face.

    A camera looking down at the shelf sees a top face whole. The ray of the pixel beyond the
    face's far edge that hits something farther passed over the object, so the object ends in
    front of where that ray crosses the top's height (the height at its lowest: the median of
    the face's points less its error); three columns must say so, and the median of them is
    the bound (a stray column is left out). The level view a frame is rectified into cannot
    say this: its rays past an object were never cast."""
    z = depth_metres(obs.depth)
    measured = np.isfinite(z) & (z > 0)
    points = obs.camera.unproject(np.where(measured, z, 0.0))
    flat = _horizontal(points) & measured & (segmentation > 0)
    sigma = axial_sigma(sensor, np.nan_to_num(z, nan=1.0)) if sensor is not None \
        else np.full(z.shape, 1e-4)
    rays = tuple(np.broadcast_to(a, z.shape) for a in obs.camera.directions())
    boxes = find_objects(segmentation)
    backs: dict[int, float] = {}
    for label in np.unique(segmentation[flat]):
        rows, cols = boxes[label - 1]
        # The segment's box and the two rows above it: all that the bound looks at.
        box = (slice(max(rows.start - 2, 0), rows.stop), cols)
        own = segmentation[box] == label
        face, low = _top_face(points[box][..., 2], flat[box] & own, sigma[box])
        if face is None:
            continue
        back = _back_beyond(points[box], z[box], measured[box], face, own, sigma[box],
                            tuple(a[box] for a in rays), obs.camera.position, low)
        if back is not None:
            backs[int(label)] = back
    return backs


def _top_face(height: np.ndarray, flat: np.ndarray,
              sigma: np.ndarray) -> tuple[np.ndarray | None, float]:
    """One segment's top face (its level points near its highest) and the lowest its height
    may be; None when too few points show one."""
    zs = height[flat]
    if len(zs) < _TOP_PIXELS:
        return None, 0.0
    s = median(sigma[flat])
    # A stray or two may stick out above the face.
    top = median(zs[zs > np.sort(zs)[-min(5, len(zs))] - 6 * s - 1e-3])
    face = flat & (np.abs(height - top) < 3 * s + 1e-3)
    if face.sum() < _TOP_PIXELS:
        return None, 0.0
    return face, top - 1e-3 - 3 * s / np.sqrt(face.sum())


def _back_beyond(points: np.ndarray, z: np.ndarray, measured: np.ndarray, face: np.ndarray,
                 own: np.ndarray, sigma: np.ndarray, rays: tuple[np.ndarray, ...],
                 position: np.ndarray, low: float) -> float | None:
    """The bound on the back from the rays just beyond the top ``face``'s far edge."""
    h, _ = face.shape
    first_face, first = (np.where(m.any(axis=0), m.argmax(axis=0), h) for m in (face, own))
    # Where the segment's first row is the face's, its far edge is the top face's.
    cols = np.flatnonzero((first_face < h) & (first > 1) & (first_face - first <= 2))
    x_face = points[..., 0][face]
    found = []
    for up in (1, 2):  # the pixel just beyond may have no return: then the next one
        beyond = first[cols] - up
        dx, dy, dz = (a[beyond, cols] for a in rays)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (low - position[2]) / dz
            x_at = position[0] + dx * t
            past = (dz < 0) & (t > 0) & measured[beyond, cols] & ~own[beyond, cols] \
                & (z[beyond, cols] > t + 3 * sigma[beyond, cols] + 1e-3) \
                & (x_at >= x_face.min()) & (x_at <= x_face.max())
        found.append((np.where(past, position[1] + dy * t, np.nan), ~measured[beyond, cols]))
    (near, missing), (far, _) = found
    y_at = np.where(np.isfinite(near), near, np.where(missing, far, np.nan))
    y_at = y_at[np.isfinite(y_at)]
    # A box's far edge is straight (prisms stand square to the shelf): every column bounds
    # all of it, and the median leaves a stray column out. A cylinder's is round, so the
    # bound is a box's only; perception takes it for the segments it fits as cuboids.
    return median(y_at) if len(y_at) >= 3 else None


def _horizontal(points: np.ndarray, step: int = 2) -> np.ndarray:
    """Points on a horizontal face: their height changes less along the image's columns
    (``step`` rows each way, a baseline the sensor's noise does not swamp) than their
    place on the floor does."""
    # Row r: points[r + step] - points[r - step], channel by channel (contiguous results).
    dx, dy, dz = (points[2 * step:, :, k] - points[:-2 * step, :, k] for k in range(3))
    flat = np.zeros(points.shape[:2], bool)
    with np.errstate(invalid="ignore"):
        flat[step:-step] = 4.0 * dz * dz < dx * dx + dy * dy  # |dz| < hypot(dx, dy) / 2
    return flat


def _faces_away(points: np.ndarray, valid: np.ndarray, segmentation: np.ndarray,
                view: Camera) -> np.ndarray:
    """Points of a top face above the view's camera, which the view would see from below,
    through the object: each segment's highest points (within ``TOP_BAND`` of its top, and
    behind its front by as much) where that top is above the view's camera. The camera that
    took the frame, higher up, saw the face; drawn into the view, a strip of it would show in
    front of what stands on it."""
    labels = np.where(valid, segmentation, 0).ravel()
    z = points[..., 2].ravel()
    top = np.full(int(labels.max()) + 1, np.inf)
    # Per label, highest first: one sort of a combined key (heights are within +-50 m), of
    # the objects' points only (the shelf's, label 0, have no top here).
    at = np.flatnonzero(labels)
    if len(at):
        zs = z[at]
        order = np.argsort(labels[at] * 100.0 - np.where(np.isfinite(zs), zs, -50.0))
        sorted_labels = labels[at][order]
        starts = np.flatnonzero(np.r_[True, sorted_labels[1:] != sorted_labels[:-1]])
        counts = np.diff(np.r_[starts, len(order)])
        # The top: the 5th highest point of a segment (a noisy point or two may stick out).
        pick = np.minimum(starts + 4, starts + counts - 1)
        top[sorted_labels[starts]] = zs[order[pick]]
    # The face, not the front edge below it: a point behind the segment's front.
    y = points[..., 1].ravel()
    front = np.full(len(top), -np.inf)
    np.maximum.at(front, labels, np.where(np.isfinite(y), y, -np.inf))
    away = (top[labels] > view.position[2]) & (z > top[labels] - TOP_BAND) & \
        (y < front[labels] - TOP_BAND)
    return away.reshape(valid.shape)


def _without_strays(z: np.ndarray, segmentation: np.ndarray,
                    sensor: SensorConfig) -> np.ndarray:
    """Readings far from the median of their segment's 8-neighbours dropped: a structured-light
    camera's lateral jitter lends an edge pixel its neighbour's depth, which in the camera's
    own image only blurs the edge but, drawn as a 3-D point into another view, puts the
    object's label on its neighbour's surface (below a stacked object's bottom, hiding the
    contact it stands on)."""
    h, w = z.shape
    # Only an object's readings can be strays: their neighbours are gathered from padded
    # images, where a neighbour of another segment, without depth or off the image reads inf
    # (it sorts last).
    at = np.flatnonzero((segmentation > 0).ravel() & np.isfinite(z).ravel())
    r, c = np.divmod(at, w)
    z_pad = np.pad(np.where(np.isnan(z), np.inf, z), 1, constant_values=np.inf).ravel()
    seg_pad = np.pad(segmentation, 1, constant_values=-1).ravel()
    own = segmentation.ravel()[at]
    neighbours = []
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if (dr, dc) != (0, 0):
                nb = (r + 1 + dr) * (w + 2) + c + 1 + dc
                neighbours.append(np.where(seg_pad[nb] == own, z_pad[nb], np.inf))
    around = _sorted_eight(neighbours)
    count = np.isfinite(around).sum(axis=0)
    middle = np.take_along_axis(around, np.maximum(count - 1, 0)[None] // 2, axis=0)[0]
    value = z.ravel()[at]
    tol = np.maximum(STRAY, 3.0 * axial_sigma(sensor, value))
    out = z.copy().ravel()
    out[at[(count > 0) & (np.abs(value - middle) > tol)]] = np.nan
    return out.reshape(h, w)


# An optimal sorting network of eight inputs (19 compare-exchanges in 6 layers).
_NETWORK_8 = ((0, 2), (1, 3), (4, 6), (5, 7), (0, 4), (1, 5), (2, 6), (3, 7), (0, 1), (2, 3),
              (4, 5), (6, 7), (2, 4), (3, 5), (1, 4), (3, 6), (1, 2), (3, 4), (5, 6))


def _sorted_eight(images: list[np.ndarray]) -> np.ndarray:
    """Eight arrays sorted element by element (8, ...), by a sorting network: whole-array
    minima and maxima, many times faster than ``np.sort`` over an axis of eight."""
    out = list(images)
    for i, j in _NETWORK_8:
        out[i], out[j] = np.minimum(out[i], out[j]), np.maximum(out[i], out[j])
    return np.stack(out)


def _borrowed_depth(z: np.ndarray, segmentation: np.ndarray, rounds: int = 2) -> np.ndarray:
    """An object's pixels without depth (an edge's dropout) given the depth of a neighbour of
    the same segment, so their colour and label reach the view too (the target's edge pixels
    are its visibility); a nearest neighbour's depth, one pixel inwards per round. Only a
    place to draw them: the view gets no depth from them."""
    h, w = z.shape
    flat_seg = segmentation.ravel()
    z = z.ravel().copy()
    todo = np.flatnonzero(np.isnan(z) & (flat_seg > 0))
    for _ in range(rounds):
        if not len(todo):
            break
        # A neighbour of another segment (or none) lends nothing: it reads inf.
        own = np.where(np.isnan(z), np.inf, z)
        r, c = np.divmod(todo, w)
        got = np.full(len(todo), np.inf)
        for dr, dc in _FOUR:
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            nb = np.where(ok, rr * w + cc, 0)
            got = np.minimum(got, np.where(ok & (flat_seg[nb] == flat_seg[todo]), own[nb],
                                           np.inf))
        lent = np.isfinite(got)
        z[todo[lent]] = got[lent]
        todo = todo[~lent]
    return z.reshape(h, w)


def _splat(points: np.ndarray, view: Camera) -> tuple[np.ndarray, np.ndarray]:
    """A z-buffer of ``points`` in ``view``: per view pixel, of the points on the nearest
    surface (within ``EDGE_STEP`` of the nearest point), the one nearest the pixel's centre
    ray; its depth (NaN where none lands) and its index in ``points`` (-1). Taking the
    nearest point outright would pick, on a face seen at a grazing angle, the front of every
    pixel's footprint: a top face would come out high."""
    u, v, d = view.project(points)
    inside = np.flatnonzero((d > 0) & (u >= 0) & (u < view.width) & (v >= 0) & (v < view.height))
    u, v, d = u[inside], v[inside], d[inside]
    col, row = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    pixel = row * view.width + col
    size = view.height * view.width
    # Unbuffered per-pixel minima (ufunc.at), not sorts: a sort of the frame's points is
    # most of the rectification's time.
    nearest = np.full(size, np.inf)
    np.minimum.at(nearest, pixel, d)
    keep = np.flatnonzero(d <= nearest[pixel] + EDGE_STEP)
    fu, fv = u[keep] - col[keep] - 0.5, v[keep] - row[keep] - 0.5
    off = fu * fu + fv * fv
    at = pixel[keep]
    least = np.full(size, np.inf)
    np.minimum.at(least, at, off)
    best = keep[off == least[at]]
    chosen = np.full(size, len(d))
    np.minimum.at(chosen, pixel[best], best)  # a tie goes to the first point
    landed = np.flatnonzero(chosen < len(d))
    depth = np.full(size, np.nan)
    depth[landed] = d[chosen[landed]]
    src = np.full(size, -1, dtype=inside.dtype)
    src[landed] = inside[chosen[landed]]
    return depth, src


def _in_gaps(depth: np.ndarray, view: Camera) -> np.ndarray:
    """View pixels whose point lies behind a nearer surface on both sides, along the row or
    the column, within ``GAP_REACH`` pixels: where the camera sampled that surface more
    sparsely than the view does, a point from behind it lands between its samples (the target
    behind a front face, seen from above, would show through)."""
    near = _image(depth, view)
    behind = np.zeros(near.shape, bool)
    for before, after in _GAP_SIDES:
        sides = [cv2.erode(near, kernel, anchor=anchor) for kernel, anchor in (before, after)]
        behind |= np.maximum(*sides) < near - EDGE_STEP
    return (behind & np.isfinite(near)).ravel()


def _sides(reach: int) -> tuple[tuple[tuple[np.ndarray, tuple[int, int]], ...], ...]:
    """Per axis (columns, rows), the kernels and anchors whose erosion is the nearest depth
    within ``reach`` pixels before and after a pixel (the pixel itself left out)."""
    line = np.ones(reach + 1, np.uint8)
    before, after = line.copy(), line.copy()
    before[-1] = after[0] = 0
    column = ((before[:, None], (0, reach)), (after[:, None], (0, 0)))
    row = ((before[None], (reach, 0)), (after[None], (0, 0)))
    return column, row


_GAP_SIDES = _sides(GAP_REACH)


def _image(depth: np.ndarray, view: Camera) -> np.ndarray:
    """Flat view ``depth`` as a float32 image, inf where NaN (for OpenCV's morphology)."""
    return np.where(np.isnan(depth), np.inf, depth).reshape(view.height, view.width) \
        .astype(np.float32)


def _nearest_within(image: np.ndarray, px: int) -> np.ndarray:
    """Each pixel of a float32 depth ``image`` (inf for none) as near as the nearest within
    ``px`` pixels each way."""
    return cv2.erode(image, np.ones((2 * px + 1, 2 * px + 1), np.uint8))


def _fill_from_source(guess: np.ndarray, src: np.ndarray, usable: np.ndarray,
                      points: np.ndarray, camera: Camera, view: Camera) -> np.ndarray:
    """View pixels no point landed on (``src`` -1), looked up in the source image: a depth
    ``guess`` (the nearest surface around), projected into the camera, names the source pixel that
    should show it; kept when that pixel's own point lands within a pixel of the view pixel
    (the same surface, not something in front of or behind it)."""
    todo = np.flatnonzero((src < 0) & np.isfinite(guess.ravel()))
    if not len(todo):
        return src
    shape = (view.height, view.width)
    rows, cols = np.divmod(todo, view.width)
    # Each pixel's ray at unit depth, as the unprojection of a depth of 1 minus the centre.
    ray = np.stack([(c + np.broadcast_to(d, shape)[rows, cols]) - c
                    for c, d in zip(view.position, view.directions(), strict=True)], axis=-1)
    p = np.asarray(view.position) + ray * guess.ravel()[todo][:, None]
    u, v, d = camera.project(p)
    ok = (d > 0) & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    cand = np.where(ok, np.floor(v).astype(np.int64).clip(0, camera.height - 1) * camera.width
                    + np.floor(u).astype(np.int64).clip(0, camera.width - 1), 0)
    ok &= usable.ravel()[cand]
    pu, pv, _ = view.project(_gather(points, cand))
    ok &= (np.abs(pu - (cols + 0.5)) <= 1.0) & (np.abs(pv - (rows + 0.5)) <= 1.0)
    out = src.copy()
    out[todo[ok]] = cand[ok]
    return out


def nearest_around(depth: np.ndarray) -> np.ndarray:
    """Each pixel's depth as near as the nearest within ``NEAR_PX`` pixels: what the
    occupancy reads on a rectified frame. Where the level view's ray meets a surface between
    two of the camera's samples (a top face seen at a grazing angle spans rows the camera
    sampled sparsely), a sample from behind shows through; taking it would claim a line of
    sight past the surface and rule out target poses that are possible."""
    near = _nearest_within(np.where(np.isfinite(depth), depth, np.inf).astype(np.float32),
                           NEAR_PX)
    return np.where(np.isfinite(near), near, depth).astype(depth.dtype)


def _spread_labels(labels: np.ndarray, depth: np.ndarray, drawn: np.ndarray) -> np.ndarray:
    """Pixels nothing was drawn into take the label of the neighbour nearest in depth, round
    by round from the drawn ones (a hole beside an object is taken for the object: what was never
    seen is not taken for a line of sight past it). Their depth stays unknown, for depth
    restoration to draw from that segment's surfaces, and perception's certain (inner)
    extents rest on measured pixels only."""
    h, w = labels.shape
    # Padded by one pixel that no neighbour search takes (its depth reads inf), so that a
    # pixel's 4-neighbours are fixed offsets with no bounds to check.
    out = np.pad(labels, 1).ravel()
    near = np.pad(np.where(drawn & np.isfinite(depth), depth, np.inf), 1,
                  constant_values=np.inf).ravel()
    # Only a hole within _ROUNDS steps of an object's pixel can take its label, by a chain of
    # holes within twice that: the holes farther out stay the shelf's whatever they are
    # given, and spreading into them changes nothing nearer.
    reach = 2 * (2 * _ROUNDS) + 1
    near_object = cv2.dilate((drawn & (labels > 0)).astype(np.uint8),
                             np.ones((reach, reach), np.uint8)).astype(bool)
    holes = np.flatnonzero((near_object & ~drawn).ravel())
    todo = (holes // w + 1) * (w + 2) + holes % w + 1
    offsets = [dr * (w + 2) + dc for dr, dc in _FOUR]
    for _ in range(_ROUNDS):
        if not len(todo):
            break
        best = np.full(len(todo), np.inf)
        pick = out[todo]
        for off in offsets:
            nd = near[todo + off]
            better = nd < best
            best = np.where(better, nd, best)
            pick = np.where(better, out[todo + off], pick)
        got = np.isfinite(best)
        # Assigned after the round, so a round spreads one pixel outwards.
        out[todo] = pick
        near[todo[got]] = best[got]
        todo = todo[~got]
    return out.reshape(h + 2, w + 2)[1:-1, 1:-1].copy()
