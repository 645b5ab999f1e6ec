"""The pinhole camera: intrinsics in the OpenCV convention, extrinsics to the shelf frame.

The simulated camera is level and looks along shelf -y, so the camera axes in the shelf frame
are x_cam = -x, y_cam = -z, z_cam = -y: image right is shelf -x, image down is shelf -z, and the
depth of a point (metres along the optical axis) is ``camera_y - y``. Pixel (u, v) is column u,
row v; its centre ray passes through (u + 0.5, v + 0.5).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from staxbt.config import CameraConfig

# Rotation taking camera-frame vectors to the shelf frame (columns: camera axes in shelf).
R_SHELF_CAMERA = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class Camera:
    """A level pinhole camera at ``position`` (shelf frame, metres) looking along -y."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position: tuple[float, float, float]

    @classmethod
    def from_config(cls, config: CameraConfig) -> Camera:
        cx, cy = config.principal_point
        return cls(config.width, config.height, config.fx, config.fy, cx, cy,
                   tuple(float(v) for v in config.position))

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 matrix K (OpenCV convention, pixels)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def extrinsics(self) -> np.ndarray:
        """4x4 pose of the camera in the shelf frame (T_shelf_camera)."""
        t = np.eye(4)
        t[:3, :3] = R_SHELF_CAMERA
        t[:3, 3] = self.position
        return t

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Shelf-frame points (..., 3) to continuous pixel coordinates (u, v) and depth."""
        points = np.asarray(points, dtype=float)
        px, py, pz = self.position
        depth = py - points[..., 1]
        u = self.cx - self.fx * (points[..., 0] - px) / depth
        v = self.cy - self.fy * (points[..., 2] - pz) / depth
        return u, v, depth

    def column_slope(self, u: np.ndarray | int) -> np.ndarray:
        """dx/d(depth) of the centre ray of column ``u``: x = px + slope * depth."""
        return -(np.asarray(u) + 0.5 - self.cx) / self.fx

    def row_slope(self, v: np.ndarray | int) -> np.ndarray:
        """dz/d(depth) of the centre ray of row ``v``: z = pz + slope * depth."""
        return -(np.asarray(v) + 0.5 - self.cy) / self.fy

    @cached_property
    def _column_slopes(self) -> np.ndarray:
        return self.column_slope(np.arange(self.width))

    @cached_property
    def _row_slopes(self) -> np.ndarray:
        return self.row_slope(np.arange(self.height))

    def ray_slopes(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-column x slope (W,) and per-row z slope (H,) of the centre rays."""
        return self._column_slopes, self._row_slopes

    def unproject(self, depth: np.ndarray) -> np.ndarray:
        """Depth image (H, W) to shelf-frame points (H, W, 3)."""
        sx, sz = self.ray_slopes()
        px, py, pz = self.position
        x = px + sx[None, :] * depth
        z = pz + sz[:, None] * depth
        return np.stack([x, py - depth, z], axis=-1)
