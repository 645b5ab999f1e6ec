"""``fetch``: the real Fetch over rosbridge and its suction valve over CAN, with the
:class:`~staxbt.robots.base.Robot` interface.

What a step does on the robot:

- **observe**: the base backs up to the observation pose (``[fetch] observe_y`` in front of the
  shelf, torso at ``observe_torso``), the head points at the shelf, one matched rgb / depth /
  camera_info set is taken, and the camera's pose comes from tf and the calibration;
- **plan**: the action's motion is planned from the belief's estimate of the object (never
  from hidden truth) and the arm's joints read from ``/joint_states``, over the base stations,
  with the same planner and ruckig timing as ``sim``;
- **execute**: the base drives to the plan's station (``cmd_vel`` with ``odom`` feedback:
  turn, drive straight, turn), the torso rises (the motion is planned again where the base
  stands if it ended more than ``REPLAN_OFFSET`` off, or if the arm moved), then one
  FollowJointTrajectory goal per piece between vacuum switches
  (:mod:`staxbt.robots.fetch.arm`); "vacuum on" waits for the seal, the carry is watched by
  the valve's pressure.

Outcomes: an aborted or rejected goal that could not run (INVALID_GOAL, INVALID_JOINTS,
OLD_HEADER_TIMESTAMP) is a ``kinematic_failure`` naming the code; a tolerance violation is
``aborted``, a preemption ``preempted``, a run-stop ``run_stopped`` (the trial waits for the
release), and after each the joints are read again and the arm's way home re-planned, never
the rest of the old trajectory resent. No seal and a loss of vacuum are ``suction_lost``.
A lost bridge, a silent valve or controller and an invalid joint state end the trial
(:class:`~staxbt.robots.base.RobotFault`).

**Nothing held is dropped by the software**: the vacuum is switched off only by the placement
step, or when the valve itself reports that nothing is held; a fault, Ctrl-C or a lost bridge
leave it on (the valve node holds it when the host's heartbeat stops too).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass

import numpy as np

from staxbt.config import Config, ConfigError
from staxbt.motion.collision import ShelfBox
from staxbt.motion.kinematics import BasePlacement, FetchArm, torso_move
from staxbt.motion.planner import KinematicFailure, plan, reset_plan
from staxbt.perception.belief import Belief
from staxbt.render.observation import Observation
from staxbt.robots.base import (
    KINEMATIC_FAILURE,
    Motion,
    Outcome,
    RobotFault,
    execute_now,
    reset_now,
)
from staxbt.robots.fetch import frames
from staxbt.robots.fetch.actionlib import ActionClient, ActionSilentError, Goal
from staxbt.robots.fetch.arm import (
    PLANNING_CODES,
    Piece,
    describe_error,
    goal_message,
    pieces,
    read_joints,
)
from staxbt.robots.fetch.bridge import Bridge, BridgeError, same_stamp
from staxbt.robots.fetch.calibration import Calibration, CalibrationError
from staxbt.robots.fetch.camera import FrameError, observation
from staxbt.robots.fetch.tf import TfBuffer, TfError
from staxbt.robots.fetch.valve import Valve, ValveError, open_bus, parse_can
from staxbt.robots.reach import (
    ReachFilter,
    believed_obstacles,
    estimate,
    plan_action,
    stations,
)
from staxbt.world.action import Action
from staxbt.world.objects import ShelfObject

# actionlib_msgs/GoalStatus
PREEMPTED, SUCCEEDED, ABORTED, REJECTED = 2, 3, 4, 5
TICK = 0.25  # s of waiting per step() call: the tree keeps ticking while the robot moves
POLL = 0.02  # s between checks of the drive's odometry (and of the valve while waiting)
GOAL_SLACK = 5.0  # s past a goal's duration before it counts as hung (Fetch: + 0.6 s)
# s (wall clock) a drive's phase may go without getting 1 drive tolerance nearer its goal (a
# heading at 0.3 m per rad) before the base counts as stuck: blocked, or not hearing cmd_vel.
DRIVE_STALL = 5.0
HEAD_TIMEOUT = 10.0
SNAPSHOT_TIMEOUT = 5.0
SHELF_CENTRE = (0.0, 0.0, 0.15)  # m, shelf frame: where the head looks
# m (and REPLAN_OFFSET / 0.3 m rad): a base this far off its station gets its plan made again
# where it stands; nearer, the tool is off by at most a few millimetres and the plan stands.
REPLAN_OFFSET = 0.005

Steps = Generator[None, None, Outcome]


@dataclass
class _Run:
    """A motion being executed: its step generator and when it began."""

    steps: Steps
    started: float


class FetchRobot:
    """The Fetch facing the calibrated shelf (module docstring)."""

    name = "fetch"

    def __init__(self, config: Config, *, log: Callable[[str], None] = print) -> None:
        self.config, self.fc, self.log = config, config.fetch, log
        try:
            self.calibration = Calibration.load(self.fc.calibration)
        except CalibrationError as exc:
            raise ConfigError(f"[fetch] calibration: {exc}") from None
        self.stations = stations(config)
        self.belief: Belief | None = None
        self.history: list[tuple[Action, Outcome]] = []
        self._run: _Run | None = None
        self._lost_vacuum: float | None = None
        self._holding: str | None = None
        self._arm_cache: tuple[tuple, FetchArm] | None = None
        self.bridge = Bridge(self.fc.bridge, connect_timeout=self.fc.connect_timeout,
                             lost_after=self.fc.bridge_timeout)
        self.valve: Valve | None = None
        try:
            self._connect()
        except BaseException:
            self.close()
            raise

    # --- connection ----------------------------------------------------------------------

    def _connect(self) -> None:
        fc = self.fc
        try:
            self.bridge.connect()
        except BridgeError as exc:
            raise RobotFault(f"{exc}; is rosbridge_server running on the robot? (see "
                             "`python -m staxbt.fetch check`)") from None
        self.tf = TfBuffer()
        self.bridge.subscribe("/tf", "tf2_msgs/TFMessage", self.tf.on_message)
        self.bridge.subscribe("/tf_static", "tf2_msgs/TFMessage", self.tf.on_static)
        self._joints = self.bridge.latest(fc.joint_states_topic, "sensor_msgs/JointState")
        self._odom = self.bridge.latest(fc.odom_topic, "nav_msgs/Odometry")
        self._robot_state = self.bridge.latest(fc.robot_state_topic,
                                               "fetch_driver_msgs/RobotState")
        self._cmd_vel = self.bridge.publisher(fc.cmd_vel_topic, "geometry_msgs/Twist")
        self.arm = ActionClient(self.bridge, fc.arm_action, "control_msgs/FollowJointTrajectory",
                                silent_after=fc.bridge_timeout)
        self.head = ActionClient(self.bridge, fc.head_action, "control_msgs/PointHead",
                                 silent_after=fc.bridge_timeout)
        for client in (self.arm, self.head):
            if not client.wait_for_server(fc.connect_timeout):
                raise RobotFault(f"no action server {client.ns} on {fc.bridge} (no status "
                                 f"within {fc.connect_timeout:g} s)")
        try:
            interface, channel = parse_can(fc.can)
            bus = open_bus(interface, channel, fc.can_bitrate)
            self.valve = Valve(bus, hold_kpa=fc.hold_kpa, part_kpa=fc.part_kpa,
                               evacuation_s=fc.evacuation_s,
                               heartbeat_timeout_s=fc.valve_timeout)
        except (ValueError, ValveError) as exc:
            raise RobotFault(f"the suction valve on {fc.can}: {exc}") from None
        deadline = time.monotonic() + fc.connect_timeout
        while self.valve.silent() is not None and time.monotonic() < deadline:
            time.sleep(0.02)
        self._check()
        self.q, self.torso = self._read_joints()
        self.station = self._nearest_station()

    def close(self, *, stop_arm: bool = True) -> None:
        """Stop the base (and, by default, the arm where it is); the vacuum stays as it is."""
        try:
            if self.bridge.lost() is None and getattr(self, "_cmd_vel", None) is not None:
                self._stop_base()
                if stop_arm and self._run is not None and getattr(self, "_goal", None):
                    self._goal.cancel()
        except Exception:
            pass
        if self.valve is not None:
            self.valve.close()  # never a vacuum-off: nothing held is dropped
        self.bridge.close()

    def __enter__(self) -> FetchRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def reach_filter(self) -> ReachFilter:
        """The arm's filter of a policy's candidates, from the belief."""
        return ReachFilter(self.config)

    def on_event(self, event: str, value: object) -> None:
        """Trial events (TrialContext's listeners): the belief the next plan rests on."""
        if event == "belief":
            self.belief = value  # type: ignore[assignment]

    # --- the Robot interface -------------------------------------------------------------

    def observe(self) -> Observation:
        """Back up, lower the torso, point the head, take one matched RGB-D set."""
        self._finish(self._look())
        return self._frame

    def plan(self, action: Action) -> Motion | Outcome:
        """The motion of ``action`` on the belief's estimate of its object."""
        self._check()
        obj = self._estimate(action.object_id)
        if obj is None:
            return self._record(action, Outcome("refused", f"{action.object_id} is not in "
                                                "the belief", blocked_by=None))
        self.q, self.torso = self._read_joints()
        result = plan_action(action, obj, self.config, self.station, self.q,
                             self._obstacles(action.object_id))
        if isinstance(result, KinematicFailure):
            return self._record(action, Outcome.of_failure(result))
        return Motion(action, float(result.plan.duration), result)

    def start(self, motion: Motion) -> None:
        if self._run is not None:
            raise RuntimeError("start() while a motion runs")
        self._run = _Run(self._execute(motion.action, motion.plan), time.perf_counter())

    def step(self) -> Outcome | None:
        if self._run is None:
            raise RuntimeError("step() without a started motion")
        try:
            next(self._run.steps)
            return None
        except StopIteration as done:
            self._run = None
            return done.value

    def execute(self, action: Action) -> Outcome:
        return execute_now(self, action)

    def start_reset(self) -> None:
        if self._run is not None:
            raise RuntimeError("start_reset() while a motion runs")
        self._run = _Run(self._go_home("reset"), time.perf_counter())

    def reset_arm(self) -> Outcome:
        return reset_now(self)

    def frames(self) -> dict[str, np.ndarray]:
        """Every arm link and the tool ("tool", the TCP) by forward kinematics of the last
        ``/joint_states`` with the base where odometry last put it (shelf frame, 4x4); {}
        while either has not come (never waits: a recorder asks every tick)."""
        try:
            joints, odom = self._joints.get(timeout=0), self._odom.get(timeout=0)
            if joints is None or odom is None:
                return {}
            torso, q = read_joints(joints)
            base = np.linalg.inv(self.calibration.odom_shelf) @ frames.from_transform(
                odom["pose"]["pose"])
        except (BridgeError, ValueError, KeyError, TypeError):
            return {}  # the trial's own checks report a lost bridge or a bad message
        here = BasePlacement(float(base[0, 3]), float(base[1, 3]), frames.yaw_of(base), torso)
        poses = self.stations.arms[0].link_poses(
            q, torso=torso, base_pose=here.base_pose(self.config.sim.shelf_elevation))
        return {**poses, "tool": poses["tcp"]}

    # --- watchdogs -----------------------------------------------------------------------

    def _check(self) -> None:
        """RobotFault when the trial cannot go on: bridge, valve or joint state."""
        reason = self.bridge.lost()
        if reason is not None:
            raise RobotFault(f"lost the ROS bridge: {reason}")
        if self.valve is not None and (silent := self.valve.silent()) is not None:
            raise RobotFault(f"the suction valve is silent on {self.fc.can}: {silent}")
        for client in (getattr(self, "arm", None), getattr(self, "head", None)):
            # actionlib servers publish their status at 5 Hz or more, goal or not.
            if client is not None and client.status_age() > self.fc.bridge_timeout:
                what = "arm" if client is self.arm else "head"
                raise RobotFault(f"the {what} controller is silent: no status on "
                                 f"{client.ns}/status for {client.status_age():.1f} s")

    def _watch(self) -> None:
        """Polled while a goal runs (from Goal.wait): the same checks, plus the joints."""
        self._check()
        self._read_joints()

    def _runstopped(self) -> bool:
        msg = self._robot_state.get(timeout=0)
        return bool(msg and msg.get("runstopped"))

    # --- reading the robot ---------------------------------------------------------------

    def _read_joints(self) -> tuple[np.ndarray, float]:
        """Arm joints (ARM_JOINTS order) and the torso, by name; RobotFault if a joint is
        missing or not a finite number."""
        msg = self._joints.get(timeout=self.fc.connect_timeout)
        if msg is None:
            raise RobotFault(f"no {self.fc.joint_states_topic} within "
                             f"{self.fc.connect_timeout:g} s")
        try:
            torso, q = read_joints(msg)
        except ValueError as exc:
            raise RobotFault(f"invalid joint state: {exc} in {self.fc.joint_states_topic}"
                             ) from None
        return q, torso

    def _base_in_odom(self) -> np.ndarray:
        msg = self._odom.get(timeout=self.fc.connect_timeout)
        if msg is None:
            raise RobotFault(f"no {self.fc.odom_topic} within {self.fc.connect_timeout:g} s")
        try:
            return frames.from_transform(msg["pose"]["pose"])
        except (KeyError, TypeError, ValueError) as exc:
            raise RobotFault(f"{self.fc.odom_topic}: not a pose: {exc}") from None

    def _shelf_pose(self, pose_in_shelf: np.ndarray) -> np.ndarray:
        """A shelf-frame pose in odom."""
        return self.calibration.odom_shelf @ pose_in_shelf

    def _nearest_station(self) -> int:
        """The station where the base stands (odometry) with the torso nearest its height."""
        base = np.linalg.inv(self.calibration.odom_shelf) @ self._base_in_odom()
        return min(range(len(self.stations)), key=lambda i: (
            abs(self.stations.placements[i].x - base[0, 3]),
            abs(self.stations.placements[i].torso - self.torso)))

    def _arm_here(self, station: BasePlacement) -> FetchArm:
        """The arm's model with its base where odometry says it stands (shelf frame)."""
        base = np.linalg.inv(self.calibration.odom_shelf) @ self._base_in_odom()
        key = (round(base[0, 3], 4), round(base[1, 3], 4), round(frames.yaw_of(base), 4),
               station.torso)
        if self._arm_cache is None or self._arm_cache[0] != key:
            placement = BasePlacement(key[0], key[1], key[2], station.torso)
            self._arm_cache = (key, FetchArm(self.config, placement))
        return self._arm_cache[1]

    def _estimate(self, object_id: str) -> ShelfObject | None:
        """The belief's estimate of an object, as the planner's object."""
        return None if self.belief is None else estimate(self.belief, object_id)

    def _obstacles(self, object_id: str) -> tuple[ShelfBox, ...]:
        return believed_obstacles(self.belief, object_id)

    # --- motions as step generators ------------------------------------------------------

    def _finish(self, steps: Steps) -> Outcome:
        """Run a step generator to its end (for motions outside the tree's ticking)."""
        while True:
            try:
                next(steps)
            except StopIteration as done:
                return done.value

    def _look(self) -> Steps:
        self._check()
        yield from self._wait_runstop()
        yield from self._torso_to(self.fc.observe_torso)
        look = BasePlacement(0.0, self.fc.observe_y)
        yield from self._drive_to(self._shelf_pose(look.base_pose(self.config.sim
                                                                   .shelf_elevation)))
        yield from self._point_head()
        self._frame = self._snapshot()
        return Outcome("done", "looked")

    def _execute(self, action: Action, planned) -> Steps:
        self._check()
        yield from self._wait_runstop()
        placement = self.stations.placements[planned.station]
        yield from self._drive_to(self._shelf_pose(placement.base_pose(
            self.config.sim.shelf_elevation)))
        self.station = planned.station
        yield from self._torso_to(placement.torso)
        self.q, self.torso = self._read_joints()
        motion = planned.plan
        here = self._arm_here(placement)
        offset = np.linalg.inv(self.stations.arms[planned.station].base_pose) @ here.base_pose
        moved = np.max(np.abs(self.q - motion.joints.q[0]))
        if (np.linalg.norm(offset[:2, 3]) > REPLAN_OFFSET or abs(frames.yaw_of(offset))
                > REPLAN_OFFSET / 0.3 or moved > 0.02):
            # The base stands off its station (odometry drift, a nudge) or the arm moved since
            # planning: plan again where the base is and from the joints read now.
            self.log(f"fetch: planned again: the base stands "
                     f"{1000 * np.linalg.norm(offset[:2, 3]):.1f} mm and "
                     f"{np.degrees(abs(frames.yaw_of(offset))):.2f} deg off station "
                     f"{planned.station}, the arm {moved:.3f} rad from the plan's start")
            again = plan(action, self._estimate(action.object_id), here, self.config, self.q,
                         self._obstacles(action.object_id))
            if isinstance(again, KinematicFailure):
                return self._record(action, Outcome.of_failure(again))
            motion = again
        parts = pieces(motion, placement.torso)
        started = time.perf_counter()
        for k, piece in enumerate(parts):
            if action.is_suction and k == 1:
                outcome = yield from self._vacuum_on(action)
                if outcome is not None:
                    return self._record(action, outcome)
            if action.is_suction and k == 2:
                yield from self._vacuum_off(action)
            outcome = yield from self._follow(piece, carrying=action.is_suction and k == 1)
            if outcome is not None:
                return self._record(action, (yield from self._recover(outcome)))
        return self._record(action, Outcome("done", f"{len(parts)} goal(s) in "
                                            f"{time.perf_counter() - started:.1f} s"))

    def _go_home(self, why: str) -> Steps:
        self.q, self.torso = self._read_joints()
        arm = self._arm_here(self.stations.placements[self.station])
        home = reset_plan(self.q, arm, self.config)
        parts = pieces(home, self.stations.placements[self.station].torso)
        for piece in parts:
            outcome = yield from self._follow(piece, carrying=False)
            if outcome is not None:
                return outcome
        return Outcome("done", f"arm home ({why})")

    def _recover(self, outcome: Outcome) -> Generator[None, None, Outcome]:
        """After a goal stopped mid-way: wait out a run-stop, then take the arm home from
        where it is (planned from the joints read now), unless it holds an object."""
        yield from self._wait_runstop()
        if outcome.kinematic:
            return outcome  # the tree's recovery resets the arm
        if self._holding is not None and self.valve is not None and self.valve.holding:
            raise RobotFault(f"{outcome.status} while holding {self._holding}: the vacuum stays "
                             "on and the arm where it is; take the object off the cup by hand")
        yield from self._release_if_empty()
        home = yield from self._go_home(outcome.status)
        if home.status != "done":
            raise RobotFault(f"{outcome.status}, and the arm could not go home: {home.reason}")
        return outcome

    # --- the arm -------------------------------------------------------------------------

    def _follow(self, piece: Piece, *, carrying: bool) -> Generator[None, None, Outcome | None]:
        """Send one goal and wait for its result; None when it succeeded."""
        self._lost_vacuum = None
        if carrying and self.valve is not None:
            self.valve.watch(self._on_vacuum_loss)
        self._goal: Goal | None = self.arm.send(goal_message(piece))
        deadline = time.monotonic() + piece.duration + GOAL_SLACK
        try:
            while True:
                try:
                    result = self._goal.wait(TICK, poll=self._poll)
                    break
                except TimeoutError:
                    if self._lost_vacuum is not None:
                        self._goal.cancel()
                        return Outcome("suction_lost", f"vacuum lost while carrying "
                                       f"{self._holding} in {piece.name}: "
                                       f"{self._lost_vacuum:.1f} kPa")
                    if time.monotonic() > deadline:
                        self._goal.cancel()
                        raise RobotFault(f"the arm's goal ({piece.name}) has not ended "
                                         f"{GOAL_SLACK:g} s after its {piece.duration:.1f} s"
                                         ) from None
                    yield
        except ActionSilentError as exc:
            self._goal.cancel()
            raise RobotFault(f"the arm controller is silent: {exc}") from None
        except BridgeError as exc:
            raise RobotFault(f"lost the ROS bridge: {exc}") from None
        finally:
            if carrying and self.valve is not None:
                self.valve.unwatch()
        self._goal = None
        return self._judge(result, piece)

    def _poll(self) -> None:
        self._watch()
        if self._lost_vacuum is not None:
            raise TimeoutError  # leave wait() now: _follow cancels and reports the loss

    def _on_vacuum_loss(self, pressure: float) -> None:
        self._lost_vacuum = pressure

    def _judge(self, result, piece: Piece) -> Outcome | None:
        """What a goal's result means (None: it succeeded); every other result is logged,
        the arm's way home included (the tree records only the actions' outcomes)."""
        outcome = self._meaning(result, piece)
        if outcome is not None:
            self.log(f"fetch: {outcome.status}: {outcome.reason}")
        return outcome

    def _meaning(self, result, piece: Piece) -> Outcome | None:
        code = int((result.result or {}).get("error_code", 0) or 0)
        if result.status == SUCCEEDED and code == 0:
            return None
        what = describe_error(result.result or {})
        # A run-stop aborts the goal; robot_state may tell of it a moment after the result.
        self._robot_state.get(timeout=3 * self.fc.bridge_timeout, newer=True)
        if self._runstopped():
            return Outcome("run_stopped", f"run-stopped in {piece.name}: {what}")
        if result.status == PREEMPTED:
            return Outcome("preempted", f"the arm's goal was preempted in {piece.name}")
        if result.status in (ABORTED, REJECTED) and code in PLANNING_CODES:
            return Outcome(KINEMATIC_FAILURE, f"kinematic failure in {piece.name}: the "
                           f"controller refused the goal: {what}", segment=piece.name)
        return Outcome("aborted", f"the controller stopped the arm in {piece.name}: {what}")

    def _torso_to(self, height: float) -> Generator[None, None, None]:
        q, torso = self._read_joints()
        if abs(torso - height) < 2e-3:
            return
        timing = torso_move(torso, height, self.config.motion.sample_period)
        path = np.column_stack((timing.positions[:, 0], np.repeat(q[None], len(timing.times),
                                                                  axis=0)))
        outcome = yield from self._follow(Piece("torso", timing.times, path), carrying=False)
        if outcome is not None:
            raise RobotFault(f"the torso could not move to {height:.3f} m: {outcome.reason}")

    # --- the valve -----------------------------------------------------------------------

    def _vacuum_on(self, action: Action) -> Generator[None, None, Outcome | None]:
        assert self.valve is not None
        yield
        try:
            seal = self.valve.vacuum_on()
        except ValveError as exc:
            raise RobotFault(f"the suction valve did not switch on: {exc}") from None
        self._check()
        if not seal.ok:
            outcome = Outcome("suction_lost", f"no seal on {action.object_id}: {seal.reason}")
            return (yield from self._recover(outcome))
        self._holding = action.object_id
        return None

    def _vacuum_off(self, action: Action) -> Generator[None, None, None]:
        """The placement: the only step that lets go of a held object."""
        assert self.valve is not None
        self.log(f"fetch: vacuum off: placing {action.object_id}")
        self._valve_off()
        deadline = time.monotonic() + self.fc.release_s
        while self.valve.holding and time.monotonic() < deadline:
            self._check()
            time.sleep(POLL)
            yield
        self._holding = None
        if self.valve.holding:
            self.log(f"fetch: {action.object_id} still on the cup {self.fc.release_s:g} s after "
                     "the vacuum went off")

    def _valve_off(self) -> None:
        assert self.valve is not None
        try:
            self.valve.vacuum_off()
        except ValveError as exc:
            raise RobotFault(f"the suction valve did not switch off: {exc}") from None

    def _release_if_empty(self) -> Generator[None, None, None]:
        """Switch the vacuum off after a failed grasp or a loss, once the valve says the cup
        holds nothing (so nothing can fall)."""
        if self.valve is None or not self.valve.commanded:
            return
        deadline = time.monotonic() + self.fc.release_s
        while self.valve.holding and time.monotonic() < deadline:
            time.sleep(POLL)
            yield
        if not self.valve.holding:
            self.log(f"fetch: vacuum off: the cup holds nothing ({self.valve.pressure_kpa:.1f} "
                     "kPa)")
            self._valve_off()
            self._holding = None

    # --- base, head, camera --------------------------------------------------------------

    def _drive_to(self, goal: np.ndarray) -> Generator[None, None, None]:
        """Turn towards the goal, drive straight (backwards when it lies behind), turn to its
        heading; cmd_vel at 1 / POLL Hz from the odom feedback."""
        tol = self.fc.drive_tolerance
        turn_tol = tol / 0.3
        for phase in ("aim", "drive", "turn"):
            last_yield = time.monotonic()
            best, since = math.inf, time.monotonic()
            while True:
                self._check()
                if self._runstopped():
                    self._stop_base()
                    yield from self._wait_runstop()
                    since = time.monotonic()
                base = self._base_in_odom()
                d = goal[:2, 3] - base[:2, 3]
                dist = float(np.hypot(*d))
                yaw = frames.yaw_of(base)
                if phase == "turn" or dist < tol:
                    error = math.remainder(frames.yaw_of(goal) - yaw, math.tau)
                    if phase != "turn":
                        break
                    if abs(error) < turn_tol:
                        break
                    v = 0.0
                else:
                    bearing = math.atan2(d[1], d[0])
                    back = abs(math.remainder(bearing - yaw, math.tau)) > math.pi / 2
                    error = math.remainder(bearing + (math.pi if back else 0.0) - yaw, math.tau)
                    if phase == "aim" and abs(error) < turn_tol:
                        break
                    # Proportional, so that it settles without overshooting its tolerance.
                    v = 0.0 if phase == "aim" else (-1 if back else 1) * min(
                        self.fc.base_max_speed, 1.5 * dist + 0.2 * tol)
                # What the phase reduces: the distance, or the heading error (0.3 m per rad).
                off = dist if phase == "drive" else 0.3 * abs(error)
                if off < best - tol:
                    best, since = off, time.monotonic()
                elif time.monotonic() - since > DRIVE_STALL:
                    self._stop_base()
                    raise RobotFault(f"the base made no progress for {DRIVE_STALL:g} s in its "
                                     f"{phase} ({100 * dist:.1f} cm from its goal): blocked, or "
                                     f"{self.fc.cmd_vel_topic} does not reach it")
                w = float(np.clip(1.5 * error, -self.fc.base_max_turn, self.fc.base_max_turn))
                self._cmd_vel({"linear": {"x": v, "y": 0.0, "z": 0.0},
                               "angular": {"x": 0.0, "y": 0.0, "z": w}})
                time.sleep(POLL)
                if time.monotonic() - last_yield >= TICK:
                    last_yield = time.monotonic()
                    yield
            self._stop_base()

    def _stop_base(self) -> None:
        self._cmd_vel({"linear": {"x": 0.0, "y": 0.0, "z": 0.0},
                       "angular": {"x": 0.0, "y": 0.0, "z": 0.0}})

    def _point_head(self) -> Generator[None, None, None]:
        target = self.calibration.odom_shelf @ np.array([*SHELF_CENTRE, 1.0])
        goal = self.head.send({"target": {"header": {"seq": 0, "stamp": {"secs": 0, "nsecs": 0},
                                                     "frame_id": self.fc.odom_frame},
                                          "point": dict(zip("xyz", map(float, target[:3]),
                                                            strict=True))},
                               "pointing_axis": {"x": 1.0, "y": 0.0, "z": 0.0},
                               "pointing_frame": "", "min_duration": {"secs": 0, "nsecs": 0},
                               "max_velocity": 1.0})
        deadline = time.monotonic() + HEAD_TIMEOUT
        while True:
            try:
                result = goal.wait(TICK, poll=self._check)
                break
            except TimeoutError:
                if time.monotonic() > deadline:
                    goal.cancel()
                    raise RobotFault(f"the head did not point within {HEAD_TIMEOUT:g} s"
                                     ) from None
                yield
            except ActionSilentError as exc:
                raise RobotFault(f"the head controller is silent: {exc}") from None
        if result.status != SUCCEEDED:
            raise RobotFault(f"the head could not point at the shelf: {result.text}")

    def _snapshot(self) -> Observation:
        fc = self.fc
        topics = {fc.rgb_topic: "sensor_msgs/Image", fc.depth_topic: "sensor_msgs/Image",
                  fc.camera_info_topic: "sensor_msgs/CameraInfo"}
        try:
            msgs = self.bridge.snapshot(topics, timeout=SNAPSHOT_TIMEOUT, match=same_stamp)
        except BridgeError as exc:
            self._check()
            raise RobotFault(f"no camera frame: {exc}") from None
        header = msgs[fc.depth_topic].get("header") or {}
        stamp = header.get("stamp") or {}
        taken = float(stamp.get("secs", 0)) + 1e-9 * float(stamp.get("nsecs", 0))
        deadline = time.monotonic() + SNAPSHOT_TIMEOUT
        while True:  # the camera's pose at the image's time: tf from then or later
            try:
                odom_camera = self.tf.lookup(fc.odom_frame, header.get("frame_id", ""), taken)
                break
            except TfError as exc:
                if time.monotonic() > deadline:
                    raise RobotFault(f"the camera's pose: {exc}") from None
                self._check()
                time.sleep(0.01)
        shelf_camera = np.linalg.inv(self.calibration.odom_shelf) @ odom_camera
        try:
            return observation(msgs[fc.rgb_topic], msgs[fc.depth_topic],
                               msgs[fc.camera_info_topic], shelf_camera,
                               fc.image_decimation,
                               (fc.rgb_topic, fc.depth_topic, fc.camera_info_topic))
        except FrameError as exc:
            raise RobotFault(f"unusable camera frame: {exc}") from None

    def _wait_runstop(self) -> Generator[None, None, None]:
        if not self._runstopped():
            return
        self.log(f"fetch: run-stopped: waiting up to {self.fc.runstop_wait:g} s for the "
                 "release (Ctrl-C stops the trial)")
        deadline = time.monotonic() + self.fc.runstop_wait
        while self._runstopped():
            self._check()
            if time.monotonic() > deadline:
                raise RobotFault(f"run-stopped for {self.fc.runstop_wait:g} s")
            time.sleep(POLL)
            yield
        self.log("fetch: run-stop released: going on")

    def _record(self, action: Action, outcome: Outcome) -> Outcome:
        self.history.append((action, outcome))
        return outcome

