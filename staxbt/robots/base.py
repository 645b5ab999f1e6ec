"""The robot interface shared by ``foss``, ``sim`` and ``fetch``, and the outcome of a step.

Every robot observes (one :class:`~staxbt.render.observation.Observation` format whatever
produced it), plans an action into a motion (a kinematic failure is a returned value, not an
exception), executes a motion over as many :meth:`Robot.step` calls as it takes (so a behaviour
tree keeps ticking while the arm moves) and resets its arm. :meth:`Robot.execute` does the
three in one call for the episode runner. :meth:`Robot.start_reset` starts the arm's way
home, which :meth:`Robot.step` then runs like a motion (the tree's ResetArm returns RUNNING
meanwhile); :meth:`Robot.reset_arm` is the all-at-once form.

:class:`ShelfRobot` holds what the simulated robots share: the true state, observations drawn
by the project's ray caster, ground truth for evaluation and the history of outcomes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from staxbt.config import Config, ConfigError
from staxbt.perception.belief import Belief
from staxbt.render.camera import Camera, opening_problem
from staxbt.render.observation import Observation, observe_state, without_segmentation
from staxbt.render.renderer import render_state, state_labels, target_visibility
from staxbt.render.sensor import Sensor
from staxbt.world.action import Action
from staxbt.world.first_order import MoveResult
from staxbt.world.geometry import Prism, point_distance
from staxbt.world.objects import FLOOR, ShelfObject
from staxbt.world.scene import Scene
from staxbt.world.state import ShelfState

if TYPE_CHECKING:  # the arm model loads SAPIEN, which plain foss never needs
    from staxbt.motion.planner import KinematicFailure

# "done": executed as asked; "stopped": a push ended at a contact; "blocked": the tool or the
# object met something before the object moved (a step; the robot felt where); "refused": not
# executed (state unchanged), decided before anything moved; "kinematic_failure": the arm
# cannot do it;
# the others are physical outcomes of real execution (the world changed, not as intended);
# on the Fetch, "aborted" (a tolerance violation), "preempted" and "run_stopped" stop the arm
# mid-motion.
KINEMATIC_FAILURE = "kinematic_failure"
PHYSICAL_OUTCOMES = ("knocked", "toppled", "suction_lost", "off_support")
OUTCOME_STATUSES = ("done", "stopped", "blocked", "refused", KINEMATIC_FAILURE,
                    *PHYSICAL_OUTCOMES, "aborted", "preempted", "run_stopped")


class RobotFault(RuntimeError):  # noqa: N818 - a fault, as robotics calls it
    """The robot cannot go on (a lost bridge, a silent valve or controller, an invalid joint
    state): the trial ends with this message, its recording closed, nothing held dropped."""


@dataclass(frozen=True)
class Outcome:
    """What happened when a robot executed an action, and why."""

    status: str
    reason: str = ""
    blocked_by: str | None = None
    segment: str | None = None  # the motion segment of a kinematic failure
    details: tuple[tuple[str, Any], ...] = ()  # physical outcomes: (object id, what) pairs
    felt: Prism | None = None  # where a blocked move met something (shelf frame)

    def __post_init__(self) -> None:
        if self.status not in OUTCOME_STATUSES:
            raise ValueError(f"unknown outcome status {self.status!r}")

    @classmethod
    def of_move(cls, result: MoveResult) -> Outcome:
        """The outcome the first-order model's ``result`` stands for (done, stopped, refused)."""
        return cls(result.status, result.reason, blocked_by=result.blocked_by, felt=result.felt)

    @classmethod
    def of_failure(cls, failure: KinematicFailure) -> Outcome:
        """A kinematic failure, naming its segment."""
        return cls(KINEMATIC_FAILURE, failure.describe(), segment=failure.segment)

    @property
    def executed(self) -> bool:
        """A step was made: the robot acted (the world may have changed, not as intended, or
        not at all when the move was blocked)."""
        return self.status not in ("refused", KINEMATIC_FAILURE)

    @property
    def kinematic(self) -> bool:
        return self.status == KINEMATIC_FAILURE

    def known_move(self, action: Action) -> Action | None:
        """What the step did to the shelf as far as the robot knows it exactly: ``action`` when
        it was done as asked, a move of nothing when it was blocked before its object moved,
        None when it was anything else."""
        if self.status == "done":
            return action
        if self.status == "blocked":
            return replace(action, dx=0.0, dy=0.0, dz=0.0)
        return None

    @property
    def not_again(self) -> bool:
        """The same move would end the same way where the estimates are what they are: it met
        something before its object moved; perception keeps it out of the next proposals."""
        return self.status == "blocked"

    @property
    def lost_grasp(self) -> bool:
        """Its object came off the cup (a grasp the cup could not make or hold): a move of it
        grasped at the same spot would lose it again, wherever it went."""
        return self.status == "suction_lost"


@dataclass(frozen=True)
class Motion:
    """A planned action: what the robot will do, and for how long (seconds)."""

    action: Action
    duration: float = 0.0
    plan: Any = None  # the arm's motion plan, for robots that have an arm


class Robot(Protocol):
    """A robot facing a shelf.

    Optional, looked up with ``getattr``: ``on_event(event, value)`` hears the trial's events
    (the "belief" a robot plans from), ``reach_filter`` drops from a policy's candidates what
    its arm cannot make (:class:`staxbt.robots.reach.ReachFilter`), ``true_state`` and
    ``true_visibility`` give a simulator's truth for evaluation, ``frames()`` the robot's
    frames now for a recording: a name -> 4x4 pose in the shelf frame of the tool ("tool")
    and of every arm link (by its URDF name), never waiting for one ({} when none is known).
    """

    name: str

    def observe(self) -> Observation: ...

    def plan(self, action: Action) -> Motion | Outcome: ...

    def start(self, motion: Motion) -> None: ...

    def step(self) -> Outcome | None: ...

    def execute(self, action: Action) -> Outcome: ...

    def start_reset(self) -> None: ...

    def reset_arm(self) -> Outcome: ...


def execute_now(robot: Robot, action: Action) -> Outcome:
    """Plan, start and step a motion to its end (what :meth:`Robot.execute` does)."""
    motion = robot.plan(action)
    if isinstance(motion, Outcome):
        return motion
    robot.start(motion)
    while (outcome := robot.step()) is None:
        pass
    return outcome


def reset_now(robot: Robot) -> Outcome:
    """Start the arm's way home and step it to the end (what :meth:`Robot.reset_arm` does)."""
    robot.start_reset()
    while (outcome := robot.step()) is None:
        pass
    return outcome


class ShelfRobot:
    """What the simulated robots share: the true state, frames of it, the outcome history."""

    name = "shelf"

    def __init__(self, config: Config, scene: Scene) -> None:
        self.config = config
        self.camera = Camera.from_config(config.camera)  # the level view: the task's truth
        self.sensing_camera = Camera.sensing(config.camera, config.sensor)
        problem = opening_problem(self.sensing_camera, config.shelf)
        if problem is not None:
            raise ConfigError(f"[sensor] position/tilt/quaternion: {problem}")
        # The camera model's noise is seeded by the episode's scene: the same trial each run.
        self.sensor = Sensor(config.sensor, scene.seed or 0)
        self.state: ShelfState = scene.state
        self.history: list[tuple[Action, Outcome]] = []
        self.belief: Belief | None = None  # the latest, from on_event: what plans rest on

    def on_event(self, event: str, value: object) -> None:
        """Trial events (TrialContext's listeners, the episode loop): the latest belief."""
        if event == "belief":
            self.belief = value  # type: ignore[assignment]

    def observe(self) -> Observation:
        """An RGB-D frame of the true state from the sensing camera, drawn by the project's
        ray caster, as the configured camera model delivers it."""
        return self.deliver(observe_state(self.state, self.sensing_camera))

    def deliver(self, frame: Observation) -> Observation:
        """What the camera hands perception: the sensor model's frame, without the
        simulator's segmentation when perception must segment RGB-D itself."""
        frame = self.sensor.apply(frame)
        if self.config.perception.segmentation == "rgbd":
            frame = without_segmentation(frame)
        return frame

    def true_segmentation(self) -> tuple[np.ndarray, dict[str, int]]:
        """The exact segmentation of the level view and each object's label (evaluation
        only: how perception's segments and tracks compare with the truth)."""
        return render_state(self.state, self.camera, with_rgb=False).segmentation, \
            state_labels(self.state)

    def execute(self, action: Action) -> Outcome:
        """Plan, start and step ``action`` to its outcome."""
        return execute_now(self, action)

    def reset_arm(self) -> Outcome:
        """Move the arm home, all at once."""
        return reset_now(self)

    def true_state(self) -> ShelfState:
        """The exact state (for the oracle and evaluation; other policies never call it)."""
        return self.state

    def true_visibility(self) -> float:
        """Ground-truth visibility (for evaluation only; policies never call this)."""
        return target_visibility(self.state, self.camera)

    def resolve(self, action: Action) -> Action:
        """The action on the objects it physically meets.

        With the simulator's segmentation perception names objects by their true ids; with
        RGB-D segmentation by its own track ids, which a simulated robot must turn into the
        object its tool would touch: the one nearest the tool's first contact ``q`` (a real
        arm goes to ``q`` and meets whatever is there), and for a stack the one nearest the
        spot the object is lowered onto.
        """
        if self.state.has(action.object_id) and (action.support == FLOOR
                                                 or self.state.has(action.support)):
            return action
        moved = self.state.get(action.object_id) if self.state.has(action.object_id) else \
            _nearest(self.state.objects, _inside(action))
        support = action.support
        if support != FLOOR and not self.state.has(support):
            spot = (action.q[0] + action.dx, action.q[1] + action.dy,
                    moved.prism.z0 + action.dz - 1e-3)
            support = _nearest([o for o in self.state.objects if o.id != moved.id], spot).id
        return replace(action, object_id=moved.id, support=support)

    def _record(self, action: Action, outcome: Outcome) -> Outcome:
        self.history.append((action, outcome))
        return outcome


def _inside(action: Action) -> tuple[float, float, float]:
    """A point just inside the object at the tool's contact: a push blade meets the face
    behind the object (the object lies the way it is pushed), the cup its top face."""
    x, y, z = action.q
    if action.is_suction:
        return (x, y, z - _PROBE)
    return (x + math.copysign(_PROBE, action.dx), y, z)


_PROBE = 0.01  # m into the object from the tool's contact point


def _nearest(objects: Sequence[ShelfObject], point: tuple[float, float, float]) -> ShelfObject:
    """The object whose solid lies nearest ``point`` (0 inside it)."""
    return min(objects, key=lambda o: point_distance(o.prism, *point))
