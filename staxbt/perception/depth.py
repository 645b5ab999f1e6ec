"""Depth restoration: from a real camera's noisy, holed frame to surfaces perception can fit.

Every occluder is an upright prism (a box or a cylinder) and the camera is level, so each
image column is a vertical plane: the pixels of one segment in one column either see the
prism's vertical side at one depth ``d_side(u)``, or its horizontal top at the depth where the
row's ray falls to the top's height, ``d_top(v)``; a pixel sees the farther of the two
entries, ``max(d_side(u), d_top(v))``. :func:`restore` fits that model to each segment:

1. per column, the median depth of the pixels not on the top face (robust to the holes, jitter
   and mixed pixels of an edge); the top's height from the pixels clearly behind the side;
2. over the columns, a box (front plane, plus the side plane facing the camera) and a circle,
   weighted by each column's standard error from the sensor model (:mod:`staxbt.render.sensor`);
3. a model that fits within the noise while the other does not is adopted, and the segment's
   depth redrawn from it; otherwise (a small or ambiguous view) the column medians stand.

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
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation
from staxbt.render.renderer import SHELF_LABEL, shelf_background
from staxbt.render.sensor import axial_sigma, depth_metres

_CHI2_OK = 4.0  # a model fits when its reduced chi-square stays below this
_PREFER = 4.0  # ... and the other model's is this many times larger (or it does not fit)
_OUTLIER = 4.0  # columns this many standard errors off a model are not held against it
_FLOOR = 2e-4  # m: the smallest standard error of a column median (jitter, quantisation)


class NoUsableDepthError(ValueError):
    """The frame holds too little depth to perceive from (the message says how little)."""


@dataclass(frozen=True)
class Restored:
    """A restored frame and what restoring it found."""

    observation: Observation  # depth float32 metres, finite everywhere
    valid_share: float  # pixels that returned depth
    shapes: dict[int, str]  # label -> "cuboid", "cylinder", "ambiguous" or "empty"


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
        raise NoUsableDepthError(f"no usable depth: {share:.0%} of the pixels returned depth "
                            f"(at least {need:.0%} needed)")
    cam = obs.camera
    background, _ = shelf_background(cam, config.shelf)
    seg = obs.segmentation
    depth = depth / _scale_error(depth, background, seg == SHELF_LABEL)
    out = background.astype(np.float64).copy()
    shapes: dict[int, str] = {}
    # A pixel beside another segment may have read it (jitter, a lidar's mixed pixels).
    inner = np.ones(seg.shape, bool)
    inner[:, 1:] &= seg[:, 1:] == seg[:, :-1]
    inner[:, :-1] &= seg[:, :-1] == seg[:, 1:]
    flat = seg.ravel()
    order = np.argsort(flat, kind="stable")
    bounds = np.flatnonzero(np.diff(flat[order])) + 1
    for chunk in np.split(order, bounds):
        label = int(flat[chunk[0]])
        if label == SHELF_LABEL:
            continue
        rows, cols = np.divmod(chunk, seg.shape[1])
        d, shape = _restore_segment(rows, cols, depth[rows, cols], inner[rows, cols], cam,
                                    config)
        out[rows, cols] = np.minimum(d, background[rows, cols])  # nothing lies behind the shelf
        shapes[label] = shape
    return Restored(replace(obs, depth=out.astype(np.float32)), share, shapes)


def _scale_error(depth: np.ndarray, background: np.ndarray, shelf: np.ndarray) -> float:
    """The frame's depth scale error (a lidar's per-frame bias), read off the shelf itself,
    whose depth the calibration knows: the median ratio of observed to known depth."""
    seen = shelf & np.isfinite(depth)
    if seen.sum() < 100:
        return 1.0
    return float(np.median(depth[seen] / background[seen]))


@dataclass
class _Columns:
    u: np.ndarray  # image columns with side pixels
    median: np.ndarray  # their median side depth (m)
    error: np.ndarray  # standard error of each median (m)
    count: np.ndarray


def _restore_segment(rows: np.ndarray, cols: np.ndarray, d: np.ndarray, inner: np.ndarray,
                     cam: Camera, config: Config) -> tuple[np.ndarray, str]:
    ok = np.isfinite(d)
    if ok.sum() < 3:
        return np.zeros(len(d)), "empty"
    if (ok & inner).sum() >= max(3, ok.sum() // 2):
        ok &= inner  # the edge pixels are the least trustworthy: fit without them
    r, c, dv = rows[ok], cols[ok], d[ok]
    sigma = axial_sigma(config.sensor, dv)
    z_top = _top_height(r, c, dv, sigma, cam)
    side = np.ones(len(dv), bool)
    if z_top is not None:
        slope = cam.row_slope(r)
        z = cam.position[2] + slope * dv
        side = ~(np.abs(z - z_top) < np.maximum(3 * np.abs(slope) * sigma, 1e-3))
    columns = _column_medians(c[side], dv[side], config)
    if columns is None:
        side_depth, shape = None, "ambiguous"
    else:
        side_depth, shape = _fit_side(columns, cam, config)
    return _redraw(rows, cols, side_depth, z_top, cam), shape


def _top_height(r: np.ndarray, c: np.ndarray, d: np.ndarray, sigma: np.ndarray,
                cam: Camera) -> float | None:
    """The top face's height, or None when no top face is in view (a consensus fit).

    Each pixel clearly behind its column's side proposes the height its ray falls to; the
    proposal that explains the most pixels within the noise, as ``max(side, top)``, wins, if
    it explains more than no top at all. A pixel that read a neighbouring row (the lateral
    jitter) is about one row's depth step off and counts for none.
    """
    lower = _column_lower_median(r, c, d)
    slope = cam.row_slope(r)
    pz = cam.position[2]
    z_all = pz + slope * d
    behind = (d > lower + 3 * sigma + 1e-3) & (slope < 0) & (z_all < pz - 2e-3)
    if behind.sum() < 3:
        return None
    proposals = np.unique(np.round(np.quantile(z_all[behind], np.linspace(0, 1, 41)), 4))
    tol = 2.5 * sigma + 1e-3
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
    return float(np.median(z_all[on_top]))


def _column_lower_median(r: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Per pixel: the median depth of the lower half of its column's pixels."""
    order = np.lexsort((r, c))
    cs = c[order]
    start = np.r_[0, np.flatnonzero(np.diff(cs)) + 1]
    count = np.diff(np.r_[start, len(cs)])
    rank = np.arange(len(cs)) - np.repeat(start, count)
    lower = rank >= np.repeat(count // 2, count)
    keys, med = _group_median(cs[lower], d[order][lower])
    per = np.empty(len(d))
    per[order] = med[np.searchsorted(keys, cs)]
    return per


def _group_median(keys: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The (lower) median of ``values`` for each distinct key, keys sorted."""
    order = np.lexsort((values, keys))
    k = keys[order]
    start = np.r_[0, np.flatnonzero(np.diff(k)) + 1]
    count = np.diff(np.r_[start, len(k)])
    return k[start], values[order][start + (count - 1) // 2]


def _column_medians(c: np.ndarray, d: np.ndarray, config: Config) -> _Columns | None:
    if len(c) == 0:
        return None
    u, med = _group_median(c, d)
    count = np.bincount(np.searchsorted(u, c), minlength=len(u))
    sigma = axial_sigma(config.sensor, med)
    q = config.sensor.quantum
    error = np.sqrt((np.pi / 2 * sigma**2 + q * q / 12) / count + _FLOOR**2)
    return _Columns(u, med, error, count)


SideDepth = Callable[[np.ndarray], np.ndarray]  # image columns -> side depth (m)


def _fit_side(col: _Columns, cam: Camera, config: Config) -> tuple[SideDepth, str]:
    """The side depth of any column under the adopted model, and the model's name."""
    box = _fit_box(col, cam)
    cyl = _fit_circle(col, cam, config)
    box_ok = box is not None and box[1] <= _CHI2_OK
    cyl_ok = cyl is not None and cyl[1] <= _CHI2_OK

    def medians(u: np.ndarray) -> np.ndarray:
        return np.interp(u, col.u, col.median)

    def or_medians(model: SideDepth) -> SideDepth:  # a grazing ray the fit just misses
        return lambda u: np.where(np.isfinite(d := model(u)), d, medians(u))

    if box_ok and (not cyl_ok or cyl[1] > _PREFER * box[1]):
        return or_medians(box[0]), "cuboid"
    if cyl_ok and (not box_ok or box[1] > _PREFER * cyl[1]):
        return or_medians(cyl[0]), "cylinder"
    return medians, "ambiguous"


def _fit_box(col: _Columns, cam: Camera) -> tuple[SideDepth, float] | None:
    """A front plane, plus the side plane facing the camera; (model, reduced chi-square)."""
    keep = np.ones(len(col.u), bool)
    for _ in range(2):
        fit = _box_least_squares(col, cam, keep)
        if fit is None:
            return None
        model = fit
        pred = model(col.u)
        res = np.abs(col.median - pred) / col.error
        keep_next = res < _OUTLIER
        if keep_next.sum() < 0.8 * len(keep) or (keep_next == keep).all():
            break
        keep = keep_next
    res = (col.median - pred)[keep] / col.error[keep]
    dof = max(int(keep.sum()) - 2, 1)
    return model, float(res @ res / dof)


def _box_least_squares(col: _Columns, cam: Camera, keep: np.ndarray) -> SideDepth | None:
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
    m, a = col.median[order], 1.0 / slope[order]
    pre = [np.r_[0.0, np.cumsum(x)] for x in (w, w * m, w * m * m)]
    suf = [np.r_[np.cumsum(x[::-1])[::-1], 0.0] for x in (w * m * m, w * a * m, w * a * a)]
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
    side_cols = col.u[order][k:]
    lo, hi = (side_cols.min() - 1, side_cols.max() + 1) if side_x is not None else (0, -1)

    def model(u: np.ndarray) -> np.ndarray:
        out = np.full(np.shape(u), d_front)
        if side_x is not None:  # only where the side was seen: it ends at the box's corner
            s = cam.column_slope(u)
            with np.errstate(divide="ignore", invalid="ignore"):
                on_side = np.where((s * side_x > 0) & (u >= lo) & (u <= hi), side_x / s, -np.inf)
            out = np.maximum(out, on_side)
        return out

    return model


def _fit_circle(col: _Columns, cam: Camera, config: Config) -> tuple[SideDepth, float] | None:
    """An upright cylinder's circle through the column points, refined on the depths."""
    if len(col.u) < 4:
        return None
    px, py, _ = cam.position
    slope = cam.column_slope(col.u)
    x, y = px + slope * col.median, py - col.median
    w = 1.0 / col.error**2
    a = np.c_[2 * x, 2 * y, np.ones_like(x)] * np.sqrt(w)[:, None]
    sol, *_ = np.linalg.lstsq(a, (x * x + y * y) * np.sqrt(w), rcond=None)
    r2 = sol[2] + sol[0] ** 2 + sol[1] ** 2
    if not r2 > 0:
        return None
    p = np.array([sol[0], sol[1], np.sqrt(r2)])
    for _ in range(4):  # Gauss-Newton on the depth residuals
        pred = _circle_entry(p, slope, px, py)
        if not np.isfinite(pred).all():
            return None
        jac = np.stack([(_circle_entry(p + h, slope, px, py) - pred) / 1e-6
                        for h in np.eye(3) * 1e-6], axis=1)
        lhs = jac.T @ (jac * w[:, None])
        try:
            p = p + np.linalg.solve(lhs, jac.T @ (w * (col.median - pred)))
        except np.linalg.LinAlgError:
            return None
    pred = _circle_entry(p, slope, px, py)
    r_lo, r_hi = config.objects.cylinder_radius
    if not (np.isfinite(pred).all() and 0.5 * r_lo <= p[2] <= 1.5 * r_hi):
        return None
    res = (col.median - pred) / col.error
    keep = np.abs(res) < _OUTLIER
    if keep.sum() < 0.8 * len(res):
        return None

    def model(u: np.ndarray) -> np.ndarray:
        return _circle_entry(p, cam.column_slope(u), px, py)

    return model, float(res[keep] @ res[keep] / max(int(keep.sum()) - 3, 1))


def _circle_entry(p: np.ndarray, slope: np.ndarray, px: float, py: float) -> np.ndarray:
    """Depth at which each column's ray enters the circle (cx, cy, r); NaN if it misses."""
    cx, cy, r = p
    ox, oy = px - cx, py - cy
    qa = slope * slope + 1.0
    qb = 2.0 * (slope * ox - oy)
    qc = ox * ox + oy * oy - r * r
    disc = qb * qb - 4 * qa * qc
    with np.errstate(invalid="ignore"):
        return (-qb - np.sqrt(disc)) / (2 * qa)


def _redraw(rows: np.ndarray, cols: np.ndarray, side_depth: SideDepth | None,
            z_top: float | None, cam: Camera) -> np.ndarray:
    """Each pixel's depth: the farther of its column's side entry and its row's top entry."""
    d = np.full(len(rows), -np.inf)
    if side_depth is not None:
        d = side_depth(cols)
    if z_top is not None:
        slope = cam.row_slope(rows)
        with np.errstate(divide="ignore"):
            top = np.where(slope < 0, (z_top - cam.position[2]) / slope, -np.inf)
        d = np.maximum(d, top)
    return np.where(np.isfinite(d) & (d > 0), d, 0.0)
