"""Instance segmentation from RGB-D alone (``[perception] segmentation = "rgbd"``).

A real camera gives colour, depth, intrinsics and a pose, never object labels. This is a
classical pipeline (OpenCV and numpy; no network to train or ship), in the camera's own frame:

1. **The shelf first.** Every pixel's depth becomes a shelf-frame point (the camera's pose);
   points beyond the interior's walls, floor, ceiling and back (by more than the sensor's
   noise) are the shelf, and so is every pixel of the shelf's colour, whatever its depth
   reads; an object's foot on the floor or its side against a wall keeps its pixels.
2. **Links between neighbours.** Two 4-neighbours belong together when their chromaticity
   (colour over brightness: shading and exposure change brightness, not chromaticity) agrees
   and the depth between them is continuous: no jump, or a jump that the surface's own slope
   on either side explains (a top face seen at a grazing angle steps a lot per row).
3. **Components** of the link graph are the segments; specks too small to be an object are
   given to the neighbouring segment nearest in depth.
4. **Stacks.** A component whose points stand in two layers, a top face inside it below its
   highest points with points above it, is cut at that height: an object standing on another
   of the same colour comes apart.

Labels are 1..K in order of first pixel (raster order), 0 for the shelf; which object each
one is, across frames, is :mod:`staxbt.perception.tracking`'s job.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from staxbt.config import Config
from staxbt.perception.pixels import channel_norm, label_means, median, planes_of
from staxbt.render.camera import Camera, opening_window
from staxbt.render.observation import segments, stable_order
from staxbt.render.sensor import axial_sigma, depth_metres

# Chromaticity distance (L2 over r, g, b shares) under which two neighbours share a colour:
# well above the noise of a 3x3 mean (about 0.01 on the darkest generated colours under
# carmine's RGB noise), below the distance of most pairs of generated colours (measured by
# benchmarks/bench_segmentation.py).
CHROMA_LINK = 0.025
CHROMA_REGION = 0.02  # the same between two regions' mean chromaticities
SHELF_CHROMA = 0.05  # a pixel this close to the shelf's chromaticity may be the shelf
PLANE_BAND = 0.004  # m: the least tolerance of the shelf-plane test (sensor noise adds)
JUMP = 0.012  # m: the least depth jump that separates neighbours
SMALLEST = 40  # px: components smaller than this are specks (edge pixels), not objects
# px around the opening's box: the 3x3 filters' reach and the two rows above a segment that
# the bounds on boxes' backs read (perception.belief), and a pixel to spare.
WINDOW_MARGIN = 4


def segment(rgb: np.ndarray, depth: np.ndarray, camera: Camera, config: Config) -> np.ndarray:
    """Instance labels (H, W) int32 of one frame: 0 for the shelf, 1..K for objects."""
    # Only the box around the opening can show an object: the rest of the image (half of it
    # from the design's and the head's poses) is not worked on.
    rows, cols = opening_window(camera, config.shelf, WINDOW_MARGIN)
    labels = np.zeros(depth.shape[:2], np.int32)
    labels[rows, cols] = _segment(rgb[rows, cols], depth[rows, cols], camera.cropped(rows, cols),
                                  config)
    return labels


def _segment(rgb: np.ndarray, depth: np.ndarray, camera: Camera, config: Config) -> np.ndarray:
    z = depth_metres(depth)
    valid = np.isfinite(z)
    chroma = _chromaticity(rgb)
    sigma = axial_sigma(config.sensor, np.where(valid, z, 1.0))
    points = camera.unproject(np.where(valid, z, np.nan))
    candidate = ~_shelf_pixels(points, valid, sigma, chroma, config)
    smooth_right, smooth_down = _continuous(z, valid, sigma, 1), _continuous(z, valid, sigma, 0)
    right, down = _links(chroma, candidate, smooth_right, smooth_down)
    labels = _components(candidate, right, down)
    planes = planes_of(chroma)  # once: every per-segment mean colour reads them
    labels = _absorb_specks(labels, z, chroma, planes)
    labels = _merge_regions(labels, planes, smooth_right, smooth_down)
    labels = _split_stacks(labels, points)
    labels = _join_pieces(labels, planes, points, config)
    return _renumber(labels)


def _chromaticity(rgb: np.ndarray) -> np.ndarray:
    # A median, not a mean: a mean ramps across an edge between two colours, and neighbours
    # on the ramp would chain the two objects together.
    smooth = cv2.medianBlur(np.ascontiguousarray(rgb, np.uint8), 3).astype(np.float32)
    return smooth / (smooth.sum(axis=-1, keepdims=True) + 1.0)


def _shelf_pixels(points: np.ndarray, valid: np.ndarray, sigma: np.ndarray, chroma: np.ndarray,
                  config: Config) -> np.ndarray:
    shelf_cfg = config.shelf
    colour = np.asarray(shelf_cfg.color, np.float32)
    shelf_like = channel_norm(chroma - colour / (colour.sum() + 1.0)) < SHELF_CHROMA
    band = np.maximum(PLANE_BAND, 3.0 * sigma)
    x, y, h = points[..., 0], points[..., 1], points[..., 2]
    half_w, half_d = shelf_cfg.width / 2, shelf_cfg.depth / 2
    # Beyond a plane by more than the band: only the shelf (or noise) is there.
    with np.errstate(invalid="ignore"):  # no depth: NaN points, never beyond
        beyond = ((np.abs(x) > half_w + band) | (y < -half_d - band) | (h < -band)
                  | (h > shelf_cfg.height + band) | (y > half_d + band))
    # The shelf's colour is the shelf even where the depth reads an object (a structured-light
    # camera's jitter lends a background pixel its neighbour's depth): no object has that
    # colour (the generator's occluders are saturated; a real shelf's colour is configured).
    return shelf_like | (valid & beyond)


def _links(chroma: np.ndarray, candidate: np.ndarray, smooth_right: np.ndarray,
           smooth_down: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whether each pixel joins its right neighbour (H, W-1) and the one below (H-1, W)."""
    out = []
    for axis, smooth in ((1, smooth_right), (0, smooth_down)):
        a, b = _pairs(candidate, axis)
        ca, cb = _pairs(chroma, axis)
        out.append(a & b & smooth & (channel_norm(ca - cb) < CHROMA_LINK))
    return out[0], out[1]


def _merge_regions(labels: np.ndarray, planes: np.ndarray, smooth_right: np.ndarray,
                   smooth_down: np.ndarray) -> np.ndarray:
    """Join neighbouring regions whose mean chromaticities agree (means are far less noisy
    than pixels) along a boundary that is mostly continuous in depth."""
    n = int(labels.max()) + 1
    mean = label_means(labels, planes, n)
    keys, smooth = [], []
    for axis, ok in ((1, smooth_right), (0, smooth_down)):
        a, b = _pairs(labels, axis)
        border = (a != b) & (a > 0) & (b > 0)
        lo, hi = np.minimum(a[border], b[border]), np.maximum(a[border], b[border])
        keys.append(lo.astype(np.int64) * n + hi)
        smooth.append(ok[border])
    key, smooth_all = np.concatenate(keys), np.concatenate(smooth)
    if not len(key):
        return labels
    pairs, inverse = np.unique(key, return_inverse=True)
    total = np.bincount(inverse)
    continuous = np.bincount(inverse, smooth_all.astype(np.float64))
    a, b = np.divmod(pairs, n)
    join = (total >= 3) & (continuous >= 0.6 * total) & \
        (np.linalg.norm(mean[a] - mean[b], axis=1) < CHROMA_REGION)
    if not join.any():
        return labels
    graph = coo_matrix((np.ones(int(join.sum()), np.int8), (a[join], b[join])), shape=(n, n))
    _, root = connected_components(graph, directed=False)
    root = root + 1
    root[0] = 0
    return root[labels]


def _pairs(image: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    if axis == 1:
        return image[:, :-1], image[:, 1:]
    return image[:-1], image[1:]


def _along(image: np.ndarray, axis: int, start: int, stop: int) -> np.ndarray:
    """``image``'s rows (axis 0) or columns (axis 1) start..stop-1, as a view."""
    return image[start:stop] if axis == 0 else image[:, start:stop]


def _continuous(z: np.ndarray, valid: np.ndarray, sigma: np.ndarray, axis: int) -> np.ndarray:
    """No depth jump between neighbours p, q, or one that the slope beyond p or q explains
    (linear extrapolation from p's other neighbour or from q's)."""
    filled = np.where(valid, z, np.nan)
    n = z.shape[axis]
    zp, zq = _along(filled, axis, 0, n - 1), _along(filled, axis, 1, n)
    tol = np.maximum(JUMP, 6.0 * _along(sigma, axis, 0, n - 1))
    with np.errstate(invalid="ignore"):
        jump = np.abs(zq - zp) > tol
        before = np.concatenate([_along(filled, axis, 0, 1), _along(filled, axis, 0, n - 2)],
                                axis=axis)
        after = np.concatenate([_along(filled, axis, 2, n), _along(filled, axis, n - 1, n)],
                               axis=axis)
        from_p = np.abs(zq - (2 * zp - before)) <= tol
        from_q = np.abs(zp - (2 * zq - after)) <= tol
    # Where depth is missing on either side, colour alone decides.
    return ~jump | from_p | from_q | np.isnan(zp) | np.isnan(zq)


def _components(candidate: np.ndarray, right: np.ndarray, down: np.ndarray) -> np.ndarray:
    """Components of the link graph, labelled 1..K (0: not a candidate). The graph is drawn as
    an image of twice the resolution, pixels at even places and links between them, whose
    4-connected components OpenCV labels in one pass (no sparse graph to build and sort)."""
    h, w = candidate.shape
    grid = np.zeros((2 * h - 1, 2 * w - 1), np.uint8)
    grid[::2, ::2] = candidate
    grid[::2, 1::2] = right  # a link joins two candidates only
    grid[1::2, ::2] = down
    _, labels = cv2.connectedComponents(grid, connectivity=4, ltype=cv2.CV_32S)
    return labels[::2, ::2].copy()


def _split_stacks(labels: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Cut every component that stands in layers (see :func:`_layer_height`) at each
    layer's height, from the bottom up."""
    labels = labels.copy()
    flat = labels.ravel()
    z = points[..., 2].ravel()
    xy = points[..., :2].reshape(-1, 2)
    order = stable_order(flat)
    bounds = np.flatnonzero(np.diff(flat[order])) + 1
    fresh = int(flat.max()) + 1
    queue = [chunk for chunk in np.split(order, bounds) if flat[chunk[0]] > 0]
    while queue:
        chunk = queue.pop()
        seen = chunk[np.isfinite(z[chunk])]
        cut = _layer_height(z[seen], xy[seen]) if len(seen) >= 2 * STACK_LAYER else None
        if cut is None:
            continue
        upper = chunk[np.isfinite(z[chunk]) & (z[chunk] > cut)]
        flat[upper] = fresh
        fresh += 1
        queue.append(upper)
        queue.append(np.setdiff1d(chunk, upper, assume_unique=True))
    return labels


STACK_BIN = 0.004  # m: height bins of a component's points
STACK_STEP = 0.01  # m: how much narrower or further back an upper layer must be
STACK_LAYER = 30  # px: the least pixels of each layer
# m: how far an upper layer must rise above the cut. A top face seen from above, under depth
# noise, spills points a bin or two above its own: they span less x and lie further back than
# the face below (the box's front), as an upper object would, but rise only millimetres.
STACK_RISE = 0.02


def _layer_height(z: np.ndarray, xy: np.ndarray) -> float | None:
    """The height of the lowest top face inside a component with a narrower or set-back
    layer standing on it (None: one layer).

    A top face puts many points into one height bin (a vertical face about a row's worth);
    above it the points must span less x (an upper object's footprint lies inside the lower
    one's) or start further back; an occluder in front hides the lower part instead, which
    makes the lower layer the narrower one and is not cut.
    """
    k = np.floor((z - z.min()) / STACK_BIN).astype(np.int64)
    counts = np.bincount(k)
    typical = max(median(counts[counts > 0]), 2.0)
    for b in np.flatnonzero(counts >= 3 * typical):
        below, above = k < b, k > b + 1
        if below.sum() < STACK_LAYER or above.sum() < STACK_LAYER:
            continue
        cut = float(z.min() + (b + 1.5) * STACK_BIN)
        if _percentiles(z[above], (95,))[0] - cut < STACK_RISE:
            continue
        lo_b, hi_b = _percentiles(xy[below, 0], (5, 95))
        lo_a, hi_a = _percentiles(xy[above, 0], (5, 95))
        (front_b,) = _percentiles(xy[below, 1], (95,))
        (front_a,) = _percentiles(xy[above, 1], (95,))
        narrower = (lo_a - lo_b >= STACK_STEP and hi_b - hi_a >= -STACK_STEP / 2) or \
                   (hi_b - hi_a >= STACK_STEP and lo_a - lo_b >= -STACK_STEP / 2)
        if narrower or (front_b - front_a >= STACK_STEP and lo_a >= lo_b - STACK_STEP / 2
                        and hi_a <= hi_b + STACK_STEP / 2):
            return cut
    return None


def _percentiles(values: np.ndarray, qs: tuple[float, ...]) -> np.ndarray:
    """``np.percentile(values, qs)`` (its linear method, to the bit) without its overhead,
    which is most of the stack test's time: a sort and numpy's own interpolation."""
    ordered = np.sort(values)
    virtual = (len(ordered) - 1) * np.true_divide(np.asarray(qs, float), 100)
    below = np.floor(virtual)
    gamma = virtual - below
    lo = below.astype(np.int64)
    a, b = ordered[lo], ordered[np.minimum(lo + 1, len(ordered) - 1)]
    diff = b - a
    return np.where(gamma >= 0.5, b - diff * (1 - gamma), a + diff * gamma)


PIECE_CHROMA = 0.012  # two pieces this close in mean chromaticity may be one object
PIECE_FRONT = 0.01  # m: and their fronts this close


def _join_pieces(labels: np.ndarray, planes: np.ndarray, points: np.ndarray,
                 config: Config) -> np.ndarray:
    """Pieces of one object that a nearer one cuts apart joined again: segments that do
    not touch, of one colour, with fronts at one depth, heights that overlap and a joint
    width that one object could have (``[objects]`` sizes)."""
    n = int(labels.max()) + 1
    if n <= 2:
        return labels
    mean = label_means(labels, planes, n)
    stats = {}
    measured = np.where(np.isfinite(points[..., 0]), labels, 0)
    for label, rows, cols in segments(measured):
        if len(rows) < SMALLEST:
            continue
        p = np.sort(points[rows, cols], axis=0)  # 2nd and 98th percentiles, robust to strays
        lo, hi = _percentile(p, 0.02), _percentile(p, 0.98)
        stats[label] = ((lo[0], hi[0]), hi[1], (lo[2], hi[2]))
    widest = max(config.objects.cuboid_width[1], 2 * config.objects.cylinder_radius[1])
    root = np.arange(n)
    keys = sorted(stats)
    for i, a in enumerate(keys):
        for b in keys[i + 1:]:
            (xa, ya, za), (xb, yb, zb) = stats[a], stats[b]
            if np.linalg.norm(mean[a] - mean[b]) >= PIECE_CHROMA or abs(ya - yb) > PIECE_FRONT:
                continue
            if min(za[1], zb[1]) - max(za[0], zb[0]) < 0.01:
                continue  # one above the other: a stack of one colour, not one object
            if max(xa[1], xb[1]) - min(xa[0], xb[0]) > widest:
                continue
            root[root == root[b]] = root[a]
    return root[labels]


def _percentile(ordered: np.ndarray, q: float) -> np.ndarray:
    """np.percentile's (linear) q-quantile of each column of an already sorted array."""
    pos = q * (len(ordered) - 1)
    k = int(np.floor(pos))
    nxt = min(k + 1, len(ordered) - 1)
    return ordered[k] + (ordered[nxt] - ordered[k]) * (pos - k)


def _absorb_specks(labels: np.ndarray, z: np.ndarray, chroma: np.ndarray, planes: np.ndarray,
                   rounds: int = 8) -> np.ndarray:
    """Specks join a 4-neighbouring segment, round by round inwards: the one whose mean
    colour is nearest the speck pixel's, nearest in depth as well where both have depth."""
    n = int(labels.max()) + 1
    counts = np.bincount(labels.ravel(), minlength=n)
    speck = (counts[labels] < SMALLEST) & (labels > 0)
    mean = label_means(np.where(speck, 0, labels), planes, n)
    labels = np.where(speck, -1, labels)
    h, w = labels.shape
    flat_labels, flat_z = labels.ravel(), z.ravel()
    flat_chroma = chroma.reshape(-1, 3)
    todo = np.flatnonzero(flat_labels == -1)
    for _ in range(rounds):
        if not len(todo):
            break
        r, c = np.divmod(todo, w)
        best = np.full(len(todo), np.inf)
        pick = np.full(len(todo), -1)
        for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            nb = np.where(ok, rr * w + cc, 0)
            nl = np.where(ok, flat_labels[nb], -1)
            colour = channel_norm(flat_chroma[todo] - mean[np.maximum(nl, 0)])
            with np.errstate(invalid="ignore"):
                gap = np.abs(flat_z[nb] - flat_z[todo]) / JUMP
            cost = colour / CHROMA_LINK + np.where(np.isfinite(gap), gap, 0.0)
            better = (nl > 0) & (cost < best)
            best = np.where(better, cost, best)
            pick = np.where(better, nl, pick)
        # Assigned together after the round, so a round spreads one pixel inwards.
        flat_labels[todo] = pick
        todo = todo[pick < 0]
    return np.where(labels < 0, 0, labels)


def _renumber(labels: np.ndarray) -> np.ndarray:
    """Labels 1..K in raster order of first pixel, 0 kept."""
    flat = labels.ravel()
    uniq, first = np.unique(flat, return_index=True)
    order = uniq[np.argsort(first)]
    order = order[order > 0]
    lut = np.zeros(int(flat.max()) + 1, np.int32)
    lut[order] = np.arange(1, len(order) + 1, dtype=np.int32)
    return lut[labels]


def match_instances(found: np.ndarray, truth: np.ndarray, smallest: int = 50,
                    iou: float = 0.5) -> dict[int, int]:
    """True label -> found label for every true object (of at least ``smallest`` visible
    pixels) that one found segment overlaps at IoU >= ``iou`` (at most one can, for iou > 0.5;
    at 0.5 the larger overlap wins)."""
    pairs = truth.astype(np.int64) * (int(found.max()) + 1) + found
    both = np.bincount(pairs.ravel())
    t_size = np.bincount(truth.ravel())
    f_size = np.bincount(found.ravel())
    nz = np.flatnonzero(both)
    t_lab, f_lab = np.divmod(nz, int(found.max()) + 1)
    keep = (t_lab > 0) & (f_lab > 0)
    t_lab, f_lab, inter = t_lab[keep], f_lab[keep], both[nz][keep]
    union = t_size[t_lab] + f_size[f_lab] - inter
    score = inter / union
    out: dict[int, int] = {}
    best: dict[int, float] = {}
    for t, f, s in zip(t_lab.tolist(), f_lab.tolist(), score.tolist(), strict=True):
        if s >= iou and t_size[t] >= smallest and s > best.get(t, 0.0):
            out[t], best[t] = f, s
    return out
