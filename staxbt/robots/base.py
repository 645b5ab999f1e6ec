"""The robot interface shared by ``foss``, ``sim`` and ``fetch``, and the outcome of a step.

Every robot observes (:class:`~staxbt.render.observation.Observation`), executes one action and
resets its arm; what differs is how real the execution is.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from staxbt.render.observation import Observation
from staxbt.world.action import Action

# "done": executed as asked; "stopped": a push ended at a contact; "refused": not executed
# (state unchanged), e.g. a collision on the path; the others come from real execution.
OUTCOME_STATUSES = ("done", "stopped", "refused", "kinematic_failure", "suction_lost",
                    "toppled", "knocked", "off_support")


@dataclass(frozen=True)
class Outcome:
    """What happened when a robot executed an action, and why."""

    status: str
    reason: str = ""
    blocked_by: str | None = None
    segment: str | None = None  # the motion segment of a kinematic failure

    @property
    def executed(self) -> bool:
        """The world changed as a result (possibly not as intended)."""
        return self.status not in ("refused", "kinematic_failure")


class Robot(Protocol):
    """A robot facing a shelf."""

    name: str

    def observe(self) -> Observation: ...

    def execute(self, action: Action) -> Outcome: ...

    def reset_arm(self) -> Outcome: ...
