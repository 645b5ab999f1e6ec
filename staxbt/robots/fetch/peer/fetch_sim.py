"""The simulated Fetch behind the peer's rosbridge: SAPIEN physics driven by ROS messages.

One thread steps the physics (:class:`~staxbt.robots.sim.world.ShelfWorld`: the shelf, the
objects, the bluction tool as a kinematic body) in simulated time, ``rate`` times as fast as
the wall clock, and runs the robot's controllers on it:

- ``arm_with_torso_controller/follow_joint_trajectory`` with the rules of
  :mod:`~staxbt.robots.fetch.peer.controller` (a new goal preempts the running one and starts
  from where the joints are: robot_controllers splices it; cancel → PREEMPTED);
- ``head_controller/point_head`` (pan and tilt move at 1.57 rad/s to aim at the point);
- ``cmd_vel`` (a unicycle, stopped 0.25 s after the last command) with ``odom``;
- the run-stop in ``robot_state``;
- ``/joint_states`` at 100 Hz, ``/tf`` at 50 Hz (``/tf_static`` latched), the head camera as
  rgb8 / 16UC1 / camera_info at 15 Hz while someone subscribes, drawn by the project's ray
  caster from the physics' state with the ``carmine`` sensor model;
- the suction cup: the valve node on CAN decides the vacuum; the cup holds an object while the
  vacuum is past the part-present level and the cup sits on that object's top face.

Faults (``--fault``) make the robot misbehave the way a real one can; each is documented in
:data:`FAULTS`. Frames: the peer's odom frame is where base_link starts, station 0 of
``SimConfig.base_stations`` in the shelf frame.
"""

from __future__ import annotations

import contextlib
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from staxbt.config import Config
from staxbt.motion.kinematics import FetchArm
from staxbt.render.camera import OPENCV_OFFSET, Camera
from staxbt.render.observation import observe_state
from staxbt.render.sensor import Sensor
from staxbt.robots.fetch import frames
from staxbt.robots.fetch.arm import CONTROLLER_JOINTS
from staxbt.robots.fetch.peer.actionlib_server import ActionServer, GoalHandle
from staxbt.robots.fetch.peer.controller import (
    ERROR_NAMES,
    INVALID_JOINTS,
    PATH_TOLERANCE_VIOLATED,
    SUCCESSFUL,
    GoalError,
    Trajectory,
    parse_goal,
    within_goal_tolerance,
)
from staxbt.robots.fetch.peer.rosbridge import RosbridgeServer, encode_uint8, ros_time
from staxbt.robots.fetch.touch import links_in_base, tcp_in_base
from staxbt.robots.reach import stations
from staxbt.robots.sim.state import reconstruct
from staxbt.robots.sim.world import BODIES, ShelfWorld
from staxbt.world.scene import Scene

FAULTS = {
    "drop-socket": "the websocket closes mid-way through the first arm motion",
    "silent-status": "the arm controller's status topic stops once the first goal runs",
    "invalid-joints": "the first arm goal is aborted with INVALID_JOINTS",
    "tolerance": "the first arm goal is aborted mid-motion with PATH_TOLERANCE_VIOLATED",
    "preempt": "the first arm goal is preempted mid-motion",
    "no-seal": "the valve never reaches the hold pressure",
    "vacuum-lost": "the pressure rises (the seal leaks) once an object has been held 0.5 s",
    "can-silent": "the valve stops answering after its first vacuum command",
    "nan-joints": "/joint_states carries NaN positions once the first arm goal has ended",
    "runstop": "the run-stop is pressed mid-way through the first arm motion, released 2 s later",
    "base-stuck": "the base's wheels are blocked (cmd_vel moves nothing) once the first arm goal "
                  "has ended",
}
ARM_CONTROLLER = "arm_with_torso_controller/follow_joint_trajectory"
HEAD_ACTION = "head_controller/point_head"
HEAD_JOINTS = ("head_pan_joint", "head_tilt_joint")
HEAD_SPEED = 1.57  # rad/s
HEAD_SETTLED = 0.005  # rad
CMD_VEL_TIMEOUT = 0.25  # s (wall clock): the base stops when cmd_vel goes quiet (Fetch's mux)
MAX_LINEAR, MAX_ANGULAR = 1.0, 1.5  # m/s, rad/s
# The cup is a bellows cup: under vacuum its lip reaches a face up to BELLOWS_STROKE below the
# TCP (a 1.5-fold bellows' stroke, about 15 mm), and the tool may press GRIP_TOLERANCE into it.
# Perception's top heights seen from the head are good to about a centimetre, so a rigid cup
# that needs the face within millimetres would rarely seal on a real robot either.
BELLOWS_STROKE = 0.015  # m
PLACED_GAP = 0.01  # m: an object let go of this close above its support was placed
MOVED_REPORTED = 0.01  # m: an object a goal moved farther than this is logged
GRIP_TOLERANCE = 0.005  # m
FAULT_AT = 0.4  # share of the first arm goal's duration where mid-motion faults strike
RUNSTOP_HOLD = 2.0  # s of wall-clock time the run-stop stays pressed (a person, not the sim)
STAMP_EPOCH = 1_700_000_000.0  # the peer's ROS clock: this plus simulated time
PERIODS = {"joint_states": 0.01, "tf": 0.02, "odom": 0.02, "robot_state": 0.1,
           "camera": 1 / 15}  # s of wall-clock time


@dataclass(frozen=True)
class CameraModel:
    """The head camera's intrinsics (a Carmine 1.09 at 640x480, about 58 degrees wide), as its
    CameraInfo's K gives them: ROS's convention, pixel centres at whole coordinates."""

    width: int = 640
    height: int = 480
    fx: float = 554.0
    fy: float = 554.0
    cx: float = 320.0
    cy: float = 240.0


@dataclass
class _ArmGoal:
    handle: GoalHandle
    trajectory: Trajectory
    fault: str | None = None  # the mid-motion fault this goal carries
    before: dict[str, np.ndarray] = field(default_factory=dict)  # object positions at the start


@dataclass
class _Clock:
    """Simulated time, and the wall-clock rates of what the robot publishes (a sim running
    faster than real time publishes no faster than a real robot)."""

    sim: float = 0.0
    last: dict[str, float] = field(default_factory=dict)

    def due(self, what: str) -> bool:
        now = time.perf_counter()
        if now - self.last.get(what, -math.inf) >= PERIODS[what] - 1e-9:
            self.last[what] = now
            return True
        return False


class FetchSim:
    """A simulated Fetch facing ``scene``'s shelf, serving ROS topics through ``server``.

    ``valve`` is the simulated valve node (its ``held`` and ``vacuum`` decide the suction);
    the sim tells it whether the cup is sealed on a face through :meth:`sealed`.
    """

    def __init__(self, config: Config, scene: Scene, server: RosbridgeServer, *,
                 rate: float = 1.0, faults: frozenset[str] = frozenset(),
                 missing: frozenset[str] = frozenset(), camera: CameraModel = CameraModel(),
                 log: Callable[[str], None] = print) -> None:
        unknown = sorted(set(faults) - set(FAULTS))
        if unknown:
            raise ValueError(f"unknown fault(s) {', '.join(unknown)}; known: "
                             f"{', '.join(FAULTS)}")
        self.config, self.server, self.rate, self.faults = config, server, rate, set(faults)
        self.missing = frozenset("/" + t.lstrip("/") for t in missing)  # topics never offered
        self.camera_model, self.log = camera, log
        self.stations = stations(config)
        # Its own model of the arm: the physics thread computes forward kinematics with it,
        # and a model's kinematics state must not be shared with a client in the same process.
        self._arm = FetchArm(config, self.stations.placements[0])
        # The odom frame: base_link where the robot starts (station 0), in the shelf frame.
        self.shelf_odom = self._arm.base_pose.copy()
        self.base = np.zeros(3)  # x, y, yaw of base_link in odom
        self.joints = np.concatenate(([self._arm.placement.torso], self.stations.home))
        self.velocities = np.zeros(len(CONTROLLER_JOINTS))
        self.head = np.zeros(2)
        self.head_goal: tuple[GoalHandle, np.ndarray] | None = None
        self.world = ShelfWorld(config, scene.state, self.stations)
        self._objects = {o.id: o for o in scene.state.all_objects()}
        self.state = scene.state
        # The camera's noise: one seeded draw per look (a subscription to the depth image),
        # so a trial's frames do not depend on how many 15 Hz frames went by unwatched.
        self._sensor_config = (replace(config.sensor, model="carmine")
                               if config.sensor.model == "ideal" else config.sensor)
        self._seed = scene.seed or 0
        self._looks = 0
        self._watched = False
        self.valve = None  # set by the peer (the valve node)
        self.runstopped = False
        self._runstop_until = 0.0
        self._arm_goal: _ArmGoal | None = None
        self._arm_goals = 0
        self._first_goal_ended = False
        self._base_stuck = False
        self._cmd_vel = (np.zeros(2), -math.inf)
        self._sealed = False
        self._sealed_logged = False
        self._nan_logged = False
        self._lock = threading.Lock()  # callbacks (server threads) vs the physics thread
        self._clock = _Clock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._camera_thread: threading.Thread | None = None
        # Frames to draw: (camera pose, state, stamp); the newest only, drawn off the physics.
        self._frames: queue.Queue = queue.Queue(maxsize=1)
        self._seq = 0
        self._advertise()
        self.arm_server = ActionServer(server, ARM_CONTROLLER,
                                       "control_msgs/FollowJointTrajectory",
                                       self._on_arm_goal, self._on_arm_cancel)
        self.head_server = ActionServer(server, HEAD_ACTION, "control_msgs/PointHead",
                                        self._on_head_goal, self._on_head_cancel)
        server.on_publish("/cmd_vel", "geometry_msgs/Twist", self._on_cmd_vel)

    # --- lifecycle -----------------------------------------------------------------------

    def start(self) -> None:
        self.world.settle(self.config.sim.settle_time)
        self.arm_server.start()
        self.head_server.start()
        self._publish_static()
        self._thread = threading.Thread(target=self._run, name="fetch-sim", daemon=True)
        self._thread.start()
        self._camera_thread = threading.Thread(target=self._run_camera, name="fetch-camera",
                                               daemon=True)
        self._camera_thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._frames.put(None)
        for thread in (self._thread, self._camera_thread):
            if thread is not None:
                thread.join(timeout=5)
        self.arm_server.stop()
        self.head_server.stop()

    def _next_step(self) -> float:
        """The ROS time of the next physics step: goals start on the step grid, so that the
        arm's samples do not depend on when, between two steps, a goal arrived."""
        return STAMP_EPOCH + self._clock.sim + self.world.dt

    @property
    def now(self) -> float:
        """The peer's ROS time (s)."""
        return STAMP_EPOCH + self._clock.sim

    def sealed(self) -> bool:
        """The suction cup sits on a top face (the valve node's seal condition)."""
        return self._sealed

    # --- the physics thread --------------------------------------------------------------

    def _run(self) -> None:
        dt = self.world.dt
        wall0 = time.perf_counter()
        sim0 = self._clock.sim
        while not self._stop.is_set():
            behind = sim0 + self.rate * (time.perf_counter() - wall0) - self._clock.sim
            if behind < dt:
                time.sleep(min(0.002, (dt - behind) / self.rate))
                continue
            with self._lock:
                self._tick(dt)
            self._publish()
            # Behind the clock this loop never sleeps: without a pause the lock passes straight
            # back to it and the bridge's callbacks (cmd_vel, goals) starve.
            time.sleep(0)

    def _tick(self, dt: float) -> None:
        self._clock.sim += dt
        t = self.now
        if self.runstopped and time.perf_counter() >= self._runstop_until:
            self.runstopped = False
            self.log("peer: run-stop released")
        self._move_arm(t)
        self._move_head(dt)
        self._move_base(dt)
        bodies = self.base_in_shelf() @ links_in_base(self._arm, self.joints[0],
                                                      self.joints[1:], BODIES)
        self._update_suction(bodies[0])
        self.world.step_poses(bodies[0], bodies[1:])

    def _move_arm(self, t: float) -> None:
        goal = self._arm_goal
        if goal is None or self.runstopped:
            self.velocities[:] = 0.0
            return
        traj = goal.trajectory
        progress = (t - traj.start) / max(traj.end - traj.start, 1e-9)
        if goal.fault is not None and progress >= FAULT_AT:
            self._strike(goal)
            return
        previous = self.joints.copy()
        self.joints = traj.at(t)
        self.velocities = (self.joints - previous) / self.world.dt
        if t >= traj.end:
            self._report_moved(goal)
            self._arm_goal = None
            self._first_goal_ended = True
            self.velocities[:] = 0.0
            if within_goal_tolerance(self.joints, traj):
                goal.handle.succeed({"error_code": SUCCESSFUL, "error_string": ""})
            else:  # pragma: no cover - the simulated joints follow exactly
                goal.handle.abort({"error_code": -5, "error_string": "goal tolerance"})

    def _positions(self) -> dict[str, np.ndarray]:
        return {oid: pose[:3, 3].copy() for oid, pose in self.world.poses().items()}

    def _report_moved(self, goal: _ArmGoal) -> None:
        """Log the objects a goal moved (the held one aside): what the tool met on its way."""
        moved = {oid: float(np.linalg.norm(p - goal.before[oid]))
                 for oid, p in self._positions().items()
                 if oid in goal.before and oid != self.world.held}
        far = {oid: d for oid, d in moved.items() if d > MOVED_REPORTED}
        if far:
            self.log("peer: the arm's goal moved " + ", ".join(
                f"{oid} by {100 * d:.1f} cm" for oid, d in sorted(far.items())))

    def _strike(self, goal: _ArmGoal) -> None:
        """A mid-motion fault of the first arm goal."""
        fault, goal.fault = goal.fault, None
        self.log(f"peer: fault {fault} at {FAULT_AT:.0%} of the first arm goal")
        if fault == "drop-socket":
            self.server.drop_connections()
            return  # the arm goes on: the robot does not know the bridge's client is gone
        self._arm_goal = None
        self._first_goal_ended = True
        self.velocities[:] = 0.0
        if fault == "tolerance":
            goal.handle.abort({"error_code": PATH_TOLERANCE_VIOLATED,
                               "error_string": "shoulder_lift_joint path tolerance violated"})
        elif fault == "preempt":
            goal.handle.preempt({"error_code": SUCCESSFUL, "error_string": "preempted"})
        elif fault == "runstop":
            self.runstopped = True
            self._runstop_until = time.perf_counter() + RUNSTOP_HOLD
            goal.handle.abort({"error_code": PATH_TOLERANCE_VIOLATED,
                               "error_string": "run-stopped: motors disabled"})

    def _move_head(self, dt: float) -> None:
        if self.head_goal is None or self.runstopped:
            return
        handle, target = self.head_goal
        step = np.clip(target - self.head, -HEAD_SPEED * dt, HEAD_SPEED * dt)
        self.head += step
        if np.all(np.abs(target - self.head) <= HEAD_SETTLED):
            self.head_goal = None
            handle.succeed({})

    def _move_base(self, dt: float) -> None:
        (v, w), stamp = self._cmd_vel
        if time.perf_counter() - stamp > CMD_VEL_TIMEOUT or self.runstopped:
            return
        if "base-stuck" in self.faults and self._first_goal_ended:
            if not self._base_stuck:
                self._base_stuck = True
                self.log("peer: fault base-stuck: the wheels are blocked")
            return
        x, y, yaw = self.base
        self.base = np.array([x + v * math.cos(yaw) * dt, y + v * math.sin(yaw) * dt,
                              math.remainder(yaw + w * dt, math.tau)])

    # --- geometry ------------------------------------------------------------------------

    def base_in_shelf(self) -> np.ndarray:
        return self.shelf_odom @ frames.planar(*self.base)

    def _tool_pose(self) -> np.ndarray:
        """The TCP in the shelf frame: the arm's forward kinematics at the base's pose, the
        torso lifting the whole arm along base z."""
        return self.base_in_shelf() @ tcp_in_base(self._arm, self.joints[0], self.joints[1:])

    def camera_in_shelf(self) -> np.ndarray:
        return self.base_in_shelf() @ frames.camera_in_base(self.joints[0], *self.head)

    def _update_suction(self, tool: np.ndarray) -> None:
        """Seal, hold and drop as the valve's vacuum and the cup's contact say."""
        valve = self.valve
        if valve is None or not (valve.vacuum or self.world.held):
            self._sealed = False  # no vacuum, no seal to find (and no AABBs to compute)
            return
        target = self.world.held or self._face_under(tool[:3, 3])
        if target is None and not self._sealed_logged:
            self._sealed_logged = True
            self.log(f"peer: the cup at {np.round(tool[:3, 3], 4)} is on no top face: "
                     f"{self._nearest_top(tool[:3, 3])}")
        self._sealed = target is not None
        holding = valve.held and self._sealed
        if holding and self.world.held is None:
            self.world.attach(target)
            self.log(f"peer: the cup holds {target}")
        elif not holding and self.world.held is not None:
            why = "the vacuum was switched off" if not valve.vacuum else \
                "the seal failed with the vacuum on"
            self.log(f"peer: the cup lets go of {self.world.held}: {why}, "
                     f"{self._resting(self.world.held)}")
            self.world.release()

    def _resting(self, oid: str) -> str:
        """Whether an object let go of was placed (its bottom on the floor or on a top
        beneath it) or dropped (how far above)."""
        lo, hi = self.world.bounds(oid)
        below = [0.0]
        for other in self._objects:
            if other == oid:
                continue
            olo, ohi = self.world.bounds(other)
            overlaps = olo[0] < hi[0] and lo[0] < ohi[0] and olo[1] < hi[1] and lo[1] < ohi[1]
            if overlaps and ohi[2] <= lo[2] + 0.01:
                below.append(float(ohi[2]))
        gap = lo[2] - max(below)
        return "placed" if gap <= PLACED_GAP else f"dropped {100 * gap:.1f} cm above its support"

    def _nearest_top(self, tcp: np.ndarray) -> str:
        def distance(oid: str) -> float:
            lo, hi = self.world.bounds(oid)
            outside = np.maximum(np.maximum(lo[:2] - tcp[:2], tcp[:2] - hi[:2]), 0.0)
            return float(np.linalg.norm(outside)) + abs(hi[2] - tcp[2])

        best = min(self._objects, key=distance)
        lo, hi = self.world.bounds(best)
        return (f"nearest {best}, x {lo[0]:.3f}..{hi[0]:.3f} y {lo[1]:.3f}..{hi[1]:.3f} "
                f"top {hi[2]:.4f}")

    def _face_under(self, tcp: np.ndarray) -> str | None:
        for oid in self._objects:
            lo, hi = self.world.bounds(oid)
            if (lo[0] <= tcp[0] <= hi[0] and lo[1] <= tcp[1] <= hi[1]
                    and -GRIP_TOLERANCE <= tcp[2] - hi[2] <= BELLOWS_STROKE):
                return oid
        return None

    # --- ROS: callbacks (server threads) -------------------------------------------------

    def _on_arm_goal(self, handle: GoalHandle) -> None:
        with self._lock:
            try:
                traj = parse_goal(handle.goal, CONTROLLER_JOINTS, self.joints, self._next_step())
            except GoalError as exc:
                self.log(f"peer: arm goal aborted: {ERROR_NAMES[exc.code]}: {exc}")
                _abort(handle, exc.code, str(exc))
                return
            # The faults strike the first goal that moves the arm (not the torso alone).
            moves_arm = bool(np.max(np.abs(traj.positions[:, 1:] - self.joints[1:])) > 1e-3)
            first = moves_arm and self._arm_goals == 0
            self._arm_goals += moves_arm
            if "invalid-joints" in self.faults and first:
                self.log("peer: fault invalid-joints on the first arm goal")
                _abort(handle, INVALID_JOINTS, "joint names do not match the controller")
                self._first_goal_ended = True
                return
            if self.runstopped:
                _abort(handle, PATH_TOLERANCE_VIOLATED, "run-stopped: motors disabled")
                return
            if self._arm_goal is not None:  # spliced: the new goal starts where the arm is
                self._arm_goal.handle.preempt({"error_code": SUCCESSFUL,
                                               "error_string": "replaced by a new goal"})
            fault = next((f for f in ("tolerance", "preempt", "drop-socket", "runstop")
                          if f in self.faults), None) if first else None
            handle.accept()
            self._arm_goal = _ArmGoal(handle, traj, fault, self._positions())
            if first and "silent-status" in self.faults:
                self.log("peer: fault silent-status: the arm's status topic stops")
                self.arm_server.silent = True

    def _on_arm_cancel(self, handle: GoalHandle) -> None:
        with self._lock:
            if self._arm_goal is not None and self._arm_goal.handle is handle:
                self._arm_goal = None
                self.velocities[:] = 0.0
            handle.preempt({"error_code": SUCCESSFUL, "error_string": "cancelled"})

    def _on_head_goal(self, handle: GoalHandle) -> None:
        target = handle.goal.get("target") or {}
        frame = (target.get("header") or {}).get("frame_id", frames.BASE_FRAME)
        point = target.get("point") or {}
        with self._lock:
            try:
                p = np.array([float(point[k]) for k in "xyz"] + [1.0])
            except (KeyError, TypeError, ValueError):
                handle.reject({}, "target.point needs x, y and z")
                return
            if frame.lstrip("/") == "odom":
                p = np.linalg.inv(frames.planar(*self.base)) @ p
            elif frame.lstrip("/") != frames.BASE_FRAME:
                handle.reject({}, f"unknown frame {frame!r} (base_link or odom)")
                return
            if self.head_goal is not None:
                self.head_goal[0].preempt({})
            handle.accept()
            self.head_goal = (handle, np.array(frames.point_head(p[:3], self.joints[0])))

    def _on_head_cancel(self, handle: GoalHandle) -> None:
        with self._lock:
            if self.head_goal is not None and self.head_goal[0] is handle:
                self.head_goal = None
            handle.preempt({})

    def _on_cmd_vel(self, msg: dict) -> None:
        try:
            v = float(msg["linear"]["x"])
            w = float(msg["angular"]["z"])
        except (KeyError, TypeError, ValueError):
            return  # a malformed Twist moves nothing, as the base driver drops it
        # One assignment of a new tuple: the physics thread reads the pair whole, no lock
        # needed (the lock is the physics step's, and a Twist must not wait for it).
        self._cmd_vel = (np.clip([v, w], [-MAX_LINEAR, -MAX_ANGULAR],
                                 [MAX_LINEAR, MAX_ANGULAR]), time.perf_counter())

    # --- ROS: publishing -----------------------------------------------------------------

    def _advertise(self) -> None:
        if "/tf_static" not in self.missing:
            self.server.advertise("/tf_static", "tf2_msgs/TFMessage", latch=True)  # as ROS
        for topic, kind in (("/joint_states", "sensor_msgs/JointState"),
                            ("/tf", "tf2_msgs/TFMessage"),
                            ("/odom", "nav_msgs/Odometry"),
                            ("/robot_state", "fetch_driver_msgs/RobotState"),
                            ("/head_camera/rgb/image_raw", "sensor_msgs/Image"),
                            ("/head_camera/depth_registered/image_raw", "sensor_msgs/Image"),
                            ("/head_camera/rgb/camera_info", "sensor_msgs/CameraInfo")):
            if topic not in self.missing:
                self.server.advertise(topic, kind)

    def _send(self, topic: str, msg: dict) -> None:
        if topic not in self.missing:
            self.server.publish(topic, msg)

    def _header(self, frame_id: str = "") -> dict:
        self._seq += 1
        return {"seq": self._seq, "stamp": ros_time(self.now), "frame_id": frame_id}

    def _publish(self) -> None:
        clock = self._clock
        with self._lock:
            messages = []
            if clock.due("joint_states"):
                messages.append(("/joint_states", self._joint_states()))
            if clock.due("tf"):
                messages.append(("/tf", self._tf()))
            if clock.due("odom"):
                messages.append(("/odom", self._odom()))
            if clock.due("robot_state"):
                messages.append(("/robot_state", {"header": self._header(),
                                                  "ready": not self.runstopped,
                                                  "faulted": False,
                                                  "runstopped": self.runstopped}))
            watched = self.server.subscribers("/head_camera/depth_registered/image_raw") > 0
            if watched and not self._watched:
                self._looks += 1
            self._watched = watched
            camera_due = watched and clock.due("camera")
            camera = (self.camera_in_shelf(), self._settled_state(), self.now) \
                if camera_due else None
        for topic, msg in messages:
            self._send(topic, msg)
        if camera is not None:
            with contextlib.suppress(queue.Full):  # the camera is still drawing the last one
                self._frames.put_nowait(camera)

    def _run_camera(self) -> None:
        """Draw and send frames on their own thread: a 640x480 frame takes tens of ms, which
        the physics and /joint_states must not wait for."""
        while (job := self._frames.get()) is not None:
            self._publish_camera(*job)

    def _joint_states(self) -> dict:
        positions = [float(v) for v in self.joints] + [float(v) for v in self.head]
        if "nan-joints" in self.faults and self._first_goal_ended:
            if not self._nan_logged:
                self._nan_logged = True
                self.log("peer: fault nan-joints: /joint_states carries NaN from now on")
            positions[1] = math.nan
        velocities = [float(v) for v in self.velocities] + [0.0, 0.0]
        return {"header": self._header(), "name": list(CONTROLLER_JOINTS + HEAD_JOINTS),
                "position": positions, "velocity": velocities, "effort": []}

    def _tf(self) -> dict:
        edges = [("odom", frames.BASE_FRAME, frames.planar(*self.base))]
        edges += frames.head_chain(self.joints[0], *self.head)
        return {"transforms": [self._stamped(p, c, pose) for p, c, pose in edges]}

    def _stamped(self, parent: str, child: str, pose: np.ndarray) -> dict:
        return {"header": self._header(parent), "child_frame_id": child,
                "transform": frames.to_transform(pose)}

    def _publish_static(self) -> None:
        self._send("/tf_static", {"transforms": [
            self._stamped(p, c, pose) for p, c, pose in frames.static_chain()]})

    def _odom(self) -> dict:
        x, y, yaw = self.base
        (v, w), stamp = self._cmd_vel
        moving = time.perf_counter() - stamp <= CMD_VEL_TIMEOUT and not self.runstopped
        q = Rotation.from_euler("z", yaw).as_quat()
        return {"header": self._header("odom"), "child_frame_id": frames.BASE_FRAME,
                "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0},
                                  "orientation": dict(zip("xyzw", map(float, q), strict=True))},
                         "covariance": [0.0] * 36},
                "twist": {"twist": {"linear": {"x": float(v) if moving else 0.0, "y": 0.0,
                                               "z": 0.0},
                                    "angular": {"x": 0.0, "y": 0.0,
                                                "z": float(w) if moving else 0.0}},
                          "covariance": [0.0] * 36}}

    def _settled_state(self):
        poses = self.world.poses()
        bounds = {oid: self.world.bounds(oid) for oid in poses}
        self.state = reconstruct(self.state, self._objects, poses, bounds)
        return self.state

    def _publish_camera(self, pose: np.ndarray, state, now: float) -> None:
        """One matched rgb8 / 16UC1 (mm) / camera_info set, drawn off the physics lock."""
        m = self.camera_model
        camera = Camera(m.width, m.height, m.fx, m.fy, m.cx + OPENCV_OFFSET, m.cy + OPENCV_OFFSET,
                        tuple(pose[:3, 3]), tuple(map(tuple, pose[:3, :3])))
        seed = int(np.random.SeedSequence([self._seed, self._looks]).generate_state(1)[0])
        sensor = Sensor(self._sensor_config, seed)
        frame = sensor.apply(observe_state(state, camera))
        depth_mm = np.asarray(frame.depth, dtype="<u2")  # the sensor model gives 16UC1 mm
        header = {"seq": 0, "stamp": ros_time(now), "frame_id": frames.CAMERA_FRAME}
        self._send("/head_camera/rgb/image_raw", {
            "header": header, "height": m.height, "width": m.width, "encoding": "rgb8",
            "is_bigendian": 0, "step": 3 * m.width,
            "data": encode_uint8(np.ascontiguousarray(frame.rgb, dtype=np.uint8).tobytes())})
        self._send("/head_camera/depth_registered/image_raw", {
            "header": header, "height": m.height, "width": m.width, "encoding": "16UC1",
            "is_bigendian": 0, "step": 2 * m.width, "data": encode_uint8(depth_mm.tobytes())})
        self._send("/head_camera/rgb/camera_info", camera_info(m, header))


def _abort(handle: GoalHandle, code: int, text: str) -> None:
    """Fetch's controllers accept a goal, then abort it (never reject it)."""
    handle.accept()
    handle.abort({"error_code": code, "error_string": text}, text)


def camera_info(m: CameraModel, header: dict) -> dict:
    """A ``sensor_msgs/CameraInfo`` for a pinhole camera without distortion."""
    return {"header": header, "height": m.height, "width": m.width,
            "distortion_model": "plumb_bob", "D": [0.0] * 5,
            "K": [m.fx, 0.0, m.cx, 0.0, m.fy, m.cy, 0.0, 0.0, 1.0],
            "R": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            "P": [m.fx, 0.0, m.cx, 0.0, 0.0, m.fy, m.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}

