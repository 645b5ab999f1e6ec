"""One mechanical-search episode: observe, believe, rank, execute the first feasible action.

This loop is the paper's §3 episode, shared by the benchmark and (through the same pieces) the
behaviour tree. It ends with success when the target's visibility reaches V, or with failure
at the horizon or when no ranked action is feasible; it never raises for a scene.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

from staxbt.config import Config
from staxbt.perception.belief import Belief, perceive
from staxbt.perception.depth import NoUsableDepthError
from staxbt.perception.tracking import IdentityAudit
from staxbt.policies.base import PolicyBase, PolicySpec, make_policy
from staxbt.render.camera import Camera
from staxbt.robots.base import Outcome, Robot
from staxbt.robots.foss import FossRobot
from staxbt.world.action import Action
from staxbt.world.scene import Scene


@dataclass(frozen=True)
class StepRecord:
    """One executed step: what was chosen, what happened, and what it cost to decide."""

    action: Action
    outcome: Outcome
    visibility: float  # after the step
    decision_s: float  # perception + ranking before the step
    ranked: int  # actions the policy ranked
    tried: tuple[Outcome, ...] = ()  # what the attempts before this one ended in (not steps)

    @property
    def infeasible(self) -> int:
        """Ranked actions tried and not executed before this one (refused or unreachable)."""
        return len(self.tried)

    @property
    def attempts(self) -> int:
        """Actions tried for this step, this one included; a retry is an attempt of its own."""
        return sum(1 + _first_try_failed(o) for o in (*self.tried, self.outcome))

    @property
    def kinematic_failures(self) -> int:
        """Attempts, this step's own included, that ended in a kinematic failure (a retry's
        first try included)."""
        return sum(o.kinematic + _first_try_failed(o) for o in (*self.tried, self.outcome))


@dataclass
class EpisodeResult:
    """How an episode ended.

    ``success`` is the robot's own verdict, from the estimated visibility (what a real robot
    decides on); ``true_success`` scores the same end against the simulator's exact
    visibility (None without a simulator). On exact frames the two agree.
    """

    success: bool
    failure_reason: str = ""
    records: list[StepRecord] = field(default_factory=list)
    initial_visibility: float = 0.0
    final_visibility: float = 0.0
    true_final_visibility: float | None = None
    true_success: bool | None = None
    identity_switches: int | None = None  # RGB-D segmentation in simulation (IdentityAudit)

    @property
    def steps(self) -> int:
        """Executed actions."""
        return len(self.records)

    @property
    def decision_times(self) -> list[float]:
        return [r.decision_s for r in self.records]

    @property
    def mean_decision_s(self) -> float:
        times = self.decision_times
        return sum(times) / len(times) if times else 0.0


def execute_first_feasible(robot: Robot, ranked: list[Action]) -> tuple[Action | None, Outcome,
                                                                        tuple[Outcome, ...]]:
    """Try the ranked actions in order; return the one executed, its outcome, and the
    outcomes of the attempts that were not executed before it.

    The same recovery as the default tree (DESIGN.md §3): after a kinematic failure the arm is
    reset and the action tried once more; a second failure moves on to the next action.
    """
    tried: list[Outcome] = []
    last = Outcome("refused", "the policy ranked no action")
    for action in ranked:
        outcome = robot.execute(action)
        if outcome.kinematic:
            robot.reset_arm()
            outcome = replace(robot.execute(action), details=(("retried after", outcome.reason),))
        if outcome.executed:
            return action, outcome, tuple(tried)
        tried.append(outcome)
        last = outcome
    return None, last, tuple(tried)


def _first_try_failed(outcome: Outcome) -> int:
    """1 when ``outcome`` is a retry after a kinematic failure."""
    return int(any(key == "retried after" for key, _ in outcome.details))


def run_episode(robot: Robot, policy: PolicyBase, config: Config, horizon: int,
                seed: int = 0) -> EpisodeResult:
    """Run until visibility >= V (success), ``horizon`` steps or no feasible action."""
    truth = getattr(robot, "true_state", None)
    policy.reset(truth=truth, seed=seed)
    pair(policy, robot)
    heard = getattr(robot, "on_event", None)  # a robot that plans from the belief hears it
    threshold = config.episode.visibility_threshold
    start = time.perf_counter()
    try:
        belief: Belief = perceive(robot.observe(), config)
        if heard is not None:
            heard("belief", belief)
    except NoUsableDepthError as exc:
        return _scored(robot, EpisodeResult(False, failure_reason=str(exc)), threshold)
    result = EpisodeResult(False, initial_visibility=belief.visibility)
    perceive_s = time.perf_counter() - start
    audit = _audit(robot, config, belief, result)
    while belief.visibility < threshold:
        if result.steps >= horizon:
            result.failure_reason = f"horizon of {horizon} steps reached"
            break
        start = time.perf_counter()
        ranked = policy.rank(belief)
        decision = perceive_s + time.perf_counter() - start
        action, outcome, tried = execute_first_feasible(robot, ranked)
        if action is None:
            result.failure_reason = (f"no feasible action among {len(ranked)} ranked"
                                     + (f" (last refusal: {outcome.reason})" if ranked else ""))
            break
        start = time.perf_counter()
        blind = None
        try:
            belief = perceive(robot.observe(), config, belief, felt=outcome.felt,
                              blocked=action if outcome.not_again else None,
                              lost=action if outcome.lost_grasp else None,
                              done=outcome.known_move(action))
            if heard is not None:
                heard("belief", belief)
        except NoUsableDepthError as exc:
            blind = exc  # the step was made; what it did cannot be seen
        perceive_s = time.perf_counter() - start
        if audit is not None and blind is None:
            _check(audit, robot, belief, result)
        result.records.append(StepRecord(action, outcome, belief.visibility, decision,
                                         len(ranked), tried))
        if blind is not None:
            result.failure_reason = str(blind)
            return _scored(robot, result, threshold)
    result.success = belief.visibility >= threshold
    result.final_visibility = belief.visibility
    return _scored(robot, result, threshold)


def pair(policy: PolicyBase, robot: Robot) -> None:
    """Give ``policy`` the robot's filter of what its arm can make (if it has one), so that
    the candidates it ranks are only those."""
    policy.reach = getattr(robot, "reach_filter", None)


def _scored(robot: Robot, result: EpisodeResult, threshold: float) -> EpisodeResult:
    """The result with its end scored against the simulator's exact visibility, if any."""
    true_visibility = getattr(robot, "true_visibility", None)
    if true_visibility is not None:
        result.true_final_visibility = true_visibility()
        result.true_success = result.true_final_visibility >= threshold
    return result


def _audit(robot: Robot, config: Config, belief: Belief,
           result: EpisodeResult) -> IdentityAudit | None:
    """An identity audit of the episode's frames, where perception names objects itself and
    a simulator knows the truth."""
    if config.perception.segmentation != "rgbd" or not hasattr(robot, "true_segmentation"):
        return None
    audit = IdentityAudit()
    _check(audit, robot, belief, result)
    return audit


def _check(audit: IdentityAudit, robot: Robot, belief: Belief, result: EpisodeResult) -> None:
    truth, labels = robot.true_segmentation()
    audit.check(belief.observation.segmentation, belief.observation.labels, truth, labels)
    result.identity_switches = audit.switches


BENCH_ROBOTS = ("foss", "sim")


def run_trial(scene: Scene, policy: str | PolicySpec, config: Config,
              horizon: int | None = None, robot_name: str = "foss") -> EpisodeResult:
    """One benchmark episode on ``robot_name`` (one of :data:`BENCH_ROBOTS`): the policy's
    preprocessing, then the episode."""
    camera = Camera.from_config(config.camera)
    agent = make_policy(policy, config, camera)
    prepared = replace(scene, state=agent.preprocess(scene.state))
    if robot_name == "sim":
        from staxbt.robots.sim import SimRobot  # SAPIEN loads only for the physics

        robot: Robot = SimRobot(config, prepared)
    elif robot_name == "foss":
        robot = FossRobot(config, prepared)
    else:
        raise ValueError(f"unknown robot {robot_name!r}: one of {', '.join(BENCH_ROBOTS)}")
    steps = config.horizon(scene.n_objects) if horizon is None else horizon
    return run_episode(robot, agent, config, steps, seed=scene.seed or 0)
