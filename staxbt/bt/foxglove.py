"""A trial in Foxglove's own schemas: the shelf, the objects, the occupancy, frames, the camera.

The recorder writes these protobuf messages (``foxglove-schemas-protobuf``) beside its JSON
channels, so Foxglove's 3-D, Image and Plot panels show a trial without any staxbt code:

* ``/tf`` (``foxglove.FrameTransforms``): every frame as a child of ``shelf``, the root — the
  camera (``camera``: x right, y down, z forward, the convention of both staxbt and Foxglove),
  the tool (``tool``) and, on ``sim`` and ``fetch``, every arm link by its URDF name;
* ``/scene`` (``foxglove.SceneUpdate``): the shelf's parts (translucent grey), each believed
  object (``belief/<id>``: its certain part in blue, its bound faintly), where the seen target
  is (``belief/target``, green) and, where a simulator knows it, each true object
  (``truth/<id>``, orange; the target red), each with its id written above it;
* ``/occupancy`` (``foxglove.Grid``): the target's pose distribution behind P_t on the shelf
  floor: a cell per candidate pose, ``probability`` 1 / (poses possible) where the target may
  be and 0 elsewhere, coloured by it (``red``/``green``/``blue``/``alpha``);
* ``/camera/calibration`` (``foxglove.CameraCalibration``), ``/camera/rgb``
  (``foxglove.CompressedImage``, PNG), ``/camera/depth`` (32FC1 m), ``/camera/segmentation``
  (16UC1) and ``/camera/depth_raw`` (``foxglove.RawImage``).

Every position is in metres in the shelf frame; timestamps are seconds since the trial began.
"""

from __future__ import annotations

import io
from collections.abc import Mapping

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from matplotlib import colormaps
from PIL import Image
from scipy.spatial.transform import Rotation

from staxbt.config import Config
from staxbt.motion.collision import shelf_boxes
from staxbt.perception.belief import Belief
from staxbt.perception.occupancy import pose_grid
from staxbt.render.camera import OPENCV_OFFSET, Camera
from staxbt.world.geometry import Prism
from staxbt.world.state import ShelfState

ROOT = "shelf"
CAMERA = "camera"

# RGBA, 0..1: the shelf faint, the estimates blue, the truth orange (see the module docstring).
SHELF_COLOR = (0.55, 0.55, 0.55, 0.18)
BELIEF_COLOR = (0.15, 0.45, 0.95, 0.8)
BELIEF_BOUND_COLOR = (0.15, 0.45, 0.95, 0.12)
BELIEF_TARGET_COLOR = (0.1, 0.8, 0.3, 0.5)
TRUTH_COLOR = (1.0, 0.55, 0.1, 0.45)
TRUTH_TARGET_COLOR = (0.9, 0.1, 0.1, 0.55)
TEXT_COLOR = (1.0, 1.0, 1.0, 1.0)
GRID_COLORMAP = "viridis"
GRID_EMPTY = (40, 40, 40, 60)  # a pose the target cannot take: dark, nearly clear
GRID_ALPHA = 200
GRID_HEIGHT = 0.001  # m above the floor: drawn over it, under every object

# A grid cell: the probability, then the colour Foxglove reads by these four names.
_GRID_CELL = np.dtype([("probability", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                       ("alpha", "u1")])


def _stamp(message, ns: int) -> None:
    message.timestamp.FromNanoseconds(ns)


def _color(target: Color, rgba: tuple[float, float, float, float]) -> None:
    target.r, target.g, target.b, target.a = rgba


def _set_rigid(translation, rotation, matrix: np.ndarray) -> None:
    """A 4x4 pose into a message's Vector3 and Quaternion fields."""
    matrix = np.asarray(matrix)
    translation.x, translation.y, translation.z = (float(v) for v in matrix[:3, 3])
    rotation.x, rotation.y, rotation.z, rotation.w = Rotation.from_matrix(matrix[:3, :3]).as_quat()


def _set_pose(pose, matrix: np.ndarray) -> None:
    _set_rigid(pose.position, pose.orientation, matrix)


# --- frames -----------------------------------------------------------------------------------


def transforms(poses: Mapping[str, np.ndarray], ns: int) -> FrameTransforms:
    """Each named 4x4 pose (shelf frame) as a transform from ``shelf`` to that frame."""
    out = FrameTransforms()
    for name, pose in poses.items():
        t = out.transforms.add()
        _stamp(t, ns)
        t.parent_frame_id, t.child_frame_id = ROOT, name
        _set_rigid(t.translation, t.rotation, pose)
    return out


def calibration(camera: Camera, ns: int, frame_id: str = CAMERA) -> CameraCalibration:
    """The pinhole camera without distortion. Foxglove (as ROS) puts pixel centres at whole
    coordinates, staxbt at half ones (pixel u's centre ray passes through u + 0.5): its
    principal point is staxbt's less half a pixel."""
    cx, cy = camera.cx - OPENCV_OFFSET, camera.cy - OPENCV_OFFSET
    out = CameraCalibration(frame_id=frame_id, width=camera.width, height=camera.height,
                            distortion_model="plumb_bob", D=[0.0] * 5,
                            K=[camera.fx, 0.0, cx, 0.0, camera.fy, cy, 0.0, 0.0, 1.0],
                            R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                            P=[camera.fx, 0.0, cx, 0.0, 0.0, camera.fy, cy, 0.0,
                               0.0, 0.0, 1.0, 0.0])
    _stamp(out, ns)
    return out


# --- images -----------------------------------------------------------------------------------


def png_image(rgb: np.ndarray, ns: int, frame_id: str = CAMERA) -> CompressedImage:
    """An (H, W, 3) uint8 image, PNG-compressed."""
    png = io.BytesIO()
    Image.fromarray(rgb).save(png, format="PNG")
    out = CompressedImage(frame_id=frame_id, format="png", data=png.getvalue())
    _stamp(out, ns)
    return out


def raw_image(pixels: np.ndarray, encoding: str, ns: int, frame_id: str = CAMERA) -> RawImage:
    """A single-channel image already in its wire dtype (little-endian): "32FC1" or "16UC1"."""
    h, w = pixels.shape
    out = RawImage(frame_id=frame_id, width=w, height=h, encoding=encoding,
                   step=pixels.itemsize * w, data=np.ascontiguousarray(pixels).tobytes())
    _stamp(out, ns)
    return out


# --- the scene --------------------------------------------------------------------------------


def _entity(update: SceneUpdate, entity_id: str, ns: int, metadata: Mapping[str, object]
            ) -> SceneEntity:
    entity = update.entities.add()
    _stamp(entity, ns)
    entity.frame_id, entity.id = ROOT, entity_id
    for key, value in metadata.items():
        entity.metadata.add(key=key, value=str(value))
    return entity


def _solid(entity: SceneEntity, p: Prism, rgba: tuple[float, float, float, float]) -> None:
    """An upright prism: a cylinder for a circular footprint, else a box."""
    primitive = entity.cylinders.add() if p.circle else entity.cubes.add()
    _set_pose(primitive.pose, _centred(p))
    primitive.size.x, primitive.size.y, primitive.size.z = p.x1 - p.x0, p.y1 - p.y0, p.z1 - p.z0
    if p.circle:  # protobuf's default scales are 0: a cone to a point
        primitive.bottom_scale = primitive.top_scale = 1.0
    _color(primitive.color, rgba)


def _centred(p: Prism) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = ((p.x0 + p.x1) / 2, (p.y0 + p.y1) / 2, (p.z0 + p.z1) / 2)
    return pose


def _label(entity: SceneEntity, text: str, at: tuple[float, float, float]) -> None:
    label = entity.texts.add()
    pose = np.eye(4)
    pose[:3, 3] = at
    _set_pose(label.pose, pose)
    label.billboard, label.scale_invariant, label.font_size, label.text = True, True, 14.0, text
    _color(label.color, TEXT_COLOR)


def _above(p: Prism) -> tuple[float, float, float]:
    x, y = p.centre
    return (x, y, p.z1 + 0.02)


def scene(config: Config, belief: Belief | None, truth: ShelfState | None, ns: int
          ) -> SceneUpdate:
    """The whole scene now, replacing the last one: the shelf, the believed objects (when
    perceived), the true ones (when a simulator knows them)."""
    update = SceneUpdate()
    gone = update.deletions.add()
    _stamp(gone, ns)
    gone.type = SceneEntityDeletion.ALL
    shelf = _entity(update, "shelf", ns, {"role": "shelf"})
    for part in shelf_boxes(config.shelf, config.sim.shelf_elevation):
        (x0, y0, z0), (x1, y1, z1) = part.lo, part.hi
        _solid(shelf, Prism(x0, x1, y0, y1, z0, z1), SHELF_COLOR)
    if belief is not None:
        for o in belief.objects:
            entity = _entity(update, f"belief/{o.id}", ns, {
                "role": "belief", "object": o.id, "shape": o.shape, "support": o.support,
                "pixels": o.pixels, "depth_known": o.depth_known, "top_known": o.top_known})
            _solid(entity, o.inner, BELIEF_COLOR)
            _solid(entity, o.outer, BELIEF_BOUND_COLOR)
            _label(entity, o.id, _above(o.outer))
        if belief.target_bound is not None:
            entity = _entity(update, "belief/target", ns, {"role": "belief target"})
            _solid(entity, belief.target_bound, BELIEF_TARGET_COLOR)
            _label(entity, "target (seen)", _above(belief.target_bound))
    if truth is not None:
        for obj in truth.all_objects():
            target = obj.id == truth.target.id
            entity = _entity(update, f"truth/{obj.id}", ns, {
                "role": "truth target" if target else "truth", "object": obj.id,
                "shape": obj.shape, "support": truth.support.get(obj.id, "")})
            _solid(entity, obj.prism, TRUTH_TARGET_COLOR if target else TRUTH_COLOR)
            _label(entity, f"{obj.id} (true)", _above(obj.prism))
    return update


# --- the occupancy ----------------------------------------------------------------------------


def occupancy_cells(belief: Belief) -> np.ndarray:
    """(ny, nx) probability of each candidate pose of the target (uniform over the poses still
    possible, as P_t is made of them; all 0 when none is)."""
    possible = belief.occupancy[belief.target_ratio].possible
    n = int(possible.sum())
    return possible / n if n else np.zeros(possible.shape)


def cell_colors(p: np.ndarray) -> np.ndarray:
    """(…, 4) uint8 RGBA of probabilities: the colormap of p / max p, the empty poses dark."""
    top = float(p.max()) if p.size else 0.0
    rgba = (colormaps[GRID_COLORMAP](p / top if top > 0 else p) * 255).round().astype(np.uint8)
    rgba[..., 3] = GRID_ALPHA
    rgba[p <= 0] = GRID_EMPTY
    return rgba


def occupancy_grid(config: Config, belief: Belief, ns: int) -> Grid:
    """The target's pose distribution as a grid on the shelf floor (rows along y)."""
    xs, ys = pose_grid(config)
    p = occupancy_cells(belief)
    if p.shape != (len(ys), len(xs)):
        raise ValueError(f"occupancy grid {p.shape} is not the config's pose grid "
                         f"{(len(ys), len(xs))}")
    step_x = float(xs[1] - xs[0]) if len(xs) > 1 else config.occupancy.pose_step_x
    step_y = float(ys[1] - ys[0]) if len(ys) > 1 else config.occupancy.pose_step_y
    cells = np.zeros(p.shape, dtype=_GRID_CELL)
    cells["probability"] = p
    rgba = cell_colors(p)
    for k, name in enumerate(("red", "green", "blue", "alpha")):
        cells[name] = rgba[..., k]
    grid = Grid(frame_id=ROOT, column_count=len(xs), cell_stride=_GRID_CELL.itemsize,
                row_stride=_GRID_CELL.itemsize * len(xs), data=cells.tobytes())
    _stamp(grid, ns)
    grid.pose.position.x = float(xs[0]) - step_x / 2
    grid.pose.position.y = float(ys[0]) - step_y / 2
    grid.pose.position.z = GRID_HEIGHT
    grid.pose.orientation.w = 1.0
    grid.cell_size.x, grid.cell_size.y = step_x, step_y
    for name in _GRID_CELL.names:
        dtype, offset = _GRID_CELL.fields[name][:2]
        kind = PackedElementField.FLOAT32 if dtype.kind == "f" else PackedElementField.UINT8
        grid.fields.add(name=name, offset=offset, type=kind)
    return grid
