"""Depth restoration: from a real camera's noisy, holed frame to surfaces perception can fit.

Every occluder is an upright prism (a box or a cylinder) and the camera is level, so each
image column is a vertical plane: the pixels of one segment in one column either see the
prism's vertical side at one depth ``d_side(u)``, or its horizontal top at the depth where the
row's ray falls to the top's height, ``d_top(v)``; a pixel sees the farther of the two
entries, ``max(d_side(u), d_top(v))``. :func:`restore` fits that model to each segment:

1. the top's height, by consensus among the pixels clearly behind their column's side; per
   column, a robust mean of the pixels not on the top face (the pixels near the column's
   median: robust to the holes, jitter and mixed pixels of an edge);
2. over the columns, a box (front plane, plus the side plane facing the camera) and a circle,
   weighted by each column's standard error from the sensor model (:mod:`staxbt.render.sensor`);
3. a model that fits within the noise while the other does not is adopted, and the segment's
   depth redrawn from it; otherwise (a small or ambiguous view) the column depths stand.

The shelf (label 0) is redrawn from its known geometry. A pixel with nothing to restore it
from becomes depth 0, the nearest possible reading: it may hide anything and proves nothing
free, and it is no object's surface. A frame with too little depth to perceive from raises
:class:`NoUsableDepthError`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from staxbt.config import Config
from staxbt.perception.pixels import median
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, segments, stable_order
from staxbt.render.renderer import SHELF_LABEL, shelf_background
from staxbt.render.sensor import axial_sigma, depth_metres

_CHI2_OK = 4.0  # a model fits when its reduced chi-square stays below this
_PREFER = 4.0  # ... and the other model's is this many times larger (or it does not fit)
_LOOSE = 3.0  # ... or below this many times it while the other model fails outright:
_DECISIVE = 10.0  # ... fails to fit by this factor, or cannot be fitted at all
_OUTLIER = 4.0  # columns this many standard errors off a model are not held against it
_FLOOR = 2e-4  # m: the smallest standard error of a column's depth (jitter, quantisation)
_SOLID_COLUMN = 3  # pixels a column needs to count in a shape fit
_STEEP_TOP = 0.1  # a top face's depth is trusted where its rows descend at least this steeply


class NoUsableDepthError(ValueError):
    """The frame holds too little depth to perceive from (the message says how little)."""


@dataclass(frozen=True)
class Restored:
    """A restored frame and what restoring it found."""

    observation: Observation  # depth float32 metres, finite everywhere
    valid_share: float  # pixels that returned depth
    shapes: dict[int, str]  # label -> "cuboid", "cylinder", "ambiguous" or "empty"
    # Pixels of a side whose depth rests on their own column's readings, not on a model carried
    # into a column with no readings (a side seen edge-on turns a millimetre of fit into
    # centimetres of depth there), nor on the fitted top (likewise at its far edge).
    measured: np.ndarray


def needs_restoring(obs: Observation, config: Config) -> bool:
    """Whether the frame is not an exact simulator frame (a sensor model, holes or 16UC1)."""
    depth = obs.depth
    if config.sensor.model != "ideal" or not np.issubdtype(depth.dtype, np.floating):
        return True
    return not bool(np.isfinite(depth).all() and (depth > 0).all())


def restore(obs: Observation, config: Config) -> Restored:
    """The frame with every segment's depth redrawn from its fitted surfaces (see module)."""
    depth = depth_metres(obs.depth)
    valid = np.isfinite(depth)
    share = float(valid.mean())
    need = config.perception.min_valid_depth
    if share < need:
        raise NoUsableDepthError(f"no usable depth: {share:.0%} of the pixels returned "
                                 f"depth (at least {need:.0%} needed)")
    cam = obs.camera
    background, _ = shelf_background(cam, config.shelf)
    seg = obs.segmentation
    depth = depth / _scale_error(depth, background, seg == SHELF_LABEL)
    out = background.astype(np.float64).copy()
    measured = np.ones(seg.shape, bool)
    shapes: dict[int, str] = {}
    # A pixel beside another segment may have read it (jitter, a lidar's mixed pixels).
    inner = np.ones(seg.shape, bool)
    inner[:, 1:] &= seg[:, 1:] == seg[:, :-1]
    inner[:, :-1] &= seg[:, :-1] == seg[:, 1:]
    lower = _lower_medians(seg, depth)
    for label, rows, cols in segments(obs.segmentation):
        d, shape, sure = _restore_segment(rows, cols, depth[rows, cols], inner[rows, cols],
                                          lower[rows, cols], cam, config)
        out[rows, cols] = np.minimum(d, background[rows, cols])  # nothing lies behind the shelf
        measured[rows, cols] = sure
        shapes[label] = shape
        if shape == "empty":  # no depth to place it by: unknown, not an object to estimate
            seg = seg if seg is not obs.segmentation else seg.copy()
            seg[rows, cols] = SHELF_LABEL
    return Restored(replace(obs, depth=out.astype(np.float32), segmentation=seg), share, shapes,
                    measured)


def _scale_error(depth: np.ndarray, background: np.ndarray, shelf: np.ndarray) -> float:
    """The frame's depth scale error (a lidar's per-frame bias), read off the shelf itself,
    whose depth the calibration knows: the median ratio of observed to known depth."""
    seen = (shelf & np.isfinite(depth)).ravel()[::7]  # a sample is plenty for a median
    if seen.sum() < 100:
        return 1.0
    return median(depth.ravel()[::7][seen] / background.ravel()[::7][seen])


@dataclass
class _Columns:
    u: np.ndarray  # image columns with side pixels
    depth: np.ndarray  # their side depth (m): a robust mean of the column's side pixels
    error: np.ndarray  # standard error of each depth (m)
    count: np.ndarray  # pixels the depth rests on


def _restore_segment(rows: np.ndarray, cols: np.ndarray, d: np.ndarray, inner: np.ndarray,
                     lower: np.ndarray, cam: Camera,
                     config: Config) -> tuple[np.ndarray, str, np.ndarray]:
    """The segment's restored depth, its shape, and which of its pixels were measured."""
    ok = np.isfinite(d)
    if ok.sum() < 3:
        return np.zeros(len(d)), "empty", np.zeros(len(d), bool)
    r, c, dv = rows[ok], cols[ok], d[ok]
    sigma = axial_sigma(config.sensor, dv)
    z_top = _top_height(r, dv, lower[ok], sigma, cam)  # every pixel: a thin top is all edge
    side = np.ones(len(dv), bool)
    if z_top is not None:
        slope = cam.row_slope(r)
        z = cam.position[2] + slope * dv
        side = ~(np.abs(z - z_top) < np.maximum(3 * np.abs(slope) * sigma, 1e-3))
    trusted = inner[ok]
    if (side & trusted).sum() >= max(3, side.sum() // 2):
        side &= trusted  # the sides from interior pixels: an edge pixel may have read beyond
    columns = _column_depths(c[side], dv[side], config)
    if columns is None:
        side_depth, shape = None, "ambiguous"
    else:
        side_depth, shape = _fit_side(columns, cam, config)
    depth, on_top = _redraw(rows, cols, side_depth, z_top, cam)
    # The top seen at a grazing angle is as unsure as a side seen edge-on: where its rows
    # descend by less than 1 in 10, a millimetre of height is over a centimetre of depth.
    steep = np.abs(cam.row_slope(rows)) >= _STEEP_TOP
    side_sure = np.isin(cols, columns.u) if columns is not None else np.zeros_like(on_top)
    # A hole (no reading) given to the segment may lie beyond the object: never measured.
    sure = np.where(on_top, steep, side_sure) & ok
    return depth, shape, sure


_SPREAD = np.arange(15, dtype=np.float64)


def _top_height(r: np.ndarray, d: np.ndarray, lower: np.ndarray, sigma: np.ndarray,
                cam: Camera) -> float | None:
    """The top face's height, or None when no top face is in view (a consensus fit).

    Each pixel clearly behind its column's side proposes the height its ray falls to; the
    proposal that explains the most pixels within the noise, as ``max(side, top)``, wins, if
    it explains more than no top at all. A pixel that read a neighbouring row (the lateral
    jitter) is about one row's depth step off and counts for none.
    """
    slope = cam.row_slope(r)
    pz = cam.position[2]
    z_all = pz + slope * d
    behind = (d > lower + 3 * sigma + 1e-3) & (slope < 0) & (z_all < pz - 2e-3)
    if behind.sum() < 3:
        return None
    heights = np.sort(z_all[behind])
    # np.linspace's 15 indices (i * step, the last exactly the end) and np.unique of the 15
    # sorted values (rounding keeps their order), each without its overhead.
    at = _SPREAD * ((len(heights) - 1) / 14)
    at[-1] = len(heights) - 1
    picked = np.round(heights[at.astype(int)], 4)
    proposals = picked[np.concatenate(([True], picked[1:] != picked[:-1]))]
    tol = 2.5 * sigma + 1e-3
    # Only pixels some proposal would put on the top face can tell the proposals apart.
    with np.errstate(divide="ignore"):
        deepest = np.where(slope < 0, (proposals.min() - pz) / slope, -np.inf)
    rel = deepest > lower - tol
    d, lower, tol, slope, z_all = d[rel], lower[rel], tol[rel], slope[rel], z_all[rel]
    with np.errstate(divide="ignore"):
        top = np.where(slope[None, :] < 0, (proposals[:, None] - pz) / slope[None, :], -np.inf)
    fits = np.abs(d[None, :] - np.maximum(lower[None, :], top)) < tol[None, :]
    score = fits.sum(axis=1)
    best = int(np.argmax(score))
    if score[best] < int((np.abs(d - lower) < tol).sum()) + 2:
        return None
    on_top = fits[best] & (top[best] > lower + tol)
    if on_top.sum() < 3:
        return None
    return median(z_all[on_top])


def _lower_medians(seg: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Per pixel: the median depth of the lower half of its segment's pixels in its column
    (NaN for the shelf and for pixels without depth); all segments at once."""
    flat = np.flatnonzero((seg != SHELF_LABEL) & np.isfinite(depth))  # raster order
    width = seg.shape[1]
    key = seg.ravel()[flat].astype(np.int64) * width + flat % width
    order = stable_order(key)  # each (segment, column) top to bottom
    keys = key[order]
    start = _starts(keys)
    count = np.diff(np.append(start, len(keys)))
    rank = np.arange(len(keys)) - np.repeat(start, count)
    low = rank >= np.repeat(count // 2, count)
    values = depth.ravel()[flat][order]
    k, med = _group_median(keys[low], values[low])
    out = np.full(depth.size, np.nan)
    out[flat[order]] = med[np.searchsorted(k, keys)]
    return out.reshape(depth.shape)


def _starts(sorted_keys: np.ndarray) -> np.ndarray:
    """Where each run of equal keys begins in a sorted array (none in an empty one)."""
    if not len(sorted_keys):
        return np.zeros(0, np.int64)
    return np.flatnonzero(np.concatenate(([True], sorted_keys[1:] != sorted_keys[:-1])))


def _group_median(keys: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (lower) median of ``values`` (depths, under 100 m) for each distinct integer key,
    keys sorted."""
    order = np.argsort(keys * 100.0 + values)  # one sort by key, then value
    k = keys[order]
    start = _starts(k)
    count = np.diff(np.append(start, len(k)))
    return k[start], values[order][start + (count - 1) // 2]


def _column_depths(c: np.ndarray, d: np.ndarray, config: Config) -> _Columns | None:
    """Each column's side depth: the mean of the pixels near the column's median (robust to
    what an edge pixel read, and finer than the 1 mm quantum, which the noise dithers)."""
    if len(c) == 0:
        return None
    u, med = _group_median(c, d)
    index = np.searchsorted(u, c)
    sigma = axial_sigma(config.sensor, d)
    q = config.sensor.quantum
    near = np.abs(d - med[index]) <= 3 * np.hypot(sigma, q)
    count = np.bincount(index[near], minlength=len(u))
    total = np.bincount(index[near], weights=d[near], minlength=len(u))
    mean = np.where(count > 0, total / np.maximum(count, 1), med)
    count = np.maximum(count, 1)
    sigma_u = axial_sigma(config.sensor, mean)
    # The lateral jitter makes a pixel read a neighbouring column: on a side seen at a grazing
    # angle that is depth noise too, as large as the depth step between columns.
    step = np.zeros(len(u))
    if len(u) > 1:  # the larger depth step to a neighbouring column, per column of jitter
        per = np.abs(np.diff(mean)) / np.diff(u)
        step = np.maximum(np.append(per, 0.0), np.concatenate(([0.0], per)))
    lateral = _lateral_px(config) * step
    error = np.sqrt((sigma_u**2 + q * q / 12 + lateral**2) / count + _FLOOR**2)
    return _Columns(u, mean, error, count)


def _lateral_px(config: Config) -> float:
    sensor = config.sensor
    return {"carmine": sensor.carmine_lateral_px, "l515": sensor.l515_lateral_px}.get(
        sensor.model, 0.0)


SideDepth = Callable[[np.ndarray], np.ndarray]  # image columns -> side depth (m)


def _fit_side(col: _Columns, cam: Camera, config: Config) -> tuple[SideDepth, str]:
    """The side depth of any column under the adopted model, and the model's name.

    The models are fitted on the columns of at least three pixels: a column of one or two is
    a sliver along an edge, where a reading is as likely a neighbour's as its own.
    """
    solid = col.count >= _SOLID_COLUMN
    fit_on = _Columns(col.u[solid], col.depth[solid], col.error[solid], col.count[solid]) \
        if solid.sum() >= 3 else col
    box = _fit_box(fit_on, cam)
    # A front and a side meeting at a corner, fitting within the noise, are a box's: no arc
    # of a circle fits both planes at once.
    corner = box is not None and box[2] and box[1] <= _CHI2_OK
    cyl = None if corner else _fit_circle(fit_on, cam, config)
    box_ok = box is not None and box[1] <= _CHI2_OK
    cyl_ok = cyl is not None and cyl[0] <= _CHI2_OK

    def measured(u: np.ndarray) -> np.ndarray:
        return np.interp(u, col.u, col.depth)

    def checked(model: SideDepth) -> SideDepth:
        """The model where the column agrees with it: a plane seen at a grazing angle turns a
        millimetre of fit into centimetres of depth, and the column's own reading says so."""
        def side(u: np.ndarray) -> np.ndarray:
            d = model(u)
            at = np.clip(np.searchsorted(col.u, u), 0, len(col.u) - 1)
            seen = col.u[at] == u
            off = np.abs(d - col.depth[at]) > _OUTLIER * col.error[at] + 2 * config.sensor.quantum
            return np.where(~np.isfinite(d) | (seen & off), measured(u), d)
        return side

    def on_circle(p: np.ndarray) -> SideDepth:  # a grazing ray the circle just misses: tangent
        px, py, _ = cam.position
        return checked(lambda u: _circle_entry(p, cam.column_slope(u), px, py, tangent=True))

    if box_ok and (not cyl_ok or cyl[0] > _PREFER * box[1]):
        return checked(box[0]), "cuboid"
    if cyl_ok and (not box_ok or box[1] > _PREFER * cyl[0]):
        return on_circle(cyl[1]), "cylinder"
    if box_ok and cyl_ok:  # both fit: the circle's third parameter must earn its place
        n = len(fit_on.u)
        gain = box[1] * max(n - 2, 1) - cyl[0] * max(n - 3, 1)
        return (on_circle(cyl[1]), "cylinder") if gain >= 9.0 else (checked(box[0]),
                                                                     "cuboid")
    # Neither fits within the noise (outlier columns the trimming kept): one that fits
    # within a few times it, while the other fails outright, still tells the shape.
    loose = _LOOSE * _CHI2_OK
    if box is not None and box[1] <= loose and (cyl is None or cyl[0] > _DECISIVE * box[1]):
        return checked(box[0]), "cuboid"
    if cyl is not None and cyl[0] <= loose and (box is None or box[1] > _DECISIVE * cyl[0]):
        return on_circle(cyl[1]), "cylinder"
    return measured, "ambiguous"


def _fit_box(col: _Columns, cam: Camera) -> tuple[SideDepth, float, bool] | None:
    """A front plane, plus the side plane facing the camera; (model, reduced chi-square,
    whether a side plane was needed)."""
    keep = np.ones(len(col.u), bool)
    for _ in range(2):
        fit = _box_least_squares(col, cam, keep)
        if fit is None:
            return None
        model, has_side = fit
        pred = model(col.u)
        res = np.abs(col.depth - pred) / col.error
        keep_next = res < _OUTLIER
        if keep_next.sum() < 0.8 * len(keep) or (keep_next == keep).all():
            break
        keep = keep_next
    res = (col.depth - pred)[keep] / col.error[keep]
    dof = max(int(keep.sum()) - 2, 1)
    return model, float(res @ res / dof), has_side


def _box_least_squares(col: _Columns, cam: Camera,
                       keep: np.ndarray) -> tuple[SideDepth, bool] | None:
    """Best split of the columns into front (outer) and side (inner) by weighted least squares.

    Side pixels lie on x = x_s, so their depth is (x_s - px) / slope(u); the side facing the
    camera is the one nearer the image centre, so the split runs from the outer columns in.
    """
    slope = cam.column_slope(col.u)
    if not keep.any():
        return None
    inward = 1 if (slope[keep] > 0).all() else (-1 if (slope[keep] < 0).all() else 0)
    order = np.argsort(col.u) if inward >= 0 else np.argsort(-col.u)
    w = np.where(keep, 1.0 / col.error**2, 0.0)[order]
    m, a = col.depth[order], 1.0 / slope[order]
    pre = [np.concatenate(([0.0], np.cumsum(x))) for x in (w, w * m, w * m * m)]
    suf = [np.append(np.cumsum(x[::-1])[::-1], 0.0) for x in (w * m * m, w * a * m, w * a * a)]
    with np.errstate(divide="ignore", invalid="ignore"):
        front = pre[2] - np.where(pre[0] > 0, pre[1] ** 2 / pre[0], 0.0)
        side = suf[0] - np.where(suf[2] > 0, suf[1] ** 2 / suf[2], 0.0)
    n = len(order)
    chi = front + (side if inward else np.where(np.arange(n + 1) == n, 0.0, np.inf))
    k = int(np.argmin(chi))
    if chi[n] - chi[k] < 9.0:  # a side plane must earn its parameter (3 sigma)
        k = n
    d_front = pre[1][k] / pre[0][k] if pre[0][k] > 0 else -np.inf
    side_x = suf[1][k] / suf[2][k] if k < n and suf[2][k] > 0 else None

    def model(u: np.ndarray) -> np.ndarray:
        out = np.full(np.shape(u), d_front)
        if side_x is not None:  # the farther entry: the side beyond the corner, else the front
            s = cam.column_slope(u)
            with np.errstate(divide="ignore", invalid="ignore"):
                on_side = np.where(s * side_x > 0, side_x / s, -np.inf)
            out = np.maximum(out, on_side)
        return out

    return model, side_x is not None


def _fit_circle(col: _Columns, cam: Camera,
                config: Config) -> tuple[float, np.ndarray] | None:
    """An upright cylinder's circle through the column points, refined on the depths;
    (reduced chi-square, (cx, cy, r))."""
    if len(col.u) < 4:
        return None
    px, py, _ = cam.position
    slope = cam.column_slope(col.u)
    x, y = px + slope * col.depth, py - col.depth
    w = 1.0 / col.error**2
    a = np.empty((len(x), 3))
    a[:, 0], a[:, 1], a[:, 2] = 2 * x, 2 * y, 1.0
    sol = _solve3(a.T @ (a * w[:, None]), a.T @ (w * (x * x + y * y)))
    if sol is None:  # the points on a line: no circle
        return None
    r2 = sol[2] + sol[0] ** 2 + sol[1] ** 2
    if not r2 > 0:
        return None
    p = np.array([sol[0], sol[1], np.sqrt(r2)])
    for _ in range(4):  # Gauss-Newton on the depth residuals
        pred = _circle_entry(p, slope, px, py)
        if not np.isfinite(pred).all():
            return None
        # The entry depth t solves (ox + s t)^2 + (oy - t)^2 = r^2 (o: camera - centre), so
        # dt/dp = -(df/dp) / (df/dt) by implicit differentiation.
        ex, ey = px - p[0] + slope * pred, py - p[1] - pred
        dfdt = 2 * (slope * ex - ey)
        jac = np.empty((len(ex), 3))
        jac[:, 0], jac[:, 1], jac[:, 2] = ex, ey, p[2]
        jac *= (2.0 / dfdt)[:, None]
        step = _solve3(jac.T @ (jac * w[:, None]), jac.T @ (w * (col.depth - pred)))
        if step is None:
            return None
        p = p + step
        if np.abs(step).max() < 1e-5:  # converged to a hundredth of a millimetre
            break
    pred = _circle_entry(p, slope, px, py)
    r_lo, r_hi = config.objects.cylinder_radius
    if not (np.isfinite(pred).all() and 0.5 * r_lo <= p[2] <= 1.5 * r_hi):
        return None
    res = (col.depth - pred) / col.error
    keep = np.abs(res) < _OUTLIER
    if keep.sum() < 0.8 * len(res):
        return None
    return float(res[keep] @ res[keep] / max(int(keep.sum()) - 3, 1)), p


def _solve3(m: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """x with m x = b for a 3x3 m by Cramer's rule (None when m is singular to working
    precision): ``np.linalg.solve``'s overhead is most of a circle fit's time."""
    (a, b_, c), (d, e, f), (g, h, i) = m.tolist()
    r0, r1, r2 = b.tolist()
    co = (e * i - f * h, f * g - d * i, d * h - e * g)
    det = a * co[0] + b_ * co[1] + c * co[2]
    scale = max(abs(a), abs(b_), abs(c), abs(d), abs(e), abs(f), abs(g), abs(h), abs(i))
    if not abs(det) > 1e-13 * scale ** 3:
        return None
    return np.array([r0 * co[0] + r1 * (c * h - b_ * i) + r2 * (b_ * f - c * e),
                     r0 * co[1] + r1 * (a * i - c * g) + r2 * (c * d - a * f),
                     r0 * co[2] + r1 * (b_ * g - a * h) + r2 * (a * e - b_ * d)]) / det


def _circle_entry(p: np.ndarray, slope: np.ndarray, px: float, py: float,
                  tangent: bool = False) -> np.ndarray:
    """Depth at which each column's ray enters the circle (cx, cy, r); where it misses, NaN,
    or with ``tangent`` the depth of its closest approach."""
    cx, cy, r = p
    ox, oy = px - cx, py - cy
    qa = slope * slope + 1.0
    qb = 2.0 * (slope * ox - oy)
    qc = ox * ox + oy * oy - r * r
    disc = qb * qb - 4 * qa * qc
    if tangent:
        disc = np.maximum(disc, 0.0)
    with np.errstate(invalid="ignore"):
        return (-qb - np.sqrt(disc)) / (2 * qa)


def _redraw(rows: np.ndarray, cols: np.ndarray, side_depth: SideDepth | None,
            z_top: float | None, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's depth, the farther of its column's side entry and its row's top entry,
    and which pixels the top gave."""
    d = np.full(len(rows), -np.inf)
    if side_depth is not None:
        d = side_depth(cols)
    on_top = np.zeros(len(rows), bool)
    if z_top is not None:
        slope = cam.row_slope(rows)
        with np.errstate(divide="ignore"):
            top = np.where(slope < 0, (z_top - cam.position[2]) / slope, -np.inf)
        on_top = top > d
        d = np.maximum(d, top)
    return np.where(np.isfinite(d) & (d > 0), d, 0.0), on_top
