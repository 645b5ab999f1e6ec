"""The SAPIEN physics world of the ``sim`` robot: shelf, objects, tool, arm and suction.

The world
    SAPIEN's world frame is the shelf frame raised by ``SimConfig.shelf_elevation``: the ground
    is z = 0 and the centre of the shelf floor is (0, 0, elevation). The shelf is static boxes,
    the same parts the arm planner checks (:func:`staxbt.motion.collision.shelf_boxes`). Every
    object, the target included, is a dynamic body of its real size (a box, or a cylinder
    standing on its end) with the mass ``ObjectConfig.density`` gives it. The bluction tool is
    a kinematic body with the collision shapes of the URDF's ``bluction_link`` (shaft, blades,
    cup), its frame the TCP, moved with ``set_kinematic_target`` every physics step to where
    the arm's joint trajectory puts it (forward kinematics of each joint sample, interpolated
    between samples). Every other link of the arm, from the shoulder to the palm, is a
    kinematic body of its own with the URDF link's collision shapes, moved the same way, so the
    arm pushes what it meets; :meth:`ShelfWorld.arm_contacts` names the links touching an
    object (the planner kept them off the objects it believed in, so such a contact is one the
    plan did not foresee). Kinematic bodies make no contacts with the static shelf: the planner
    has checked the arm against it. The URDF articulation itself stands on its base station
    with its joints set to the trajectory's samples, colliding with nothing (it is the arm's
    kinematic model and the camera's robot, not a body in the physics).

Suction
    At the first "vacuum on" sample a drive (a PhysX D6 joint) is created between the tool and
    the object under the cup, holding their relative pose with a stiff spring whose force is
    capped at ``SimConfig.suction_force`` (the vacuum's hold). If the object is pulled more
    than ``SimConfig.suction_break`` from where the cup holds it, the seal breaks: the drive is
    removed and the step's outcome is "suction_lost". At "vacuum off" the drive is removed and
    the object woken up.

Determinism: a fixed timestep, PhysX's enhanced determinism, one solver thread, the same order
of bodies and calls: the same scene and actions give the same result. Units: metres, seconds,
kilograms, newtons, radians.
"""

from __future__ import annotations

import math

import numpy as np

from staxbt.config import Config
from staxbt.motion.collision import shelf_boxes
from staxbt.motion.kinematics import OBJECT_LINKS, URDF_PATH, sapien
from staxbt.robots.reach import Stations
from staxbt.world.objects import ShelfObject
from staxbt.world.state import ShelfState

# The arm's links that are bodies of their own (the tool, the last, is ShelfWorld.tool).
LINK_BODIES = OBJECT_LINKS
# What a motion moves, as frames of the arm: the tool (by its TCP frame), then the link bodies.
BODIES = ("tcp", *LINK_BODIES)

# The suction drive's spring (the hold and the break distance are SimConfig parameters):
# stiff enough that the cup holds its object rigidly, capped so that it can lose it.
SUCTION_TORQUE = 5.0  # N m
SUCTION_STIFFNESS = 2.0e4  # N/m: sags the heaviest object 1.1 mm under gravity
SUCTION_ANGULAR_STIFFNESS = 200.0  # N m/rad


class SimError(RuntimeError):
    """The simulation cannot be built as asked (e.g. no Vulkan device for SAPIEN's camera)."""


class ShelfWorld:
    """The SAPIEN scene: shelf, objects, target, tool and arm (module docstring)."""

    def __init__(self, config: Config, state: ShelfState, arms: Stations,
                 render: bool = False) -> None:
        """``render`` adds SAPIEN's render system (needs Vulkan), for :class:`SapienCamera`."""
        self.config = config
        self.elevation = config.sim.shelf_elevation
        self.dt = config.sim.timestep
        sapien.physx.set_scene_config(enable_enhanced_determinism=True, cpu_workers=0)
        systems = [sapien.physx.PhysxCpuSystem()]
        if render:
            systems.append(sapien.render.RenderSystem())
        self.scene = sapien.Scene(systems)
        self.scene.set_timestep(self.dt)
        self.scene.add_ground(0.0, render=False)
        self._build_shelf()
        self.bodies: dict[str, sapien.physx.PhysxRigidDynamicComponent] = {}
        for obj in state.all_objects():
            self.bodies[obj.id] = self._build_object(obj)
        self.tool = self._build_tool(arms)
        self.links = self._build_links(arms)
        self._object_of = {body.entity.name: oid for oid, body in self.bodies.items()}
        self.arm = self._build_arm()
        self._drive: sapien.physx.PhysxDriveComponent | None = None
        self._held: str | None = None

    # --- building ------------------------------------------------------------------------

    def _material(self, friction: tuple[float, float]) -> sapien.physx.PhysxMaterial:
        return self.scene.create_physical_material(friction[0], friction[1], 0.0)

    def _build_shelf(self) -> None:
        builder = self.scene.create_actor_builder()
        material = self._material(self.config.sim.shelf_friction)
        for part in shelf_boxes(self.config.shelf, self.elevation):
            lo, hi = np.array(part.lo), np.array(part.hi)
            centre = (lo + hi) / 2 + (0.0, 0.0, self.elevation)
            builder.add_box_collision(sapien.Pose(centre), (hi - lo) / 2, material=material)
        builder.set_physx_body_type("static")
        builder.build(name="shelf")

    def _build_object(self, obj: ShelfObject) -> sapien.physx.PhysxRigidDynamicComponent:
        builder = self.scene.create_actor_builder()
        material = self._material(self.config.sim.object_friction)
        density = self.config.objects.density
        w, d, h = obj.size
        if obj.shape == "cylinder":
            # SAPIEN's cylinders lie along local +x: a quarter turn about y stands it up.
            upright = sapien.Pose(q=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
            builder.add_cylinder_collision(upright, radius=w / 2, half_length=h / 2,
                                           material=material, density=density)
        else:
            builder.add_box_collision(half_size=(w / 2, d / 2, h / 2), material=material,
                                      density=density)
        builder.set_physx_body_type("dynamic")
        x, y, z = obj.position
        builder.set_initial_pose(sapien.Pose([x, y, z + h / 2 + self.elevation]))
        entity = builder.build(name=obj.id)
        return entity.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)

    def _build_tool(self, arms: Stations) -> sapien.physx.PhysxRigidDynamicComponent:
        """A kinematic body with the bluction link's collision shapes, framed at the TCP."""
        arm = arms.arms[0]
        poses = arm.link_poses(arm.home)
        tcp_to_link = np.linalg.inv(poses["tcp"]) @ poses["bluction_link"]
        link = next(lk for lk in arm.articulation.get_links() if lk.name == "bluction_link")
        builder = self.scene.create_actor_builder()
        material = self._material(self.config.sim.tool_friction)
        for shape in link.get_collision_shapes():
            local = tcp_to_link @ shape.local_pose.to_transformation_matrix()
            pose = sapien.Pose(local.astype(np.float32))
            if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
                builder.add_box_collision(pose, shape.half_size, material=material)
            elif isinstance(shape, sapien.physx.PhysxCollisionShapeCylinder):
                builder.add_cylinder_collision(pose, radius=shape.radius,
                                               half_length=shape.half_length, material=material)
            else:
                raise SimError(f"bluction_link: unsupported shape {type(shape).__name__}")
        builder.set_physx_body_type("kinematic")
        builder.set_initial_pose(self.world_pose(arm.fk(arm.home)))
        return builder.build(name="bluction tool").find_component_by_type(
            sapien.physx.PhysxRigidDynamicComponent)

    def _build_links(self, arms: Stations) -> dict[str, sapien.physx.PhysxRigidDynamicComponent]:
        """A kinematic body per arm link but the tool (:data:`LINK_BODIES`), framed as the
        link, with its collision shapes."""
        arm = arms.arms[0]
        poses = arm.link_poses(arm.home)
        urdf_links = {lk.name: lk for lk in arm.articulation.get_links()}
        material = self._material(self.config.sim.tool_friction)
        bodies = {}
        for name in LINK_BODIES:
            builder = self.scene.create_actor_builder()
            for shape in urdf_links[name].get_collision_shapes():
                pose = shape.local_pose
                if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
                    builder.add_box_collision(pose, shape.half_size, material=material)
                elif isinstance(shape, sapien.physx.PhysxCollisionShapeCylinder):
                    builder.add_cylinder_collision(pose, radius=shape.radius,
                                                   half_length=shape.half_length,
                                                   material=material)
                elif isinstance(shape, sapien.physx.PhysxCollisionShapeSphere):
                    builder.add_sphere_collision(pose, radius=shape.radius, material=material)
                else:
                    raise SimError(f"{name}: unsupported shape {type(shape).__name__}")
            builder.set_physx_body_type("kinematic")
            builder.set_initial_pose(self.world_pose(poses[name]))
            bodies[name] = builder.build(name=f"arm:{name}").find_component_by_type(
                sapien.physx.PhysxRigidDynamicComponent)
        return bodies

    def _build_arm(self) -> sapien.physx.PhysxArticulation:
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        articulation = loader.load(str(URDF_PATH))
        for link in articulation.get_links():
            link.disable_gravity = True
            for shape in link.get_collision_shapes():
                shape.set_collision_groups([0, 0, 0, 0])  # collides with nothing
        return articulation

    # --- frames --------------------------------------------------------------------------

    def world_pose(self, shelf_pose: np.ndarray) -> sapien.Pose:
        """A 4x4 pose in the shelf frame as a SAPIEN pose in the world frame."""
        pose = np.array(shelf_pose, dtype=float)
        pose[2, 3] += self.elevation
        return sapien.Pose(pose.astype(np.float32))

    def place_arm(self, base_pose: np.ndarray, torso: float, q: np.ndarray) -> None:
        """Put the articulation's root at ``base_pose`` (shelf frame) with joints ``q``."""
        self.arm.set_root_pose(self.world_pose(base_pose))
        self.arm.set_qpos(np.concatenate(([torso], q)).astype(np.float32))

    def link_poses(self) -> dict[str, np.ndarray]:
        """Every link of the articulation (the arm's kinematic model, where the motion's
        samples put it), by URDF name, as a 4x4 pose in the shelf frame."""
        out = {}
        for link in self.arm.get_links():
            pose = link.entity_pose.to_transformation_matrix().astype(float)
            pose[2, 3] -= self.elevation
            out[link.name] = pose
        return out

    def tcp_link_pose(self) -> np.ndarray:
        """The articulation's TCP link pose in the shelf frame (4x4)."""
        link = next(lk for lk in self.arm.get_links() if lk.name == "tcp")
        pose = link.entity_pose.to_transformation_matrix().astype(float)
        pose[2, 3] -= self.elevation
        return pose

    # --- stepping ------------------------------------------------------------------------

    def step(self, tool_position: np.ndarray | None = None,
             tool_quaternion: np.ndarray | None = None,
             link_positions: np.ndarray | None = None,
             link_quaternions: np.ndarray | None = None) -> None:
        """One physics step, the tool and (if given) the links of :data:`LINK_BODIES` moving
        to the world poses given (positions (3,) / (L, 3) m, quaternions wxyz)."""
        if tool_position is not None:
            self.tool.set_kinematic_target(sapien.Pose(tool_position, tool_quaternion))
        if link_positions is not None:
            for body, p, q in zip(self.links.values(), link_positions, link_quaternions,
                                  strict=True):
                body.set_kinematic_target(sapien.Pose(p, q))
        self.scene.step()

    def step_poses(self, tool: np.ndarray, links: np.ndarray) -> None:
        """One physics step with the tool's TCP and the link bodies moving to these 4x4 poses
        in the shelf frame (``links`` (L, 4, 4), :data:`LINK_BODIES` order)."""
        self.tool.set_kinematic_target(self.world_pose(tool))
        for body, pose in zip(self.links.values(), links, strict=True):
            body.set_kinematic_target(self.world_pose(pose))
        self.scene.step()

    def arm_contacts(self) -> list[tuple[str, str]]:
        """(link, object id) of every arm link (the tool excepted) pressing on an object now."""
        touching = []
        for contact in self.scene.get_contacts():
            names = [b.entity.name for b in contact.bodies]
            link = next((n[4:] for n in names if n.startswith("arm:")), None)
            other = next((self._object_of[n] for n in names if n in self._object_of), None)
            if link is None or other is None:
                continue
            if any(np.linalg.norm(point.impulse) > 0.0 for point in contact.points):
                touching.append((link, other))
        return touching

    def settle(self, seconds: float) -> None:
        for _ in range(round(seconds / self.dt)):
            self.scene.step()

    # --- suction -------------------------------------------------------------------------

    @property
    def held(self) -> str | None:
        """The object the suction cup holds, if any."""
        return self._held

    def attach(self, object_id: str) -> None:
        """Switch the vacuum on: hold ``object_id`` where it is relative to the cup."""
        body = self.bodies[object_id]
        relative = self.tool.entity_pose.inv() * body.entity_pose
        drive = self.scene.create_drive(self.tool, relative, body, sapien.Pose())
        # PhysX caps a drive's impulse per step, not its force (measured: a limit of 60 held
        # 10 kg, 60 / 240 held 5 kg and dropped 6.5 kg), so the limits are scaled by the step.
        damping = 2.0 * math.sqrt(SUCTION_STIFFNESS * body.mass)  # critically damped
        for axis in (drive.set_drive_property_x, drive.set_drive_property_y,
                     drive.set_drive_property_z):
            axis(SUCTION_STIFFNESS, damping, self.config.sim.suction_force * self.dt)
        angular_damping = 2.0 * math.sqrt(SUCTION_ANGULAR_STIFFNESS * float(np.max(body.inertia)))
        for axis in (drive.set_drive_property_twist, drive.set_drive_property_swing):
            axis(SUCTION_ANGULAR_STIFFNESS, angular_damping, SUCTION_TORQUE * self.dt)
        drive.set_drive_target(sapien.Pose())
        self._drive, self._held = drive, object_id

    def release(self) -> None:
        """Switch the vacuum off: remove the drive and wake the object up."""
        if self._drive is None:
            return
        body = self.bodies[self._held]
        body.entity.remove_component(self._drive)
        body.wake_up()
        self._drive, self._held = None, None

    def hold_error(self) -> float:
        """How far (m) the held object is from where the cup holds it (0 when none)."""
        if self._drive is None:
            return 0.0
        body = self.bodies[self._held]
        expected = self.tool.entity_pose * self._drive.pose_in_parent
        return float(np.linalg.norm(body.entity_pose.p - expected.p))

    # --- reading -------------------------------------------------------------------------

    def poses(self) -> dict[str, np.ndarray]:
        """Every body's pose as a 4x4 matrix in the shelf frame."""
        out = {}
        for oid, body in self.bodies.items():
            pose = body.entity_pose.to_transformation_matrix().astype(float)
            pose[2, 3] -= self.elevation
            out[oid] = pose
        return out

    def bounds(self, object_id: str) -> tuple[np.ndarray, np.ndarray]:
        """The body's axis-aligned bounding box (lo, hi) in the shelf frame."""
        lo, hi = self.bodies[object_id].compute_global_aabb_tight()
        shift = np.array([0.0, 0.0, self.elevation])
        return np.asarray(lo, dtype=float) - shift, np.asarray(hi, dtype=float) - shift


