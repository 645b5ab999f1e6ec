"""The geometric occupancy distribution: where the hidden target could be (DESIGN.md §4).

A target pose (x, y on the floor) is *possible* when the target there would be fully hidden
from the camera and would intersect nothing observed. The distribution is the normalised sum of
the silhouettes of the possible poses: ``p2d[v, u]`` is the chance that pixel (v, u) would show
the target if the occluders were removed (uniform over the possible poses of a grid), and
``p1d[u]`` its sum over rows.

The hidden test is exact for the pixel-centre rays the renderer uses. The camera is level, so
each image column is a vertical plane: a pose's footprint cuts column u's plane in a chord
[d_in, d_out] of depths, and the target at that pose would be seen in column u exactly when

* a ray steep enough to be below the target's top at d_in reaches past d_in (observed depth
  > d_in): a suffix maximum of the depth over rows answers it in O(1); or
* a ray that descends to the top plane z = h inside the chord ends below that plane (observed
  point lower than h): a "next row below h" table answers it in O(1).

Everything that depends only on the camera and the pose grid (chords, row bands, silhouette
rows) is computed once per config; an observation costs a few gathers per (pose, column).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache, partial

import numpy as np

from staxbt.config import Config
from staxbt.render.camera import Camera
from staxbt.render.sensor import axial_sigma, depth_error_bound
from staxbt.world.geometry import Prism

_EPS = 1e-5  # m: ties between observed and target depth count as hidden (exact frames)
_COLLAPSE_SLACK = 2  # pixels around a visible target that may belong to it
_COVERAGE = 0.95  # an explaining pose covers this share of the best pose's target pixels
_TOUCH = 1e-6  # m: surfaces this close touch without interpenetrating


@dataclass(frozen=True)
class DepthView:
    """Lookup tables of one depth image: suffix maxima, observed heights, next rows below."""

    depth: np.ndarray
    suffix_max: np.ndarray
    z_obs: np.ndarray
    below: dict[float, np.ndarray]
    target_mask: np.ndarray | None
    grown: np.ndarray | None = None  # target pixels with their slack, treated as the target
    local: np.ndarray | None = None  # for a partial view: image column -> its column here
    full_grown: np.ndarray | None = None  # a partial view's whole-image ``grown``

    @property
    def image_grown(self) -> np.ndarray | None:
        return self.grown if self.local is None else self.full_grown

    @property
    def collapse(self) -> bool:
        return self.target_mask is not None


@dataclass(frozen=True)
class Tables:
    """One aspect ratio's occupancy of one depth image, as exact integer bookkeeping."""

    ratio: float
    seen: np.ndarray  # (E,) bool: would this (pose, column) show the target?
    bad: np.ndarray  # (P,) int: columns of each pose that would show it
    hits: np.ndarray  # (P,) int: observed objects each pose would interpenetrate
    explains: np.ndarray  # (P,) bool: covers the visible target pixels (always, if none)
    columns: np.ndarray  # (W,) silhouette pixels of the possible poses per column (integers)

    @property
    def possible(self) -> np.ndarray:
        return (self.bad == 0) & (self.hits == 0) & self.explains

    @property
    def count(self) -> int:
        return int(self.possible.sum())

    @property
    def p1d(self) -> np.ndarray:
        count = self.count
        return self.columns / count if count else np.zeros_like(self.columns)


@dataclass(frozen=True)
class Occupancy:
    """The distribution for one target aspect ratio (height : width)."""

    aspect_ratio: float
    p1d: np.ndarray  # (W,) float64
    possible: np.ndarray  # (ny, nx) bool over the pose grid
    collapsed: bool  # the target was partly visible and the poses had to explain it
    tables: Tables | None = None  # the bookkeeping it came from (for incremental updates)
    view: DepthView | None = None
    splat: Callable[[], np.ndarray] | None = field(default=None, repr=False, compare=False)

    @property
    def n_possible(self) -> int:
        return int(self.possible.sum())

    @cached_property
    def p2d(self) -> np.ndarray:
        """(H, W) float64, drawn when first asked for: only pictures read it."""
        return self.splat()


@dataclass(frozen=True)
class _Entries:
    """One row per (pose, column) pair where the pose's footprint meets the column's plane."""

    pose: np.ndarray  # index into the flattened (ny, nx) pose grid
    col: np.ndarray
    d_in: np.ndarray
    d_out: np.ndarray


class OccupancyModel:
    """Pose grid and camera geometry, precomputed once; :meth:`compute` per observation."""

    def __init__(self, config: Config, camera: Camera) -> None:
        self.config = config
        self.camera = camera
        # A pose is seen only when the depth says so beyond the sensor's noise: a ray must
        # reach this much past the pose, or end this much below the target's top.
        self.eps_depth = _EPS + _depth_margin(config)
        self.eps_height = _EPS + self.eps_depth * float(np.abs(camera.row_slope(
            np.array([0, camera.height - 1]))).max())
        t = config.target
        self.width, self.depth = t.width, t.depth
        self.heights = {r: t.width * r for r in config.occupancy.aspect_ratios}
        self.xs, self.ys = pose_grid(config)
        gx, gy = np.meshgrid(self.xs, self.ys)
        self._gx, self._gy = gx.ravel(), gy.ravel()
        self.entries = self._chords(self._gx, self._gy)
        self.bands = {r: self._bands(self.entries, h) for r, h in self.heights.items()}
        self._rows = {r: np.maximum(b["sil1"] - b["sil0"] + 1, 0).astype(np.float64)
                      for r, b in self.bands.items()}  # silhouette pixels per entry
        e = self.entries
        width = camera.width
        self._flat = {r: (b["front"] * width + e.col, b["top0"] * width + e.col,
                          b["top0"] <= b["top1"]) for r, b in self.bands.items()}
        self._d_in_eps = e.d_in + self.eps_depth
        self._pose_start = np.searchsorted(e.pose, np.arange(len(self._gx) + 1))
        self._by_col = np.argsort(e.col, kind="stable")
        self._col_start = np.searchsorted(e.col[self._by_col], np.arange(camera.width + 1))
        self._mean_silhouette: dict[float, float] = {}

    @property
    def grid_shape(self) -> tuple[int, int]:
        return (len(self.ys), len(self.xs))

    def bound(self, occupancy: Occupancy) -> Prism | None:
        """The box every pose still possible lies in (a grid step's slack around them), when
        the poses had to explain a visible target: where the seen target certainly is."""
        if not occupancy.collapsed or not occupancy.possible.any():
            return None
        rows, cols = np.nonzero(occupancy.possible)
        occ = self.config.occupancy
        hw = self.width / 2 + occ.pose_step_x / 2
        hd = self.depth / 2 + occ.pose_step_y / 2
        return Prism(float(self.xs[cols].min() - hw), float(self.xs[cols].max() + hw),
                     float(self.ys[rows].min() - hd), float(self.ys[rows].max() + hd), 0.0,
                     self.heights[occupancy.aspect_ratio])

    # --- precomputation -------------------------------------------------------------------

    def _chords(self, gx: np.ndarray, gy: np.ndarray) -> _Entries:
        cam = self.camera
        px, py, _ = cam.position
        x0, x1 = gx - self.width / 2, gx + self.width / 2
        y0, y1 = gy - self.depth / 2, gy + self.depth / 2
        corners_u = [cam.cx - cam.fx * (cx - px) / (py - cy)
                     for cx in (x0, x1) for cy in (y0, y1)]
        u_lo = np.ceil(np.min(corners_u, axis=0) - 0.5).astype(int)
        u_hi = np.floor(np.max(corners_u, axis=0) - 0.5).astype(int)
        u_lo, u_hi = np.clip(u_lo, 0, cam.width - 1), np.clip(u_hi, 0, cam.width - 1)
        span = int((u_hi - u_lo).max()) + 1
        pose = np.repeat(np.arange(len(gx)), span)
        col = (u_lo[:, None] + np.arange(span)[None, :]).ravel()
        keep = col <= np.repeat(u_hi, span)
        pose, col = pose[keep], col[keep]
        slope = cam.column_slope(col)
        with np.errstate(divide="ignore", invalid="ignore"):
            ta, tb = (x0[pose] - px) / slope, (x1[pose] - px) / slope
        d_in = np.maximum(np.minimum(ta, tb), py - y1[pose])
        d_out = np.minimum(np.maximum(ta, tb), py - y0[pose])
        keep = d_in < d_out
        return _Entries(pose[keep], col[keep], d_in[keep], d_out[keep])

    def _bands(self, e: _Entries, h: float) -> dict[str, np.ndarray]:
        """Row indices per entry: the front band's first row, the top band, the silhouette."""
        cam = self.camera
        pz = cam.position[2]
        rows = cam.height
        base = cam.cy - 0.5
        front_real = base + cam.fy * (pz - h) / e.d_in  # rows >= this meet z <= h by d_in
        top_real = base + cam.fy * (pz - h) / e.d_out  # rows > this meet z = h before d_out
        floor_real = base + cam.fy * pz / e.d_in  # rows <= this are above the floor at d_in
        front = np.clip(np.ceil(front_real), 0, rows).astype(np.int32)
        top0 = np.clip(np.floor(top_real) + 1, 0, rows).astype(np.int32)
        top1 = np.clip(np.ceil(front_real) - 1, -1, rows - 1).astype(np.int32)
        sil0 = top0
        sil1 = np.clip(np.floor(floor_real), -1, rows - 1).astype(np.int32)
        return {"front": front, "top0": top0, "top1": top1, "sil0": sil0, "sil1": sil1}

    # --- per observation ------------------------------------------------------------------

    def compute(self, depth: np.ndarray, obstacles: list[Prism],
                target_mask: np.ndarray | None = None) -> dict[float, Occupancy]:
        """Distributions for every configured aspect ratio.

        ``depth`` is the observed depth (H, W) in metres; ``obstacles`` are prisms certainly
        inside observed objects; ``target_mask`` marks visible target pixels, whose presence
        collapses the distribution onto the poses that explain them.
        """
        view = self.view(depth, target_mask)
        footprints = [self._footprint_hits(self._gx, self._gy, p) for p in obstacles]
        plain: DepthView | None = None
        out = {}
        for ratio in self.heights:
            t, used = self.tables(ratio, view, obstacles, footprints), view
            if view.collapse and t.count == 0:
                # No pose the frame allows explains the target pixels (a few stray ones, or
                # a target of another shape): they say nothing of where this one is.
                plain = plain or self.view(depth)
                t, used = self.tables(ratio, plain, obstacles, footprints), plain
            out[ratio] = Occupancy(ratio, t.p1d, t.possible.reshape(self.grid_shape),
                                   used.collapse, t, used,
                                   partial(self._splat, self.bands[ratio], t.possible))
        return out

    def view(self, depth: np.ndarray, target_mask: np.ndarray | None = None) -> DepthView:
        """The lookup tables of a depth image (see the module doc)."""
        collapse = target_mask is not None and bool(target_mask.any())
        # The target hides nothing of itself; a grid pose a little off the true one may cover
        # a couple of pixels beside the visible target, so those count as target too.
        grown = _dilate(target_mask, _COLLAPSE_SLACK) if collapse else None
        return self._view(depth, grown, target_mask if collapse else None)

    def _view(self, depth: np.ndarray, grown: np.ndarray | None,
              target_mask: np.ndarray | None) -> DepthView:
        depth = np.asarray(depth, dtype=np.float64)
        if grown is not None:
            depth = np.where(grown, 0.0, depth)
        z_obs = self.camera.position[2] + self.camera.row_slope(
            np.arange(depth.shape[0]))[:, None] * depth
        if grown is not None:
            z_obs = np.where(grown, np.inf, z_obs)
        below = {r: _next_row_below(z_obs, h - self.eps_height) for r, h in self.heights.items()}
        return DepthView(depth, _suffix_max(depth), z_obs, below, target_mask, grown)

    def tables(self, ratio: float, view: DepthView, obstacles: list[Prism],
               footprints: list[np.ndarray] | None = None) -> Tables:
        """The occupancy of ``view`` for one aspect ratio, from scratch; ``footprints``: each
        obstacle's :meth:`_footprint_hits` on the grid, when the caller has them."""
        e, b = self.entries, self.bands[ratio]
        n_poses = len(self.xs) * len(self.ys)
        front, top0, has_top = self._flat[ratio]
        # Flat gathers from precomputed indices: the same test as _seen_entries, for all.
        seen = view.suffix_max.ravel()[front] > self._d_in_eps
        seen |= has_top & (view.below[ratio].ravel()[top0] <= b["top1"])
        bad = self._per_pose(seen)
        if footprints is None:
            footprints = [self._footprint_hits(self._gx, self._gy, p) for p in obstacles]
        h = self.heights[ratio]
        hits = sum((f.astype(np.int64) for p, f in zip(obstacles, footprints, strict=True)
                    if _overlaps_height(p, h)), np.zeros(n_poses, np.int64))
        explains = (self._explains(b, view.target_mask, n_poses) if view.target_mask is not None
                    else np.ones(n_poses, bool))
        possible = (bad == 0) & (hits == 0) & explains
        # Only the possible poses' entries: the same additions in the same order as weighting
        # every entry by possible (a sum gains nothing from +0.0), on a fraction of them.
        mine = self._entries_of(np.flatnonzero(possible))
        # float64 also when no pose is possible: bincount of nothing is an int array.
        columns = np.bincount(e.col[mine], weights=self._rows[ratio][mine],
                              minlength=self.camera.width).astype(np.float64, copy=False)
        return Tables(ratio, seen, bad, hits, explains, columns)

    def _per_pose(self, flags: np.ndarray) -> np.ndarray:
        """How many of each pose's entries are set (entries are sorted by pose)."""
        counts = np.empty(len(flags) + 1, np.int32)  # int32: a tenth of an int64 cumsum's time
        counts[0] = 0
        np.cumsum(flags, dtype=np.int32, out=counts[1:])
        return (counts[self._pose_start[1:]] - counts[self._pose_start[:-1]]).astype(np.int64)

    def _entries_of(self, poses: np.ndarray) -> np.ndarray:
        """The indices of these poses' entries, pose by pose, in entry order."""
        starts = self._pose_start[poses]
        lengths = self._pose_start[poses + 1] - starts
        offsets = np.cumsum(lengths) - lengths
        return np.repeat(starts - offsets, lengths) + np.arange(int(lengths.sum()))

    def changed_view(self, parent: DepthView, depth: np.ndarray, cols: np.ndarray) -> DepthView:
        """The tables of ``depth`` in columns ``cols``, where it differs from ``parent``'s.

        Only those columns are kept: :meth:`updated` looks nothing else up.
        """
        full = parent.image_grown
        grown = full[:, cols] if full is not None else None
        sub = self._view(depth[:, cols], grown, None)
        local = np.full(self.camera.width, -1, np.int64)
        local[cols] = np.arange(len(cols))
        return DepthView(sub.depth, sub.suffix_max, sub.z_obs, sub.below, parent.target_mask,
                         grown, local, full)

    def updated(self, parent: Tables, view: DepthView, cols: np.ndarray,
                removed: Prism | None, added: Prism | None) -> Tables:
        """``parent`` after the depth changed in columns ``cols`` and one obstacle moved.

        Only the (pose, column) entries of the changed columns are tested again, and only the
        poses whose possibility changed are added or taken out: exact integer bookkeeping, so
        the result equals :meth:`tables` on the new image.
        """
        ratio = parent.ratio
        e, b = self.entries, self.bands[ratio]
        idx = _gather(self._col_start, self._by_col, cols)
        columns_of = e.col if view.local is None else view.local[e.col]
        now = _seen_entries(columns_of, e.d_in, b, view.suffix_max, view.below[ratio], idx,
                            self.eps_depth)
        flips = idx[now != parent.seen[idx]]  # usually few: count only what changed
        seen = parent.seen.copy()
        seen[flips] = ~seen[flips]
        n_poses = len(parent.bad)
        bad = parent.bad + np.bincount(e.pose[flips], weights=np.where(seen[flips], 1.0, -1.0),
                                       minlength=n_poses).astype(np.int64)
        hits = parent.hits.copy()
        h = self.heights[ratio]
        for prism, sign in ((removed, -1), (added, 1)):
            if prism is not None:
                hits += sign * self._collides(self._gx, self._gy, h, [prism])
        possible = (bad == 0) & (hits == 0) & parent.explains
        flipped = np.flatnonzero(possible != parent.possible)
        columns = parent.columns.copy()
        if len(flipped):
            ent = _gather(self._pose_start, None, flipped)
            sign = np.where(possible[e.pose[ent]], 1.0, -1.0)
            columns += np.bincount(e.col[ent], weights=self._rows[ratio][ent] * sign,
                                   minlength=self.camera.width)
        return Tables(ratio, seen, bad, hits, parent.explains, columns)

    def possible_at(self, xs: np.ndarray, ys: np.ndarray, ratio: float, depth: np.ndarray,
                    obstacles: list[Prism]) -> np.ndarray:
        """The same test at arbitrary floor poses (no visible target)."""
        xs, ys = np.atleast_1d(np.asarray(xs, float)), np.atleast_1d(np.asarray(ys, float))
        h = self.heights[ratio]
        e = self._chords(xs, ys)
        depth = np.asarray(depth, dtype=np.float64)
        z_obs = self.camera.position[2] + self.camera.row_slope(
            np.arange(depth.shape[0]))[:, None] * depth
        seen = _seen(e, self._bands(e, h), _suffix_max(depth), z_obs, h, len(xs),
                     self.eps_depth, self.eps_height)
        return ~(seen | self._collides(xs, ys, h, obstacles))

    def _collides(self, gx: np.ndarray, gy: np.ndarray, h: float,
                  obstacles: list[Prism]) -> np.ndarray:
        """Poses whose target box would interpenetrate an observed object."""
        hit = np.zeros(gx.shape, bool)
        for p in obstacles:
            if _overlaps_height(p, h):
                hit |= self._footprint_hits(gx, gy, p)
        return hit

    def _footprint_hits(self, gx: np.ndarray, gy: np.ndarray, p: Prism) -> np.ndarray:
        """Poses whose target footprint would overlap the obstacle's (heights aside)."""
        hw, hd, tol = self.width / 2, self.depth / 2, _TOUCH
        cx, cy = p.centre
        ex = np.abs(gx - cx) - hw
        ey = np.abs(gy - cy) - hd
        if p.circle:
            return np.hypot(np.maximum(ex, 0), np.maximum(ey, 0)) < p.radius - tol
        return (ex < (p.x1 - p.x0) / 2 - tol) & (ey < (p.y1 - p.y0) / 2 - tol)

    def _explains(self, b: dict[str, np.ndarray], mask: np.ndarray, n_poses: int) -> np.ndarray:
        """Poses whose silhouette covers (nearly) as many visible target pixels as the best."""
        e = self.entries
        cum = np.vstack([np.zeros((1, mask.shape[1])), np.cumsum(mask, axis=0)])
        inside = cum[np.maximum(b["sil1"] + 1, b["sil0"]), e.col] - cum[b["sil0"], e.col]
        covered = np.bincount(e.pose, weights=inside, minlength=n_poses)
        best = covered.max(initial=0.0)
        return covered >= _COVERAGE * best if best > 0 else np.zeros(n_poses, bool)

    def _splat(self, b: dict[str, np.ndarray], possible: np.ndarray) -> np.ndarray:
        """Sum of the possible poses' silhouettes over their count."""
        h, w = self.camera.height, self.camera.width
        e = self.entries
        keep = possible[e.pose] & (b["sil0"] <= b["sil1"])
        count = int(possible.sum())
        if count == 0:
            return np.zeros((h, w))
        col = e.col[keep]
        starts = b["sil0"][keep] * w + col
        ends = (b["sil1"][keep] + 1) * w + col
        diff = np.bincount(starts, minlength=(h + 1) * w) - np.bincount(
            ends, minlength=(h + 1) * w)
        return np.cumsum(diff.reshape(h + 1, w), axis=0)[:h] / count

    def mean_silhouette(self, ratio: float) -> float:
        """A pose's mean silhouette pixels over the whole grid: the scale of P_t."""
        if ratio not in self._mean_silhouette:
            self._mean_silhouette[ratio] = float(self.silhouette_pixels(ratio).mean())
        return self._mean_silhouette[ratio]

    def silhouette_pixels(self, ratio: float) -> np.ndarray:
        """Pixel count of each pose's silhouette (flattened pose grid)."""
        b, e = self.bands[ratio], self.entries
        n = np.maximum(b["sil1"] - b["sil0"] + 1, 0)
        return np.bincount(e.pose, weights=n, minlength=len(self.xs) * len(self.ys))


def _overlaps_height(p: Prism, h: float) -> bool:
    """Whether an obstacle reaches into the heights of a target h tall."""
    return not (p.z0 >= h - _TOUCH or p.z1 <= _TOUCH)


def _seen(e: _Entries, b: dict[str, np.ndarray], suffix_max: np.ndarray, z_obs: np.ndarray,
          h: float, n_poses: int, eps_depth: float, eps_height: float) -> np.ndarray:
    """Poses of which some column would show the target."""
    seen = _seen_entries(e.col, e.d_in, b, suffix_max, _next_row_below(z_obs, h - eps_height),
                         slice(None), eps_depth)
    return np.bincount(e.pose, weights=seen, minlength=n_poses) > 0


def _seen_entries(col: np.ndarray, d_in: np.ndarray, b: dict[str, np.ndarray],
                  suffix_max: np.ndarray, below: np.ndarray, idx, eps: float) -> np.ndarray:
    """Entries ``idx`` whose column would show the target at their pose."""
    c = col[idx]
    seen = suffix_max[b["front"][idx], c] > d_in[idx] + eps
    top0, top1 = b["top0"][idx], b["top1"][idx]
    seen |= (top0 <= top1) & (below[top0, c] <= top1)
    return seen


def _gather(start: np.ndarray, order: np.ndarray | None, keys: np.ndarray) -> np.ndarray:
    """Indices of the entries of the given groups, from a CSR layout (start offsets)."""
    first, last = start[keys], start[keys + 1]
    lengths = last - first
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    offsets = np.repeat(first - np.cumsum(lengths) + lengths, lengths) + np.arange(total)
    return offsets if order is None else order[offsets]


def _dilate(mask: np.ndarray, radius: int) -> np.ndarray:
    """Binary dilation by a (2 radius + 1) square."""
    out = mask.copy()
    for _ in range(radius):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def pose_grid(config: Config) -> tuple[np.ndarray, np.ndarray]:
    """The candidate target poses' centres on the floor (shelf frame, metres): xs (nx,) and
    ys (ny,); ``Occupancy.possible[iy, ix]`` is the pose at (xs[ix], ys[iy])."""
    t = config.target
    (xmin, xmax), (ymin, ymax) = config.shelf.x_range, config.shelf.y_range
    return (_grid(xmin + t.width / 2, xmax - t.width / 2, config.occupancy.pose_step_x),
            _grid(ymin + t.depth / 2, ymax - t.depth / 2, config.occupancy.pose_step_y))


def _grid(lo: float, hi: float, step: float) -> np.ndarray:
    n = int(np.floor((hi - lo) / step + 1e-9)) + 1
    offset = (hi - lo - (n - 1) * step) / 2  # centre the grid in the interval
    return lo + offset + step * np.arange(n)


def _suffix_max(depth: np.ndarray) -> np.ndarray:
    """``out[v, u]`` = max of depth[v:, u]; row H is -inf (no rows)."""
    flipped = np.maximum.accumulate(depth[::-1], axis=0)[::-1]
    return np.vstack([flipped, np.full((1, depth.shape[1]), -np.inf)])


def _next_row_below(z_obs: np.ndarray, h: float) -> np.ndarray:
    """``out[v, u]`` = the first row >= v whose observed point is lower than h (else H)."""
    rows = z_obs.shape[0]
    index = np.where(z_obs < h, np.arange(rows)[:, None], rows)
    nxt = np.minimum.accumulate(index[::-1], axis=0)[::-1]
    return np.vstack([nxt, np.full((1, z_obs.shape[1]), rows)])


def _depth_margin(config: Config) -> float:
    """The sensor's worst depth error at the back of the shelf: 3 sigma, a quantum, the bias."""
    sensor = config.sensor
    if sensor.model == "ideal":
        return 0.0
    far = config.camera.position[1] - config.shelf.y_range[0]
    return float(3 * axial_sigma(sensor, far) + sensor.quantum
                 + depth_error_bound(sensor, far))


@dataclass(frozen=True)
class History:
    """P'_t, and what the next frame needs to extend it.

    On exact frames it is the paper's P'_t = min(P_t, P'_(t-1)). On a real camera's frames one
    frame that wrongly rules a column out would zero it for the rest of the episode, so there a
    column stays ruled out only once two frames (any two) have ruled it out:
    P'_t = min(P_t, R_(t-1)), where R is 0 for such columns and, elsewhere, the smallest non-zero
    value any frame gave it. The current frame always counts in full. Either way, a frame that
    contradicts the history outright (their minimum leaves no column possible) restarts it.
    """

    value: np.ndarray  # P'_t, what the policies read
    smallest: np.ndarray  # per column, the smallest non-zero P seen so far (inf: none yet)
    zeroed: np.ndarray  # per column, how many frames ruled it out


def history(previous: History | None, current: np.ndarray, robust: bool = False) -> History:
    """The history after a frame whose 1-D distribution is ``current``."""
    zero = current <= 0
    smallest = np.where(zero, np.inf, current)
    if previous is None:
        return History(current.copy(), smallest, zero.astype(np.int64))
    if robust:
        remembered = np.where(previous.zeroed >= 2, 0.0, previous.smallest)
    else:
        remembered = previous.value
    value = np.minimum(current, remembered)
    if not value.any() and current.any():  # the frame or the history is wrong: trust now
        return History(current.copy(), smallest, zero.astype(np.int64))
    return History(value, np.minimum(previous.smallest, smallest), previous.zeroed + zero)


@lru_cache(maxsize=4)
def occupancy_model(config: Config, camera: Camera) -> OccupancyModel:
    """The model for a config and camera, built once per process."""
    return OccupancyModel(config, camera)
