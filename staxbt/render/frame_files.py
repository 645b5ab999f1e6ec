"""One RGB-D frame a user saved from their own camera, read into an :class:`Observation`.

``python -m staxbt.scene belief --rgb RGB.png --depth DEPTH.png --intrinsics FILE
--camera-pose FILE`` perceives such a frame. The files:

- **RGB**: an 8-bit colour image OpenCV reads (PNG, JPEG), 3 channels (an alpha channel is
  dropped). A grey or 16-bit colour image is refused.
- **Depth**, registered to the RGB image (same size, the colour camera's pixels): a 16-bit
  single-channel PNG (or TIFF) whose units times ``depth_scale`` are metres (0: no return), or
  32-bit float metres as a TIFF or ``.npy`` (NaN or 0: no return).
- **Intrinsics** (JSON, TOML or YAML) of the colour camera at the saved size: ``width, height,
  fx, fy, cx, cy`` (``ppx, ppy``: librealsense's names for cx, cy), or a ROS CameraInfo's
  ``width, height, K`` (``k`` in ROS 2), or the ROS camera_calibration YAML's ``image_width,
  image_height, camera_matrix: {data}``, all with OpenCV's convention (the centre of pixel
  (u, v) at (u, v); staxbt adds half a pixel to cx and cy). Distortion is not modelled: give
  rectified images.
- **Camera pose** (JSON, TOML or YAML): T_shelf_camera, the camera's optical frame (x right,
  y down, z forward) in the shelf frame (origin at the centre of the shelf floor, +y out of the
  opening, +z up): ``position: [x, y, z]`` metres and one of ``quaternion: [x, y, z, w]``
  (tf's order), ``rotation`` (3x3 R_shelf_camera, its columns the optical axes) or ``tilt``
  (degrees: the design's level camera, looking into the shelf, pitched down).

Every problem raises :class:`FrameError` with one sentence naming the file and what is wrong.
"""

from __future__ import annotations

import io
import json
import math
import reprlib
import tomllib
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from PIL import Image

from staxbt.config import DEFAULT, LIMITS, ShelfConfig
from staxbt.render.camera import (
    OPENCV_OFFSET,
    Camera,
    Rotation,
    from_quaternion,
    opening_problem,
    tilted,
)
from staxbt.render.observation import Observation

IMAGE_FILE_BYTES = 256 * 2**20  # a 2048 x 2048 float TIFF is 16 MiB uncompressed
TEXT_FILE_BYTES = 2**20  # an intrinsics or pose file is a few hundred bytes
MAX_DEPTH = 20.0  # m: a median depth beyond this is a wrong scale, not a shelf
QUATERNION_TOLERANCE = 1e-3
ROTATION_TOLERANCE = 1e-3
_DEPTH_FORMS = "16-bit millimetres (a 16-bit PNG) or 32-bit float metres (TIFF or .npy)"
_INTRINSICS_FORMS = ("give width, height, fx, fy, cx, cy; or width, height and K: [9 numbers] "
                     "(a ROS CameraInfo); or image_width, image_height and camera_matrix: "
                     "{data: [9 numbers]} (ROS camera_calibration)")
_POSE_FRAME = ("the pose is T_shelf_camera: the optical frame (x right, y down, z forward) in "
               "the shelf frame, origin at the centre of the shelf floor, +y out of the "
               "opening, +z up")


class FrameError(ValueError):
    """A frame file is unusable (the message names the file and the problem)."""


def load_frame(rgb_path: str | Path, depth_path: str | Path, intrinsics_path: str | Path,
               pose_path: str | Path, depth_scale: float = 0.001,
               shelf: ShelfConfig = DEFAULT.shelf) -> Observation:
    """The frame the four files describe, unsegmented (all shelf), depth float32 metres with
    NaN where the camera returned nothing; the camera must see the whole shelf opening."""
    check_depth_scale(depth_scale)
    rgb = load_rgb(rgb_path)
    depth = load_depth(depth_path, depth_scale)
    height, width = rgb.shape[:2]
    if depth.shape != rgb.shape[:2]:
        raise FrameError(f"depth {depth_path}: {depth.shape[1]}x{depth.shape[0]} pixels, but "
                         f"the RGB image {rgb_path} is {width}x{height}; register the depth to "
                         "the colour image (e.g. RealSense's align_to color)")
    w, h, fx, fy, cx, cy = load_intrinsics(intrinsics_path)
    if (w, h) != (width, height):
        raise FrameError(f"intrinsics {intrinsics_path}: width x height {w}x{h} differ from "
                         f"the images' {width}x{height}; give the calibration of the colour "
                         "camera at the size you saved")
    position, rotation = load_pose(pose_path)
    # Every form read is in OpenCV's convention (ROS's and librealsense's too).
    camera = Camera(width, height, fx, fy, cx + OPENCV_OFFSET, cy + OPENCV_OFFSET, position,
                    rotation)
    problem = opening_problem(camera, shelf)
    if problem:
        raise FrameError(f"camera pose {pose_path}: {problem} ({_POSE_FRAME})")
    return Observation(rgb, depth, np.zeros((height, width), np.int32), camera)


def check_depth_scale(depth_scale: float) -> float:
    if not (isinstance(depth_scale, int | float) and 0 < depth_scale <= 1):
        raise FrameError(f"--depth-scale must be metres per unit of the 16-bit depth image, in "
                         f"(0, 1] (0.001: millimetres), got {depth_scale}")
    return float(depth_scale)


# --- images ---------------------------------------------------------------------------------


def load_rgb(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an 8-bit colour image file."""
    path = Path(path)
    image = _decode_image(path, "RGB image", "an 8-bit colour PNG or JPEG")
    if image.ndim == 2 or image.shape[2] < 3:
        raise FrameError(f"RGB image {path}: a grey image (one channel); give the camera's "
                         "8-bit colour image (3 channels)")
    if image.dtype != np.uint8:
        raise FrameError(f"RGB image {path}: {_bits(image)} colour; give 8-bit colour "
                         "(PNG or JPEG)")
    return np.ascontiguousarray(cv2.cvtColor(image[..., :3], cv2.COLOR_BGR2RGB))


def load_depth(path: str | Path, depth_scale: float = 0.001) -> np.ndarray:
    """(H, W) float32 metres, NaN where the camera returned nothing."""
    path = Path(path)
    scale = check_depth_scale(depth_scale)
    if path.suffix.lower() == ".npy":
        raw = _load_npy(path)
    else:
        raw = _decode_image(path, "depth", f"a depth image: {_DEPTH_FORMS}")
    if raw.ndim == 3 and raw.shape[2] == 1:
        raw = raw[..., 0]
    if raw.ndim == 3:
        raise FrameError(f"depth {path}: {raw.shape[2]} channels; depth is one channel, "
                         f"{_DEPTH_FORMS}")
    if raw.ndim != 2:
        raise FrameError(f"depth {path}: an array of shape {raw.shape}; depth is an image "
                         f"(height, width) of {_DEPTH_FORMS}")
    if raw.dtype.kind == "b" or (raw.dtype.kind in "iu" and raw.dtype.itemsize == 1):
        raise FrameError(f"depth {path}: 8-bit depth; it must be {_DEPTH_FORMS} (8 bits lose "
                         "the depth: the camera's own 16-bit image is the one to save)")
    if raw.dtype.kind in "iu":
        metres = raw.astype(np.float64) * scale
        unit = f"with --depth-scale {scale:g}"
    elif raw.dtype.kind == "f":
        metres = raw.astype(np.float64)
        unit = "read as float metres"
    else:
        raise FrameError(f"depth {path}: values of type {raw.dtype}; give {_DEPTH_FORMS}")
    with np.errstate(invalid="ignore"):
        metres[~np.isfinite(metres) | (metres <= 0)] = np.nan
    valid = np.isfinite(metres)
    if not valid.any():
        raise FrameError(f"depth {path}: no pixel has depth (all 0 or NaN: no return "
                         "anywhere)")
    median = float(np.median(metres[valid]))
    if median > MAX_DEPTH:
        hint = ("float depth must be metres, not millimetres" if raw.dtype.kind == "f" else
                "is --depth-scale the camera's (metres per unit)?")
        raise FrameError(f"depth {path}: the median depth is {median:.1f} m ({unit}), but a "
                         f"shelf is seen from about a metre; {hint}")
    return metres.astype(np.float32)


def _bits(image: np.ndarray) -> str:
    return f"{8 * image.dtype.itemsize}-bit" + (" float" if image.dtype.kind == "f" else "")


def _file_bytes(path: Path, what: str, limit: int) -> bytes:
    if not path.exists():
        raise FrameError(f"{what} {path}: no such file")
    if not path.is_file():
        raise FrameError(f"{what} {path}: not a file")
    size = path.stat().st_size
    if size == 0:
        raise FrameError(f"{what} {path}: an empty file")
    if size > limit:
        raise FrameError(f"{what} {path}: {size} bytes; at most {limit}")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise FrameError(f"{what} {path}: cannot be read ({exc.strerror or exc})") from None


def _check_pixels(path: Path, what: str, width: int, height: int) -> None:
    if width * height > LIMITS.pixels:
        raise FrameError(f"{what} {path}: {width}x{height} pixels; at most {LIMITS.pixels} "
                         "(e.g. 640x480)")


@contextmanager
def _quiet_opencv() -> Iterator[None]:
    """OpenCV warns on stderr about a truncated file; the refusal says it in one line."""
    logging = cv2.utils.logging
    level = logging.getLogLevel()
    logging.setLogLevel(logging.LOG_LEVEL_SILENT)
    try:
        yield
    finally:
        logging.setLogLevel(level)


def _decode_image(path: Path, what: str, wanted: str) -> np.ndarray:
    data = _file_bytes(path, what, IMAGE_FILE_BYTES)
    size = None
    try:  # the header's size first: refuse a huge image before decoding it
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(io.BytesIO(data)) as header:
                size = header.size
    except Exception:  # Pillow cannot parse every file OpenCV reads: checked after decoding
        pass
    if size is not None:
        _check_pixels(path, what, *size)
    image = None
    if data:
        with _quiet_opencv():
            try:
                image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
            except cv2.error:
                image = None
    if image is None or image.size == 0:
        raise FrameError(f"{what} {path}: not an image OpenCV can read (truncated or another "
                         f"format); give {wanted}")
    _check_pixels(path, what, image.shape[1], image.shape[0])
    return image


def _load_npy(path: Path) -> np.ndarray:
    _file_bytes(path, "depth", IMAGE_FILE_BYTES)  # exists, is a file, not too large
    try:
        header = np.load(path, mmap_mode="r", allow_pickle=False)
        if header.ndim >= 2:
            _check_pixels(path, "depth", header.shape[1], header.shape[0])
        return np.array(header)
    except FrameError:
        raise
    except (OSError, ValueError, EOFError):
        raise FrameError(f"depth {path}: not a NumPy .npy array of numbers (truncated, another "
                         "format, or Python objects); save float metres with numpy.save") from None


# --- intrinsics and pose --------------------------------------------------------------------


def load_mapping(path: str | Path, what: str) -> dict[str, Any]:
    """The top-level table of a JSON, TOML or YAML file (chosen by the file's suffix)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".json", ".toml", ".yaml", ".yml"):
        raise FrameError(f"{what} {path}: name the file .json, .toml, .yaml or .yml (its "
                         "format)")
    try:
        text = _file_bytes(path, what, TEXT_FILE_BYTES).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FrameError(f"{what} {path}: not UTF-8 text (byte {exc.start})") from None
    try:
        if suffix == ".json":
            data = json.loads(text)
        elif suffix == ".toml":
            data = tomllib.loads(text)
        else:
            data = _load_yaml(text, path, what)
    except json.JSONDecodeError as exc:
        raise FrameError(f"{what} {path}:{exc.lineno}: not JSON ({exc.msg})") from None
    except tomllib.TOMLDecodeError as exc:
        raise FrameError(f"{what} {path}: not TOML ({exc})") from None
    except RecursionError:
        raise FrameError(f"{what} {path}: nested too deeply") from None
    if not isinstance(data, dict):
        raise FrameError(f"{what} {path}: must be a table of fields (a JSON object, TOML "
                         f"table or YAML mapping), got {type(data).__name__}")
    return data


def _load_yaml(text: str, path: Path, what: str) -> Any:
    try:
        import yaml
    except ImportError:
        raise FrameError(f"{what} {path}: reading YAML needs PyYAML (pip install pyyaml); or "
                         "give the file as JSON or TOML") from None
    try:  # a `rostopic echo` ends its message with ---: the first document counts
        return next((d for d in yaml.safe_load_all(text) if d is not None), None)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or type(exc).__name__
        raise FrameError(f"{what} {path}{where}: not YAML ({problem})") from None


_SHOW = reprlib.Repr()
_SHOW.maxlevel, _SHOW.maxlist, _SHOW.maxdict, _SHOW.maxstring = 2, 6, 6, 40


def _show(value: Any) -> str:
    """A short repr of what a file gave (bounded however large or self-similar it is)."""
    return _SHOW.repr(value)


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise FrameError(f"{what} must be a number, got {_show(value)}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise FrameError(f"{what} must be a finite number, got {_show(value)}")
    return number


def _numbers(value: Any, count: int, what: str, keys: str = "") -> list[float]:
    """``count`` numbers from a list, or from a mapping with the one-letter ``keys``."""
    if keys and isinstance(value, dict) and set(keys) <= set(value):
        value = [value[k] for k in keys]
    if not isinstance(value, list | tuple) or len(value) != count:
        spelled = f" [{', '.join(keys)}]" if keys else ""
        raise FrameError(f"{what} must be a list of {count} numbers{spelled}, got "
                         f"{_show(value)}")
    return [_number(v, what) for v in value]


def _integer(value: Any, what: str) -> int:
    number = _number(value, what)
    if number != int(number) or not 0 < number <= 100_000:
        raise FrameError(f"{what} must be a positive whole number of pixels, got "
                         f"{_show(value)}")
    return int(number)


def load_intrinsics(path: str | Path) -> tuple[int, int, float, float, float, float]:
    """(width, height, fx, fy, cx, cy) of an intrinsics file (see the module)."""
    path = Path(path)
    data = load_mapping(path, "intrinsics")
    where = f"intrinsics {path}:"
    fields = {k: data[k] for k in ("width", "height", "fx", "fy", "cx", "cy") if k in data}
    fields |= {c: data[p] for p, c in (("ppx", "cx"), ("ppy", "cy")) if p in data}
    if {"camera_matrix", "image_width", "image_height"} & set(data):  # camera_calibration
        matrix = data.get("camera_matrix")
        k = matrix.get("data") if isinstance(matrix, dict) else matrix
        missing = [n for n, v in (("image_width", data.get("image_width")),
                                  ("image_height", data.get("image_height")),
                                  ("camera_matrix.data", k)) if v is None]
        if missing:
            raise FrameError(f"{where} missing {', '.join(missing)} ({_INTRINSICS_FORMS})")
        fields = {"width": data["image_width"], "height": data["image_height"],
                  **_from_k(k, f"{where} camera_matrix.data")}
    elif not {"fx", "fy", "cx", "cy"} & set(fields) and ("K" in data or "k" in data):
        name = "K" if "K" in data else "k"
        fields |= _from_k(data[name], f"{where} {name}")
    missing = [n for n in ("width", "height", "fx", "fy", "cx", "cy") if n not in fields]
    if missing:
        raise FrameError(f"{where} missing {', '.join(missing)} ({_INTRINSICS_FORMS})")
    width = _integer(fields["width"], f"{where} width")
    height = _integer(fields["height"], f"{where} height")
    fx, fy, cx, cy = (_number(fields[n], f"{where} {n}") for n in ("fx", "fy", "cx", "cy"))
    if not (fx > 0 and fy > 0):
        raise FrameError(f"{where} the focal lengths must be positive pixels, got fx={fx:g}, "
                         f"fy={fy:g}")
    for name, focal, size in (("fx", fx, width), ("fy", fy, height)):
        if not 0.05 * size <= focal <= 100 * size:
            raise FrameError(f"{where} {name} must lie in [{0.05 * size:g}, {100 * size:g}] px "
                             f"for a {size}-pixel image (a field of view between about 1 and "
                             f"170 degrees), got {focal:g}")
    if not (0 <= cx <= width and 0 <= cy <= height):
        raise FrameError(f"{where} the principal point (cx, cy) = ({cx:g}, {cy:g}) lies outside "
                         f"the {width}x{height} image")
    return width, height, fx, fy, cx, cy


def _from_k(value: Any, what: str) -> dict[str, float]:
    """fx, fy, cx, cy of a row-major pinhole matrix K = [fx, 0, cx, 0, fy, cy, 0, 0, 1]."""
    if isinstance(value, list) and len(value) == 3 and all(isinstance(r, list) for r in value):
        value = [v for row in value for v in row]
    k = _numbers(value, 9, f"{what} (row-major [fx, 0, cx, 0, fy, cy, 0, 0, 1])")
    if k[3] != 0 or k[6] != 0 or k[7] != 0 or k[8] != 1:
        raise FrameError(f"{what} must be a row-major pinhole matrix [fx, 0, cx, 0, fy, cy, 0, "
                         f"0, 1], got {k}")
    if abs(k[1]) > 1e-6 * max(abs(k[0]), 1.0):
        raise FrameError(f"{what} has skew {k[1]:g}; only cameras without skew are modelled "
                         "(K[1] = 0)")
    return {"fx": k[0], "fy": k[4], "cx": k[2], "cy": k[5]}


def load_pose(path: str | Path) -> tuple[tuple[float, float, float], Rotation]:
    """(position, R_shelf_camera) of a camera pose file (see the module)."""
    path = Path(path)
    data = load_mapping(path, "camera pose")
    where = f"camera pose {path}:"
    if "position" not in data:
        raise FrameError(f"{where} missing position: [x, y, z] (metres, shelf frame; "
                         f"{_POSE_FRAME})")
    x, y, z = _numbers(data["position"], 3, f"{where} position", "xyz")
    if max(abs(x), abs(y), abs(z)) > LIMITS.length:
        raise FrameError(f"{where} position [{x:g}, {y:g}, {z:g}] lies farther than "
                         f"{LIMITS.length:g} m from the shelf; it is metres")
    given = [k for k in ("quaternion", "orientation", "rotation", "tilt") if k in data]
    if not given:
        raise FrameError(f"{where} missing the orientation: give quaternion: [x, y, z, w], "
                         "rotation: 3x3 (R_shelf_camera) or tilt: degrees down")
    if len(given) > 1:
        raise FrameError(f"{where} gives {' and '.join(given)}; give one orientation")
    name = given[0]
    if name in ("quaternion", "orientation"):
        q = _numbers(data[name], 4, f"{where} {name}", "xyzw")
        norm = math.sqrt(sum(v * v for v in q))
        if abs(norm - 1) > QUATERNION_TOLERANCE:
            raise FrameError(f"{where} {name} {q} has norm {norm:.4f}, not 1 (within "
                             f"{QUATERNION_TOLERANCE:g}): give a unit quaternion [x, y, z, w], "
                             "tf's order")
        rotation = from_quaternion(q)
    elif name == "rotation":
        rotation = _rotation(data[name], f"{where} rotation")
    else:
        tilt = _number(data[name], f"{where} tilt")
        if not -80 <= tilt <= 80:
            raise FrameError(f"{where} tilt must be degrees in [-80, 80] (the level camera "
                             f"pitched down), got {tilt:g}")
        rotation = tilted(tilt)
    return (x, y, z), rotation


def _rotation(value: Any, what: str) -> Rotation:
    rows = value if isinstance(value, list) and len(value) == 3 else None
    if rows is None or not all(isinstance(r, list) for r in rows):
        raise FrameError(f"{what} must be 3 rows of 3 numbers (R_shelf_camera), got "
                         f"{_show(value)}")
    m = np.array([_numbers(r, 3, what) for r in rows])
    error = float(np.abs(m.T @ m - np.eye(3)).max())
    if error > ROTATION_TOLERANCE:
        raise FrameError(f"{what} is not orthonormal (R^T R differs from the identity by up to "
                         f"{error:.3g}, more than {ROTATION_TOLERANCE:g})")
    det = float(np.linalg.det(m))
    if det < 0:
        raise FrameError(f"{what} has determinant {det:.3f}: a reflection, not a rotation "
                         "(det must be +1; is one axis flipped?)")
    u, _, vt = np.linalg.svd(m)  # the nearest rotation: exact to float precision
    return tuple(tuple(float(v) for v in row) for row in u @ vt)  # type: ignore[return-value]
