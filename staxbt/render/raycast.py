"""Exact ray casting of boxes, upright cylinders and the shelf interior.

Each primitive is intersected analytically with the centre ray of every pixel inside its image
bounding box, so the cost is the objects' pixel area, not the image's. A ray is parameterised by
its depth t (metres along the optical axis): point = camera + t * (sx, -1, sz), with per-column
slope sx and per-row slope sz (see :class:`~staxbt.render.camera.Camera`).

Faces are numbered for shading: 0/1 = -x/+x, 2/3 = -y/+y (back/front), 4/5 = -z/+z
(bottom/top), 6 = the curved side of a cylinder.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from staxbt.render.camera import Camera
from staxbt.world.geometry import Prism

FACE_SIDE = 6


@dataclass(frozen=True)
class Hit:
    """Ray hits of one primitive inside an image window (rows r0:r1, columns c0:c1)."""

    r0: int
    r1: int
    c0: int
    c1: int
    depth: np.ndarray  # (r1-r0, c1-c0) float64, inf where the ray misses
    face: np.ndarray  # (r1-r0, c1-c0) int8
    normal_x: np.ndarray | None = None  # cylinder side normals (shading only)
    normal_y: np.ndarray | None = None


def image_window(prism: Prism, camera: Camera) -> tuple[int, int, int, int] | None:
    """Pixel rows/columns whose centre rays may hit ``prism`` (None: outside the view)."""
    # Scalar arithmetic on the 8 corners (Camera.project's formulas): this runs for every
    # object in every state a search expands, where numpy's per-call overhead dominates.
    px, py, pz = camera.position
    depths = (py - prism.y0, py - prism.y1)
    if min(depths) <= 1e-9:
        return (0, camera.height, 0, camera.width)  # straddles the camera plane: test all
    us = [camera.cx - camera.fx * (x - px) / d for x in (prism.x0, prism.x1) for d in depths]
    vs = [camera.cy - camera.fy * (z - pz) / d for z in (prism.z0, prism.z1) for d in depths]
    c0 = max(math.floor(min(us) - 0.5), 0)
    c1 = min(math.ceil(max(us) + 0.5), camera.width)
    r0 = max(math.floor(min(vs) - 0.5), 0)
    r1 = min(math.ceil(max(vs) + 0.5), camera.height)
    if c0 >= c1 or r0 >= r1:
        return None
    return (r0, r1, c0, c1)


def _slab(origin: float, slope: np.ndarray, lo: float, hi: float,
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth interval where ``origin + slope * t`` lies in [lo, hi], and which side is entered."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = (lo - origin) / slope
        t_hi = (hi - origin) / slope
    enter = np.minimum(t_lo, t_hi)
    leave = np.maximum(t_lo, t_hi)
    parallel = slope == 0
    inside = (lo <= origin) & (origin <= hi)
    enter = np.where(parallel, np.where(inside, -np.inf, np.inf), enter)
    leave = np.where(parallel, np.where(inside, np.inf, -np.inf), leave)
    entered_high = slope < 0  # moving towards -axis: enters through the high face
    return enter, leave, entered_high


def cast_prism(prism: Prism, camera: Camera, window: tuple[int, int, int, int] | None = None,
               ) -> Hit | None:
    """Entry depth and face of every centre ray in the prism's window."""
    window = window or image_window(prism, camera)
    if window is None:
        return None
    r0, r1, c0, c1 = window
    sx_all, sz_all = camera.ray_slopes()
    sx = sx_all[None, c0:c1]
    sz = sz_all[r0:r1, None]
    px, py, pz = camera.position
    # The y slab: y = py - t, independent of the pixel.
    ty0, ty1 = py - prism.y1, py - prism.y0
    z_in, z_out, z_high = _slab(pz, sz, prism.z0, prism.z1)
    shape = (r1 - r0, c1 - c0)
    if prism.circle:
        enter, leave, face, nx, ny = _cylinder_side(prism, camera, sx, shape)
        enter_t = np.maximum(enter, np.broadcast_to(z_in, shape))
        face = np.where(z_in >= enter, np.where(z_high, 5, 4), face).astype(np.int8)
        leave_t = np.minimum(leave, z_out)
    else:
        x_in, x_out, x_high = _slab(px, sx, prism.x0, prism.x1)
        enter_t = np.maximum(np.maximum(x_in, ty0), z_in)
        leave_t = np.minimum(np.minimum(x_out, ty1), z_out)
        face = np.full(shape, 3, np.int8)  # front
        face = np.where(np.broadcast_to(x_in, shape) >= np.maximum(ty0, z_in),
                        np.where(np.broadcast_to(x_high, shape), 1, 0), face)
        face = np.where(np.broadcast_to(z_in, shape) >= np.maximum(ty0, x_in),
                        np.where(np.broadcast_to(z_high, shape), 5, 4), face).astype(np.int8)
        nx = ny = None
    hit = (enter_t <= leave_t) & (enter_t > 0)
    depth = np.where(hit, enter_t, np.inf)
    return Hit(r0, r1, c0, c1, depth, face, nx, ny)


def _cylinder_side(prism: Prism, camera: Camera, sx: np.ndarray, shape: tuple[int, int]):
    """Depth interval inside the infinite vertical cylinder, per column."""
    cx, cy = prism.centre
    r = prism.radius
    px, py, _ = camera.position
    ox, oy = px - cx, py - cy
    # |(ox + sx t, oy - t)|^2 = r^2  ->  a t^2 + b t + c = 0
    a = sx**2 + 1.0
    b = 2.0 * (sx * ox - oy)
    c = ox**2 + oy**2 - r**2
    disc = b**2 - 4 * a * c
    ok = disc >= 0
    root = np.sqrt(np.where(ok, disc, 0.0))
    enter = np.where(ok, (-b - root) / (2 * a), np.inf)
    leave = np.where(ok, (-b + root) / (2 * a), -np.inf)
    safe = np.where(ok, enter, 0.0)
    nx = (ox + sx * safe) / r
    ny = (oy - safe) / r
    enter = np.broadcast_to(enter, shape)
    leave = np.broadcast_to(leave, shape)
    face = np.full(shape, FACE_SIDE, np.int8)
    return enter, leave, face, np.broadcast_to(nx, shape), np.broadcast_to(ny, shape)


def shelf_interior(camera: Camera, width: float, depth: float, height: float,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth, face and an inside-the-opening mask of the empty shelf, for every pixel.

    Rays through the opening end on the interior's back wall, floor, ceiling or side walls
    (faces 2, 5, 4, 1/0 as seen from inside); the others end on the shelf's front panel.
    """
    sx, sz = camera.ray_slopes()
    sx = sx[None, :]
    sz = sz[:, None]
    px, py, pz = camera.position
    shape = (camera.height, camera.width)
    t_open = py - depth / 2
    xo = px + sx * t_open
    zo = pz + sz * t_open
    inside = (np.abs(xo) <= width / 2) & (zo >= 0) & (zo <= height)
    _, x_out, x_high = _slab(px, sx, -width / 2, width / 2)
    _, z_out, z_high = _slab(pz, sz, 0.0, height)
    t_back = py + depth / 2
    exit_t = np.minimum(np.minimum(np.broadcast_to(x_out, shape), t_back),
                        np.broadcast_to(z_out, shape))
    face = np.full(shape, 3, np.int8)  # back wall, seen from inside, faces +y
    face = np.where(np.broadcast_to(x_out, shape) <= np.minimum(t_back, z_out),
                    np.where(np.broadcast_to(x_high, shape), 1, 0), face)
    face = np.where(np.broadcast_to(z_out, shape) <= np.minimum(t_back, x_out),
                    np.where(np.broadcast_to(z_high, shape), 5, 4), face).astype(np.int8)
    depth_img = np.where(inside, exit_t, t_open)
    face = np.where(inside, face, 3).astype(np.int8)
    return depth_img, face, inside
