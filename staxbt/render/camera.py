"""The pinhole camera: intrinsics in the OpenCV convention, extrinsics to the shelf frame.

The design's camera (DESIGN.md §2, ``[camera]``) is level and looks along shelf -y, so the
camera axes in the shelf frame are x_cam = -x, y_cam = -z, z_cam = -y: image right is shelf -x,
image down is shelf -z, and the depth of a point (metres along the optical axis) is
``camera_y - y``. Perception, the occupancy distributions and the policies work in that level
view; a camera anywhere else (``rotation``: the Fetch's tilted head camera) is rectified into it
(:mod:`staxbt.perception.rectify`). Pixel (u, v) is column u, row v; its centre ray passes
through (u + 0.5, v + 0.5).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from staxbt.config import CameraConfig, SensorConfig, ShelfConfig

#: staxbt's principal point less OpenCV's: OpenCV, ROS, librealsense and Foxglove put pixel
#: (u, v)'s centre at (u, v), staxbt at (u + 0.5, v + 0.5).
OPENCV_OFFSET = 0.5
# Rotation taking camera-frame vectors to the shelf frame (columns: camera axes in shelf).
R_SHELF_CAMERA = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])
Rotation = tuple[tuple[float, float, float], tuple[float, float, float],
                 tuple[float, float, float]]


def tilted(degrees: float) -> Rotation:
    """The level camera's rotation pitched ``degrees`` down (about the image x axis)."""
    a = math.radians(degrees)
    # About the camera's x axis (right), the optical axis (z) turning towards image down (+y).
    pitch = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), math.sin(a)],
                      [0.0, -math.sin(a), math.cos(a)]])
    return _as_rotation(R_SHELF_CAMERA @ pitch)


def from_quaternion(q: Sequence[float]) -> Rotation:
    """Rotation of a unit quaternion (x, y, z, w), tf's order (normalised here)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return _as_rotation(np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]))


def _as_rotation(m: np.ndarray) -> Rotation:
    return tuple(tuple(float(v) for v in row) for row in m)  # type: ignore[return-value]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera at ``position`` (shelf frame, metres); ``rotation`` is R_shelf_camera
    (None: level, looking along -y: the design's camera)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position: tuple[float, float, float]
    rotation: Rotation | None = None

    def __post_init__(self) -> None:
        if self.rotation is not None and np.allclose(self.rotation, R_SHELF_CAMERA, atol=1e-12):
            object.__setattr__(self, "rotation", None)  # one spelling of level

    @classmethod
    def from_config(cls, config: CameraConfig) -> Camera:
        """The design's level camera: the view perception and the task are defined in."""
        cx, cy = config.principal_point
        return cls(config.width, config.height, config.fx, config.fy, cx, cy,
                   tuple(float(v) for v in config.position))

    @classmethod
    def sensing(cls, view: CameraConfig, sensor: SensorConfig) -> Camera:
        """The camera that takes the frames (``[sensor]``'s pose and intrinsics, each
        defaulting to the view's)."""
        level = cls.from_config(view)
        width = sensor.width or level.width
        height = sensor.height or level.height
        rotation = (from_quaternion(sensor.quaternion) if sensor.quaternion is not None
                    else tilted(sensor.tilt))
        return cls(width, height, sensor.fx or level.fx, sensor.fy or level.fy,
                   width / 2 if sensor.cx is None else sensor.cx,
                   height / 2 if sensor.cy is None else sensor.cy,
                   tuple(float(v) for v in sensor.position or level.position), rotation)

    @property
    def level(self) -> bool:
        return self.rotation is None

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 matrix K in pixels, with staxbt's principal point (OpenCV's is
        :data:`OPENCV_OFFSET` less)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @cached_property
    def matrix(self) -> np.ndarray:
        """3x3 R_shelf_camera (columns: the camera's axes in the shelf frame)."""
        return R_SHELF_CAMERA if self.rotation is None else np.array(self.rotation)

    @property
    def extrinsics(self) -> np.ndarray:
        """4x4 pose of the camera in the shelf frame (T_shelf_camera)."""
        t = np.eye(4)
        t[:3, :3] = self.matrix
        t[:3, 3] = self.position
        return t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shelf-frame points (..., 3) to continuous pixel coordinates (u, v) and depth."""
        points = np.asarray(points, dtype=float)
        # Channel by channel with the matrix's entries as scalars: a (N, 3) @ (3, 3) product
        # runs several times slower than these nine scaled sums on a frame's points.
        offsets = [points[..., k] - self.position[k] for k in range(3)]
        x, y, depth = (_scaled_sum(offsets, self.matrix[:, j]) for j in range(3))
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.cx + self.fx * x / depth
            v = self.cy + self.fy * y / depth
        return u, v, depth

    def directions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shelf-frame direction (dx, dy, dz) of every pixel's centre ray, per unit depth,
        each broadcastable to (H, W): the point at depth t is ``position + t * d``."""
        return self._directions

    @cached_property
    def _directions(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Cached for both: the ray caster asks for them once per object it casts.
        if self.rotation is None:
            sx, sz = self.ray_slopes()
            return sx[None, :], np.full((1, 1), -1.0), sz[:, None]
        u = (np.arange(self.width) + 0.5 - self.cx) / self.fx
        v = (np.arange(self.height) + 0.5 - self.cy) / self.fy
        local = np.stack(np.broadcast_arrays(u[None, :], v[:, None], 1.0), axis=-1)
        d = local @ self.matrix.T
        return d[..., 0], d[..., 1], d[..., 2]

    def column_slope(self, u: np.ndarray | int) -> np.ndarray:
        """dx/d(depth) of the centre ray of column ``u``: x = px + slope * depth (level)."""
        self._require_level()
        return -(np.asarray(u) + 0.5 - self.cx) / self.fx

    def row_slope(self, v: np.ndarray | int) -> np.ndarray:
        """dz/d(depth) of the centre ray of row ``v``: z = pz + slope * depth (level)."""
        self._require_level()
        return -(np.asarray(v) + 0.5 - self.cy) / self.fy

    def _require_level(self) -> None:
        if self.rotation is not None:
            raise ValueError("column and row slopes belong to a level camera; rectify the "
                             "frame into the level view first")

    @cached_property
    def _column_slopes(self) -> np.ndarray:
        return self.column_slope(np.arange(self.width))

    @cached_property
    def _row_slopes(self) -> np.ndarray:
        return self.row_slope(np.arange(self.height))

    def ray_slopes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-column x slope (W,) and per-row z slope (H,) of the centre rays (level)."""
        return self._column_slopes, self._row_slopes

    def cropped(self, rows: slice, cols: slice) -> Camera:
        """The camera of the image window ``[rows, cols]`` (unit steps): its pixels see what
        the same pixels of the whole image see."""
        return _cropped(self, rows.start, rows.stop, cols.start, cols.stop)

    def unproject(self, depth: np.ndarray) -> np.ndarray:
        """Depth image (H, W) to shelf-frame points (H, W, 3)."""
        dx, dy, dz = self.directions()
        # (H, W, 3) over three contiguous planes: perception reads the points channel by
        # channel, which on interleaved points is strided and many times slower.
        return np.stack(np.broadcast_arrays(self.position[0] + dx * depth,
                                            self.position[1] + dy * depth,
                                            self.position[2] + dz * depth)).transpose(1, 2, 0)


@lru_cache(maxsize=16)
def _cropped(camera: Camera, top: int, bottom: int, left: int, right: int) -> Camera:
    # The same window of the same camera is one object, every frame: its rays are cached.
    return Camera(right - left, bottom - top, camera.fx, camera.fy, camera.cx - left,
                  camera.cy - top, camera.position, camera.rotation)


def _scaled_sum(parts: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """sum(w * p), skipping the zero weights (the level camera's matrix is mostly zeros)."""
    out = None
    for part, weight in zip(parts, weights, strict=True):
        if weight != 0.0:
            term = part * weight
            out = term if out is None else out + term
    return np.zeros_like(parts[0]) if out is None else out


def opening_window(camera: Camera, shelf: ShelfConfig, margin: int) -> tuple[slice, slice]:
    """Rows and columns of the image's box around the shelf opening, ``margin`` pixels wider
    on each side (clipped to the image). From in front of the opening, whatever the camera sees
    inside the shelf it sees through the opening: no object shows outside this box."""
    corners = np.array([(x, shelf.depth / 2, z) for x in shelf.x_range
                        for z in (0.0, shelf.height)])
    u, v, _ = camera.project(corners)
    return (slice(max(int(np.floor(v.min())) - margin, 0),
                  min(int(np.ceil(v.max())) + margin, camera.height)),
            slice(max(int(np.floor(u.min())) - margin, 0),
                  min(int(np.ceil(u.max())) + margin, camera.width)))


def opening_problem(camera: Camera, shelf: ShelfConfig) -> str | None:
    """None when the shelf opening's four corners and the back floor corners project in front
    of ``camera`` and inside its image, else one sentence naming the first corner that fails."""
    front, back = shelf.depth / 2, -shelf.depth / 2
    corners = [("opening", (x, front, z)) for z in (0.0, shelf.height) for x in shelf.x_range]
    corners += [("back floor", (x, back, 0.0)) for x in shelf.x_range]
    u, v, depth = camera.project(np.array([p for _, p in corners]))
    for (name, (x, y, z)), ui, vi, di in zip(corners, u, v, depth, strict=True):
        where = f"the {name} corner (x={x:+.2f}, y={y:+.2f}, z={z:.2f})"
        if not di > 0:
            return f"cannot see the whole shelf: {where} lies behind the camera (depth {di:.2f} m)"
        if not (0 <= ui < camera.width and 0 <= vi < camera.height):
            return (f"cannot see the whole shelf: {where} projects to pixel ({ui:.0f}, {vi:.0f}), "
                    f"outside the {camera.width}x{camera.height} image")
    return None
