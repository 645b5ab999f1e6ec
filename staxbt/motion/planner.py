"""Motion planning for one action: a timed joint trajectory of the Fetch arm, or the reason why
there is none.

:func:`plan` turns an action into the bluction tool's path (:mod:`staxbt.motion.path`), solves
inverse kinematics along every straight segment, times it with ruckig and checks it:

1. IK at knots every ``[motion] ik_step`` of path length, each seeded with the previous knot's
   solution extrapolated by the last step; every knot is checked against the shelf and,
   for every link but the tool, against the other objects as the robot believes them (their
   outer prisms: never hidden truth; the tool's own contacts are the physics'). The
   path's first pose is solved from the current joint state, and if the path cannot be
   followed from that solution, from other seeds (home, home mirrored, fixed seeds): up to
   ``max_start_attempts`` distinct starting solutions, and no more once the path meets a
   point where IK from none of the seeds finds a solution (every start would end there).
2. Between knots the joints follow a shape-preserving cubic (PCHIP) in path length; the tool's
   pose at every knot midpoint is checked by forward kinematics, and where it strays from the
   line by more than ``interpolation_tolerance`` an IK knot is added there, so the
   interpolation stands for the straight line it replaces.
3. Each segment is timed along its length under the tool's Cartesian limits; if the joints
   would then move faster than their velocity limits (finite differences of the sampled
   trajectory), the segment is retimed with the Cartesian limits scaled down, at most
   ``max_retimes`` times.
4. A joint-space transit (7-DoF ruckig under the joint limits) joins the current joint state
   to the path's first pose.

Whatever fails — an unreachable pose, a limit that cannot be met, a link that would hit the
shelf or a believed object — comes back as a :class:`KinematicFailure` naming the segment, a
value for the behaviour tree to route, never an exception. :func:`reset_plan` takes the arm
home from anywhere.

Units: seconds, metres, radians; positions in the shelf frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import PchipInterpolator

from staxbt.config import DEFAULT, Config
from staxbt.motion.collision import ShelfBox, ShelfCollider
from staxbt.motion.kinematics import FetchArm, rotation_angle
from staxbt.motion.path import Segment, as_point, entry_y, tool_path
from staxbt.motion.timing import CartesianLimits, Timing, time_joint_move, time_path
from staxbt.motion.tool import WORKING_ROTATION, working_pose
from staxbt.world.action import Action
from staxbt.world.objects import ShelfObject

_NO_IK = "no IK solution"  # the knot failure that says the point is out of reach
_VELOCITY_TOLERANCE = 1e-6  # rad/s: finite-difference noise allowed over a limit
_RETIME_MARGIN = 0.95  # retime to this fraction of the limit, not onto it


@dataclass(frozen=True)
class KinematicFailure:
    """Why an action has no motion: the segment, a reason, and where along it (the sample
    index within that segment's timed samples, and the TCP position, when known)."""

    segment: str
    reason: str
    sample_index: int | None = None
    position: tuple[float, float, float] | None = None

    def describe(self) -> str:
        return f"kinematic failure in {self.segment}: {self.reason}"


@dataclass(frozen=True)
class JointTrajectory:
    """Arm joints sampled in time: times (T,) s, q (T, 7) rad in ARM_JOINTS order, vacuum (T,)
    True while suction is on, segment (T,) index into the plan's segments."""

    times: np.ndarray
    q: np.ndarray
    vacuum: np.ndarray
    segment: np.ndarray


@dataclass(frozen=True)
class ToolTrajectory:
    """The TCP in the shelf frame at the joint trajectory's times: positions (T, 3) m,
    rotations (T, 3, 3)."""

    times: np.ndarray
    positions: np.ndarray
    rotations: np.ndarray


@dataclass(frozen=True)
class MotionPlan:
    """A checked, timed motion: its segments, the joint and tool trajectories sampled at
    MotionConfig.sample_period, and the speed scale each segment was timed at. For
    :func:`plan` segment 0 is the joint-space "transit" to the path's entry pose; for
    :func:`reset_plan` an optional straight "withdraw" out of the shelf, then "home"."""

    segments: tuple[Segment, ...]
    joints: JointTrajectory
    tool: ToolTrajectory
    speed_scales: tuple[float, ...] = field(default=())  # per segment, 1.0 = the tool's limits

    @property
    def duration(self) -> float:
        return float(self.joints.times[-1])

    @property
    def final_q(self) -> np.ndarray:
        return self.joints.q[-1]


@dataclass
class _Piece:
    """One timed segment before assembly."""

    segment: Segment
    times: np.ndarray  # from 0
    q: np.ndarray
    tool_positions: np.ndarray
    tool_rotations: np.ndarray
    speed_scale: float = 1.0


class _PlanError(Exception):
    """Internal: carries a KinematicFailure out of the nested search (never leaves here)."""

    def __init__(self, failure: KinematicFailure, progress: float,
                 unsolved: np.ndarray | None = None) -> None:
        super().__init__(failure.describe())
        self.failure = failure
        self.progress = progress  # segments completed plus the fraction of the failing one
        self.unsolved = unsolved  # the path point IK found no solution at, if that was it


# --- public API --------------------------------------------------------------------------


def plan(action: Action, obj: ShelfObject, arm: FetchArm, config: Config = DEFAULT,
         current_q: np.ndarray | None = None,
         obstacles: Sequence[ShelfBox] = ()) -> MotionPlan | KinematicFailure:
    """The motion for ``action`` on ``obj`` from joint state ``current_q`` (home if None),
    every link but the tool clear of ``obstacles`` (the other objects, as believed)."""
    start_q = arm.home if current_q is None else np.asarray(current_q, dtype=float)
    try:
        segments = tool_path(action, obj, config)
    except ValueError as exc:
        return KinematicFailure("path", str(exc))
    # In the transit the tool must not meet any believed object either, the moved one included.
    tool = arm.tool_collider([*obstacles, ShelfBox.of_prism(obj.id, obj.prism)])
    checks = _Checks(arm, arm.object_collider(list(obstacles)) if obstacles else None,
                     tool if obstacles else None)
    entry = working_pose(segments[0].start)
    best: _PlanError | None = None
    rejected: list[str] = []  # why the entry pose's solutions were refused
    for first in _start_solutions(checks, entry, start_q, rejected,
                                  config.motion.max_start_attempts):
        try:
            return _plan_from(segments, first, start_q, checks, config)
        except _PlanError as failed:
            if best is None or failed.progress > best.progress:
                best = failed
            if failed.unsolved is not None and not _solvable(arm, failed.unsolved, start_q):
                break  # every path passes there, and no seed reaches it: no start will
    if best is None:
        why = f" (the first: {rejected[0]})" if rejected else ""
        return KinematicFailure(segments[0].name, "no collision-free IK solution for the entry "
                                f"pose {_fmt(segments[0].start)}{why}", 0, segments[0].start)
    return best.failure


def reset_plan(current_q: np.ndarray, arm: FetchArm, config: Config = DEFAULT) -> MotionPlan:
    """Back to ``arm.home`` from anywhere: first straight out of the shelf along +y when the
    tool is inside it in the working orientation (if IK allows), then a joint-space move."""
    q = np.asarray(current_q, dtype=float)
    pieces: list[_Piece] = []
    withdraw = _withdraw_segment(q, arm, config)
    if withdraw is not None:
        try:
            knots_s, knots_q = _track(withdraw, q, arm, config, None)
            pieces.append(_time_line(withdraw, knots_s, knots_q, arm, config))
            q = pieces[-1].q[-1]
        except _PlanError:
            pass  # no straight way out: the joint move alone takes the arm home
    pieces.append(_joint_move("home", q, arm.home, arm, config, None))
    return _assemble(pieces)


# --- what every configuration is checked against -----------------------------------------


@dataclass(frozen=True)
class _Checks:
    """The arm and the believed objects (None: none) that its links must clear."""

    arm: FetchArm
    objects: ShelfCollider | None = None
    tool: ShelfCollider | None = None  # the tool against every believed object
    transit: bool = False  # check ``tool`` too: the joint-space transit, where nothing is touched

    def contact(self, q: np.ndarray) -> str | None:
        """Why ``q`` touches the shelf or a believed object, or None."""
        hit = self.arm.contact(q, self.objects, self.tool if self.transit else None)
        if hit is None:
            return None
        link, part, shelf = hit
        return f"{link} hits the shelf's {part}" if shelf else \
            f"{link} would hit {part} (as believed)"


# --- the search over start seeds ---------------------------------------------------------


def _start_solutions(checks: _Checks, pose: np.ndarray, start_q: np.ndarray,
                     rejected: list[str], attempts: int) -> Iterator[np.ndarray]:
    """Distinct collision-free IK solutions for a path's first pose, at most ``attempts``,
    found lazily (most paths need only the first): seeded by the current
    state, home, home mirrored, then fixed seeds spread over the joint ranges, because the
    arm's reachable set in front of the shelf has several branches. The contacts of the
    solutions refused are appended to ``rejected``."""
    arm = checks.arm
    found: list[np.ndarray] = []
    for seed in arm.seeds(start_q):
        q = arm.ik(pose, seed)
        if q is None:
            continue
        if (contact := checks.contact(q)) is not None:
            rejected.append(contact)
            continue
        if all(np.max(np.abs(q - other)) > 0.1 for other in found):
            found.append(q)
            yield q
            if len(found) == attempts:
                return


def _plan_from(segments: list[Segment], first: np.ndarray, start_q: np.ndarray,
               checks: _Checks, config: Config) -> MotionPlan:
    arm = checks.arm
    knots = []
    q = first
    for i, segment in enumerate(segments):
        try:
            knots_s, knots_q = _track(segment, q, arm, config, checks)
        except _PlanError as failed:
            failed.progress += i + 1
            raise
        knots.append((knots_s, knots_q))
        q = knots_q[-1]
    try:
        pieces = [_joint_move("transit", start_q, first, arm, config,
                              replace(checks, transit=True))]
    except _PlanError as failed:
        failed.progress += len(segments) + 1
        raise
    for i, (segment, (knots_s, knots_q)) in enumerate(zip(segments, knots, strict=True)):
        try:
            pieces.append(_time_segment(segment, knots_s, knots_q, arm, config))
        except _PlanError as failed:
            failed.progress += len(segments) + 2 + i
            raise
    return _assemble(pieces)


# --- IK along a segment -----------------------------------------------------------------


def _track(segment: Segment, q: np.ndarray, arm: FetchArm, config: Config,
           checks: _Checks | None) -> tuple[np.ndarray, np.ndarray]:
    """IK knots along a segment from joint state ``q`` (which must be at its start): path
    lengths (K,) and joints (K, 7); every knot checked by ``checks`` (None: unchecked)."""
    length = segment.length
    n = max(1, math.ceil(length / config.motion.ik_step)) if length > 0 else 0
    s = np.linspace(0.0, length, n + 1)
    start, end = np.array(segment.start), np.array(segment.end)
    qs = [q]
    for k in range(1, len(s)):
        reason, nxt = _knot(segment, s[k], qs, arm, checks, config.motion.max_knot_joint_step)
        if reason is not None:
            position = start + (end - start) * (s[k] / length)
            raise _failure(segment, f"{reason} at {_fmt(position)}", s[k], position, config,
                           unsolved=reason == _NO_IK)
        qs.append(nxt)
    return _refine(segment, s, np.array(qs), arm, config)


def _knot(segment: Segment, s_k: float, history: list[np.ndarray], arm: FetchArm,
          checks: _Checks | None, max_step: float) -> tuple[str | None, np.ndarray | None]:
    """IK at path length ``s_k``, predicted from the last two knots; (reason, None) on failure
    (also when a joint would jump more than ``max_step`` from the last knot)."""
    start, end = np.array(segment.start), np.array(segment.end)
    position = start + (end - start) * (s_k / segment.length)
    # Predict the next solution from the last step: the IK then converges in 1-2 steps.
    last = history[-1]
    guess = 2 * last - history[-2] if len(history) > 1 else last
    q = arm.ik(working_pose(position), np.clip(guess, arm.limits.lower, arm.limits.upper))
    if q is None:
        return _NO_IK, None
    if np.max(np.abs(q - last)) > max_step:
        return "the arm would jump between IK branches (near a singularity)", None
    if checks is not None and (contact := checks.contact(q)) is not None:
        return contact, None
    return None, q


def _solvable(arm: FetchArm, position: np.ndarray, start_q: np.ndarray) -> bool:
    """Whether IK finds the working pose at ``position`` from any of the arm's seeds."""
    pose = working_pose(position)
    return any(arm.ik(pose, seed) is not None for seed in arm.seeds(start_q))


def _failure(segment: Segment, reason: str, s: float, position: np.ndarray,
             config: Config, unsolved: bool = False) -> _PlanError:
    """A failure at path length ``s`` along a segment (``unsolved``: IK found no solution
    there); the sample index is that of the segment's timing at the tool's full speed."""
    timing = time_path(segment.length, CartesianLimits.from_config(config.motion),
                       config.motion.sample_period)
    index = int(np.searchsorted(timing.positions[:, 0], s - 1e-12))
    where = s / segment.length if segment.length > 0 else 1.0
    return _PlanError(KinematicFailure(segment.name, reason, index, as_point(position)), where,
                      position if unsolved else None)


# --- timing -------------------------------------------------------------------------------


def _time_segment(segment: Segment, knots_s: np.ndarray, knots_q: np.ndarray, arm: FetchArm,
                  config: Config) -> _Piece:
    if segment.mode == "dwell":
        steps = max(1, round(config.motion.vacuum_dwell / config.motion.sample_period))
        times = np.arange(steps + 1) * config.motion.sample_period
        return _Piece(segment, times, np.repeat(knots_q[-1:], len(times), axis=0),
                      np.repeat([segment.start], len(times), axis=0),
                      np.repeat(WORKING_ROTATION[None], len(times), axis=0))
    return _time_line(segment, knots_s, knots_q, arm, config)


def _time_line(segment: Segment, knots_s: np.ndarray, knots_q: np.ndarray, arm: FetchArm,
               config: Config) -> _Piece:
    """Time a straight segment, retiming it slower while its joints outrun their limits."""
    spline = _joint_spline(knots_s, knots_q)
    limits = CartesianLimits.from_config(config.motion)
    scale = 1.0
    retimes = config.motion.max_retimes
    for attempt in range(retimes + 1):
        timing = time_path(segment.length, limits.scaled(scale), config.motion.sample_period)
        q = spline(timing.positions[:, 0])
        ratio = _velocity_ratio(timing.times, q, arm)
        if ratio <= 1.0 + _VELOCITY_TOLERANCE:
            break
        if attempt == retimes:
            worst = arm.joint_names[int(np.argmax(_joint_speeds(timing.times, q, arm)))]
            raise _PlanError(KinematicFailure(segment.name, f"{worst} would exceed its velocity "
                                           f"limit even at {scale:.0%} of the tool's speed"),
                          0.0)
        # Scaling v, a, j by k, k², k³ slows the same motion by 1/k, so every joint speed
        # scales by k: one retime is usually enough.
        scale *= _RETIME_MARGIN / ratio
    if not arm.within_limits(q):
        index = int(np.argmax(np.any((q < arm.limits.lower) | (q > arm.limits.upper), axis=1)))
        raise _PlanError(KinematicFailure(segment.name, "the joints leave their position limits "
                                       "between IK knots", index), 0.0)
    return _Piece(segment, timing.times, q, _line_positions(segment, timing),
                  np.repeat(WORKING_ROTATION[None], len(timing.times), axis=0), scale)


def _joint_spline(knots_s: np.ndarray, knots_q: np.ndarray) -> PchipInterpolator | _Constant:
    """Joints as a shape-preserving cubic in path length (it never overshoots the knots, so it
    stays inside the joint limits that they respect)."""
    if len(knots_s) < 2:
        return _Constant(knots_q[0])
    return PchipInterpolator(knots_s, knots_q, axis=0)


def _refine(segment: Segment, knots_s: np.ndarray, knots_q: np.ndarray, arm: FetchArm,
            config: Config) -> tuple[np.ndarray, np.ndarray]:
    """Add IK knots at the midpoints where the interpolated joints put the tool off the line
    by more than ``[motion] interpolation_tolerance`` (at most ``max_refinements`` rounds)."""
    start, end = np.array(segment.start), np.array(segment.end)
    off_line, off_turn = config.motion.interpolation_tolerance
    for _ in range(config.motion.max_refinements + 1):
        if len(knots_s) < 2:
            return knots_s, knots_q
        middles = (knots_s[1:] + knots_s[:-1]) / 2
        bad_s, bad_q = [], []
        for s_mid, q_mid in zip(middles, _joint_spline(knots_s, knots_q)(middles), strict=True):
            target = start + (end - start) * (s_mid / segment.length)
            pose = arm.fk(q_mid)
            off = float(np.linalg.norm(pose[:3, 3] - target))
            turn = rotation_angle(pose[:3, :3], WORKING_ROTATION)
            if off > off_line or turn > off_turn:
                solved = arm.ik(working_pose(target), q_mid)
                if solved is None:
                    raise _failure(segment, f"no IK solution at {_fmt(target)}", s_mid, target,
                                   config)
                bad_s.append(s_mid)
                bad_q.append(solved)
        if not bad_s:
            return knots_s, knots_q
        order = np.argsort(np.concatenate((knots_s, bad_s)))
        knots_s = np.concatenate((knots_s, bad_s))[order]
        knots_q = np.concatenate((knots_q, bad_q))[order]
    raise _failure(segment, "the joint interpolation keeps leaving the line (too curved in "
                   "joint space)", float(knots_s[-1]), end, config)


@dataclass(frozen=True)
class _Constant:
    """A zero-length segment's joints: the same at every s."""

    q: np.ndarray

    def __call__(self, s: np.ndarray) -> np.ndarray:
        return np.repeat(self.q[None], len(np.atleast_1d(s)), axis=0)


def _joint_speeds(times: np.ndarray, q: np.ndarray, arm: FetchArm) -> np.ndarray:
    """Largest finite-difference speed of each joint over the trajectory, over its limit."""
    if len(times) < 2:
        return np.zeros(q.shape[1])
    speeds = np.abs(np.diff(q, axis=0)) / np.diff(times)[:, None]
    return speeds.max(axis=0) / arm.limits.velocity


def _velocity_ratio(times: np.ndarray, q: np.ndarray, arm: FetchArm) -> float:
    return float(np.max(_joint_speeds(times, q, arm), initial=0.0))


def _line_positions(segment: Segment, timing: Timing) -> np.ndarray:
    start, end = np.array(segment.start), np.array(segment.end)
    if segment.length == 0:
        return np.repeat(start[None], len(timing.times), axis=0)
    return start + np.outer(timing.positions[:, 0] / segment.length, end - start)


# --- joint-space moves --------------------------------------------------------------------


def _joint_move(name: str, q0: np.ndarray, q1: np.ndarray, arm: FetchArm, config: Config,
                checks: _Checks | None) -> _Piece:
    """A synchronised joint-space move under the joint limits, checked by ``checks`` (None:
    unchecked)."""
    limits = arm.limits
    timing = time_joint_move(q0, q1, limits.velocity, limits.acceleration, limits.jerk,
                             config.motion.sample_period)
    q = timing.positions
    poses = [arm.fk(qk) for qk in q]
    segment = Segment(name, as_point(poses[0][:3, 3]), as_point(poses[-1][:3, 3]), vacuum=False)
    if checks is not None:
        for k in _check_indices(q, config.motion.transit_check_step):
            contact = checks.contact(q[k])
            if contact is not None:
                raise _PlanError(KinematicFailure(name, contact, int(k),
                                               as_point(poses[k][:3, 3])), 0.0)
    return _Piece(segment, timing.times, q, np.array([p[:3, 3] for p in poses]),
                  np.array([p[:3, :3] for p in poses]))


def _check_indices(q: np.ndarray, step: float) -> np.ndarray:
    """Samples to collision-check along a joint move: every one, or fewer when they are
    closer than ``step`` (rad) apart, always the last."""
    travel = np.concatenate(([0.0], np.cumsum(np.max(np.abs(np.diff(q, axis=0)), axis=1))))
    marks = np.floor(travel / step)
    keep = np.concatenate(([True], marks[1:] != marks[:-1]))
    keep[-1] = True
    return np.flatnonzero(keep)


def _withdraw_segment(q: np.ndarray, arm: FetchArm, config: Config) -> Segment | None:
    """A straight move out of the shelf along +y, if the tool is in it and level."""
    pose = arm.fk(q)
    inside = pose[1, 3] < config.actions.pull_out_y(config.shelf)
    level = rotation_angle(pose[:3, :3], WORKING_ROTATION) < math.radians(1.0)
    if not (inside and level):
        return None
    start = as_point(pose[:3, 3])
    return Segment("withdraw", start, (start[0], entry_y(config), start[2]), vacuum=False)


# --- assembly -----------------------------------------------------------------------------


def _assemble(pieces: list[_Piece]) -> MotionPlan:
    """Concatenate timed pieces; each piece's first sample repeats the previous one's last."""
    times, qs, vacuum, index, positions, rotations = [], [], [], [], [], []
    offset = 0.0
    for i, piece in enumerate(pieces):
        keep = slice(0, None) if i == 0 else slice(1, None)
        times.append(piece.times[keep] + offset)
        qs.append(piece.q[keep])
        n = len(piece.times[keep])
        vacuum.append(np.full(n, piece.segment.vacuum))
        index.append(np.full(n, i))
        positions.append(piece.tool_positions[keep])
        rotations.append(piece.tool_rotations[keep])
        offset += float(piece.times[-1])
    all_times = np.concatenate(times)
    joints = JointTrajectory(all_times, np.concatenate(qs), np.concatenate(vacuum),
                             np.concatenate(index))
    tool = ToolTrajectory(all_times, np.concatenate(positions), np.concatenate(rotations))
    return MotionPlan(tuple(p.segment for p in pieces), joints, tool,
                      tuple(p.speed_scale for p in pieces))

def _fmt(p: np.ndarray | tuple) -> str:
    return f"({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m"
