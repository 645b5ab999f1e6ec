"""Where the shelf stands: the shelf frame's pose in the Fetch's ``odom`` frame.

``python -m staxbt.fetch calibrate`` measures it by **touching known points with the tool**:
the operator brings the suction cup onto three or more marked points of the shelf floor
(:data:`TOUCH_POINTS`, shelf frame), staxbt reads ``/joint_states`` and the base's ``odom`` pose
at each and computes the cup's position by the arm's forward kinematics; the rigid transform
that best maps the shelf points onto the touched ones (Kabsch, least squares) is the
calibration, written with its residual. ``odom`` is the frame the base's motions are measured
in, so the shelf stays put when the base drives between stations.

The file (TOML)::

    frame = "odom"
    translation = [x, y, z]          # m
    quaternion = [x, y, z, w]
    method = "touch"                  # or "peer" (the simulated robot's own truth)
    residual_mm = 0.4
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w
from scipy.spatial.transform import Rotation

from staxbt.robots.fetch.frames import pose

# Marked points on the shelf floor (shelf frame, m): 0.5-0.6 m apart across the floor and
# 0.15 m deep, so that the fit's rotation is well conditioned; all four within the arm's reach
# from the middle station with the tool level.
TOUCH_POINTS = ((-0.30, 0.15, 0.0), (0.30, 0.15, 0.0), (-0.25, 0.0, 0.0), (0.25, 0.0, 0.0))
MAX_RESIDUAL_MM = 5.0  # a fit worse than this means a point was touched wrongly


class CalibrationError(ValueError):
    """A calibration file or measurement that cannot be used; the message says why."""


@dataclass(frozen=True)
class Calibration:
    """T_frame_shelf: the shelf frame in ``frame`` (odom)."""

    odom_shelf: np.ndarray
    frame: str = "odom"
    method: str = "touch"
    residual_mm: float = 0.0

    def save(self, path: str | Path) -> None:
        x, y, z, w = Rotation.from_matrix(self.odom_shelf[:3, :3]).as_quat()
        data = {"frame": self.frame, "translation": [float(v) for v in self.odom_shelf[:3, 3]],
                "quaternion": [float(x), float(y), float(z), float(w)], "method": self.method,
                "residual_mm": float(self.residual_mm)}
        Path(path).write_text("# The shelf frame's pose in the robot's odom frame (staxbt)\n"
                              + tomli_w.dumps(data))

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise CalibrationError(f"{path}: no calibration file; measure the shelf with "
                                   "`python -m staxbt.fetch calibrate --bridge URL --out "
                                   f"{path}`") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise CalibrationError(f"{path}: cannot read: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise CalibrationError(f"{path}: not valid TOML: {exc}") from None
        t = _vector(data, "translation", 3, path)
        q = _vector(data, "quaternion", 4, path)
        if np.linalg.norm(q) < 1e-6:
            raise CalibrationError(f"{path}: quaternion: must not be zero")
        frame = data.get("frame", "odom")
        if not isinstance(frame, str) or not frame:
            raise CalibrationError(f"{path}: frame: must be a frame name such as \"odom\"")
        return cls(pose(t, q), frame, str(data.get("method", "touch")),
                   float(data.get("residual_mm", 0.0)))


def _vector(data: dict, key: str, n: int, path: Path) -> list[float]:
    value = data.get(key)
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(v, int | float) and math.isfinite(v) for v in value)):
        raise CalibrationError(f"{path}: {key}: must be a list of {n} finite numbers, got "
                               f"{value!r}")
    return [float(v) for v in value]


def fit(shelf_points: Sequence[Sequence[float]],
        touched: Sequence[Sequence[float]]) -> tuple[np.ndarray, float]:
    """The rigid T mapping shelf points onto the touched ones (odom), and the RMS residual
    (mm). CalibrationError for fewer than three points or points on one line."""
    a = np.asarray(shelf_points, dtype=float)
    b = np.asarray(touched, dtype=float)
    if len(a) < 3 or a.shape != b.shape:
        raise CalibrationError(f"needs three or more touched points, got {len(b)}")
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    if np.linalg.matrix_rank(a - ca, tol=1e-3) < 2:
        raise CalibrationError("the points lie on one line: the shelf's rotation is unknown")
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = cb - rot @ ca
    residual = np.sqrt(np.mean(np.sum((a @ rot.T + out[:3, 3] - b) ** 2, axis=1)))
    return out, float(1000 * residual)
