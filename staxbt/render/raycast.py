"""Exact ray casting of boxes, upright cylinders and the shelf interior, from any camera pose.

Each primitive is intersected analytically with the centre ray of every pixel inside its image
bounding box, so the cost is the objects' pixel area, not the image's. A ray is parameterised by
its depth t (metres along the optical axis): point = camera + t * (dx, dy, dz), the per-pixel
directions of :meth:`~staxbt.render.camera.Camera.directions`. The level camera's are
(sx per column, -1, sz per row); its paths below keep the per-column/per-row shapes and scalar
y arithmetic, because search renders visibility through them millions of times.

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
    if camera.rotation is not None:
        return _projected_window(prism, camera)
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


def _projected_window(prism: Prism, camera: Camera) -> tuple[int, int, int, int] | None:
    """The window of any camera: the pixel bounding box of the 8 projected corners (the
    projection of a convex solid lies in their hull; a cylinder lies in its square prism)."""
    corners = np.array([(x, y, z) for x in (prism.x0, prism.x1) for y in (prism.y0, prism.y1)
                        for z in (prism.z0, prism.z1)])
    u, v, depth = camera.project(corners)
    if depth.min() <= 1e-9:
        return (0, camera.height, 0, camera.width)  # straddles the camera plane: test all
    c0 = max(math.floor(u.min() - 0.5), 0)  # the level path's padding
    c1 = min(math.ceil(u.max() + 0.5), camera.width)
    r0 = max(math.floor(v.min() - 0.5), 0)
    r1 = min(math.ceil(v.max() + 0.5), camera.height)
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
    level = camera.rotation is None  # Camera.level, without the property call
    dx, dy, dz = camera.directions()
    if level:  # (1, W), (1, 1), (H, 1)
        dx, dz = dx[:, c0:c1], dz[r0:r1]
    else:
        dx, dy, dz = dx[r0:r1, c0:c1], dy[r0:r1, c0:c1], dz[r0:r1, c0:c1]
    px, py, pz = camera.position
    shape = (r1 - r0, c1 - c0)
    z_in, z_out, z_high = _slab(pz, dz, prism.z0, prism.z1)
    if prism.circle:
        enter, leave, face, nx, ny = _cylinder_side(prism, camera, dx, dy, shape, level)
        enter_t = np.maximum(enter, np.broadcast_to(z_in, shape))
        face = np.where(z_in >= enter, np.where(z_high, 5, 4), face).astype(np.int8)
        leave_t = np.minimum(leave, z_out)
    else:
        if level:  # dy = -1: y = py - t for every pixel (the slab below, as scalars)
            y_in, y_out = py - prism.y1, py - prism.y0
        else:
            y_in, y_out, y_high = _slab(py, dy, prism.y0, prism.y1)
            y_face = np.where(np.broadcast_to(y_high, shape), 3, 2)  # front when moving to -y
        x_in, x_out, x_high = _slab(px, dx, prism.x0, prism.x1)
        enter_t = np.maximum(np.maximum(x_in, y_in), z_in)
        leave_t = np.minimum(np.minimum(x_out, y_out), z_out)
        face = np.full(shape, 3, np.int8) if level else y_face
        face = np.where(np.broadcast_to(x_in, shape) >= np.maximum(y_in, z_in),
                        np.where(np.broadcast_to(x_high, shape), 1, 0), face)
        face = np.where(np.broadcast_to(z_in, shape) >= np.maximum(y_in, x_in),
                        np.where(np.broadcast_to(z_high, shape), 5, 4), face).astype(np.int8)
        nx = ny = None
    hit = (enter_t <= leave_t) & (enter_t > 0)
    depth = np.where(hit, enter_t, np.inf)
    return Hit(r0, r1, c0, c1, depth, face, nx, ny)


def _cylinder_side(prism: Prism, camera: Camera, dx: np.ndarray, dy: np.ndarray,
                   shape: tuple[int, int], level: bool):
    """Depth interval inside the infinite vertical cylinder (per column for a level camera)."""
    cx, cy = prism.centre
    r = prism.radius
    px, py, _ = camera.position
    ox, oy = px - cx, py - cy
    if level:
        dy = -1.0  # a float, not a (1, 1) array: numpy's scalar path is the faster one
    # |(ox + dx t, oy + dy t)|^2 = r^2  ->  a t^2 + b t + c = 0
    a = dx**2 + dy**2
    b = 2.0 * (dx * ox + dy * oy)
    c = ox**2 + oy**2 - r**2
    vertical = None
    if not level:  # a tilted camera's ray may be vertical (a = 0): no 0 / 0, settled below
        vertical = a == 0
        a = np.where(vertical, 1.0, a)
    disc = b**2 - 4 * a * c
    ok = disc >= 0
    root = np.sqrt(np.where(ok, disc, 0.0))
    enter = np.where(ok, (-b - root) / (2 * a), np.inf)
    leave = np.where(ok, (-b + root) / (2 * a), -np.inf)
    safe = np.where(ok, enter, 0.0)
    nx = (ox + dx * safe) / r
    ny = (oy - safe) / r if level else (oy + dy * safe) / r  # the same for dy = -1
    if vertical is not None and vertical.any():  # inside the circle at every depth, or never
        enter = np.where(vertical, -np.inf if c <= 0 else np.inf, enter)
        leave = np.where(vertical, np.inf if c <= 0 else -np.inf, leave)
    enter = np.broadcast_to(enter, shape)
    leave = np.broadcast_to(leave, shape)
    face = np.full(shape, FACE_SIDE, np.int8)
    return enter, leave, face, np.broadcast_to(nx, shape), np.broadcast_to(ny, shape)


def shelf_interior(camera: Camera, width: float, depth: float, height: float,
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth, face and an inside-the-opening mask of the empty shelf, for every pixel.

    Rays through the opening (the plane y = depth / 2) end on the interior's back wall, floor,
    ceiling or side walls (faces 3, 5, 4, 1/0: their normals, seen from inside); the others end
    on the shelf's front panel in the opening's plane (face 3), or nowhere (inf) if they never
    reach that plane.
    """
    dx, dy, dz = camera.directions()
    px, py, pz = camera.position
    shape = (camera.height, camera.width)
    front = depth / 2
    with np.errstate(divide="ignore", invalid="ignore"):  # rays parallel to the opening
        t_open = (front - py) / dy  # level (dy = -1): py - depth / 2, exactly
        reaches = np.isfinite(t_open) & (t_open > 0)
        t_open = np.where(reaches, t_open, np.inf)
        xo = px + dx * t_open
        zo = pz + dz * t_open
    inside = reaches & (np.abs(xo) <= width / 2) & (zo >= 0) & (zo <= height)
    _, x_out, x_high = _slab(px, dx, -width / 2, width / 2)
    _, y_out, y_high = _slab(py, dy, -front, front)
    _, z_out, z_high = _slab(pz, dz, 0.0, height)
    x_out, y_out, z_out = (np.broadcast_to(t, shape) for t in (x_out, y_out, z_out))
    exit_t = np.minimum(np.minimum(x_out, y_out), z_out)
    # Moving to -y the ray leaves through the back wall, whose inner side faces +y.
    face = np.broadcast_to(np.where(y_high, 3, 2), shape)
    face = np.where(x_out <= np.minimum(y_out, z_out),
                    np.where(np.broadcast_to(x_high, shape), 1, 0), face)
    face = np.where(z_out <= np.minimum(y_out, x_out),
                    np.where(np.broadcast_to(z_high, shape), 5, 4), face).astype(np.int8)
    depth_img = np.where(inside, exit_t, np.broadcast_to(t_open, shape))
    face = np.where(inside, face, 3).astype(np.int8)
    return depth_img, face, inside
