"""SAPIEN's own camera for the simulated shelf (``renderer="sapien"``), where Vulkan is present.

:class:`SapienCamera` renders the physics world of a :class:`~staxbt.robots.sim.world.ShelfWorld`
with SAPIEN's rasteriser and returns the same :class:`~staxbt.render.observation.Observation`
as the project's ray caster (:func:`~staxbt.render.observation.observe_state`): rgb (H, W, 3)
uint8, depth (H, W) float32 metres along the optical axis, segmentation (H, W) int32 with the
labels of :func:`~staxbt.render.renderer.state_labels` and 0 for the shelf (and anything else
that is not an object), the labels' object ids and the target's label.

What it draws: every object's collision shapes as render shapes of the object's colour, on the
object's own entity, so that the picture shows the physics poses (tilts included, which the
reconstructed state only approximates); the shelf's parts (:func:`shelf_boxes`); and a
render-only front panel in the plane of the front frame, because the project's images assume
one around the opening (:func:`~staxbt.render.raycast.shelf_interior`) and perception reads
every pixel as the shelf or an object. The arm and the tool have no render shapes (the URDF has
no visuals), as in the project's images. The light is the project's (ambient plus one
directional light along its ``LIGHT``), with the intensities chosen so that SAPIEN's
gamma-corrected Lambert shading comes out near the project's ``0.45 + 0.55 cos``.

Known differences from the project's images: the front frame and the panel are the physics
frame's front face, ``[shelf] frame_depth`` nearer than the project's front panel; cylinders are
polygons of :data:`CYLINDER_SEGMENTS` sides; the physics poses are drawn, not the reconstructed
state's snapped ones (sub-millimetre apart after settling); edges are rasterised at pixel
centres, so a pixel on an edge may go either way; the RGB shading is close, not equal.
Measured on lavapipe (Mesa 25): depth within 0.03 mm on objects away from edges, the same label
on every pixel away from edges. Units: metres; SAPIEN's world frame is the shelf frame raised
by the elevation.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from staxbt.config import Config
from staxbt.motion.collision import shelf_boxes
from staxbt.motion.kinematics import sapien
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation
from staxbt.render.renderer import FRONT_PANEL, LIGHT, state_labels, target_pixel_count
from staxbt.world.objects import ShelfObject
from staxbt.world.state import ShelfState

if TYPE_CHECKING:
    from staxbt.robots.sim.world import ShelfWorld

NEAR = 0.05  # m: clip planes; the camera stands about 1 m from the shelf
FAR = 10.0  # m: also the depth reported where nothing was hit (none with the front panel)
PANEL_EXTENT = 5.0  # m: how far the render-only front panel reaches beyond the frame
# Perception fits circles to a cylinder's depth to 2e-5 m (PerceptionConfig.exact_fit, tuned to
# the exact ray caster); SAPIEN's own cylinder has 32 sides, 0.2 mm inside the circle at 4 cm.
# 256 sides are 5 um inside it at the largest radius (ObjectConfig.cylinder_radius, 7 cm).
CYLINDER_SEGMENTS = 256
# SAPIEN shades in linear light and writes pow(colour, 1/2.2): an ambient of 0.45^2.2 and a
# directional light of (1 - 0.45^2.2) pi (its Lambert term is albedo cos / pi) give the
# project's 0.45 (unlit) and 1.0 (lit head-on) exactly, and at most 10 % brighter in between.
AMBIENT = 0.45**2.2
SUN = (1.0 - AMBIENT) * math.pi
# SAPIEN's camera frame is x forward, y left, z up; the project's optical frame is x right,
# y down, z forward. Columns: SAPIEN's axes in the optical frame (forward = z, left = -x,
# up = -y), so R_shelf_sapien = R_shelf_camera @ _SAPIEN_IN_OPTICAL.
_SAPIEN_IN_OPTICAL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
# The level camera's (forward = -y, left = +x, up = +z: a quarter turn about z), which
# sapien_quaternion reproduces to the bit.
_CAMERA_QUATERNION = (math.cos(-math.pi / 4), 0.0, 0.0, math.sin(-math.pi / 4))  # wxyz


@functools.cache
def vulkan_problem() -> str | None:
    """None when SAPIEN can create a render system (a Vulkan device), else why not (one line).

    Cached: the answer does not change within a process, and asking costs a device probe.
    """
    try:
        sapien.render.RenderSystem()
    except Exception as exc:  # SAPIEN raises RuntimeError subclasses that vary by driver
        text = " ".join(str(exc).split()) or type(exc).__name__
        return f"SAPIEN could not create a render system: {text}"
    return None


def sapien_quaternion(camera: Camera) -> tuple[float, float, float, float]:
    """The orientation (w, x, y, z) of SAPIEN's camera frame in the shelf frame for
    ``camera``'s pose (the world frame only raises it, so the same in SAPIEN's world)."""
    m = camera.matrix @ _SAPIEN_IN_OPTICAL
    # Shepperd's method: divide by the largest of the four candidates, for precision.
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    i = int(np.argmax([trace, m[0, 0], m[1, 1], m[2, 2]]))
    if i == 0:
        w = math.sqrt(1.0 + trace) / 2
        q = (w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w),
             (m[1, 0] - m[0, 1]) / (4 * w))
    else:
        a, b, c = (i - 1, i % 3, (i + 1) % 3)  # the axis whose component is largest, the others
        big = math.sqrt(1.0 + m[a, a] - m[b, b] - m[c, c]) / 2
        v = [0.0, 0.0, 0.0]
        v[a] = big
        v[b] = (m[b, a] + m[a, b]) / (4 * big)
        v[c] = (m[c, a] + m[a, c]) / (4 * big)
        q = ((m[c, b] - m[b, c]) / (4 * big), *v)
    return tuple(float(x) for x in q)  # type: ignore[return-value]


def _material(color: tuple[int, int, int] | np.ndarray) -> sapien.render.RenderMaterial:
    """A matt, non-metallic material of a colour as the images show it: SAPIEN shades linear
    albedo and writes pow(shaded, 1/2.2), so the albedo is the colour to the power 2.2."""
    linear = (np.asarray(color, dtype=float) / 255.0) ** 2.2
    return sapien.render.RenderMaterial(base_color=[*linear.tolist(), 1.0], specular=0.0,
                                        roughness=1.0, metallic=0.0)


def _box(centre: np.ndarray, half: np.ndarray,
         material: sapien.render.RenderMaterial) -> sapien.render.RenderShapeBox:
    shape = sapien.render.RenderShapeBox(half.astype(np.float32), material)
    shape.local_pose = sapien.Pose(centre.astype(np.float32))
    return shape


class SapienCamera:
    """SAPIEN's camera on a :class:`ShelfWorld` built with ``render=True`` (module docstring).

    ``objects`` are the objects as built (their colours); the shapes drawn are the bodies'
    collision shapes, so that the picture is the physics.
    """

    def __init__(self, world: ShelfWorld, config: Config, camera: Camera,
                 objects: Mapping[str, ShelfObject]) -> None:
        self.world = world
        self.config = config
        self.camera = camera
        scene = world.scene
        self._entity_ids: dict[int, str] = {}
        for oid, body in world.bodies.items():
            render = sapien.render.RenderBodyComponent()
            material = _material(objects[oid].color)
            for shape in body.get_collision_shapes():
                render.attach(_render_shape(shape, material))
            body.entity.add_component(render)
            self._entity_ids[body.entity.per_scene_id] = oid
        shelf = next(e for e in scene.get_entities() if e.name == "shelf")
        shelf.add_component(self._shelf_render())
        panel = sapien.Entity()
        panel.name = "front panel (render only)"
        panel.add_component(self._panel_render())
        scene.add_entity(panel)
        scene.set_ambient_light([AMBIENT] * 3)
        scene.add_directional_light((-LIGHT).tolist(), [SUN] * 3, shadow=False)
        self._sensor = sapien.render.RenderCameraComponent(camera.width, camera.height)
        self._sensor.set_perspective_parameters(NEAR, FAR, camera.fx, camera.fy, camera.cx,
                                                camera.cy, 0.0)
        mount = sapien.Entity()
        mount.name = "camera"
        mount.add_component(self._sensor)
        px, py, pz = camera.position
        mount.set_pose(sapien.Pose([px, py, pz + world.elevation], sapien_quaternion(camera)))
        scene.add_entity(mount)

    def _shelf_render(self) -> sapien.render.RenderBodyComponent:
        """The shelf's parts as placed in the world; the front ones in the panel's colour, as
        the project's images draw everything around the opening."""
        render = sapien.render.RenderBodyComponent()
        inside = _material(self.config.shelf.color)
        front = _material(FRONT_PANEL)
        for part in shelf_boxes(self.config.shelf, self.world.elevation):
            lo, hi = np.array(part.lo), np.array(part.hi)
            centre = (lo + hi) / 2 + (0.0, 0.0, self.world.elevation)
            outer = part.name.startswith("front frame") or part.name == "stand"
            render.attach(_box(centre, (hi - lo) / 2, front if outer else inside))
        return render

    def _panel_render(self) -> sapien.render.RenderBodyComponent:
        """Boxes left of, right of and above the frame, in its plane, from the ground up."""
        frame = {p.name: p for p in shelf_boxes(self.config.shelf, self.world.elevation)}
        x0, y0, _ = frame["front frame, left"].lo
        x1, y1, z1 = frame["front frame, right"].hi
        e, ground = PANEL_EXTENT, -self.world.elevation
        parts = [((x0 - e, ground), (x0, z1 + e)), ((x1, ground), (x1 + e, z1 + e)),
                 ((x0, z1), (x1, z1 + e))]
        render = sapien.render.RenderBodyComponent()
        material = _material(FRONT_PANEL)
        for (ax, az), (bx, bz) in parts:
            lo, hi = np.array([ax, y0, az]), np.array([bx, y1, bz])
            centre = (lo + hi) / 2 + (0.0, 0.0, self.world.elevation)
            render.attach(_box(centre, (hi - lo) / 2, material))
        return render

    def observe(self, state: ShelfState) -> Observation:
        """A frame of the physics now, labelled with ``state``'s labels (its objects' ids).

        ``target_pixels_alone`` is the project renderer's count: the target rendered alone on
        the empty shelf depends on the target's pose only, not on what hides it, and only the
        project's exact ray caster gives it without a second SAPIEN scene.
        """
        scene = self.world.scene
        scene.update_render()  # copies the physics poses to the render bodies
        self._sensor.take_picture()
        position = self._sensor.get_picture("Position")  # OpenGL camera frame: looks along -z
        entity = self._sensor.get_picture("Segmentation")[..., 1]  # per-scene entity ids
        color = self._sensor.get_picture("Color")[..., :3]
        labels = state_labels(state)
        lookup = np.zeros(max(self._entity_ids, default=0) + 1, np.int32)
        for entity_id, oid in self._entity_ids.items():
            lookup[entity_id] = labels[oid]
        known = entity < len(lookup)
        segmentation = np.where(known, lookup[np.where(known, entity, 0)], 0).astype(np.int32)
        depth = -position[..., 2]
        depth = np.where(depth > 0, depth, FAR).astype(np.float32)  # nothing hit: far away
        rgb = np.clip(np.rint(color * 255.0), 0, 255).astype(np.uint8)
        return Observation(rgb, depth, segmentation, self.camera,
                           {label: oid for oid, label in labels.items()},
                           labels[state.target.id], target_pixel_count(state, self.camera))


def _render_shape(shape: sapien.physx.PhysxCollisionShape,
                  material: sapien.render.RenderMaterial) -> sapien.render.RenderShape:
    """The render shape of a box or cylinder collision shape, at the same local pose."""
    if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
        out = sapien.render.RenderShapeBox(shape.half_size, material)
    elif isinstance(shape, sapien.physx.PhysxCollisionShapeCylinder):
        # Along local +x like the collision shape, so the same local pose stands it up.
        out = _cylinder(shape.radius, shape.half_length, material)
    else:
        raise TypeError(f"no render shape for {type(shape).__name__}")
    out.local_pose = shape.local_pose
    return out


def _cylinder(radius: float, half_length: float, material: sapien.render.RenderMaterial,
              segments: int = CYLINDER_SEGMENTS) -> sapien.render.RenderShapeTriangleMesh:
    """A finely tessellated cylinder along local x: side with smooth normals, two flat caps."""
    theta = 2.0 * np.pi * np.arange(segments) / segments
    ring = np.c_[np.zeros(segments), radius * np.cos(theta), radius * np.sin(theta)]
    radial = np.c_[np.zeros(segments), np.cos(theta), np.sin(theta)]
    ends = [np.array([x, 0.0, 0.0]) for x in (-half_length, half_length)]
    side = [ring + end for end in ends]
    caps = [np.vstack([end, ring + end]) for end in ends]  # centre first
    vertices = np.vstack([*side, *caps])
    normals = np.vstack([radial, radial, np.tile((-1.0, 0.0, 0.0), (segments + 1, 1)),
                         np.tile((1.0, 0.0, 0.0), (segments + 1, 1))])
    i = np.arange(segments)
    j = (i + 1) % segments
    low, high = i, segments + i  # the two rings of the side
    low_next, high_next = j, segments + j
    start, end = 2 * segments, 3 * segments + 1  # the caps' centres; their rings follow
    triangles = np.vstack([
        np.c_[low, low_next, high], np.c_[low_next, high_next, high],  # counter-clockwise
        np.c_[np.full(segments, start), start + 1 + j, start + 1 + i],  # seen from outside
        np.c_[np.full(segments, end), end + 1 + i, end + 1 + j],
    ])
    uvs = np.zeros((len(vertices), 2), np.float32)
    return sapien.render.RenderShapeTriangleMesh(
        vertices.astype(np.float32), triangles.astype(np.uint32), normals.astype(np.float32),
        uvs, material)
