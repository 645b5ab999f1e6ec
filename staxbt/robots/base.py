"""The robot interface shared by ``foss``, ``sim`` and ``fetch``, and the outcome of a step.

Every robot observes (one :class:`~staxbt.render.observation.Observation` format whatever
produced it), plans an action into a motion (a kinematic failure is a returned value, not an
exception), executes a motion over as many :meth:`Robot.step` calls as it takes (so a behaviour
tree keeps ticking while the arm moves) and resets its arm. :meth:`Robot.execute` does the
three in one call for the episode runner. A robot whose arm takes time to reset also offers
``start_reset()``, after which :meth:`Robot.step` runs the reset like a motion (the tree's
ResetArm then returns RUNNING meanwhile); :meth:`Robot.reset_arm` is the all-at-once form.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from staxbt.render.observation import Observation
from staxbt.world.action import Action

# "done": executed as asked; "stopped": a push ended at a contact; "refused": not executed
# (state unchanged), e.g. a collision on the path; "kinematic_failure": the arm cannot do it;
# the others are physical outcomes of real execution (the world changed, not as intended).
OUTCOME_STATUSES = ("done", "stopped", "refused", "kinematic_failure", "suction_lost",
                    "toppled", "knocked", "off_support")


@dataclass(frozen=True)
class Outcome:
    """What happened when a robot executed an action, and why."""

    status: str
    reason: str = ""
    blocked_by: str | None = None
    segment: str | None = None  # the motion segment of a kinematic failure
    details: tuple[tuple[str, Any], ...] = ()  # physical outcomes: (object id, what) pairs

    @property
    def executed(self) -> bool:
        """The world changed as a result (possibly not as intended)."""
        return self.status not in ("refused", "kinematic_failure")

    @property
    def kinematic(self) -> bool:
        return self.status == "kinematic_failure"


@dataclass(frozen=True)
class Motion:
    """A planned action: what the robot will do, and for how long (seconds)."""

    action: Action
    duration: float = 0.0
    plan: Any = None  # the arm's motion plan, for robots that have an arm


class Robot(Protocol):
    """A robot facing a shelf."""

    name: str

    def observe(self) -> Observation: ...

    def plan(self, action: Action) -> Motion | Outcome: ...

    def start(self, motion: Motion) -> None: ...

    def step(self) -> Outcome | None: ...

    def execute(self, action: Action) -> Outcome: ...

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
