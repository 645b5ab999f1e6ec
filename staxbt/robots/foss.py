"""``foss``: the first-order shelf simulator as a robot.

It holds the exact geometric state, renders observations with the project's ray caster and
executes actions as the collision-checked rigid moves of :mod:`staxbt.world.first_order`. It
has no arm, so a motion completes at its first :meth:`step`. With ``MotionConfig.foss_reach``
it behaves as if it had ``sim``'s arm and tool: planning refuses, as a kinematic failure, what
the Fetch arm could not do (the same check, :func:`staxbt.robots.reach.reachable`), and it
executes the guarded move of :func:`staxbt.robots.guarded.guarded_move`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from staxbt.config import Config
from staxbt.motion.tool import working_pose
from staxbt.perception.belief import Belief
from staxbt.robots.base import Motion, Outcome, ShelfRobot
from staxbt.world.action import Action
from staxbt.world.first_order import MoveResult, apply_action
from staxbt.world.scene import Scene


class FossRobot(ShelfRobot):
    """First-order simulator with the :class:`~staxbt.robots.base.Robot` interface."""

    name = "foss"

    def __init__(self, config: Config, scene: Scene) -> None:
        super().__init__(config, scene)
        self._motion: Motion | None = None
        self._resetting = False
        self._tool: np.ndarray | None = None  # where the last executed move left the tool

    def frames(self) -> dict[str, np.ndarray]:
        """The tool's frame (no arm): the last executed move's contact point ``q``, carried as
        far as its object moved, in the working orientation; {} before the first move."""
        return {} if self._tool is None else {"tool": self._tool}

    def plan(self, action: Action) -> Motion | Outcome:
        if not self.config.motion.foss_reach:
            return Motion(action)
        # Imported here: the arm model loads SAPIEN, which plain foss never needs.
        from staxbt.robots.guarded import guarded_move
        from staxbt.robots.reach import believed_obstacles, reachable

        physical = self.resolve(action)
        executed, prediction = guarded_move(physical, self.state, self.config)
        if prediction.status == "blocked":  # a step: the tool meets what stops it
            return Motion(action, plan=prediction)
        if not prediction.moved:  # as sim: a refusal is the plan's answer
            return self._record(physical, Outcome.of_move(prediction))
        failure = reachable(executed, self.state.get(physical.object_id), self.config,
                            believed_obstacles(self.belief, action.object_id))
        if failure is not None:
            return self._record(physical, Outcome.of_failure(failure))
        return Motion(action, plan=prediction)

    @property
    def reach_filter(self) -> Callable[[Belief, list[Action]], list[Action]] | None:
        """With ``foss_reach``, the arm's filter of a policy's candidates (as ``sim``)."""
        if not self.config.motion.foss_reach:
            return None
        from staxbt.robots.reach import ReachFilter

        return ReachFilter(self.config)

    def start(self, motion: Motion) -> None:
        self._motion = motion

    def start_reset(self) -> None:
        self._resetting = True

    def step(self) -> Outcome | None:
        if self._resetting:
            self._resetting = False
            return Outcome("done", "foss has no arm to reset")
        if self._motion is None:
            raise RuntimeError("step() without a started motion")
        motion, self._motion = self._motion, None
        physical = self.resolve(motion.action)
        result = motion.plan if isinstance(motion.plan, MoveResult) else \
            apply_action(self.state, physical, self.config.actions)
        before = self.state.get(physical.object_id).position
        self.state = result.state
        outcome = Outcome.of_move(result)
        if outcome.executed and self.state.has(physical.object_id):
            moved = np.subtract(self.state.get(physical.object_id).position, before)
            self._tool = working_pose(np.add(physical.q, moved))
        return self._record(physical, outcome)
