"""RGB-D frames from ROS messages: ``sensor_msgs/Image`` (rgb8, 16UC1 mm or 32FC1 m) and
``sensor_msgs/CameraInfo`` into an :class:`~staxbt.render.observation.Observation`.

A real frame has no segmentation, labels or target pixel count: perception makes its own. The
images are decimated by ``decimation`` (every d-th pixel: depth is never averaged across an
edge) and the intrinsics scaled with them, in the project's pixel convention (pixel u's
centre ray passes through u + 0.5).
"""

from __future__ import annotations

import base64

import numpy as np

from staxbt.render.camera import OPENCV_OFFSET, Camera
from staxbt.render.observation import Observation


class FrameError(ValueError):
    """A message that is not a usable image or camera_info; the message names the field."""


def _data(msg: dict, topic: str) -> bytes:
    data = msg.get("data")
    if isinstance(data, str):
        return base64.b64decode(data)  # rosbridge's uint8[] encoding
    if isinstance(data, list):
        return bytes(data)
    raise FrameError(f"{topic}: data: expected base64 text, got {type(data).__name__}")


def _shape(msg: dict, topic: str) -> tuple[int, int, int]:
    try:
        h, w, step = int(msg["height"]), int(msg["width"]), int(msg["step"])
    except (KeyError, TypeError, ValueError) as exc:
        raise FrameError(f"{topic}: height/width/step: {exc!r}") from None
    if h <= 0 or w <= 0:
        raise FrameError(f"{topic}: an empty {w}x{h} image")
    return h, w, step


def decode_rgb(msg: dict, topic: str = "rgb") -> np.ndarray:
    """(H, W, 3) uint8 from an rgb8 or bgr8 Image."""
    h, w, step = _shape(msg, topic)
    encoding = msg.get("encoding")
    if encoding not in ("rgb8", "bgr8"):
        raise FrameError(f"{topic}: encoding {encoding!r}: staxbt reads rgb8 or bgr8")
    raw = np.frombuffer(_data(msg, topic), dtype=np.uint8)
    if raw.size != h * step or step < 3 * w:
        raise FrameError(f"{topic}: {raw.size} bytes for a {w}x{h} image of step {step}")
    image = raw.reshape(h, step)[:, :3 * w].reshape(h, w, 3)
    return image[..., ::-1].copy() if encoding == "bgr8" else image.copy()


def decode_depth(msg: dict, topic: str = "depth") -> np.ndarray:
    """(H, W) depth as the camera gives it, 0 where it returned nothing: uint16 millimetres
    from 16UC1, float32 metres from 32FC1 (perception reads both)."""
    h, w, step = _shape(msg, topic)
    encoding = msg.get("encoding")
    if encoding in ("16UC1", "mono16"):
        dtype, scale = ">u2" if msg.get("is_bigendian") else "<u2", 1e-3  # mm
    elif encoding == "32FC1":
        dtype, scale = ">f4" if msg.get("is_bigendian") else "<f4", 1.0
    else:
        raise FrameError(f"{topic}: encoding {encoding!r}: staxbt reads 16UC1 (mm) or 32FC1 (m)")
    raw = _data(msg, topic)
    size = np.dtype(dtype).itemsize
    if len(raw) != h * step or step < size * w:
        raise FrameError(f"{topic}: {len(raw)} bytes for a {w}x{h} image of step {step}")
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(h, step)[:, :size * w]
    depth = rows.copy().view(dtype).reshape(h, w)
    if scale != 1.0:
        return depth.astype(np.uint16)
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)


def intrinsics(info: dict, topic: str = "camera_info") -> tuple[int, int, float, float,
                                                                  float, float]:
    """(width, height, fx, fy, cx, cy) of a CameraInfo (its K matrix), the principal point in
    staxbt's convention: ROS (as OpenCV) puts pixel centres at whole coordinates, staxbt at
    half ones (:mod:`staxbt.render.camera`), so K's cx and cy gain half a pixel."""
    k = info.get("K") or info.get("k")
    if not isinstance(k, list) or len(k) != 9:
        raise FrameError(f"{topic}: K: expected 9 numbers, got {k!r}")
    fx, fy, cx, cy = (float(k[0]), float(k[4]), float(k[2]), float(k[5]))
    if fx <= 0 or fy <= 0:
        raise FrameError(f"{topic}: K: focal lengths must be positive, got {fx}, {fy}")
    return (int(info.get("width", 0)), int(info.get("height", 0)), fx, fy, cx + OPENCV_OFFSET,
            cy + OPENCV_OFFSET)


def observation(rgb: dict, depth: dict, info: dict, shelf_camera: np.ndarray,
                decimation: int = 1, topics: tuple[str, str, str] = ("rgb", "depth",
                                                                     "camera_info")
                ) -> Observation:
    """The frame perception takes, with the camera at ``shelf_camera`` (T_shelf_camera of the
    optical frame, 4x4)."""
    image = decode_rgb(rgb, topics[0])
    z = decode_depth(depth, topics[1])
    width, height, fx, fy, cx, cy = intrinsics(info, topics[2])
    if image.shape[:2] != z.shape or (width, height) != (z.shape[1], z.shape[0]):
        raise FrameError(f"{topics[0]} is {image.shape[1]}x{image.shape[0]}, {topics[1]} "
                         f"{z.shape[1]}x{z.shape[0]}, {topics[2]} {width}x{height}: a "
                         "registered frame has one size")
    d = int(decimation)
    image, z = image[::d, ::d].copy(), z[::d, ::d].copy()
    shift = 0.5 - 0.5 / d  # pixel centres of the decimated image in the original's terms
    camera = Camera(z.shape[1], z.shape[0], fx / d, fy / d, cx / d + shift, cy / d + shift,
                    tuple(float(v) for v in shelf_camera[:3, 3]),
                    tuple(tuple(float(v) for v in row) for row in shelf_camera[:3, :3]))
    return Observation(image, z, np.zeros(z.shape, np.int32), camera)
