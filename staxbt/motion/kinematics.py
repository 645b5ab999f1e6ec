"""The Fetch arm's kinematics: forward and inverse kinematics of the bluction tool.

:class:`FetchArm` loads ``assets/fetch/fetch_arm.urdf`` into a SAPIEN scene (PhysX on the CPU)
and uses SAPIEN's Pinocchio model of it for forward kinematics and body Jacobians. The inverse
kinematics is staxbt's own: damped least squares on the tool centre point's 6-D pose error,
with the joints kept inside their limits (SAPIEN's built-in CLIK ignores them), warm-started
from a seed, and checked by forward kinematics before it is returned.

The torso is not an IK joint: its height is part of the :class:`BasePlacement`, one of
``SimConfig.base_torsos`` chosen per action with the base's station (Fetch's torso moves at
0.1 m/s, :func:`torso_move`, and its planning group usually leaves it out), so the arm has
exactly seven joints and one redundant degree of freedom, and during a motion the base and
torso are fixed obstacles that are checked against the shelf once.

Frames and units: every pose is a 4x4 homogeneous matrix in the **shelf frame** (metres);
joint vectors are the seven arm joints in :data:`ARM_JOINTS` order (radians).
"""

from __future__ import annotations

import functools
import math
import tomllib
import warnings
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np

from staxbt.config import DEFAULT, Config, SimConfig
from staxbt.motion.collision import (
    LinkGeometry,
    PrimitiveBuilder,
    ShelfBox,
    ShelfCollider,
    shelf_boxes,
)
from staxbt.motion.hand import HAND_LINKS, Hand
from staxbt.motion.timing import Timing, time_joint_move
from staxbt.motion.tool import WORKING_ROTATION, working_pose

with warnings.catch_warnings():
    # Rendering is never used here; SAPIEN warns at import when it finds no Vulkan driver.
    warnings.filterwarnings("ignore", message="Failed to find system libvulkan")
    import sapien

ASSETS = Path(__file__).resolve().parents[2] / "assets" / "fetch"
URDF_PATH = ASSETS / "fetch_arm.urdf"
LIMITS_PATH = ASSETS / "joint_limits.toml"

TORSO_JOINT = "torso_lift_joint"
ARM_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "upperarm_roll_joint",
              "elbow_flex_joint", "forearm_roll_joint", "wrist_flex_joint", "wrist_roll_joint")
TCP_LINK = "tcp"
BODY_LINKS = ("base_link", "torso_lift_link")  # fixed during a trial
ARM_LINKS = ("shoulder_pan_link", "shoulder_lift_link", "upperarm_roll_link", "elbow_flex_link",
             "forearm_roll_link", "wrist_flex_link", "wrist_roll_link", "gripper_link",
             "bluction_link")
# The links checked against the believed objects: all but the tool, whose contacts with them
# are the first-order model's (the carried object's sweep, the tool's corridor) and the
# physics' to judge — it is meant to touch the object it moves.
OBJECT_LINKS = ARM_LINKS[:-1]

# Home: the arm folded in front of the robot, the tool level and pointing at the shelf with the
# TCP at ``[motion] home_tcp`` (0.15 m in front of the opening and low, where the arm still has
# room), so that every path's entry pose is a short move away (see assets/fetch/README.md).
# HOME_Q is that configuration for the default placement, and the seed that finds it for
# another one.
HOME_Q = np.array([1.365, 1.022, 0.224, 2.025, -1.49, 1.977, -1.661])

# Reflects a configuration through the arm's vertical mid-plane (pan and the rolls change sign).
_MIRROR = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])

_IK_CONVERGED_POSITION = 1e-5  # m: the solver stops here, well inside the tolerance
_IK_CONVERGED_ANGLE = 1e-4  # rad
_IK_DAMPING = 1e-2
_IK_STALL_ITERATIONS = 5  # iterations without a 1 % fall in the error before giving up
_IK_ANGLE_WEIGHT = 0.1  # m per rad, to add angle errors to position errors
_DAMPING_MATRIX = _IK_DAMPING**2 * np.eye(6)
_IK_MAX_STEP = 0.25  # rad per iteration: keeps far-from-solution steps from overshooting


@dataclass(frozen=True)
class BasePlacement:
    """Where the Fetch stands: base centre (x, y) on the ground in the shelf frame, heading
    ``yaw`` about +z (rad; -pi/2 faces the opening, base +x = shelf -y), torso height (m)."""

    x: float = 0.0
    y: float = 0.90
    yaw: float = -math.pi / 2
    torso: float = 0.386

    @classmethod
    def stations(cls, sim: SimConfig) -> tuple[BasePlacement, ...]:
        """Every station facing the opening: each of ``sim.base_stations`` at each of
        ``sim.base_torsos``, the base's x the slower loop (the first is where it starts)."""
        return tuple(cls(x=x, y=sim.base_y, torso=h)
                     for x in sim.base_stations for h in sim.base_torsos)

    @classmethod
    def station(cls, sim: SimConfig, index: int = 0) -> BasePlacement:
        """Station ``index`` of :meth:`stations`."""
        return cls.stations(sim)[index]

    def base_pose(self, elevation: float) -> np.ndarray:
        """base_link in the shelf frame; the ground is ``elevation`` below the shelf floor."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        pose = np.eye(4)
        pose[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        pose[:3, 3] = (self.x, self.y, -elevation)
        return pose


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits of the seven arm joints, in :data:`ARM_JOINTS` order (rad, rad/s...)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


class FetchArm:
    """The Fetch arm with the bluction tool, placed in front of the shelf.

    The articulation is added to ``scene`` (a new CPU PhysX scene if None) with its root at
    the base pose in the shelf frame; the kinematics below never depend on that root pose, so
    a world with another frame may move it.
    """

    def __init__(self, config: Config = DEFAULT, placement: BasePlacement | None = None,
                 *, scene: sapien.Scene | None = None, urdf_path: Path = URDF_PATH,
                 limits_path: Path = LIMITS_PATH) -> None:
        self.config = config
        m = config.motion
        # Read once: the IK's inner loop checks them at every solve.
        self._ik_tolerance = (m.ik_position_tolerance, m.ik_angle_tolerance)
        self._ik_iterations = m.ik_max_iterations
        if placement is None:
            placement = BasePlacement.station(config.sim)
        self.placement = placement
        self.scene = scene if scene is not None else sapien.Scene([sapien.physx.PhysxCpuSystem()])
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        self.articulation = loader.load(str(urdf_path))
        self.base_pose = placement.base_pose(config.sim.shelf_elevation)
        self.articulation.set_root_pose(sapien.Pose(self.base_pose.astype(np.float32)))
        self._base_inv = np.linalg.inv(self.base_pose)
        self._model = self.articulation.create_pinocchio_model()

        joints = self.articulation.get_active_joints()
        names = [j.name for j in joints]
        if names[0] != TORSO_JOINT or tuple(names[1:]) != ARM_JOINTS:
            raise ValueError(f"{urdf_path}: unexpected joints {names}")
        links = [link.name for link in self.articulation.get_links()]
        self._link_index = {name: i for i, name in enumerate(links)}
        self._tcp = self._link_index[TCP_LINK]
        self.limits = _joint_limits(joints, urdf_path, limits_path)
        self._arm_links = [self._link_index[n] for n in ARM_LINKS]
        boxes = shelf_boxes(config.shelf, config.sim.shelf_elevation)
        margin = config.motion.collision_margin
        self.collider = ShelfCollider([self._geometry(n) for n in ARM_LINKS], boxes, margin)
        self._body_collider = ShelfCollider([self._geometry(n) for n in BODY_LINKS], boxes,
                                            margin)
        self._object_links = [self._geometry(n) for n in OBJECT_LINKS]
        self.home = self._find_home()
        self.hand = self._hand()

    def _find_home(self) -> np.ndarray:
        """The home configuration for this placement (HOME_Q if IK cannot place the TCP at
        ``[motion] home_tcp``)."""
        self.home = HOME_Q.copy()
        q = self.ik(working_pose(self.config.motion.home_tcp), HOME_Q)
        if q is None or self.shelf_contact(q) is not None:
            return HOME_Q.copy()
        return q

    # --- joints -------------------------------------------------------------------------

    @property
    def joint_names(self) -> tuple[str, ...]:
        return ARM_JOINTS

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether joint positions ``q`` (..., 7) lie inside the position limits."""
        q = np.asarray(q)
        return bool(np.all(q >= self.limits.lower - tol) and np.all(q <= self.limits.upper + tol))

    def seeds(self, first: np.ndarray | None = None) -> list[np.ndarray]:
        """IK seeds for a pose far from any known state: ``first`` (if given), home, home
        mirrored left-right, then ``[motion] ik_seeds`` fixed configurations spread over the
        joint ranges (the same every call, so plans are reproducible). The arm's solutions in
        front of the shelf fall into several branches; these seeds reach into each."""
        rng = np.random.default_rng(0)
        lo, hi = self.limits.lower, self.limits.upper
        middle, half = (lo + hi) / 2, (hi - lo) / 2
        seeds = [] if first is None else [np.asarray(first, dtype=float)]
        seeds += [self.home, self.home * _MIRROR]
        seeds += [middle + 0.8 * half * rng.uniform(-1, 1, len(lo))
                  for _ in range(self.config.motion.ik_seeds)]
        return seeds

    def _full(self, q: np.ndarray) -> np.ndarray:
        return np.concatenate(([self.placement.torso], q))

    # --- forward kinematics --------------------------------------------------------------

    def fk(self, q: np.ndarray) -> np.ndarray:
        """TCP pose in the shelf frame for arm joints ``q`` (rad)."""
        self._model.compute_forward_kinematics(self._full(np.asarray(q, dtype=float)))
        return self.base_pose @ self._link_matrix(self._tcp)

    def link_poses(self, q: np.ndarray, *, torso: float | None = None,
                   base_pose: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Every link's pose in the shelf frame, by link name; ``torso`` (m) and ``base_pose``
        (base_link in the shelf frame) stand for the placement's where a real robot's differ."""
        full = np.concatenate(([self.placement.torso if torso is None else torso],
                               np.asarray(q, dtype=float)))
        self._model.compute_forward_kinematics(full)
        base = self.base_pose if base_pose is None else np.asarray(base_pose, dtype=float)
        return {name: base @ self._link_matrix(i) for name, i in self._link_index.items()}

    def poses_of(self, q: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
        """The poses (len(names), 4, 4) of the named links in the shelf frame at ``q``."""
        self._model.compute_forward_kinematics(self._full(np.asarray(q, dtype=float)))
        return self.base_pose @ np.array([self._link_matrix(self._link_index[n])
                                          for n in names])

    def shelf_contact(self, q: np.ndarray) -> tuple[str, str] | None:
        """(arm link, shelf part) of a contact between the moving arm and the shelf, or None."""
        hit = self.contact(q)
        return None if hit is None else (hit[0], hit[1])

    def object_collider(self, boxes: list[ShelfBox]) -> ShelfCollider:
        """A collider of the arm's links (the tool excepted, :data:`OBJECT_LINKS`) against
        ``boxes``: the objects as the robot believes them."""
        return ShelfCollider(self._object_links, boxes, self.config.motion.collision_margin)

    def tool_collider(self, boxes: list[ShelfBox]) -> ShelfCollider:
        """A collider of the tool alone against ``boxes``: for moves in which the tool is not
        meant to touch anything (the joint-space transit)."""
        return ShelfCollider([self._geometry(ARM_LINKS[-1])], boxes,
                             self.config.motion.collision_margin)

    def contact(self, q: np.ndarray, objects: ShelfCollider | None = None,
                tool: ShelfCollider | None = None) -> tuple[str, str, bool] | None:
        """(link, part, is the shelf) of the arm's first contact at ``q`` with the shelf or,
        for the links of :data:`OBJECT_LINKS`, with ``objects`` (:meth:`object_collider`), or
        for the tool with ``tool`` (:meth:`tool_collider`); None when it touches none. One
        forward kinematics for all."""
        self._model.compute_forward_kinematics(self._full(np.asarray(q, dtype=float)))
        poses = self.base_pose @ np.array([self._link_matrix(i) for i in self._arm_links])
        hit = self.collider.first_hit(poses)
        if hit is not None:
            return hit[0], hit[1], True
        for collider, links in ((objects, poses[:len(OBJECT_LINKS)]), (tool, poses[-1:])):
            hit = None if collider is None else collider.first_hit(links)
            if hit is not None:
                return hit[0], hit[1], False
        return None

    def body_contact(self) -> tuple[str, str] | None:
        """(base or torso link, shelf part) if the fixed robot body touches the shelf."""
        self._model.compute_forward_kinematics(self._full(self.home))
        poses = np.array([self._link_matrix(self._link_index[n]) for n in BODY_LINKS])
        return self._body_collider.first_hit(self.base_pose @ poses)

    def _link_matrix(self, index: int) -> np.ndarray:
        """Pose of a link in the base frame, after compute_forward_kinematics."""
        return self._model.get_link_pose(index).to_transformation_matrix().astype(float)

    def _hand(self) -> Hand:
        """The hand (:mod:`staxbt.motion.hand`) from the links' poses relative to the TCP."""
        poses = self.link_poses(self.home)
        tcp_inv = np.linalg.inv(poses[TCP_LINK])
        return Hand.from_links([self._geometry(n) for n in HAND_LINKS],
                               [tcp_inv @ poses[n] for n in HAND_LINKS], WORKING_ROTATION)

    # --- inverse kinematics --------------------------------------------------------------

    def ik(self, pose: np.ndarray, seed_q: np.ndarray,
           max_iterations: int | None = None) -> np.ndarray | None:
        """Arm joints that put the TCP at ``pose`` (shelf frame), found from ``seed_q``
        within ``max_iterations`` steps (None: ``[motion] ik_max_iterations``).

        Returns None when no solution within the joint limits is found within
        ``[motion] ik_position_tolerance`` and ``ik_angle_tolerance`` of the pose.
        """
        if max_iterations is None:
            max_iterations = self._ik_iterations
        target = self._base_inv @ np.asarray(pose, dtype=float)
        lo, hi = self.limits.lower, self.limits.upper
        q = np.clip(np.asarray(seed_q, dtype=float), lo, hi)
        best, stalled = math.inf, 0
        error = None  # the error at q, when the loop ended on it
        for _ in range(max_iterations):
            error = self._pose_error(q, target)
            position_error, angle_error = _length(error[:3]), _length(error[3:])
            if position_error < _IK_CONVERGED_POSITION and angle_error < _IK_CONVERGED_ANGLE:
                break
            # Stop when the error no longer falls (a limit or a singularity holds it up).
            size = position_error + _IK_ANGLE_WEIGHT * angle_error
            stalled = stalled + 1 if size > 0.99 * best else 0
            best = min(best, size)
            if stalled >= _IK_STALL_ITERATIONS:
                break
            jacobian = self._model.compute_single_link_local_jacobian(self._full(q), self._tcp)
            q = _bounded_step(q, jacobian[:, 1:], error, lo, hi)
            error = None
        return q if self._verified(q, target, error) else None

    def _pose_error(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Body-frame 6-D error [position; rotation vector] from the TCP to ``target``."""
        self._model.compute_forward_kinematics(self._full(q))
        current = self._link_matrix(self._tcp)
        rot = current[:3, :3]
        position = rot.T @ (target[:3, 3] - current[:3, 3])
        return np.concatenate((position, rotation_vector(rot.T @ target[:3, :3])))

    def _verified(self, q: np.ndarray, target: np.ndarray,
                  error: np.ndarray | None = None) -> bool:
        """Within the limits and the tolerances (``error``: the pose error at q, if known)."""
        if not self.within_limits(q):
            return False
        if error is None:
            error = self._pose_error(q, target)
        position, angle = self._ik_tolerance
        return bool(_length(error[:3]) < position and _length(error[3:]) < angle)

    # --- collision geometry ---------------------------------------------------------------

    def _geometry(self, link_name: str) -> LinkGeometry:
        link = self.articulation.get_links()[self._link_index[link_name]]
        builder = PrimitiveBuilder(link_name)
        for shape in link.get_collision_shapes():
            local = shape.local_pose.to_transformation_matrix().astype(float)
            if isinstance(shape, sapien.physx.PhysxCollisionShapeSphere):
                builder.sphere(local, shape.radius)
            elif isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
                builder.box(local, shape.half_size)
            elif isinstance(shape, sapien.physx.PhysxCollisionShapeCylinder):
                builder.cylinder(local, shape.radius, shape.half_length, axis=0)  # PhysX: along x
            else:
                raise ValueError(f"{link_name}: unsupported collision shape {type(shape).__name__}")
        return builder.build()


def _bounded_step(q: np.ndarray, jacobian: np.ndarray, error: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray) -> np.ndarray:
    """One damped-least-squares step towards ``error``; a joint that would leave its range stops
    at the limit and the others take up what it leaves undone (up to three rounds)."""
    free = np.ones(len(q), dtype=bool)
    step = np.zeros(len(q))
    remaining = error
    for _ in range(3):
        j = jacobian[:, free]
        dq_free = j.T @ np.linalg.solve(j @ j.T + _DAMPING_MATRIX, remaining)
        largest = np.max(np.abs(dq_free), initial=0.0)
        if largest > _IK_MAX_STEP:
            dq_free *= _IK_MAX_STEP / largest
        trial = step.copy()
        trial[free] = dq_free
        new = q + trial
        over = free & ((new < lo) | (new > hi))
        if not over.any():
            return new
        # Pin the offending joints at their limits and re-solve for what they leave undone.
        step[over] = np.clip(new[over], lo[over], hi[over]) - q[over]
        free &= ~over
        remaining = error - jacobian[:, ~free] @ step[~free]
        if not free.any():
            break
    return np.clip(q + step, lo, hi)


def _length(v: np.ndarray) -> float:
    """Euclidean length of a short vector: ``np.linalg.norm``'s own arithmetic (a dot product
    and a square root, to the bit) without its checks, which the IK loop pays thousands of
    times per plan."""
    return math.sqrt(v.dot(v))


def rotation_vector(rot: np.ndarray) -> np.ndarray:
    """Axis times angle (rad) of a rotation matrix (the SO(3) logarithm)."""
    cos = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(cos)
    skew = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]]) / 2
    if angle < 1e-6:
        return skew
    if math.pi - angle > 1e-4:
        return skew * (angle / math.sin(angle))
    # Near a half turn the skew part vanishes: take the axis from the symmetric part.
    axis = np.sqrt(np.maximum((np.diag(rot) + 1.0) / 2.0, 0.0))
    k = int(np.argmax(axis))
    axis = (rot[:, k] + np.eye(3)[:, k]) / (2 * axis[k])
    return angle * axis / _length(axis)


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two rotation matrices."""
    return _length(rotation_vector(a.T @ b))


@dataclass(frozen=True)
class TorsoLimits:
    """The torso lift's range (m) and planning limits (m/s, m/s², m/s³)."""

    lower: float
    upper: float
    velocity: float
    acceleration: float
    jerk: float


@functools.cache
def torso_limits(urdf_path: Path = URDF_PATH, limits_path: Path = LIMITS_PATH) -> TorsoLimits:
    """The torso's range and hardware velocity from the URDF, its planning limits from the
    TOML (the smaller velocity of the two)."""
    joint = next(j for j in ElementTree.parse(urdf_path).getroot().iter("joint")
                 if j.get("name") == TORSO_JOINT)
    limit = joint.find("limit")
    table = tomllib.loads(limits_path.read_text())[TORSO_JOINT]
    return TorsoLimits(float(limit.get("lower")), float(limit.get("upper")),
                       min(float(limit.get("velocity")), table["max_velocity"]),
                       table["max_acceleration"], table["max_jerk"])


def torso_move(start: float, end: float, sample_period: float) -> Timing:
    """The torso's rest-to-rest move from ``start`` (where it is: a measured height may lie a
    hair outside the range) to ``end`` (m, inside the range), ruckig-timed at its limits;
    (T, 1) samples."""
    lim = torso_limits()
    if not lim.lower - 1e-9 <= end <= lim.upper + 1e-9:
        raise ValueError(f"torso height {end} m outside {lim.lower}..{lim.upper} m")
    return time_joint_move(np.array([start]), np.array([end]), np.array([lim.velocity]),
                           np.array([lim.acceleration]), np.array([lim.jerk]), sample_period)


def _joint_limits(joints: list, urdf_path: Path, limits_path: Path) -> JointLimits:
    """Position limits and hardware velocities from the URDF, planning limits from the TOML."""
    table = tomllib.loads(limits_path.read_text())
    # SAPIEN does not keep the URDF's velocity limits, so they are read from the file itself.
    urdf = ElementTree.parse(urdf_path).getroot()
    hardware = {j.get("name"): float(j.find("limit").get("velocity"))
                for j in urdf.iter("joint") if j.find("limit") is not None}
    arm = [j for j in joints if j.name in ARM_JOINTS]
    lower = np.array([j.get_limits()[0][0] for j in arm], dtype=float)
    upper = np.array([j.get_limits()[0][1] for j in arm], dtype=float)
    velocity = np.array([min(hardware[j.name], table[j.name]["max_velocity"]) for j in arm])
    acceleration = np.array([table[j.name]["max_acceleration"] for j in arm], dtype=float)
    jerk = np.array([table[j.name]["max_jerk"] for j in arm], dtype=float)
    return JointLimits(lower, upper, velocity, acceleration, jerk)
