"""Estimating the visible objects from one observation.

From the depth image every pixel of an object's segment becomes a 3-D point. An upright
cylinder's depth depends on the column alone, so each column of a segment collapses to one
floor point (x, y): a cuboid's column points lie on its front plane (y = front) or on one side
plane (x = const), a cylinder's on a circle. The better of the two fits decides the shape.

Each estimate carries two prisms: ``inner``, certainly inside the object (what was seen,
grown to the smallest size the config allows), and ``outer``, certainly containing it (an edge
hidden behind a nearer object extends to the largest size the config allows). Collision checks
use ``outer``, stacking onto an object uses ``inner``, so generated actions stay safe for every
object consistent with the observation. This is what policies may know: never the true state.

Those guarantees hold on exact frames. On a real camera's frames, restored by
:mod:`staxbt.perception.depth`, they become rates, measured by ``benchmarks/
bench_perception.py --sensor carmine`` (the README gives them): the estimates take the
restoration's shapes and allow the sensor's slack, but a restoration's slip can still leave an
outer prism a little short of the object.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from staxbt.config import Config
from staxbt.perception.pixels import label_means, planes_of
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, segments
from staxbt.render.projection import column_span
from staxbt.world.geometry import Prism, box, cylinder
from staxbt.world.objects import FLOOR

_CIRCLE_SLACK = 3e-3  # m: how far a circle fitted on restored depth may be off (measured)
_EVIDENCE = 2  # rows that must see past an edge on restored frames (one may be a slip)
# On rectified frames (rays_past False): drawn from another view, a few rows beside an edge
# may show what that view saw past a neighbour the level view would see instead.
_EVIDENCE_RECTIFIED = 4


@dataclass(frozen=True)
class ObservedObject:
    """One visible object as perception estimates it (shelf frame, metres).

    ``shape`` is "cuboid", "cylinder" or "unknown" (too little seen to tell them apart).
    ``support`` is "floor", the label of the visible object beneath, or None when it rests on
    something hidden; ``support_seen`` says whether the contact itself was visible, and
    ``might_rest_on`` lists the visible objects it may rest on instead when it was not. The
    ``*_known`` flags say whether an extent was seen or only bounded.
    """

    label: int
    id: str
    shape: str
    inner: Prism
    outer: Prism
    front: float
    top: float
    bottom: float
    depth_known: bool
    top_known: bool
    x_known: tuple[bool, bool]  # (low-x edge, high-x edge)
    support: str | int | None
    support_seen: bool
    might_rest_on: tuple[int, ...]  # labels it may rest on instead (contact hidden)
    columns: tuple[int, int]  # visible mask's first and last image column
    pixels: int
    color: tuple[int, int, int]

    @property
    def estimate(self) -> Prism:
        """Best single guess of the object: its inner prism (what was certainly seen)."""
        return self.inner


@dataclass
class _Segment:
    """One segment's pixels, in raster order (row by row, columns ascending)."""

    label: int
    rows: np.ndarray
    cols: np.ndarray
    depth: np.ndarray
    points: np.ndarray  # (n, 3)
    sure: np.ndarray | None = None  # pixels whose depth was measured (None: all)
    _extremes: dict[tuple[bool, bool], np.ndarray] = field(default_factory=dict, repr=False)

    def extreme(self, of_rows: bool, low: bool) -> np.ndarray:
        """The first (low) or last pixel of each row, or the top (low) or bottom pixel of
        each column; the raster order makes both a matter of where runs begin and end."""
        key = (of_rows, low)
        if key not in self._extremes:
            if of_rows:
                group, order = self.rows, None
            else:
                order = np.argsort(self.cols, kind="stable")  # each column top to bottom
                group = self.cols[order]
            change = group[1:] != group[:-1]
            edge = np.concatenate(([True], change)) if low else np.concatenate((change, [True]))
            pick = np.zeros(len(group), bool)
            pick[np.flatnonzero(edge) if order is None else order[edge]] = True
            self._extremes[key] = pick
        return self._extremes[key]


def estimate_objects(obs: Observation, config: Config, target: set[int] | None = None,
                     shapes: dict[int, str] | None = None,
                     measured: np.ndarray | None = None,
                     rays_past: bool = True,
                     backs: dict[int, float] | None = None) -> list[ObservedObject]:
    """Estimates for every labelled segment except the shelf's and the target's.

    ``target`` names the target's segments when the frame does not (by colour, on real
    frames); by default only ``obs.target_label`` is skipped. ``shapes`` are the shapes depth
    restoration fitted (:mod:`staxbt.perception.depth`), which then replace the exact-fit test
    of a noiseless frame; ``measured`` marks the pixels whose restored depth is measured, the
    only ones trusted to say how deep an object certainly reaches. ``rays_past`` False: the
    frame's rays beside and above an object do not bound its depth (a rectified frame's were
    never cast: the camera that took it saw the object from elsewhere); ``backs`` then bound the
    labels' backs as that camera saw them (:func:`staxbt.perception.rectify.seen_backs`).
    """
    skip = set(target or ())
    if obs.target_label is not None:
        skip.add(obs.target_label)
    seg = obs.segmentation
    cam = obs.camera
    sx, sz = cam.ray_slopes()
    px, py, pz = cam.position
    raw: dict[int, _Segment] = {}
    for label, rows, cols in segments(seg):
        if label in skip:
            continue
        d = obs.depth[rows, cols].astype(np.float64)
        points = np.stack([px + sx[cols] * d, py - d, pz + sz[rows] * d], axis=-1)
        raw[label] = _Segment(label, rows, cols, d, points,
                              None if measured is None else measured[rows, cols])
    fitted = shapes or {}
    backs = backs or {}
    fits = {label: _fit(s, obs, config, fitted.get(label), rays_past, backs.get(label))
            for label, s in raw.items()}
    return _with_supports(fits, raw, obs, config)


@dataclass
class _Fit:
    shape: str
    inner: Prism
    outer: Prism
    front: float
    top: float
    top_known: bool
    depth_known: bool
    x_known: tuple[bool, bool]
    z_low: float
    bottom_occluded: bool
    top_occluded: bool
    pixel: float  # metres per pixel at the object's farthest point
    contact: np.ndarray  # (k, 2) floor (x, y) of its lowest seen pixels
    below: frozenset[int] = frozenset()  # labels of nearer things just below its lowest pixels


def _column_points(s: _Segment, z_top: float, level: float) -> np.ndarray:
    """One floor point (x, y) per image column: where the column meets the side surface.

    Below the top edge every pixel of a column hits the same vertical surface point, so the
    lowest pixel of the column stands for it, unless it lies on the top face itself.
    """
    keep = _col_extreme(s, low=False) & (s.points[:, 2] < z_top - level)
    return s.points[keep][:, :2]


def _nearer_neighbours(s: _Segment, picks: tuple[np.ndarray, ...], obs: Observation,
                       steps: tuple[tuple[int, int], ...],
                       margins: tuple[float, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each picked pixel of each pick, with its own (dr, dc) step and margin: is its
    neighbour there nearer (or off the image), and whose. All picks in one pass: each is a
    few dozen pixels, and a pass per pick is mostly numpy's overhead."""
    h, w = obs.depth.shape
    at = [np.flatnonzero(p) for p in picks]
    sizes = [len(i) for i in at]
    index = np.concatenate(at)
    rows = s.rows[index] + np.repeat([d for d, _ in steps], sizes)
    cols = s.cols[index] + np.repeat([d for _, d in steps], sizes)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    r, c = np.where(inside, rows, 0), np.where(inside, cols, 0)
    nearer = ~inside | (obs.depth[r, c] < s.depth[index] - np.repeat(margins, sizes))
    labels = np.where(inside, obs.segmentation[r, c], -1)
    bounds = np.cumsum(sizes)[:-1]
    return list(zip(np.split(nearer, bounds), np.split(labels, bounds), strict=True))


def _occluded(nearer: np.ndarray, evidence: int = 1) -> bool:
    """Whether fewer than ``evidence`` picked pixels have a clearly farther neighbour on that
    side: then the edge there is nowhere in view (a box's edge seen against the background in
    one row bounds it in every row; a neighbour at about the same depth may hide it)."""
    return int((~nearer).sum()) < min(evidence, len(nearer))


def _fit(s: _Segment, obs: Observation, config: Config, fitted: str | None = None,
         rays_past: bool = True, back_from_above: float | None = None) -> _Fit:
    cam, oc, pc = obs.camera, config.objects, config.perception
    flat, level, grow = pc.plane_tolerance, pc.level_tolerance, pc.size_margin
    margin = pc.occlusion_margin + (pc.restored_occlusion if _restored(config) else 0.0)
    x, y, z = s.points[:, 0], s.points[:, 1], s.points[:, 2]
    z_max, y_max = float(z.max()), float(y.max())
    on_top = (np.abs(z - z_max) < level) & (z_max < cam.position[2] - flat)
    has_top = _is_top_face(s, on_top, y_max, flat, level)
    on_top &= has_top
    pixel = float(s.depth.max()) / min(cam.fx, cam.fy)  # metres per pixel, at the farthest
    # On restored frames one pixel's edge may be a restoration's slip: two must agree.
    evidence = (_EVIDENCE if rays_past else _EVIDENCE_RECTIFIED) if _restored(config) else 1
    occ = _Occlusion(s, obs, margin, evidence)
    if has_top:
        top_out, top_known = z_max + grow, True
    elif not occ.top:
        top_out, top_known = z_max + pixel, True
    else:
        bound = _top_from_rays_above(s, obs, margin)
        top_out = min(config.shelf.max_stack_top, max(bound, z_max))
        top_known = bound < np.inf
    xy = _column_points(s, z_max, pc.level_tolerance)
    shape, (cx, cy, r) = _classify(xy, config, fitted)
    if shape == "cylinder":
        r = float(np.clip(r, *oc.cylinder_radius))
        # A circle fitted on restored depth is good to a few millimetres: the inner cylinder
        # keeps clear of what it cannot promise, the outer takes it in.
        circle_slack = _CIRCLE_SLACK if _restored(config) else 0.0
        shrink = grow + circle_slack
        return _Fit("cylinder", cylinder(cx, cy, max(r - shrink, grow), 0.0, z_max),
                    cylinder(cx, cy, r + grow + circle_slack, 0.0, top_out), cy + r, z_max,
                    top_known, True, (True, True), float(z.min()), occ.bottom, occ.top, pixel,
                    _lowest(s, pixel), occ.below)
    w_min, w_max = oc.cuboid_width[0], max(oc.cuboid_width[1], 2 * oc.cylinder_radius[1])
    d_min, d_max = oc.cuboid_depth[0], max(oc.cuboid_depth[1], 2 * oc.cylinder_radius[1])
    (xmin, xmax), (ymin, ymax) = config.shelf.x_range, config.shelf.y_range
    x_lo, x_hi = float(x.min()), float(x.max())
    # The inner prism rests on measured pixels only: a restored frame's unmeasured ones (a
    # hole given to the nearest segment) may lie beyond the object.
    seen = s.sure if s.sure is not None and s.sure.sum() >= 3 else np.ones(len(x), bool)
    in_lo, in_hi, in_top = float(x[seen].min()), float(x[seen].max()), float(z[seen].max())
    if shape == "ambiguous":
        return _ambiguous_fit(s, config, occ, pixel, top_out, top_known)
    # Only a front face is seen at one depth over two columns and two rows (a side face's
    # depth changes from column to column, a top face's from row to row).
    # On a restored frame two points of one face may differ by twice the surface's slack (a
    # rectified head-camera frame put one row of a box's front 2 mm nearer than the rest).
    front_rows = (np.abs(y - y_max) < flat + 2 * _noise_slack(config)) & ~on_top
    front_known = (len(np.unique(s.cols[front_rows])) >= 2
                   and len(np.unique(s.rows[front_rows])) >= 2)
    front_out = y_max if front_known else min(y_max + d_max, ymax)
    sure = y if s.sure is None or not s.sure.any() else y[s.sure]
    back_seen = float(sure.min())
    # A restored top may sit a little high; the rays over it then bound the back too tight.
    back_bound = max(_back_from_top(s, on_top, z_max - _noise_slack(config), x_lo, x_hi, obs),
                     _back_from_side(s, on_top, x_lo, x_hi, y_max, obs, flat)) \
        if rays_past else (-np.inf if back_from_above is None else back_from_above)
    depth_known = back_bound > -np.inf
    in_back = min(back_seen, y_max - d_min) if front_known else back_seen
    # The true front is at or before y_max, so the back is at most d_max behind y_max.
    out_back = back_bound if depth_known else max(y_max - d_max, ymin)
    if _restored(config):  # a restored point beyond what the rays allow is a restoration's slip
        in_back = max(in_back, min(out_back, y_max))
    # Image left is +x: a nearer left neighbour hides the high-x edge.
    # With one edge hidden, the object still spans w_min from its seen edge (known to a pixel).
    in_x0 = min(in_lo, in_hi + pixel - w_min) if occ.right and not occ.left else in_lo
    in_x1 = max(in_hi, in_lo - pixel + w_min) if occ.left and not occ.right else in_hi
    out_x0 = max(x_hi - w_max, xmin) if occ.right else x_lo - pixel
    out_x1 = min(x_lo + w_max, xmax) if occ.left else x_hi + pixel
    inner = box(in_x0, in_x1, max(in_back, ymin), y_max, 0.0, min(z_max, in_top))
    outer = box(min(out_x0, in_x0), max(out_x1, in_x1), min(out_back, inner.y0), front_out,
                0.0, max(top_out, z_max))
    return _Fit("cuboid", inner, outer, y_max, z_max, top_known, depth_known and front_known,
                (not occ.right, not occ.left), float(z.min()), occ.bottom, occ.top, pixel,
                _lowest(s, pixel), occ.below)


def _is_top_face(s: _Segment, level_pixels: np.ndarray, y_front: float, flat: float,
                 level: float) -> bool:
    """Whether the segment's highest, level pixels are a top face rather than a top edge.

    Only a horizontal face puts two pixels of one column at the same height. A top face one
    row tall fills its whole row with level pixels behind the front, all at one depth; a
    side face's or a cylinder's top row changes depth (and so height) across the row.
    """
    cols = s.cols[level_pixels]
    if len(cols) > len(np.unique(cols)):
        return True
    if not level_pixels.any():
        return False
    row = s.rows == s.rows[level_pixels].min()
    ys = s.points[row, 1]
    return (int(row.sum()) >= 2 and bool(level_pixels[row].all())
            and float(ys.max()) < y_front - flat and float(ys.max() - ys.min()) < level)


def _top_from_rays_above(s: _Segment, obs: Observation, margin: float) -> float:
    """An upper bound on the top from rays that pass above it, past nearer occluders.

    In each column, the first pixel above the segment that sees something clearly farther
    than the object shows a ray that misses the object; where that ray rises (above the
    horizon) it is lowest at the object's front, so the top lies below it there.
    """
    cam = obs.camera
    pz = cam.position[2]
    best = np.inf
    top_pick = _col_extreme(s, low=True)
    for row, col, own in zip(s.rows[top_pick], s.cols[top_pick], s.depth[top_pick],
                             strict=True):
        above = obs.depth[:row, col]
        free = np.flatnonzero(above >= own + margin)
        if not len(free):
            continue
        v = int(free[-1])  # the nearest such row above the object
        slope = float(cam.row_slope(v))
        if slope > 0:  # a rising ray: lowest over the object at its front
            best = min(best, pz + slope * float(own))
    return best


def _ambiguous_fit(s: _Segment, config: Config, occ: _Occlusion, pixel: float, top_out: float,
                   top_known: bool) -> _Fit:
    """A segment too small to tell a box from a cylinder: bound both, certain of little.

    Without a shape even a visible silhouette edge says little (a cylinder's cap is narrower
    than the cylinder), so the outer box reaches the largest object size beyond the seen points
    on every side; the inner prism degenerates to a seen surface point.
    """
    oc = config.objects
    x, y, z = s.points[:, 0], s.points[:, 1], s.points[:, 2]
    size = max(oc.cuboid_width[1], oc.cuboid_depth[1], 2 * oc.cylinder_radius[1])
    (xmin, xmax), (ymin, ymax) = config.shelf.x_range, config.shelf.y_range
    x_lo, x_hi, y_max, z_max = float(x.min()), float(x.max()), float(y.max()), float(z.max())
    outer = box(max(x_hi - size, xmin), min(x_lo + size, xmax), max(y_max - size, ymin),
                min(float(y.min()) + size, ymax), 0.0, max(top_out, z_max))
    k = int(np.argmax(y))
    inner = box(float(x[k]), float(x[k]), float(y[k]), float(y[k]), 0.0, z_max)
    return _Fit("unknown", inner, outer, y_max, z_max, top_known, False, (False, False),
                float(z.min()), occ.bottom, occ.top, pixel, _lowest(s, pixel), occ.below)


def _lowest(s: _Segment, pixel: float) -> np.ndarray:
    """Floor points of the segment's lowest pixels: where it meets what it rests on."""
    z = s.points[:, 2]
    return s.points[z <= z.min() + pixel][:, :2]


class _Occlusion:
    """Which sides of a segment border a nearer object (what lies beyond them is unseen)."""

    def __init__(self, s: _Segment, obs: Observation, margin: float, evidence: int = 1) -> None:
        # Left, right and top: a neighbour farther by the margin shows the edge; below, one
        # nearer by it stands in front.
        (left, _), (right, _), (top, _), (nearer, labels) = _nearer_neighbours(
            s, (_row_extreme(s, low=True), _row_extreme(s, low=False),
                _col_extreme(s, low=True), _col_extreme(s, low=False)),
            obs, ((0, -1), (0, 1), (-1, 0), (1, 0)), (-margin, -margin, -margin, margin))
        self.left, self.right, self.top = (_occluded(n, evidence) for n in (left, right, top))
        self.bottom = bool(nearer.any())
        self.below = frozenset(int(v) for v in labels[nearer])  # what is just in front below


def _ray_reaches(s: _Segment, obs: Observation, row: int, col: int, depth: float) -> bool:
    """Whether the ray of a pixel next to the segment passes ``depth`` without hitting it."""
    h, w = obs.depth.shape
    if not (0 <= row < h and 0 <= col < w) or obs.segmentation[row, col] == s.label:
        return False
    return bool(obs.depth[row, col] >= depth - 1e-6)


def _back_from_top(s: _Segment, on_top: np.ndarray, z_top: float, x_lo: float, x_hi: float,
                   obs: Observation) -> float:
    """Lower bound of the back face's y from rays passing just above the top face."""
    cam = obs.camera
    px, py, pz = cam.position
    best = -np.inf
    for col in np.unique(s.cols[on_top]):
        pick = on_top & (s.cols == col)
        k = np.argmin(s.rows[pick])
        row = int(s.rows[pick][k])
        slope = float(cam.row_slope(row - 1))
        if slope >= 0:
            continue
        depth = (z_top - pz) / slope
        if not _ray_reaches(s, obs, row - 1, int(col), depth):
            continue
        x_at = px + float(cam.column_slope(int(col))) * depth
        if x_lo <= x_at <= x_hi:  # the ray passes over the certain footprint
            best = max(best, py - depth)
    return best


def _back_from_side(s: _Segment, on_top: np.ndarray, x_lo: float, x_hi: float, y_front: float,
                    obs: Observation, flat: float) -> float:
    """Lower bound of the back face's y from rays passing just beside the side face."""
    cam = obs.camera
    px, py, pz = cam.position
    z_lo, z_hi = float(s.points[:, 2].min()), float(s.points[:, 2].max())
    best = -np.inf
    for x_side, step in ((x_lo, 1), (x_hi, -1)):  # image right (+u) is -x
        on_side = (np.abs(s.points[:, 0] - x_side) < flat) & ~on_top \
            & (s.points[:, 1] < y_front - flat)
        if not on_side.any():
            continue
        col = int(s.cols[on_side].max() if step > 0 else s.cols[on_side].min())
        slope_x = float(cam.column_slope(col + step))
        if slope_x == 0 or (x_side - px) / slope_x <= 0:
            continue
        depth = (x_side - px) / slope_x
        for row in s.rows[on_side & (s.cols == col)]:
            z_at = pz + float(cam.row_slope(int(row))) * depth
            if z_lo <= z_at <= z_hi and _ray_reaches(s, obs, int(row), col + step, depth):
                best = max(best, py - depth)
    return best


def _row_extreme(s: _Segment, low: bool) -> np.ndarray:
    """The first (low) or last pixel of each row of the segment."""
    return s.extreme(True, low)


def _col_extreme(s: _Segment, low: bool) -> np.ndarray:
    """The top (low) or bottom pixel of each column of the segment."""
    return s.extreme(False, low)


def _classify(xy: np.ndarray, config: Config,
              fitted: str | None = None) -> tuple[str, tuple[float, float, float]]:
    """"cuboid", "cylinder" or "ambiguous" from the column points, and the fitted circle.

    A cuboid's column points lie exactly on its front plane or one side plane, a cylinder's
    exactly on a circle; a segment of fewer than three columns, or one both fit about as well,
    stays ambiguous. A shape restoration ``fitted`` within the sensor's noise is taken as is.
    """
    if len(xy) < 3 or fitted in ("ambiguous", "empty"):
        return "ambiguous", (0.0, 0.0, 0.0)
    if fitted == "cuboid":  # a cuboid's estimate reads no circle
        return "cuboid", (0.0, 0.0, 0.0)
    x, y = xy[:, 0], xy[:, 1]
    if fitted is None:
        off_front = np.abs(y - y.max())
        res_box = min(float(np.max(np.minimum(off_front, np.abs(x - side))))
                      for side in (x.min(), x.max()))
        if res_box <= config.perception.exact_fit:
            return "cuboid", (0.0, 0.0, 0.0)
    a = np.c_[2 * x, 2 * y, np.ones_like(x)]
    sol, *_ = np.linalg.lstsq(a, x**2 + y**2, rcond=None)
    cx, cy = float(sol[0]), float(sol[1])
    r2 = float(sol[2]) + cx**2 + cy**2
    r = float(np.sqrt(r2)) if r2 > 0 else np.inf
    if fitted == "cylinder":
        return ("cylinder" if r2 > 0 else "ambiguous"), (cx, cy, r)
    res_circle = float(np.max(np.abs(np.hypot(x - cx, y - cy) - r))) if r2 > 0 else np.inf
    exact = config.perception.exact_fit
    r_lo, r_hi = config.objects.cylinder_radius
    if res_circle <= exact and res_box > 2 * res_circle and 0.5 * r_lo <= r <= 1.5 * r_hi:
        return "cylinder", (cx, cy, r)
    return "ambiguous", (cx, cy, r)


def _with_supports(fits: dict[int, _Fit], raw: dict[int, _Segment], obs: Observation,
                   config: Config) -> list[ObservedObject]:
    supports = {label: _support_of(label, fits, obs.camera, config) for label in fits}
    h_max = max(config.objects.cuboid_height[1], config.objects.cylinder_height[1])
    # Every segment's mean colour in one pass over the frame.
    colours = None if obs.rgb is None else label_means(
        obs.segmentation, planes_of(obs.rgb), int(obs.segmentation.max()) + 1)
    out = []
    for label, fit in fits.items():
        sup = supports[label]
        z0 = fits[sup.on].top if isinstance(sup.on, int) else (
            0.0 if sup.on == FLOOR else fit.z_low)
        # Certainly occupied down to its lowest seen point; it reaches down to its support
        # when the contact was seen, and at most h_max below its top when not.
        low = min(z0, fit.z_low) if sup.seen else max(0.0, fit.top - h_max)
        s = raw[label]
        colour = colours[label] if colours is not None else (0, 0, 0)
        outer = _grown(fit.outer.with_z(min(low, z0), fit.outer.z1), _noise_slack(config),
                       config)
        out.append(ObservedObject(
            label=label, id=obs.labels.get(label, f"object{label}"), shape=fit.shape,
            inner=fit.inner.with_z(min(fit.z_low, fit.top), fit.top), outer=outer,
            front=fit.front, top=fit.top, bottom=z0, depth_known=fit.depth_known,
            top_known=fit.top_known, x_known=fit.x_known, support=sup.on,
            support_seen=sup.seen, might_rest_on=sup.maybe,
            columns=(int(s.cols.min()), int(s.cols.max())), pixels=len(s.rows),
            color=tuple(int(c) for c in colour)))
    tol = config.perception.plane_tolerance
    out = [replace(o, outer=_clipped(o, out, tol, _noise_slack(config))) for o in out]
    if _restored(config):  # a restored segment's stray edge pixel is not the object's
        out = [replace(o, columns=_inside_span(o.columns, column_span(o.outer, obs.camera)))
               for o in out]
    return sorted(out, key=lambda o: o.label)


def _inside_span(columns: tuple[int, int], span: tuple[int, int] | None) -> tuple[int, int]:
    """The visible columns, clipped to the span of a prism certain to contain the object."""
    if span is None or columns[1] < span[0] or columns[0] > span[1]:
        return columns
    return (max(columns[0], span[0]), min(columns[1], span[1]))


def _restored(config: Config) -> bool:
    """Whether the frames come restored from a sensor model's noise (not exact)."""
    return config.sensor.model != "ideal"


def _noise_slack(config: Config) -> float:
    """How far a restored surface may lie from the truth (0 on exact frames), metres."""
    return config.perception.restored_slack if _restored(config) else 0.0


def _grown(p: Prism, slack: float, config: Config) -> Prism:
    """The prism grown by ``slack`` sideways and up, kept inside the shelf."""
    if slack <= 0:
        return p
    (xmin, xmax), (ymin, ymax) = config.shelf.x_range, config.shelf.y_range
    if p.circle:
        cx, cy = p.centre
        return cylinder(cx, cy, p.radius + slack, p.z0, p.z1 + slack)
    return box(max(p.x0 - slack, xmin), min(p.x1 + slack, xmax), max(p.y0 - slack, ymin),
               min(p.y1 + slack, ymax), p.z0, p.z1 + slack)


def _clipped(o: ObservedObject, others: list[ObservedObject], tol: float,
             slack: float = 0.0) -> Prism:
    """The outer box, pulled back from what other objects certainly occupy.

    Two objects never interpenetrate, so an unseen extent of ``o`` stops where another
    object's inner prism begins, along any axis where their certain parts line up
    (``slack``: how far a restored surface may lie from the truth).
    """
    p, a = o.outer, o.inner
    x0, x1, y0, y1, z0, z1 = p.x0, p.x1, p.y0, p.y1, p.z0, p.z1
    for b in (other.inner for other in others if other.label != o.label):
        z = min(a.z1, b.z1) - max(a.z0, b.z0) > tol
        under = b.z1 <= a.z0 + tol
        over = b.z0 >= a.z1 - tol
        sideways = z and not p.circle  # a fitted circle is already tight in x and y
        if not (under or over or sideways):
            continue
        ys = _span(b, 1, a.x0, a.x1, tol)  # b's y-extent over a's x-range
        xs = _span(b, 0, a.y0, a.y1, tol)
        if ys is not None and xs is not None and under:
            z0 = max(z0, b.z1)  # b lies under it: it cannot reach lower than b's top
        if ys is not None and xs is not None and over:
            # b lies over it, and a top is flat: the rays over its front that met b's front
            # said nothing of how high it reaches behind (a stack's middle box seemed as
            # tall as the stack, and no arm could lift the top box over it).
            z1 = min(z1, max(b.z0 + slack, a.z1))
        if not sideways:
            continue
        if ys is not None and ys[1] <= a.y0 + tol:
            y0 = max(y0, ys[1])  # b stands behind it
        if ys is not None and ys[0] >= a.y1 - tol:
            y1 = min(y1, ys[0])  # b stands in front
        if xs is not None and xs[1] <= a.x0 + tol:
            x0 = max(x0, xs[1])
        if xs is not None and xs[0] >= a.x1 - tol:
            x1 = min(x1, xs[0])
    if p.circle:
        return p.with_z(min(z0, a.z0), z1)
    return box(min(x0, a.x0), max(x1, a.x1), min(y0, a.y0), max(y1, a.y1), min(z0, a.z0), z1)


def _span(b: Prism, axis: int, lo: float, hi: float, tol: float) -> tuple[float, float] | None:
    """b's extent along ``axis`` (0 = x, 1 = y) over the other axis's interval [lo, hi]."""
    if axis == 1:
        other_lo, other_hi, own_lo, own_hi = b.x0, b.x1, b.y0, b.y1
    else:
        other_lo, other_hi, own_lo, own_hi = b.y0, b.y1, b.x0, b.x1
    if min(hi, other_hi) - max(lo, other_lo) <= tol:
        return None
    if not b.circle:
        return (own_lo, own_hi)
    centre, r = (other_lo + other_hi) / 2, b.radius
    nearest = min(max(centre, lo), hi)
    half = float(np.sqrt(max(r * r - (nearest - centre) ** 2, 0.0)))
    mid = (own_lo + own_hi) / 2
    return (mid - half, mid + half)


def _inside(p: Prism, xy: np.ndarray, tol: float) -> bool:
    """Whether every floor point lies in the prism's footprint."""
    if p.circle:
        cx, cy = p.centre
        return bool(np.all(np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) <= p.radius + tol))
    return bool(np.all((xy[:, 0] >= p.x0 - tol) & (xy[:, 0] <= p.x1 + tol)
                       & (xy[:, 1] >= p.y0 - tol) & (xy[:, 1] <= p.y1 + tol)))


@dataclass(frozen=True)
class _Support:
    on: str | int | None  # "floor", a label, or None (something hidden)
    seen: bool  # the contact itself was in view
    maybe: tuple[int, ...] = ()  # labels it may rest on instead, when the contact is hidden


def _support_of(label: int, fits: dict[int, _Fit], cam: Camera, config: Config) -> _Support:
    """What ``label`` rests on, from heights and footprints the observation makes certain.

    With the camera above a candidate's top, resting on it puts the contact line in view: the
    segment's lowest point sits on that top (within a pixel) above the candidate's certain
    footprint, while an object standing behind shows its lowest point below it (by less than a
    pixel when it stands close). With the camera below the top the contact hides behind the
    candidate's front edge, so only sizes can decide; what stays open is kept in ``maybe``.
    """
    pc, oc = config.perception, config.objects
    fit = fits[label]
    if fit.z_low < pc.floor_tolerance:
        return _Support(FLOOR, True)
    h_min = min(oc.cuboid_height[0], oc.cylinder_height[0])
    h_max = max(oc.cuboid_height[1], oc.cylinder_height[1])
    eps, tol = pc.level_tolerance, pc.plane_tolerance
    if _restored(config):
        # A restored top may sit a row off (a top face too thin to fit is missed, or fitted
        # a row high), and a fitted circle be a few millimetres off (its inner prism gives
        # them up): the contact test allows two and a half pixels in height and the circle's
        # slack in the footprint.
        eps += 2.5 * fit.pixel
        tol += _CIRCLE_SLACK
    resting, maybe = [], []
    for other, f in fits.items():
        if other == label or fit.top - f.top < h_min - tol:
            continue  # itself, or too tall a base for an object of at least h_min
        if fit.inner.x0 < f.outer.x0 - tol or fit.inner.x1 > f.outer.x1 + tol:
            continue  # sticks out beyond it in x
        if fit.front > f.outer.y1 + tol or fit.inner.y0 < f.outer.y0 - tol:
            continue  # reaches in front of it or behind it
        # The candidate's measured top (its inner prism's, never above its restored one) may
        # sit lower: a hole its segment was given above its face, drawn at its front's depth,
        # reads as a higher top.
        low_top = f.inner.z1
        if f.top < cam.position[2] - tol and low_top - eps <= fit.z_low <= f.top + fit.pixel + eps:
            if _inside(f.inner, fit.contact, tol):  # the contact lies on the candidate's top
                resting.append((abs(fit.z_low - f.top), other))
            else:  # or just behind it: the sightline over its back edge looks the same
                maybe.append(other)
        elif fit.z_low >= low_top - eps and (fit.below - {other, 0, -1}
                                           or f.top >= cam.position[2] - tol):
            maybe.append(other)  # the contact is hidden, by a third object or by its edge
    if resting:
        return _Support(min(resting)[1], True)
    if not fit.bottom_occluded:
        return _Support(None, False)  # its bottom is in view yet rests on nothing seen
    if maybe and fit.top > h_max + tol:
        best = max(maybe, key=lambda m: fits[m].top)
        return _Support(best, False, tuple(m for m in maybe if m != best))
    return _Support(FLOOR, False, tuple(maybe))
