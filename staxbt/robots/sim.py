"""``sim``: the shelf in SAPIEN physics (PhysX on the CPU), a Fetch arm and the bluction tool.

The world
    SAPIEN's world frame is the shelf frame raised by ``SimConfig.shelf_elevation``: the ground
    is z = 0 and the centre of the shelf floor is (0, 0, elevation). The shelf is static boxes,
    the same parts the arm planner checks (:func:`staxbt.motion.collision.shelf_boxes`). Every
    object, the target included, is a dynamic body of its real size (a box, or a cylinder
    standing on its end) with the mass ``ObjectConfig.density`` gives it. The bluction tool is
    a kinematic body with the collision shapes of the URDF's ``bluction_link`` (shaft, blades,
    cup), its frame the TCP, moved with ``set_kinematic_target`` every physics step to where
    the arm's joint trajectory puts it (forward kinematics of each joint sample, interpolated
    between samples). The arm is the URDF articulation on its base station, its joints set to
    the trajectory's samples; its links collide with nothing and feel no gravity: the planner
    has checked them against the shelf, and the tool is what touches objects.

Suction
    At the first "vacuum on" sample a drive (a PhysX D6 joint) is created between the tool and
    the object under the cup, holding their relative pose with a stiff spring whose force is
    capped at ``SimConfig.suction_force`` (the vacuum's hold). If the object is pulled more
    than ``SimConfig.suction_break`` from where the cup holds it, the seal breaks: the drive is
    removed and the step's outcome is "suction_lost". At "vacuum off" the drive is removed and
    the object woken up.

A step
    :meth:`SimRobot.plan` predicts the action with the first-order model on the true state (a
    refusal is returned, not executed), plans the move as executed
    (:func:`staxbt.robots.reach.as_executed`) over the base stations, and samples it.
    :meth:`SimRobot.step` advances ``SimConfig.step_chunk`` s of simulated time per call and returns
    None while the motion runs; then the world settles for ``SimConfig.settle_time`` and the
    settled poses are compared with the prediction (see :func:`classify`).

The true state
    Rebuilt from the physics poses after every step (:func:`reconstruct`): an upright object
    (tilted less than :data:`UPRIGHT_TILT`, and a cuboid turned less than that off a quarter
    turn) is snapped to its axis-aligned pose (width and depth swapped for an odd quarter
    turn); any other is represented by its axis-aligned bounding box as a cuboid, which holds
    all of it, so the renderer and the first-order model keep working and never take a corner
    for free space. Bottoms are snapped onto what they rest on, found from
    heights and footprints. An object that moved less than :data:`DEADBAND` keeps its previous
    pose, so an untouched shelf stays exactly the scene.

Determinism: a fixed timestep, PhysX's enhanced determinism, one solver thread, the same order
of bodies and calls: the same scene and actions give the same result. Units: metres, seconds,
kilograms, newtons, radians.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from staxbt.config import DEFAULT, Config, ShelfConfig, SimConfig
from staxbt.motion.collision import shelf_boxes
from staxbt.motion.kinematics import URDF_PATH, sapien
from staxbt.motion.planner import KinematicFailure, MotionPlan, reset_plan
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, observe_state
from staxbt.render.renderer import target_visibility
from staxbt.robots.base import Motion, Outcome, execute_now
from staxbt.robots.reach import StationPlan, Stations, as_executed, plan_action, stations
from staxbt.robots.sapien_camera import SapienCamera, vulkan_problem
from staxbt.world.action import Action
from staxbt.world.first_order import MoveResult, apply_action
from staxbt.world.geometry import footprints_overlap
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.scene import Scene
from staxbt.world.state import ShelfState

Renderer = Literal["project", "sapien"]

# The suction drive's spring (the hold and the break distance are SimConfig parameters):
# stiff enough that the cup holds its object rigidly, capped so that it can lose it.
SUCTION_TORQUE = 5.0  # N m
SUCTION_STIFFNESS = 2.0e4  # N/m: sags the heaviest object 1.1 mm under gravity
SUCTION_ANGULAR_STIFFNESS = 200.0  # N m/rad
GRIP_TOLERANCE = 0.005  # m: the cup grips a top face this close below it
# State reconstruction: snapping away the physics' sub-millimetre jitter
UPRIGHT_TILT = math.radians(5.0)  # tilted less than this: snapped upright
DEADBAND = 1e-3  # m: an object moved less than this keeps its previous pose
SUPPORT_GAP = 0.01  # m: a bottom this close above a top (or the floor) rests on it


class SimError(RuntimeError):
    """The simulation cannot be built as asked (e.g. no Vulkan device for SAPIEN's camera)."""


@dataclass(frozen=True)
class _Track:
    """A motion sampled for the physics: sample ``times`` (N,) s; per sample the arm joints
    ``q`` (N, 7) rad, the base x (N,) m in the shelf frame, the vacuum (N,) and the segment
    name; and per physics step the tool's world pose (positions (M, 3) m, quaternions (M, 4)
    wxyz) and the index of the sample it lies in."""

    times: np.ndarray
    q: np.ndarray
    base_x: np.ndarray
    vacuum: np.ndarray
    segments: tuple[str, ...]
    positions: np.ndarray
    quaternions: np.ndarray
    sample: np.ndarray

    @property
    def steps(self) -> int:
        return len(self.positions)


@dataclass
class _Execution:
    """A planned action: what the first-order model predicts and how the arm will do it."""

    requested: Action  # as the policy asked for it
    action: Action  # as executed (guarded moves)
    before: ShelfState
    prediction: MoveResult
    station: int
    plan: MotionPlan
    track: _Track
    step: int = 0
    settled: bool = False
    lost: list[tuple[str, str]] = field(default_factory=list)
    missed: bool = False  # the cup found no top face to grip
    started: tuple[float, float] = (0.0, 0.0)  # wall and CPU clocks, for statistics only


# --- the physics world -------------------------------------------------------------------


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

    def tcp_link_pose(self) -> np.ndarray:
        """The articulation's TCP link pose in the shelf frame (4x4)."""
        link = next(lk for lk in self.arm.get_links() if lk.name == "tcp")
        pose = link.entity_pose.to_transformation_matrix().astype(float)
        pose[2, 3] -= self.elevation
        return pose

    # --- stepping ------------------------------------------------------------------------

    def step(self, tool_position: np.ndarray | None = None,
             tool_quaternion: np.ndarray | None = None) -> None:
        if tool_position is not None:
            self.tool.set_kinematic_target(sapien.Pose(tool_position, tool_quaternion))
        self.scene.step()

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


# --- the true state from the physics ------------------------------------------------------


def tilt(pose: np.ndarray) -> float:
    """Angle (rad) between a body's up axis and the world's +z."""
    return math.acos(float(np.clip(pose[2, 2], -1.0, 1.0)))


def _settled_object(obj: ShelfObject, pose: np.ndarray,
                    bounds: tuple[np.ndarray, np.ndarray]) -> ShelfObject:
    """``obj`` where the physics put it: upright and axis-aligned, or (tilted, or a cuboid
    turned off the shelf's axes) its bounding box, which holds all of it."""
    quarters = 0
    if obj.shape == "cuboid":
        yaw = math.atan2(pose[1, 0], pose[0, 0])
        quarters = round(yaw / (math.pi / 2))
        turned = abs(yaw - quarters * math.pi / 2) >= UPRIGHT_TILT
    if tilt(pose) >= UPRIGHT_TILT or (obj.shape == "cuboid" and turned):
        lo, hi = bounds
        size = tuple(float(v) for v in hi - lo)
        centre = (lo + hi) / 2
        return replace(obj, shape="cuboid", size=size,
                       position=(float(centre[0]), float(centre[1]), float(lo[2])))
    w, d, h = obj.size
    if quarters % 2:
        w, d = d, w
    x, y, z = pose[:3, 3]
    return replace(obj, size=(w, d, h), position=(float(x), float(y), float(z - h / 2)))


def reconstruct(previous: ShelfState, scene_objects: dict[str, ShelfObject],
                poses: dict[str, np.ndarray],
                bounds: dict[str, tuple[np.ndarray, np.ndarray]]) -> ShelfState:
    """A :class:`ShelfState` from the physics poses (module docstring): ``scene_objects`` are
    the objects as built (their true shapes), ``previous`` the last state reported."""
    settled = {}
    for oid, obj in scene_objects.items():
        now = _settled_object(obj, poses[oid], bounds[oid])
        before = previous.get(oid)
        same_shape = (now.shape, now.size) == (before.shape, before.size)
        if same_shape and np.linalg.norm(np.subtract(now.position, before.position)) < DEADBAND:
            now = before
        settled[oid] = now
    support, placed = _support_tree(settled)
    objects = tuple(placed[o.id] for o in previous.objects)
    return ShelfState(previous.shelf, objects, placed[previous.target.id], support)


def _support_tree(objects: dict[str, ShelfObject]) -> tuple[dict[str, str],
                                                            dict[str, ShelfObject]]:
    """What each object rests on, bottom up, and the objects with their bottoms snapped onto
    it: the floor when the bottom is within SUPPORT_GAP of it, else the object below whose
    top is nearest under the bottom among those whose footprints overlap."""
    support: dict[str, str] = {}
    placed: dict[str, ShelfObject] = {}
    for obj in sorted(objects.values(), key=lambda o: (o.bottom, o.id)):
        below = [p for p in placed.values()
                 if p.top <= obj.bottom + SUPPORT_GAP and footprints_overlap(p.prism, obj.prism,
                                                                            0.0)]
        if obj.bottom < -SUPPORT_GAP:
            # Fallen off the shelf (onto the ground or the stand): left where it lies, in the
            # floor's tree, so that the state breaks a rule rather than claim it on the shelf.
            support[obj.id], z = FLOOR, obj.bottom
        elif obj.bottom <= SUPPORT_GAP or not below:
            support[obj.id], z = FLOOR, 0.0
        else:
            base = max(below, key=lambda p: p.top)
            support[obj.id], z = base.id, base.top
        x, y, _ = obj.position
        placed[obj.id] = obj if obj.bottom == z else obj.moved_to((x, y, z))
    return support, placed


# --- outcomes -----------------------------------------------------------------------------


def classify(action: Action, before: ShelfState, prediction: MoveResult, after: ShelfState,
             tilts: dict[str, float], lost: list[tuple[str, str]],
             missed: bool = False, sim: SimConfig = DEFAULT.sim) -> Outcome:
    """The step's outcome: the settled state ``after`` against the first-order prediction.

    Worst first: "suction_lost" (the object fell off the cup), "toppled" (an object tilted more than
    ``sim.topple_angle``), "off_support" (the moved object rests on something else than intended),
    "knocked" (another object moved more than ``sim.knock_distance``, or the moved one ended more
    than ``sim.done_tolerance`` from the prediction), "stopped" (a push that the first-order model
    ends at a contact), else "done". When the cup found nothing to grip (``missed``) and nothing
    moved, the outcome is "refused" (as if not executed), so that the next ranked action is tried
    instead of the same one again. ``details`` lists every finding per object.
    """
    moved = action.object_id
    details: list[tuple[str, str]] = list(lost)
    error = _distance(after.get(moved), prediction.state.get(moved))
    details.append((moved, f"ended {error * 1000:.1f} mm from the first-order prediction"))
    toppled = [oid for oid, angle in tilts.items() if angle > math.radians(sim.topple_angle)]
    details += [(oid, f"toppled: tilted {math.degrees(tilts[oid]):.0f} deg") for oid in toppled]
    intended = prediction.state.support[moved]
    off_support = after.support[moved] != intended
    if off_support:
        details.append((moved, f"rests on {after.support[moved]}, not on {intended}"))
    knocked = []
    for obj in after.all_objects():
        shift = _distance(obj, before.get(obj.id))
        if obj.id != moved and obj.id not in toppled and shift > sim.knock_distance:
            knocked.append(obj.id)
            details.append((obj.id, f"knocked {shift * 100:.1f} cm"))
        if not _on_shelf(obj, after.shelf) and _on_shelf(before.get(obj.id), before.shelf):
            details.append((obj.id, "left the shelf"))
    if missed and after == before:
        # The vacuum never held anything and nothing was touched: as if not executed.
        return Outcome("refused", lost[0][1], details=tuple(details))
    status, reason = "done", ""
    if prediction.status == "stopped":
        status, reason = "stopped", prediction.reason
    if knocked or error > sim.done_tolerance:
        status = "knocked"
        reason = (f"{', '.join(knocked)} moved" if knocked
                  else f"{moved} ended {error * 100:.1f} cm from where it should")
    if off_support:
        status, reason = "off_support", f"{moved} rests on {after.support[moved]}"
    if toppled:
        status, reason = "toppled", f"{', '.join(toppled)} toppled"
    if lost:
        status, reason = "suction_lost", f"{moved} fell off the suction cup ({lost[0][1]})"
    return Outcome(status, reason, blocked_by=prediction.blocked_by, details=tuple(details))


def _on_shelf(obj: ShelfObject, shelf: ShelfConfig) -> bool:
    """Whether ``obj``'s footprint centre is over the shelf floor and it is not below it."""
    (x0, x1), (y0, y1) = shelf.x_range, shelf.y_range
    x, y, z = obj.position
    return x0 <= x <= x1 and y0 <= y <= y1 and z >= -SUPPORT_GAP


def _distance(a: ShelfObject, b: ShelfObject) -> float:
    return float(np.linalg.norm(np.subtract(a.position, b.position)))


# --- the robot ----------------------------------------------------------------------------


class SimRobot:
    """The SAPIEN shelf with the :class:`~staxbt.robots.base.Robot` interface.

    ``fail_plans`` injects faults: the next that many plans that the first-order model accepts
    fail with a synthetic kinematic failure in the "transit" segment (for testing recovery).
    """

    name = "sim"

    def __init__(self, config: Config, scene: Scene, *, renderer: Renderer | None = None,
                 fail_plans: int = 0) -> None:
        self.config = config
        self.camera = Camera.from_config(config.camera)
        # None: the configured one ([sim] renderer, which --renderer sets).
        self.renderer = _check_renderer(config.sim.renderer if renderer is None else renderer)
        self.fail_plans = fail_plans
        self.stations = stations(config)
        self.station = 0
        self.q = self.stations.home.copy()
        self._objects = {o.id: o for o in scene.state.all_objects()}
        self.world = ShelfWorld(config, scene.state, self.stations,
                                render=self.renderer == "sapien")
        self._sapien_camera = (SapienCamera(self.world, config, self.camera, self._objects)
                               if self.renderer == "sapien" else None)
        self._place_arm(self.station, self.q)
        self.world.settle(config.sim.settle_time)
        self.state: ShelfState = scene.state
        self.state = self._read_state()
        self._toppled = self._tilted()
        self.history: list[tuple[Action, Outcome]] = []
        # Per executed action, from plan() to its outcome (statistics only, never decisions):
        self.action_wall_s: list[float] = []  # wall-clock seconds
        self.action_cpu_s: list[float] = []  # this process's CPU seconds
        self.sim_time = 0.0  # s of simulated time spent executing
        self._run: _Execution | None = None

    # --- the Robot interface -------------------------------------------------------------

    def observe(self) -> Observation:
        """An RGB-D frame: of the physics by SAPIEN's camera (renderer "sapien"), else of the
        true state by the project's ray caster."""
        if self._sapien_camera is not None:
            return self._sapien_camera.observe(self.state)
        return observe_state(self.state, self.camera)

    def plan(self, action: Action) -> Motion | Outcome:
        """Predict, then plan the arm's motion; a refusal or kinematic failure is an Outcome."""
        started = (time.perf_counter(), time.process_time())
        prediction = apply_action(self.state, action, self.config.actions)
        if not prediction.moved:
            return self._record(action, Outcome("refused", prediction.reason,
                                                blocked_by=prediction.blocked_by))
        if self.fail_plans > 0:
            self.fail_plans -= 1
            return self._record(action, Outcome("kinematic_failure", "kinematic failure in "
                                                "transit: injected fault", segment="transit"))
        executed = as_executed(action, self.state, prediction)
        obj = self.state.get(action.object_id)
        result = plan_action(executed, obj, self.config, self.station, self.q)
        if isinstance(result, KinematicFailure):
            return self._record(action, Outcome("kinematic_failure", result.describe(),
                                                segment=result.segment))
        track = self._track(result)
        run = _Execution(action, executed, self.state, prediction, result.station, result.plan,
                         track, started=started)
        return Motion(action, float(track.times[-1]), run)

    def start(self, motion: Motion) -> None:
        """Begin executing a motion returned by :meth:`plan` (nothing moves until step())."""
        if not isinstance(motion.plan, _Execution) or motion.plan.step:
            raise RuntimeError("start() needs a fresh motion from this robot's plan()")
        self._run = motion.plan

    def step(self) -> Outcome | None:
        """Advance the motion by ``SimConfig.step_chunk`` s; the outcome once it has ended and
        settled."""
        run = self._run
        if run is None:
            raise RuntimeError("step() without a started motion")
        chunk = max(1, round(self.config.sim.step_chunk / self.world.dt))
        self._advance(run, min(run.step + chunk, run.track.steps))
        if run.step < run.track.steps:
            return None
        self.world.release()
        self.world.settle(self.config.sim.settle_time)
        self.station, self.q = run.station, run.plan.final_q
        self.sim_time += run.track.times[-1] + self.config.sim.settle_time
        self._run = None
        before = self.state
        self.state = self._read_state()
        tilted = self._tilted()
        tilts = {oid: angle for oid, angle in tilted.items() if oid not in self._toppled}
        self._toppled = tilted
        outcome = classify(run.action, before, run.prediction, self.state, tilts, run.lost,
                           run.missed, self.config.sim)
        self.action_wall_s.append(time.perf_counter() - run.started[0])
        self.action_cpu_s.append(time.process_time() - run.started[1])
        return self._record(run.requested, outcome)

    def execute(self, action: Action) -> Outcome:
        """Plan, start and step ``action`` to its outcome."""
        return execute_now(self, action)

    def reset_arm(self) -> Outcome:
        """Move the arm home in joint space (after withdrawing from the shelf), in the sim."""
        arm = self.stations.arms[self.station]
        home = reset_plan(self.q, arm, self.config)
        track = self._track(StationPlan(self.station, home))
        for k in range(track.steps):
            self._physics_step(track, k)
        self.q = home.final_q
        self.sim_time += track.times[-1]
        return Outcome("done", f"arm home after {track.times[-1]:.1f} s")

    # --- ground truth (evaluation and the oracle only) -----------------------------------

    def true_state(self) -> ShelfState:
        """The state rebuilt from the physics after the last step (module docstring)."""
        return self.state

    def true_visibility(self) -> float:
        """Ground-truth visibility of the target (evaluation only)."""
        return target_visibility(self.state, self.camera)

    def holding(self) -> str | None:
        """The object attached to the suction cup now (None between actions)."""
        return self.world.held

    def tool_pose(self) -> np.ndarray:
        """The tool's TCP pose in the shelf frame (4x4), as the physics has it."""
        pose = self.world.tool.entity_pose.to_transformation_matrix().astype(float)
        pose[2, 3] -= self.world.elevation
        return pose

    # --- internals -----------------------------------------------------------------------

    def _record(self, action: Action, outcome: Outcome) -> Outcome:
        self.history.append((action, outcome))
        return outcome

    def _read_state(self) -> ShelfState:
        poses = self.world.poses()
        bounds = {oid: self.world.bounds(oid) for oid in poses}
        return reconstruct(self.state, self._objects, poses, bounds)

    def _tilted(self) -> dict[str, float]:
        """Objects tilted more than ``SimConfig.topple_angle`` now, and by how much (rad)."""
        angles = {oid: tilt(p) for oid, p in self.world.poses().items()}
        limit = math.radians(self.config.sim.topple_angle)
        return {oid: a for oid, a in angles.items() if a > limit}

    def _place_arm(self, station: int, q: np.ndarray) -> None:
        arm = self.stations.arms[station]
        self.world.place_arm(arm.base_pose, arm.placement.torso, q)

    def _track(self, planned: StationPlan) -> _Track:
        """Sample the base's drive to the plan's station (if it moves) and the plan."""
        period = self.config.motion.sample_period
        arms = self.stations
        joints = planned.plan.joints
        names = [planned.plan.segments[i].name for i in joints.segment]
        q, vacuum = joints.q, joints.vacuum
        base_x = np.full(len(q), arms.placements[planned.station].x)
        poses = [arms.arms[planned.station].fk(qk) for qk in q]
        drive = arms.drive_time(self.station, planned.station)
        if drive > 0:
            n = max(1, math.ceil(drive / period))
            x0, x1 = arms.placements[self.station].x, arms.placements[planned.station].x
            s = np.linspace(0.0, 1.0, n + 1)[:-1]
            xs = x0 + (x1 - x0) * (3 * s**2 - 2 * s**3)  # smooth start and stop
            start = arms.arms[self.station].fk(self.q)
            shifted = [start.copy() for _ in xs]
            for pose, x in zip(shifted, xs, strict=True):
                pose[0, 3] += x - x0
            q = np.concatenate((np.repeat(self.q[None], n, axis=0), q))
            vacuum = np.concatenate((np.zeros(n, dtype=bool), vacuum))
            base_x = np.concatenate((xs, base_x))
            poses = shifted + poses
            names = ["drive"] * n + names
        times = np.arange(len(q)) * period
        return _sample(times, q, base_x, vacuum, tuple(names), np.array(poses),
                       self.world.dt, self.world.elevation)

    def _advance(self, run: _Execution, end: int) -> None:
        for k in range(run.step, end):
            self._physics_step(run.track, k, run)
        run.step = end

    def _physics_step(self, track: _Track, k: int, run: _Execution | None = None) -> None:
        sample = int(track.sample[k])
        if k == 0 or sample != track.sample[k - 1]:
            self._on_sample(track, sample, run)
        self.world.step(track.positions[k], track.quaternions[k])
        if run is not None and self.world.held is not None:
            error = self.world.hold_error()
            if error > self.config.sim.suction_break:
                run.lost.append((self.world.held, f"pulled {error * 100:.1f} cm off the cup in "
                                 f"{track.segments[sample]}"))
                self.world.release()

    def _on_sample(self, track: _Track, sample: int, run: _Execution | None) -> None:
        """Joints and base to this sample; the vacuum switched where it changes."""
        station_x = track.base_x[sample]
        arm = self.stations.arms[self.station]
        base = arm.base_pose.copy()
        base[0, 3] = station_x
        self.world.place_arm(base, arm.placement.torso, track.q[sample])
        if run is None:
            return
        on = bool(track.vacuum[sample])
        was_on = sample > 0 and bool(track.vacuum[sample - 1])
        if on and not was_on and not run.lost:
            self._grip(run, track.segments[sample])
        elif was_on and not on:
            self.world.release()

    def _grip(self, run: _Execution, segment: str) -> None:
        oid = run.action.object_id
        tcp = self.tool_pose()[:3, 3]
        lo, hi = self.world.bounds(oid)
        over = lo[0] <= tcp[0] <= hi[0] and lo[1] <= tcp[1] <= hi[1]
        if over and abs(hi[2] - tcp[2]) <= GRIP_TOLERANCE:
            self.world.attach(oid)
        else:
            run.missed = True
            run.lost.append((oid, f"the cup found no top face to grip in {segment}"))


def _sample(times: np.ndarray, q: np.ndarray, base_x: np.ndarray, vacuum: np.ndarray,
            names: tuple[str, ...], poses: np.ndarray, dt: float, elevation: float) -> _Track:
    """Tool poses at every physics step, linear (positions) and normalised-linear
    (orientations) between the trajectory's samples."""
    steps = max(1, math.ceil(times[-1] / dt - 1e-9))
    t = np.minimum(np.arange(1, steps + 1) * dt, times[-1])
    index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    nxt = np.minimum(index + 1, len(times) - 1)
    span = np.where(nxt > index, times[nxt] - times[index], 1.0)
    w = ((t - times[index]) / span)[:, None]
    positions = poses[:, :3, 3] + (0.0, 0.0, elevation)
    xyzw = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
    wxyz = np.concatenate((xyzw[:, 3:], xyzw[:, :3]), axis=1)
    # Keep neighbouring quaternions in one hemisphere so that blending them never flips.
    signs = np.sign(np.sum(wxyz[1:] * wxyz[:-1], axis=1))
    signs[signs == 0] = 1.0
    wxyz[1:] *= np.cumprod(signs)[:, None]
    p = (1 - w) * positions[index] + w * positions[nxt]
    quat = (1 - w) * wxyz[index] + w * wxyz[nxt]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return _Track(times, q, base_x, vacuum, names, p.astype(np.float32),
                  quat.astype(np.float32), index)


def _check_renderer(renderer: str) -> str:
    """The project's ray caster always works; SAPIEN's camera needs a Vulkan device."""
    if renderer == "project":
        return renderer
    if renderer != "sapien":
        raise SimError(f"unknown renderer {renderer!r}: choose 'project' or 'sapien'")
    problem = vulkan_problem()
    if problem is not None:
        raise SimError(f"renderer 'sapien' needs a Vulkan device: {problem}; use "
                       "renderer='project' (the project's ray caster)")
    return renderer

