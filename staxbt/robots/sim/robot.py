"""``sim``: the shelf in SAPIEN physics (PhysX on the CPU), a Fetch arm and the bluction tool,
with the :class:`~staxbt.robots.base.Robot` interface.

A step
    :meth:`SimRobot.plan` predicts the guarded move of the action
    (:func:`staxbt.robots.guarded.guarded_move`: the first-order model on the true state, and
    the tool's own contacts; a refusal is returned, not executed), plans it over the base
    stations with every link but the tool kept off the other objects as the latest belief has
    them (:meth:`on_event`), and samples it.
    :meth:`SimRobot.step` advances ``SimConfig.step_chunk`` s of simulated time per call and
    returns None while the motion runs; then the world settles for ``SimConfig.settle_time``
    and the settled poses are compared with the prediction
    (:func:`~staxbt.robots.sim.outcomes.classify`), with every contact of an arm link and an
    object the physics reported on the way.

The physics world is :mod:`staxbt.robots.sim.world`, the state rebuilt from it
:mod:`staxbt.robots.sim.state`, the step's outcome :mod:`staxbt.robots.sim.outcomes` and
SAPIEN's camera :mod:`staxbt.robots.sim.camera`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from staxbt.config import RENDERERS, Config
from staxbt.motion.planner import KinematicFailure, MotionPlan, reset_plan
from staxbt.render.observation import Observation
from staxbt.robots.base import KINEMATIC_FAILURE, Motion, Outcome, ShelfRobot
from staxbt.robots.guarded import guarded_move
from staxbt.robots.reach import (
    ReachFilter,
    StationPlan,
    believed_obstacles,
    plan_action,
    stations,
)
from staxbt.robots.sim.camera import SapienCamera, vulkan_problem
from staxbt.robots.sim.outcomes import classify
from staxbt.robots.sim.state import reconstruct, tilt
from staxbt.robots.sim.world import BODIES, ShelfWorld, SimError
from staxbt.world.action import Action
from staxbt.world.first_order import MoveResult
from staxbt.world.scene import Scene
from staxbt.world.state import ShelfState

GRIP_TOLERANCE = 0.005  # m: the cup grips a top face this close below it
# Physics steps between looks for arm links touching objects (~25 ms at 240 Hz): a link that
# sweeps an object touches it for longer, and reading every step's contacts would double the
# cost of a step.
CONTACT_CHECK_STEPS = 6


@dataclass(frozen=True)
class _Track:
    """A motion sampled for the physics: sample ``times`` (N,) s; per sample the arm joints
    ``q`` (N, 7) rad, the base x (N,) m in the shelf frame, the torso height (N,) m, the vacuum
    (N,) and the segment name; and per physics step the world poses of the tool and of the
    arm's link bodies (:data:`BODIES`: positions (M, B, 3) m, quaternions (M, B, 4) wxyz) and
    the index of the sample it lies in."""

    times: np.ndarray
    q: np.ndarray
    base_x: np.ndarray
    torso: np.ndarray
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
    lost: list[tuple[str, str]] = field(default_factory=list)
    touched: list[tuple[str, str, str]] = field(default_factory=list)  # link, object, segment
    missed: bool = False  # the cup found no top face to grip
    started: tuple[float, float] = (0.0, 0.0)  # wall and CPU clocks, for statistics only


@dataclass(frozen=True)
class _Blocked:
    """A move the first-order model stops at its first contact, before its object moved: a
    step whose outcome is known at planning (the arm is not moved for it)."""

    requested: Action
    outcome: Outcome


@dataclass
class _Reset:
    """The arm's way home, stepped like a motion."""

    plan: MotionPlan
    track: _Track
    step: int = 0


class SimRobot(ShelfRobot):
    """The SAPIEN shelf with the :class:`~staxbt.robots.base.Robot` interface.

    ``fail_plans`` injects faults: the next that many plans that the first-order model accepts
    fail with a synthetic kinematic failure in the "transit" segment (for testing recovery).
    """

    name = "sim"

    def __init__(self, config: Config, scene: Scene, *, renderer: str | None = None,
                 fail_plans: int = 0) -> None:
        super().__init__(config, scene)
        # None: the configured one ([sim] renderer, which --renderer sets).
        self.renderer = _check_renderer(config.sim.renderer if renderer is None else renderer)
        self.fail_plans = fail_plans
        self.stations = stations(config)
        self.station = 0
        self.q = self.stations.home.copy()
        self._objects = {o.id: o for o in scene.state.all_objects()}
        self.world = ShelfWorld(config, scene.state, self.stations,
                                render=self.renderer == "sapien")
        self._sapien_camera = (SapienCamera(self.world, config, self.sensing_camera, self._objects)
                               if self.renderer == "sapien" else None)
        self._place_arm(self.station, self.q)
        self.world.settle(config.sim.settle_time)
        self.state, self._toppled = self._read_state()
        # Per executed action, from plan() to its outcome (statistics only, never decisions):
        self.action_wall_s: list[float] = []  # wall-clock seconds
        self.action_cpu_s: list[float] = []  # this process's CPU seconds
        self.sim_time = 0.0  # s of simulated time spent executing
        self._run: _Execution | _Reset | _Blocked | None = None

    # --- the Robot interface -------------------------------------------------------------

    def observe(self) -> Observation:
        """An RGB-D frame: of the physics by SAPIEN's camera (renderer "sapien"), else of the
        true state by the project's ray caster."""
        if self._sapien_camera is not None:
            return self.deliver(self._sapien_camera.observe(self.state))
        return super().observe()

    @property
    def reach_filter(self) -> ReachFilter:
        """The arm's filter of a policy's candidates, from the belief."""
        return ReachFilter(self.config)

    def plan(self, action: Action) -> Motion | Outcome:
        """Predict, then plan the arm's motion; a refusal or kinematic failure is an Outcome."""
        started = (time.perf_counter(), time.process_time())
        perceived, action = action, self.resolve(action)
        executed, prediction = guarded_move(action, self.state, self.config)
        if prediction.status == "blocked":  # a step, as on foss: ExecuteMotion reports it
            return Motion(perceived, plan=_Blocked(action, Outcome.of_move(prediction)))
        if not prediction.moved:
            return self._record(action, Outcome.of_move(prediction))
        if self.fail_plans > 0:
            self.fail_plans -= 1
            return self._record(action, Outcome(KINEMATIC_FAILURE, "kinematic failure in "
                                                "transit: injected fault", segment="transit"))
        obj = self.state.get(action.object_id)
        result = plan_action(executed, obj, self.config, self.station, self.q,
                             believed_obstacles(self.belief, perceived.object_id))
        if isinstance(result, KinematicFailure):
            return self._record(action, Outcome.of_failure(result))
        track = self._track(result)
        run = _Execution(action, executed, self.state, prediction, result.station, result.plan,
                         track, started=started)
        return Motion(perceived, float(track.times[-1]), run)

    def start(self, motion: Motion) -> None:
        """Begin executing a motion returned by :meth:`plan` (nothing moves until step())."""
        if self._run is not None:
            raise RuntimeError("start() while a motion runs")
        if isinstance(motion.plan, _Blocked):
            self._run = motion.plan
            return
        if not isinstance(motion.plan, _Execution) or motion.plan.step:
            raise RuntimeError("start() needs a fresh motion from this robot's plan()")
        self._run = motion.plan

    def step(self) -> Outcome | None:
        """Advance the motion (or the reset) by ``SimConfig.step_chunk`` s; its outcome once it
        has ended (and, for an action, the world has settled)."""
        run = self._run
        if run is None:
            raise RuntimeError("step() without a started motion")
        if isinstance(run, _Blocked):
            self._run = None
            return self._record(run.requested, run.outcome)
        chunk = max(1, round(self.config.sim.step_chunk / self.world.dt))
        end = min(run.step + chunk, run.track.steps)
        for k in range(run.step, end):
            self._physics_step(run.track, k, run if isinstance(run, _Execution) else None)
        run.step = end
        if run.step < run.track.steps:
            return None
        self._run = None
        if isinstance(run, _Reset):
            self.q = run.plan.final_q
            self.sim_time += run.track.times[-1]
            return Outcome("done", f"arm home after {run.track.times[-1]:.1f} s")
        return self._finish(run)

    def _finish(self, run: _Execution) -> Outcome:
        """Settle the world and judge the action against the first-order prediction."""
        self.world.release()
        self.world.settle(self.config.sim.settle_time)
        self.station, self.q = run.station, run.plan.final_q
        self.sim_time += run.track.times[-1] + self.config.sim.settle_time
        self.state, tilted = self._read_state()
        tilts = {oid: angle for oid, angle in tilted.items() if oid not in self._toppled}
        self._toppled = tilted
        outcome = classify(run.action, run.before, run.prediction, self.state, tilts, run.lost,
                           run.missed, self.config.sim, run.touched)
        self.action_wall_s.append(time.perf_counter() - run.started[0])
        self.action_cpu_s.append(time.process_time() - run.started[1])
        return self._record(run.requested, outcome)

    def start_reset(self) -> None:
        """Begin moving the arm home (out of the shelf, then in joint space); step() runs it."""
        if self._run is not None:
            raise RuntimeError("start_reset() while a motion runs")
        home = reset_plan(self.q, self.stations.arms[self.station], self.config)
        self._run = _Reset(home, self._track(StationPlan(self.station, home)))

    # --- ground truth (evaluation and the oracle only) -----------------------------------

    def holding(self) -> str | None:
        """The object attached to the suction cup now (None between actions)."""
        return self.world.held

    def tool_pose(self) -> np.ndarray:
        """The tool's TCP pose in the shelf frame (4x4), as the physics has it."""
        pose = self.world.tool.entity_pose.to_transformation_matrix().astype(float)
        pose[2, 3] -= self.world.elevation
        return pose

    def frames(self) -> dict[str, np.ndarray]:
        """Every arm link where the motion has put it and the tool ("tool") as the physics
        has it (shelf frame, 4x4)."""
        return {**self.world.link_poses(), "tool": self.tool_pose()}

    # --- internals -----------------------------------------------------------------------

    def _read_state(self) -> tuple[ShelfState, dict[str, float]]:
        """The state rebuilt from the physics, and the objects tilted more than
        ``SimConfig.topple_angle`` now, with how much (rad)."""
        poses = self.world.poses()
        bounds = {oid: self.world.bounds(oid) for oid in poses}
        limit = math.radians(self.config.sim.topple_angle)
        angles = {oid: tilt(p) for oid, p in poses.items()}
        return (reconstruct(self.state, self._objects, poses, bounds),
                {oid: a for oid, a in angles.items() if a > limit})

    def _place_arm(self, station: int, q: np.ndarray) -> None:
        arm = self.stations.arms[station]
        self.world.place_arm(arm.base_pose, arm.placement.torso, q)

    def _track(self, planned: StationPlan) -> _Track:
        """Sample the move to the plan's station (the base drives, the torso moves) and the
        plan."""
        period = self.config.motion.sample_period
        arms = self.stations
        joints = planned.plan.joints
        names = [planned.plan.segments[i].name for i in joints.segment]
        q, vacuum = joints.q, joints.vacuum
        to = arms.placements[planned.station]
        base_x, torso = np.full(len(q), to.x), np.full(len(q), to.torso)
        poses = [arms.arms[planned.station].poses_of(qk, BODIES) for qk in q]
        if planned.station != self.station:
            xs, hs = self._station_move(planned.station)
            start = arms.arms[self.station].poses_of(self.q, BODIES)
            frm = arms.placements[self.station]
            shifted = [start.copy() for _ in xs]
            for pose, x, h in zip(shifted, xs, hs, strict=True):
                # Every body hangs off the torso, which lifts along the base's (the shelf's) z.
                pose[:, 0, 3] += x - frm.x
                pose[:, 2, 3] += h - frm.torso
            n = len(xs)
            q = np.concatenate((np.repeat(self.q[None], n, axis=0), q))
            vacuum = np.concatenate((np.zeros(n, dtype=bool), vacuum))
            base_x, torso = np.concatenate((xs, base_x)), np.concatenate((hs, torso))
            poses = shifted + poses
            names = ["drive"] * n + names
        times = np.arange(len(q)) * period
        return _sample(times, q, base_x, torso, vacuum, tuple(names), np.array(poses),
                       self.world.dt, self.world.elevation)

    def _station_move(self, station: int) -> tuple[np.ndarray, np.ndarray]:
        """Base x and torso height (m) at each sample of the move to ``station``, its last
        sample excluded: the base drives with a smooth start and stop while the torso follows
        its ruckig profile."""
        arms, period = self.stations, self.config.motion.sample_period
        frm, to = arms.placements[self.station], arms.placements[station]
        lift = arms.torso_move(self.station, station).positions[:, 0]
        drive = arms.drive_time(self.station, station)
        driving = max(1, math.ceil(drive / period)) if drive > 0 else 0
        k = np.arange(max(driving, len(lift) - 1, 1))
        s = np.minimum(k / driving, 1.0) if driving else np.ones(len(k))
        xs = frm.x + (to.x - frm.x) * (3 * s**2 - 2 * s**3)
        hs = lift[np.minimum(k, len(lift) - 1)]
        return xs, hs

    def _physics_step(self, track: _Track, k: int, run: _Execution | None = None) -> None:
        sample = int(track.sample[k])
        if k == 0 or sample != track.sample[k - 1]:
            self._on_sample(track, sample, run)
        self.world.step(track.positions[k, 0], track.quaternions[k, 0],
                        track.positions[k, 1:], track.quaternions[k, 1:])
        if run is not None and k % CONTACT_CHECK_STEPS == 0:
            for link, oid in self.world.arm_contacts():
                if not any(t[:2] == (link, oid) for t in run.touched):
                    run.touched.append((link, oid, track.segments[sample]))
        if run is not None and self.world.held is not None:
            error = self.world.hold_error()
            if error > self.config.sim.suction_break:
                run.lost.append((self.world.held, f"pulled {error * 100:.1f} cm off the cup in "
                                 f"{track.segments[sample]}"))
                self.world.release()

    def _on_sample(self, track: _Track, sample: int, run: _Execution | None) -> None:
        """Joints and base to this sample; the vacuum switched where it changes."""
        base = self.stations.arms[self.station].base_pose.copy()
        base[0, 3] = track.base_x[sample]
        self.world.place_arm(base, track.torso[sample], track.q[sample])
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


def _sample(times: np.ndarray, q: np.ndarray, base_x: np.ndarray, torso: np.ndarray,
            vacuum: np.ndarray, names: tuple[str, ...], poses: np.ndarray, dt: float,
            elevation: float) -> _Track:
    """Body poses (``poses`` (N, B, 4, 4), shelf frame) at every physics step, linear
    (positions) and normalised-linear (orientations) between the trajectory's samples."""
    steps = max(1, math.ceil(times[-1] / dt - 1e-9))
    t = np.minimum(np.arange(1, steps + 1) * dt, times[-1])
    index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    nxt = np.minimum(index + 1, len(times) - 1)
    span = np.where(nxt > index, times[nxt] - times[index], 1.0)
    w = ((t - times[index]) / span)[:, None, None]
    positions = poses[:, :, :3, 3] + (0.0, 0.0, elevation)
    n, b = poses.shape[:2]
    xyzw = Rotation.from_matrix(poses[:, :, :3, :3].reshape(-1, 3, 3)).as_quat().reshape(n, b, 4)
    wxyz = np.concatenate((xyzw[..., 3:], xyzw[..., :3]), axis=2)
    # Keep neighbouring quaternions in one hemisphere so that blending them never flips.
    signs = np.sign(np.sum(wxyz[1:] * wxyz[:-1], axis=2))
    signs[signs == 0] = 1.0
    wxyz[1:] *= np.cumprod(signs, axis=0)[:, :, None]
    p = (1 - w) * positions[index] + w * positions[nxt]
    quat = (1 - w) * wxyz[index] + w * wxyz[nxt]
    quat /= np.linalg.norm(quat, axis=2, keepdims=True)
    return _Track(times, q, base_x, torso, vacuum, names, p.astype(np.float32),
                  quat.astype(np.float32), index)


def _check_renderer(renderer: str) -> str:
    """The project's ray caster always works; SAPIEN's camera needs a Vulkan device."""
    if renderer == "project":
        return renderer
    if renderer not in RENDERERS:
        raise SimError(f"unknown renderer {renderer!r}: choose one of {', '.join(RENDERERS)}")
    problem = vulkan_problem()
    if problem is not None:
        raise SimError(f"renderer 'sapien' needs a Vulkan device: {problem}; use "
                       "renderer='project' (the project's ray caster)")
    return renderer


