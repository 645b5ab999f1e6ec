"""Every parameter of staxbt, in one place.

The defaults are those of DESIGN.md §2 (shelf, camera, target, object sizes, V, H, B, aspect
ratios) plus the choices the project made where the design is silent (each documented beside
its field). A :class:`Config` is immutable; derive a changed one with :func:`dataclasses.replace`
or :meth:`Config.with_overrides`. It loads from and saves to TOML, one table per section::

    [camera]
    fx = 277.0

Units: metres, seconds, radians, pixels; colours are 0-255 RGB.

Frames: the shelf frame has its origin at the centre of the shelf floor, +y out of the opening,
+z up. The simulated camera is a level pinhole looking along -y, so an image column is a
vertical plane and image right is shelf -x (OpenCV convention: x right, y down, z forward).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w


class ConfigError(ValueError):
    """A configuration value is invalid; the message names the file and field."""


Range = tuple[float, float]
# What may draw sim's frames: the project's ray caster, or SAPIEN's camera (needs Vulkan).
RENDERERS = ("project", "sapien")
# Depth-camera models a simulated robot applies to its frames (staxbt.render.sensor).
SENSOR_MODELS = ("ideal", "carmine", "l515")
# Who segments a frame into objects (staxbt.perception.segmentation).
SEGMENTATIONS = ("simulator", "rgbd")
# What gives the occupancy distribution P_t: the exact geometry or the trained LAX-RAY network
# (staxbt.perception.laxray).
OCCUPANCIES = ("exact", "learned")
TORSO_RANGE = (0.0, 0.38615)  # m: torso_lift_joint's limits in assets/fetch/fetch_arm.urdf
# Named poses of the sensing camera ([sensor] fields). "head": the Fetch's head camera about
# 1.1 m above the ground with the shelf floor at SimConfig.shelf_elevation (0.55 m), 0.9 m in
# front of the opening, tilted 17 degrees down so the whole opening and the back of the floor
# are in view (rows about 52-191 of 240).
CAMERA_POSES: dict[str, dict[str, Any]] = {
    "level": {},
    "head": {"position": (0.0, 1.15, 0.55), "tilt": 17.0},
}


@dataclass(frozen=True)
class Limits:
    """Bounds on inputs that would otherwise cost unbounded memory or time (not tunable in
    TOML: a config cannot lift them). Each says why."""

    scene_file_bytes: int = 64 * 2**20  # 10 000 scenes of 20 objects take about 30 MiB
    tree_file_bytes: int = 4 * 2**20  # the project's trees are under 4 KiB
    tree_nodes: int = 20_000  # nodes in one tree file; each costs a py_trees behaviour
    tree_depth: int = 200  # nesting of XML elements; the loader recurses per level
    config_file_bytes: int = 2**20
    min_size: float = 1e-4  # m: the scene files' resolution (0.1 mm)
    length: float = 100.0  # m: no shelf, object or position is larger
    bins: int = 64  # [actions] bins: (2 + B) N + N^2 actions are generated per step
    poses: int = 200_000  # occupancy grid poses: (width / step_x) (depth / step_y)
    rollouts: int = 100_000  # MCTSSS m per decision (the paper's 500 takes ~0.2 s)
    mcts_depth: int = 10  # MCTSSS k: the tree grows as (actions)^k
    horizon: int = 10_000  # steps of one episode
    scenes: int = 100_000  # scenes one command generates (about 1 000 per second)
    pixels: int = 2048 * 2048  # camera width x height: every frame is ray cast and perceived
    trials: int = 100_000  # episodes per policy and object count in one benchmark
    workers: int = 64  # benchmark processes: each holds a full simulator


LIMITS = Limits()


@dataclass(frozen=True)
class ShelfConfig:
    """Shelf interior (metres)."""

    width: float = 0.80  # x in [-width/2, width/2]
    depth: float = 0.50  # y in [-depth/2, depth/2], back wall at -depth/2
    height: float = 0.50  # z in [0, height]
    ceiling_margin: float = 0.10  # every stack stays this far below the ceiling
    color: tuple[int, int, int] = (200, 190, 170)
    # Its construction, as the physics and the arm's collision check model it
    # (staxbt.motion.collision.shelf_boxes): walls, floor, ceiling and back this thick, and a
    # front frame this wide around the opening and this deep in front of it.
    wall_thickness: float = 0.02
    frame_width: float = 0.04
    frame_depth: float = 0.02

    @property
    def x_range(self) -> Range:
        return (-self.width / 2, self.width / 2)

    @property
    def y_range(self) -> Range:
        return (-self.depth / 2, self.depth / 2)

    @property
    def max_stack_top(self) -> float:
        return self.height - self.ceiling_margin


@dataclass(frozen=True)
class CameraConfig:
    """Level pinhole camera looking along shelf -y (pixels, metres)."""

    width: int = 320
    height: int = 240
    fx: float = 277.0
    fy: float = 277.0
    cx: float | None = None  # None: the image centre, width / 2
    cy: float | None = None  # None: the image centre, height / 2
    position: tuple[float, float, float] = (0.0, 1.10, 0.25)

    @property
    def principal_point(self) -> tuple[float, float]:
        cx = self.width / 2 if self.cx is None else self.cx
        cy = self.height / 2 if self.cy is None else self.cy
        return (cx, cy)


@dataclass(frozen=True)
class SensorConfig:
    """What the simulated depth camera gets wrong (staxbt.render.sensor; sources in README).

    ``model`` "ideal" returns the renderer's exact frames (the paper's tables); "carmine" is
    the Fetch head camera (structured light, 16UC1 millimetres, 0 = no return) and "l515" the
    paper's RealSense L515 (lidar). The numbers below belong to those two models.
    """

    model: str = "ideal"
    # carmine: sigma_z = a + b (z - z0)^2 m (Nguyen, Izadi & Lovell 2012)
    carmine_axial: tuple[float, float, float] = (0.0012, 0.0019, 0.4)
    carmine_lateral_px: float = 0.8  # sigma_L at normal incidence (Nguyen 2012), pixels
    carmine_baseline: float = 0.075  # m, projector to IR camera (shadows beside near edges)
    carmine_edge_dropout: float = 0.5  # chance a pixel on a depth edge returns nothing
    # l515: sigma_z = c z m, a per-frame bias within +-bias m, mixed pixels on edges
    l515_noise_per_m: float = 0.0025  # 2.5 mm at 1 m (L515 datasheet: depth noise)
    l515_bias: float = 0.005  # 5 mm at 1 m (datasheet: depth error)
    l515_lateral_px: float = 0.5
    l515_edge_dropout: float = 0.2
    l515_flying_pixels: float = 0.5  # chance an edge pixel mixes the two depths
    edge_step: float = 0.015  # m: a depth jump this large between neighbours is an edge
    quantum: float = 0.001  # m: both deliver 16UC1 millimetres
    rgb_noise: float = 3.0  # sigma of the per-pixel RGB noise (0-255)
    rgb_gain: tuple[float, float] = (0.85, 1.15)  # per-frame brightness (auto exposure)
    # Where the camera is and what it is (None: [camera]'s, the design's level view). A camera
    # elsewhere is rectified into that view (staxbt.perception.rectify). ``tilt`` pitches the
    # optical axis down (degrees); ``quaternion`` (x, y, z, w: tf's order) is the optical
    # frame's orientation in the shelf frame and replaces ``tilt``.
    position: tuple[float, float, float] | None = None
    tilt: float = 0.0
    quaternion: tuple[float, float, float, float] | None = None
    width: int | None = None
    height: int | None = None
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None


@dataclass(frozen=True)
class TargetConfig:
    """The hidden target: a green box resting on the floor."""

    width: float = 0.06
    depth: float = 0.06
    aspect_ratio: float = 1.0  # height : width (1:1 by default; 2 and 4 for the sensitivity study)
    color: tuple[int, int, int] = (30, 180, 60)
    # HSV window that the real-image visibility uses (OpenCV ranges: H 0-179, S and V 0-255).
    # OpenCV HSV window around the target's hue (66): wide enough for shading, RGB noise and
    # exposure, narrow enough that an occluder at the edge of [objects] forbidden_hue stays out.
    hsv_low: tuple[int, int, int] = (56, 80, 50)
    hsv_high: tuple[int, int, int] = (76, 255, 255)
    smallest_patch: int = 4  # px: smaller target-coloured specks are noise

    @property
    def height(self) -> float:
        return self.width * self.aspect_ratio


@dataclass(frozen=True)
class ObjectConfig:
    """Occluding objects and how the scene generator draws them."""

    cuboid_width: Range = (0.05, 0.16)
    cuboid_depth: Range = (0.05, 0.16)
    cuboid_height: Range = (0.06, 0.22)
    cylinder_radius: Range = (0.03, 0.07)
    cylinder_height: Range = (0.06, 0.22)
    cylinder_share: float = 0.35  # fraction of generated objects that are cylinders
    stacked_share: float = 0.35  # fraction of generated objects placed on another object
    max_stack_levels: int = 3  # objects in one stack, floor object included
    min_gap: float = 0.004  # generator: free space kept between footprints on the floor
    # Hue band (degrees) that occluder colours avoid, so the target stays the only green thing.
    forbidden_hue: Range = (70.0, 170.0)
    density: float = 400.0  # kg/m^3, for the physics simulation


@dataclass(frozen=True)
class PerceptionConfig:
    """Tolerances of the object estimates (metres; tuned to the simulator's exact depth)."""

    plane_tolerance: float = 1.5e-3  # points this close to a plane lie on it
    level_tolerance: float = 2e-4  # the points of a top face share their height this closely
    exact_fit: float = 2e-5  # a shape fit this good is exact
    floor_tolerance: float = 5e-3  # a bottom this low rests on the floor
    support_tolerance: float = 1.2e-2  # a bottom this close to an object's top rests on it
    occlusion_margin: float = 1e-3  # a neighbour this much nearer occludes
    size_margin: float = 1e-3  # grown onto a fitted cylinder's radius for the outer bound
    min_valid_depth: float = 0.3  # a frame with fewer pixels returning depth is not usable
    # A push done as asked at least this long whose object's seen edges then moved less than
    # half as far did nothing (it met something): it counts as blocked (Belief.blocked).
    # Shorter ones are within what an estimate's edge moves by between two frames.
    judged_push: float = 0.015
    # On a sensor model's frames (restored depth): how far a restored surface may lie from the
    # truth (twice the 95th percentile of the front-depth error under carmine), grown onto the
    # outer bounds, and the extra depth a neighbour must be nearer by to hide an edge.
    restored_slack: float = 1e-3
    restored_occlusion: float = 2e-3
    # The occupancy history on a sensor model's frames: "robust" (a column stays ruled out once
    # two frames rule it out) or "paper" (min(P_t, P'_(t-1)), as on exact frames).
    history: str = "robust"
    # Who segments the frame: "simulator" (its instance labels; simulation only) or "rgbd"
    # (staxbt.perception.segmentation, from depth and colour: what a real camera allows).
    segmentation: str = "simulator"
    # The occupancy distribution P_t: "exact" (the geometry, staxbt.perception.occupancy) or
    # "learned" (LAX-RAY, staxbt.perception.laxray; needs torch), from ``learned_model``
    # ("": the shipped assets/laxray.pt).
    occupancy: str = "exact"
    learned_model: str = ""


@dataclass(frozen=True)
class OccupancyConfig:
    """Geometric occupancy distribution (DESIGN.md §4)."""

    aspect_ratios: tuple[float, ...] = (1.0, 2.0, 4.0)
    pose_step_x: float = 0.005  # grid of candidate target poses on the floor
    pose_step_y: float = 0.01


@dataclass(frozen=True)
class EpisodeConfig:
    """Success and horizon."""

    visibility_threshold: float = 0.80  # V
    horizon_per_object: int = 2  # H = 2N in simulation
    hardware_horizon: int = 20  # H on the real robot


@dataclass(frozen=True)
class ActionConfig:
    """Action generation (paper §4.3) and the first-order model of a move."""

    bins: int = 8  # B
    push_min_distance: float = 0.01  # shorter pushes are not proposed
    # The bluction tool enters above the object's top face; it needs this much headroom.
    tool_clearance: float = 0.03
    tool_width: float = 0.05  # width (x) of the tool's corridor from the opening to the grasp
    lift_clearance: float = 0.01  # gap kept under a carried object above what it passes over
    pull_out_margin: float = 0.02  # a pulled-out object clears the opening by this much
    contact_tolerance: float = 1e-6  # overlaps thinner than this are touching, not colliding
    push_max_height: float = 0.04  # the blade pushes at min(h/2, this) above the bottom
    # Not proposed when true: a move that would put the shelf back as it was after an earlier
    # step, or leave it as it is (by the moves done since, every object's net displacement
    # within revisit_tolerance m). Seen again, that arrangement adds nothing to the history
    # P'_t; a greedy score that counts columns another object hides too can swing one object
    # back and forth forever. Off by default: the paper's tables were computed without it.
    prune_revisits: bool = False
    revisit_tolerance: float = 0.02

    def push_height(self, object_height: float) -> float:
        """Height (m) above an object's bottom at which the blade pushes it."""
        return min(object_height / 2, self.push_max_height)

    def pull_out_y(self, shelf: ShelfConfig) -> float:
        """y (m) that a pulled-out object's back clears: the opening plus the margin."""
        return shelf.depth / 2 + self.pull_out_margin


@dataclass(frozen=True)
class PolicyConfig:
    """Policy parameters (MCTSSS and the oracle; DARSS has none of its own)."""

    mcts_depth: int = 2  # k_max
    mcts_rollouts: int = 500  # M
    mcts_gamma: float = 0.9
    mcts_root_sampling: str = "stratified"  # "stratified" or "uniform"
    mcts_child_sampling: str = "uniform"  # "uniform" or "support"
    oracle_max_depth: int = 12  # longest plan the oracle looks for
    oracle_max_expansions: int = 400  # states expanded before the oracle gives up


@dataclass(frozen=True)
class MotionConfig:
    """Bluction tool motion limits and the Fetch arm (issue 7)."""

    tool_max_velocity: float = 0.15  # m/s, Cartesian
    tool_max_acceleration: float = 0.5  # m/s^2
    tool_max_jerk: float = 4.0  # m/s^3
    sample_period: float = 0.02  # s, trajectory sampling
    approach_distance: float = 0.10  # m, standoff in front of the first contact
    collision_margin: float = 0.003  # m: links closer than this to the shelf count as touching
    # The arm's inverse kinematics (staxbt.motion.kinematics): home puts the TCP here (shelf
    # frame, m: in front of the opening and low, where the arm still has room); fixed seeds
    # spread over the joint ranges for poses far from any known state; a solution farther
    # than the tolerances from its pose (m, rad) is refused.
    home_tcp: tuple[float, float, float] = (0.0, 0.40, 0.10)
    ik_seeds: int = 16
    ik_position_tolerance: float = 1e-3
    ik_angle_tolerance: float = math.radians(0.5)
    ik_max_iterations: int = 200
    # The tool's path (staxbt.motion.path), in metres.
    push_gap: float = 0.005  # the blade is inserted this far from the face it will push
    push_backoff: float = 0.005  # after the push, the blade moves this far off the face
    back_wall_clearance: float = 0.005  # the tool's tip stays this far from the back wall
    back_face_margin: float = 0.005  # a pushing blade's tip reaches at most this far behind
    # The cup travels this far above a top face before it touches it and after it leaves it:
    # the tool (5.5 cm from the cup's face to the top of the shaft) then stays as low as it
    # can in the corridor above the object that [actions] tool_clearance keeps free.
    contact_gap: float = 0.01
    # The planner (staxbt.motion.planner); the hand check before ranking
    # (staxbt.motion.hand) samples the tool's path at the same ik_step.
    ik_step: float = 0.01  # m of path length between IK knots
    max_knot_joint_step: float = 0.25  # rad: a larger jump between knots is a branch switch
    # (m, rad): where the joint spline strays this far off the line at a knot midpoint, an
    # IK knot is added there, at most max_refinements rounds.
    interpolation_tolerance: tuple[float, float] = (5e-4, math.radians(0.25))
    max_refinements: int = 3
    max_retimes: int = 4  # slower retimings of a segment before its joint speeds count as unmet
    vacuum_dwell: float = 0.3  # s the tool holds still while the vacuum builds up or releases
    max_start_attempts: int = 6  # distinct first-pose IK solutions a path is tracked from
    transit_check_step: float = 0.05  # rad: largest joint motion between transit checks
    # foss refuses, as kinematic failures, the actions the Fetch arm cannot execute (the sim
    # robot's own IK and planner), so that both robots agree on what is reachable. Off by
    # default: the paper's first-order experiments have no arm.
    foss_reach: bool = False


@dataclass(frozen=True)
class SimConfig:
    """SAPIEN physics world (issue 7)."""

    timestep: float = 1.0 / 240.0
    settle_time: float = 0.5  # s of physics after each action
    step_chunk: float = 0.25  # s of simulated motion per robot step() (one tree tick)
    # What draws the observations: "project" (the project's ray caster, exact, any machine)
    # or "sapien" (SAPIEN's camera; needs a Vulkan device).
    renderer: str = "project"
    # Height of the shelf floor above the ground: the reach study (staxbt/robots/reach.py)
    # found 0.55 m with three base stations lets the arm execute 68 % of generated actions
    # (27 % at 0.70 m from one spot).
    shelf_elevation: float = 0.55
    # The Fetch base: stations along shelf x (m), the first where it starts; it drives to
    # another at base_speed (m/s) when an action cannot be planned from where it stands.
    base_stations: tuple[float, ...] = (0.0, -0.2, 0.2)
    base_y: float = 0.90  # m in front of the shelf centre, facing the opening
    # The torso lift's heights (m) an action may be planned at, the first where it starts:
    # every station is a base x and one of these (the lift moves at its joint limits).
    base_torsos: tuple[float, ...] = (0.386,)
    base_speed: float = 0.2
    # The suction cup's hold (N; the heaviest generated object weighs 22 N) and how far (m) an
    # object may be pulled off the cup before the seal breaks.
    suction_force: float = 60.0
    suction_break: float = 0.015
    # (static, dynamic) friction; PhysX averages the two bodies' values.
    object_friction: tuple[float, float] = (0.5, 0.4)  # cardboard and plastic
    shelf_friction: tuple[float, float] = (0.5, 0.4)  # wood
    tool_friction: tuple[float, float] = (0.3, 0.2)  # the tool's smooth plastic blades
    # Physical outcomes: the moved object ended farther than done_tolerance (m) from the
    # first-order prediction, another moved farther than knock_distance (m), an object tilted
    # more than topple_angle (degrees).
    done_tolerance: float = 0.01
    knock_distance: float = 0.01
    topple_angle: float = 20.0


@dataclass(frozen=True)
class FetchConfig:
    """The real Fetch over rosbridge and its suction valve over CAN (issue 14;
    ``python -m staxbt.fetch check`` says whether a robot offers all of this)."""

    bridge: str = "ws://localhost:9090"  # rosbridge_server's websocket (--bridge)
    can: str = "socketcan:can0"  # INTERFACE:CHANNEL of the valve's bus (--can)
    can_bitrate: int = 500_000
    # The shelf's pose, written by python -m staxbt.fetch calibrate.
    calibration: str = "fetch_calibration.toml"
    arm_action: str = "arm_with_torso_controller/follow_joint_trajectory"
    head_action: str = "head_controller/point_head"
    joint_states_topic: str = "/joint_states"
    rgb_topic: str = "/head_camera/rgb/image_raw"
    depth_topic: str = "/head_camera/depth_registered/image_raw"  # 16UC1, mm, registered
    camera_info_topic: str = "/head_camera/rgb/camera_info"
    odom_topic: str = "/odom"
    cmd_vel_topic: str = "/cmd_vel"
    robot_state_topic: str = "/robot_state"  # fetch_driver_msgs/RobotState: runstopped
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    # Frames are decimated by this factor before perception (640x480 -> 320x240: the
    # resolution perception is measured at, and a quarter of its time).
    image_decimation: int = 2
    # Where the base stands to look (m in front of the shelf centre, torso down): the head
    # camera then sees the whole opening from about its design pose (config.CAMERA_POSES).
    observe_y: float = 1.3
    observe_torso: float = 0.0  # m; the arm acts at one of SimConfig.base_torsos
    # The vacuum (kPa below ambient): the cup holds past hold_kpa (reached within
    # evacuation_s, else "no seal"); below part_kpa nothing is held (Schmalz's H1 / H2).
    hold_kpa: float = 40.0
    part_kpa: float = 25.0
    evacuation_s: float = 2.0
    release_s: float = 1.0  # s the placement waits for the vacuum to fall below part_kpa
    valve_timeout: float = 0.5  # s without a valve heartbeat: the valve is silent
    bridge_timeout: float = 1.0  # s: a closed websocket or a silent action status is lost
    connect_timeout: float = 5.0
    runstop_wait: float = 300.0  # s a run-stopped trial waits for the release
    base_max_speed: float = 0.2  # m/s (cmd_vel)
    base_max_turn: float = 0.5  # rad/s
    drive_tolerance: float = 0.001  # m, and drive_tolerance / 0.3 m rad of heading


@dataclass(frozen=True)
class Config:
    """All of staxbt's parameters."""

    shelf: ShelfConfig = field(default_factory=ShelfConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    objects: ObjectConfig = field(default_factory=ObjectConfig)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    actions: ActionConfig = field(default_factory=ActionConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    motion: MotionConfig = field(default_factory=MotionConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    fetch: FetchConfig = field(default_factory=FetchConfig)

    def horizon(self, n_objects: int) -> int:
        """Simulation horizon H = 2N."""
        return self.episode.horizon_per_object * n_objects

    def with_overrides(self, **sections: dict[str, Any]) -> Config:
        """A copy with fields replaced, e.g. ``with_overrides(actions={"bins": 4})``; validated."""
        data = self.to_dict()
        for name, values in sections.items():
            if name not in data:
                raise ConfigError(f"unknown config section [{name}]")
            data[name].update(values)
        return Config.from_dict(data, source="overrides")

    # --- TOML -----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for section in dataclasses.fields(self):
            values = {}
            for f in dataclasses.fields(getattr(self, section.name)):
                value = getattr(getattr(self, section.name), f.name)
                if value is None:
                    continue  # TOML has no null: an absent key means the default
                values[f.name] = list(value) if isinstance(value, tuple) else value
            out[section.name] = values
        return out

    def save(self, path: str | Path) -> None:
        Path(path).write_text(tomli_w.dumps(self.to_dict()))

    @classmethod
    def load(cls, path: str | Path) -> Config:
        path = Path(path)
        try:
            if path.stat().st_size > LIMITS.config_file_bytes:
                raise ConfigError(f"{path}: larger than a config file may be "
                                  f"({LIMITS.config_file_bytes // 1024} KiB)")
            data = tomllib.loads(path.read_bytes().decode("utf-8"))
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start}): a config is TOML"
                              ) from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{path}: not valid TOML: {exc}") from None
        except RecursionError:
            raise ConfigError(f"{path}: nested too deeply to be a config") from None
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str = "config") -> Config:
        sections = {}
        known = {f.name: f for f in dataclasses.fields(cls)}
        for name, values in data.items():
            if name not in known:
                raise ConfigError(f"{source}: unknown section [{name}] (known: {', '.join(known)})")
            if not isinstance(values, dict):
                raise ConfigError(f"{source}: [{name}] must be a table")
            section_cls = _section_class(known[name])
            sections[name] = _build_section(section_cls, values, f"{source}: [{name}]")
        config = cls(**sections)
        validate(config, source)
        return config


def _section_class(f: dataclasses.Field) -> type:
    return typing.get_type_hints(Config)[f.name]


def _build_section(section_cls: type, values: dict[str, Any], where: str) -> Any:
    hints = typing.get_type_hints(section_cls)
    kwargs = {}
    for key, value in values.items():
        if key not in hints:
            raise ConfigError(f"{where} {key}: unknown field (known: {', '.join(hints)})")
        kwargs[key] = _coerce(value, hints[key], f"{where} {key}")
    return section_cls(**kwargs)


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """Check a TOML value against a field's type hint and convert lists to tuples."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in typing.get_args(hint) if a is not type(None)]
        return _coerce(value, options[0], where)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], where) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, where) for v, a in zip(value, args, strict=True))
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    return value


# --- validation ------------------------------------------------------------------------------


def validate(config: Config, source: str = "config") -> None:
    """Raise :class:`ConfigError` naming the first invalid field."""

    def fail(field_name: str, message: str) -> typing.NoReturn:
        raise ConfigError(f"{source}: {field_name}: {message}")

    def positive(section: str, name: str) -> None:
        value = getattr(getattr(config, section), name)
        if not (value > 0) or not math.isfinite(value):
            fail(f"[{section}] {name}", f"must be a positive number, got {value}")

    def size_range(section: str, name: str) -> None:
        lo, hi = getattr(getattr(config, section), name)
        if not (0 < lo <= hi) or not math.isfinite(hi):
            fail(f"[{section}] {name}", f"must be [min, max] with 0 < min <= max, got [{lo}, {hi}]")

    def share(section: str, name: str) -> None:
        value = getattr(getattr(config, section), name)
        if not 0 <= value <= 1:
            fail(f"[{section}] {name}", f"must lie in [0, 1], got {value}")

    for name in ("width", "depth", "height", "wall_thickness", "frame_width", "frame_depth"):
        positive("shelf", name)
    if not 0 <= config.shelf.ceiling_margin < config.shelf.height:
        fail("[shelf] ceiling_margin", "must lie in [0, shelf height)")
    for name in ("width", "height"):
        positive("camera", name)
    for name in ("fx", "fy"):
        positive("camera", name)
    for name in ("width", "depth", "aspect_ratio"):
        positive("target", name)
    for name in ("cuboid_width", "cuboid_depth", "cuboid_height", "cylinder_radius",
                 "cylinder_height"):
        size_range("objects", name)
    share("objects", "cylinder_share")
    share("objects", "stacked_share")
    if config.objects.max_stack_levels < 1:
        fail("[objects] max_stack_levels", "must be at least 1")
    if config.objects.min_gap < 0:
        fail("[objects] min_gap", "must not be negative")
    for ratio in config.occupancy.aspect_ratios:
        if not ratio > 0:
            fail("[occupancy] aspect_ratios", f"must be positive, got {ratio}")
    if config.target.aspect_ratio not in config.occupancy.aspect_ratios:
        fail("[target] aspect_ratio", f"must be one of [occupancy] aspect_ratios "
             f"{list(config.occupancy.aspect_ratios)}, got {config.target.aspect_ratio}")
    positive("occupancy", "pose_step_x")
    positive("occupancy", "pose_step_y")
    if not 0 < config.episode.visibility_threshold <= 1:
        fail("[episode] visibility_threshold", "must lie in (0, 1]")
    if config.episode.horizon_per_object < 1 or config.episode.hardware_horizon < 1:
        fail("[episode] horizon", "horizons must be at least 1")
    if config.actions.bins < 1:
        fail("[actions] bins", f"must be at least 1, got {config.actions.bins}")
    for name in ("tool_clearance", "tool_width", "pull_out_margin", "push_max_height",
                 "revisit_tolerance"):
        positive("actions", name)
    positive("perception", "judged_push")
    if config.policy.mcts_depth < 1 or config.policy.mcts_rollouts < 1:
        fail("[policy] mcts_depth/mcts_rollouts", "must be at least 1")
    if not 0 <= config.policy.mcts_gamma <= 1:
        fail("[policy] mcts_gamma", "must lie in [0, 1]")
    if config.policy.mcts_root_sampling not in ("stratified", "uniform"):
        fail("[policy] mcts_root_sampling", "must be 'stratified' or 'uniform'")
    if config.policy.mcts_child_sampling not in ("uniform", "support"):
        fail("[policy] mcts_child_sampling", "must be 'uniform' or 'support'")
    for name in ("tool_max_velocity", "tool_max_acceleration", "tool_max_jerk", "sample_period",
                 "ik_step", "max_knot_joint_step", "vacuum_dwell", "transit_check_step",
                 "ik_position_tolerance", "ik_angle_tolerance"):
        positive("motion", name)
    _validate_motion(config.motion, fail)
    for name in ("timestep", "step_chunk", "base_speed", "suction_force", "suction_break",
                 "done_tolerance", "knock_distance", "topple_angle"):
        positive("sim", name)
    if config.sim.renderer not in RENDERERS:
        fail("[sim] renderer", f"must be one of {', '.join(RENDERERS)}, got "
             f"{config.sim.renderer!r}")
    if not config.sim.base_stations:
        fail("[sim] base_stations", "needs at least one station")
    for name in ("object_friction", "shelf_friction", "tool_friction"):
        static, dynamic = getattr(config.sim, name)
        if not 0 <= dynamic <= static:
            fail(f"[sim] {name}", f"must be [static, dynamic] with 0 <= dynamic <= static, "
                 f"got [{static}, {dynamic}]")
    _validate_limits(config, fail)
    _validate_physics(config, fail)
    _validate_sensor(config, fail)
    _validate_camera_sees_shelf(config, fail)
    _validate_target_fits(config, fail)
    _validate_fetch(config, fail)


Fail = typing.Callable[..., typing.NoReturn]


def _validate_motion(m: MotionConfig, fail: Fail) -> None:
    for name in ("push_gap", "push_backoff", "back_wall_clearance", "back_face_margin",
                 "contact_gap", "collision_margin"):
        value = getattr(m, name)
        if not (math.isfinite(value) and 0 <= value <= 0.05):
            fail(f"[motion] {name}", f"must lie in [0, 0.05] m, got {value}")
    if not all(v > 0 and math.isfinite(v) for v in m.interpolation_tolerance):
        fail("[motion] interpolation_tolerance", "must be [metres, radians], both positive, got "
             f"{list(m.interpolation_tolerance)}")
    for name, least in (("max_refinements", 0), ("max_retimes", 0), ("max_start_attempts", 1),
                        ("ik_seeds", 0), ("ik_max_iterations", 1)):
        value = getattr(m, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < least:
            fail(f"[motion] {name}", f"must be a whole number of at least {least}, got {value}")


def _validate_fetch(config: Config, fail: Fail) -> None:
    """The Fetch's connection and valve settings (names are checked when connecting)."""
    f = config.fetch
    if not f.bridge.startswith(("ws://", "wss://")):
        fail("[fetch] bridge", f"must be a websocket URL ws://HOST:PORT, got {f.bridge!r}")
    if ":" not in f.can:
        fail("[fetch] can", f"must be INTERFACE:CHANNEL (e.g. socketcan:can0), got {f.can!r}")
    for name in ("evacuation_s", "release_s", "valve_timeout", "bridge_timeout",
                 "connect_timeout", "runstop_wait", "base_max_speed", "base_max_turn",
                 "drive_tolerance", "can_bitrate"):
        if not getattr(f, name) > 0:
            fail(f"[fetch] {name}", f"must be positive, got {getattr(f, name)}")
    if not 0 < f.part_kpa <= f.hold_kpa < 80:
        fail("[fetch] hold_kpa/part_kpa", f"need 0 < part_kpa <= hold_kpa < 80 kPa, got "
             f"{f.part_kpa} and {f.hold_kpa}")
    if not 1 <= f.image_decimation <= 8:
        fail("[fetch] image_decimation", f"must lie in 1..8, got {f.image_decimation}")
    if not TORSO_RANGE[0] <= f.observe_torso <= TORSO_RANGE[1]:
        fail("[fetch] observe_torso", f"must lie in the torso's range {TORSO_RANGE[0]:g}.."
             f"{TORSO_RANGE[1]:g} m, got {f.observe_torso}")


def _validate_limits(config: Config, fail: Fail) -> None:
    """What would cost unbounded memory or time (the bounds are :data:`LIMITS`')."""
    if config.actions.bins > LIMITS.bins:
        fail("[actions] bins", f"must be at most {LIMITS.bins}, got {config.actions.bins}")
    t = config.target
    nx = (config.shelf.width - t.width) / config.occupancy.pose_step_x + 1
    ny = (config.shelf.depth - t.depth) / config.occupancy.pose_step_y + 1
    if nx * ny > LIMITS.poses:
        fail("[occupancy] pose_step_x/pose_step_y", f"make a grid of {nx * ny:.3g} target "
             f"poses; at most {LIMITS.poses} (e.g. steps of 5 mm x 1 cm)")
    p = config.policy
    if p.mcts_rollouts > LIMITS.rollouts or p.mcts_depth > LIMITS.mcts_depth:
        fail("[policy] mcts_depth/mcts_rollouts", f"at most {LIMITS.mcts_depth} and "
             f"{LIMITS.rollouts}, got {p.mcts_depth} and {p.mcts_rollouts}")
    e = config.episode
    if max(e.hardware_horizon, e.horizon_per_object * 20) > LIMITS.horizon:
        fail("[episode] horizon", f"at most {LIMITS.horizon} steps")
    for section in ("shelf", "target"):
        for f in dataclasses.fields(getattr(config, section)):
            value = getattr(getattr(config, section), f.name)
            if isinstance(value, float) and abs(value) > LIMITS.length:
                fail(f"[{section}] {f.name}", f"{value} m is larger than any shelf "
                     f"(at most {LIMITS.length} m)")


def _validate_physics(config: Config, fail: Fail) -> None:
    """Values with no physical sense (a negative density, a 10 s physics step)."""
    o, sim, m, cam = config.objects, config.sim, config.motion, config.camera
    if cam.width * cam.height > LIMITS.pixels:
        fail("[camera] width/height", f"{cam.width} x {cam.height} pixels; at most "
             f"{LIMITS.pixels} (e.g. 640 x 480)")
    for name, size in (("fx", cam.width), ("fy", cam.height)):
        focal = getattr(cam, name)
        if not 0.05 * size <= focal <= 100 * size:
            fail(f"[camera] {name}", f"must lie in [{0.05 * size:g}, {100 * size:g}] px (a "
                 f"field of view between about 1 and 170 degrees), got {focal}")
    for name in ("width", "depth"):
        if getattr(config.target, name) < 0.01:
            fail(f"[target] {name}", f"must be at least 0.01 m (a camera resolves it), got "
                 f"{getattr(config.target, name)}")
    if not (o.density > 0 and math.isfinite(o.density)):
        fail("[objects] density", f"must be a positive number (kg/m^3), got {o.density}")
    if not (math.isfinite(o.min_gap) and 0 <= o.min_gap < config.shelf.width):
        fail("[objects] min_gap", f"must be a finite number in [0, shelf width), got "
             f"{o.min_gap}")
    lo, hi = o.forbidden_hue
    if not 0 <= lo <= hi <= 360:
        fail("[objects] forbidden_hue", f"must be [lo, hi] degrees with 0 <= lo <= hi <= 360, "
             f"got [{lo}, {hi}]")
    if not 0 < sim.timestep <= 0.01:
        fail("[sim] timestep", f"must lie in (0, 0.01] s (PhysX is stable at a few ms), got "
             f"{sim.timestep}")
    if not 0 < sim.settle_time <= 10:
        fail("[sim] settle_time", f"must lie in (0, 10] s, got {sim.settle_time}")
    if not 0 < m.approach_distance <= 0.5:
        fail("[motion] approach_distance", f"must lie in (0, 0.5] m, got "
             f"{m.approach_distance}")
    reach = config.shelf.width / 2 + 0.5  # the arm reaches about 1 m; a station stays near
    for x in sim.base_stations:
        if not (math.isfinite(x) and abs(x) <= reach):
            fail("[sim] base_stations", f"a station must stand within {reach:g} m of the "
                 f"shelf's centre, got {x}")
    if not sim.base_torsos or len(set(sim.base_torsos)) != len(sim.base_torsos):
        fail("[sim] base_torsos", f"needs at least one height, none twice, got "
             f"{list(sim.base_torsos)}")
    for h in sim.base_torsos:
        if not TORSO_RANGE[0] <= h <= TORSO_RANGE[1]:
            fail("[sim] base_torsos", f"a height must lie in the torso's range "
                 f"{TORSO_RANGE[0]:g}..{TORSO_RANGE[1]:g} m, got {h}")
    if not 0.3 <= sim.base_y <= 2.0:
        fail("[sim] base_y", f"must lie in [0.3, 2] m in front of the shelf, got {sim.base_y}")
    if not 0 <= sim.shelf_elevation <= 2.0:
        fail("[sim] shelf_elevation", f"must lie in [0, 2] m, got {sim.shelf_elevation}")
    for section, name in (("shelf", "color"), ("target", "color")):
        rgb = getattr(getattr(config, section), name)
        if not all(0 <= c <= 255 for c in rgb):
            fail(f"[{section}] {name}", f"must be [r, g, b] in 0-255, got {list(rgb)}")
    for name in ("hsv_low", "hsv_high"):
        h, sat, v = getattr(config.target, name)
        if not (0 <= h <= 179 and 0 <= sat <= 255 and 0 <= v <= 255):
            fail(f"[target] {name}", f"must be OpenCV HSV (H 0-179, S and V 0-255), got "
                 f"{[h, sat, v]}")


def _validate_sensor(config: Config, fail: Fail) -> None:
    if config.perception.history not in ("robust", "paper"):
        fail("[perception] history", f"must be 'robust' or 'paper', got "
             f"{config.perception.history!r}")
    if config.perception.occupancy not in OCCUPANCIES:
        fail("[perception] occupancy", f"must be one of {', '.join(OCCUPANCIES)}, got "
             f"{config.perception.occupancy!r}")
    if config.perception.segmentation not in SEGMENTATIONS:
        fail("[perception] segmentation", f"must be one of {', '.join(SEGMENTATIONS)}, got "
             f"{config.perception.segmentation!r}")
    sensor = config.sensor
    _validate_sensor_pose(sensor, fail)
    if sensor.model not in SENSOR_MODELS:
        fail("[sensor] model", f"must be one of {', '.join(SENSOR_MODELS)}, got {sensor.model!r}")
    for name in ("carmine_lateral_px", "carmine_baseline", "l515_noise_per_m", "l515_bias",
                 "l515_lateral_px", "edge_step", "quantum", "rgb_noise"):
        value = getattr(sensor, name)
        if not (value >= 0 and math.isfinite(value)):
            fail(f"[sensor] {name}", f"must be a number >= 0, got {value}")
    if not all(v >= 0 and math.isfinite(v) for v in sensor.carmine_axial):
        fail("[sensor] carmine_axial", f"must be [a, b, z0] >= 0, got {list(sensor.carmine_axial)}")
    for name in ("carmine_edge_dropout", "l515_edge_dropout", "l515_flying_pixels"):
        if not 0 <= getattr(sensor, name) <= 1:
            fail(f"[sensor] {name}", f"must lie in [0, 1], got {getattr(sensor, name)}")
    lo, hi = sensor.rgb_gain
    if not 0 < lo <= hi:
        fail("[sensor] rgb_gain", f"must be [min, max] with 0 < min <= max, got [{lo}, {hi}]")


def _validate_sensor_pose(sensor: SensorConfig, fail: Fail) -> None:
    """The sensing camera's own fields (whether it sees the shelf is the camera's check,
    staxbt.render.camera.opening_problem, run when a robot builds it)."""
    if not (math.isfinite(sensor.tilt) and -80.0 <= sensor.tilt <= 80.0):
        fail("[sensor] tilt", f"must be degrees in [-80, 80], got {sensor.tilt}")
    if sensor.quaternion is not None:
        q = sensor.quaternion
        norm = math.sqrt(sum(v * v for v in q)) if all(map(math.isfinite, q)) else 0.0
        if len(q) != 4 or not 0.5 < norm < 2.0:
            fail("[sensor] quaternion", f"must be a unit quaternion [x, y, z, w], got {list(q)}")
    if sensor.position is not None and not all(map(math.isfinite, sensor.position)):
        fail("[sensor] position", f"must be finite metres, got {list(sensor.position)}")
    for name in ("width", "height", "fx", "fy"):
        value = getattr(sensor, name)
        if value is not None and not (0 < value <= 100_000):
            fail(f"[sensor] {name}", f"must be positive (at most 100000), got {value}")
    for name, size in (("cx", sensor.width), ("cy", sensor.height)):
        value = getattr(sensor, name)
        if value is not None and not (math.isfinite(value) and (size is None or
                                                                0 <= value <= size)):
            fail(f"[sensor] {name}", f"must lie inside the image, got {value}")


def _validate_camera_sees_shelf(config: Config, fail: Fail) -> None:
    """The whole shelf opening must project inside the image."""
    cam, shelf = config.camera, config.shelf
    cx, cy = cam.principal_point
    px, py, pz = cam.position
    front = shelf.depth / 2
    if py <= front:
        fail("[camera] position", f"y = {py} must lie in front of the shelf opening (y > {front})")
    if not 0 <= cx <= cam.width or not 0 <= cy <= cam.height:
        fail("[camera] cx/cy", "the principal point must lie inside the image")
    depth = py - front
    for x in shelf.x_range:
        for z in (0.0, shelf.height):
            u = cx - cam.fx * (x - px) / depth
            v = cy - cam.fy * (z - pz) / depth
            if not (0 <= u < cam.width and 0 <= v < cam.height):
                fail("[camera]", f"cannot see the whole shelf: the opening corner "
                     f"(x={x:+.2f}, z={z:.2f}) projects to pixel ({u:.0f}, {v:.0f}), outside "
                     f"the {cam.width}x{cam.height} image")


def _validate_target_fits(config: Config, fail: Fail) -> None:
    t, shelf = config.target, config.shelf
    if t.width >= shelf.width or t.depth >= shelf.depth:
        fail("[target] width/depth", "the target must fit on the shelf floor")
    tallest = t.width * max(config.occupancy.aspect_ratios)
    if tallest >= config.camera.position[2]:
        fail("[occupancy] aspect_ratios", f"the tallest target ({tallest:.2f} m) must stay below "
             f"the camera ({config.camera.position[2]:.2f} m) for the geometric occupancy model")


DEFAULT = Config()
