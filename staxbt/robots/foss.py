"""``foss``: the first-order shelf simulator as a robot.

It holds the exact geometric state, renders observations with the project's ray caster and
executes actions as the collision-checked rigid moves of :mod:`staxbt.world.first_order`. It
has no arm, so a motion completes at its first :meth:`step`. With ``MotionConfig.foss_reach``
it behaves as if it had ``sim``'s arm and tool: planning refuses, as a kinematic failure, what
the Fetch arm could not do (the same check, :func:`staxbt.robots.reach.reachable`), and it
executes the guarded move of :func:`staxbt.robots.guarded.guarded_move`.
"""

from __future__ import annotations

from staxbt.config import Config
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, observe_state
from staxbt.render.renderer import target_visibility
from staxbt.robots.base import Motion, Outcome, execute_now
from staxbt.world.action import Action
from staxbt.world.first_order import MoveResult, apply_action
from staxbt.world.scene import Scene
from staxbt.world.state import ShelfState


class FossRobot:
    """First-order simulator with the :class:`~staxbt.robots.base.Robot` interface."""

    name = "foss"

    def __init__(self, config: Config, scene: Scene) -> None:
        self.config = config
        self.camera = Camera.from_config(config.camera)
        self.state: ShelfState = scene.state
        self.history: list[tuple[Action, Outcome]] = []
        self._motion: Motion | None = None

    def observe(self) -> Observation:
        return observe_state(self.state, self.camera)

    def plan(self, action: Action) -> Motion | Outcome:
        if not self.config.motion.foss_reach:
            return Motion(action)
        # Imported here: the arm model loads SAPIEN, which plain foss never needs.
        from staxbt.robots.guarded import guarded_move
        from staxbt.robots.reach import reachable

        result = apply_action(self.state, action, self.config.actions)
        executed, prediction = guarded_move(action, self.state, result, self.config)
        outcome = None
        if not prediction.moved:  # as sim: a refusal is the plan's answer
            outcome = Outcome("refused", prediction.reason, blocked_by=prediction.blocked_by)
        elif (failure := reachable(executed, self.state.get(action.object_id),
                                   self.config)) is not None:
            outcome = Outcome("kinematic_failure", failure.describe(), segment=failure.segment)
        if outcome is not None:
            self.history.append((action, outcome))
            return outcome
        return Motion(action, plan=prediction)

    def start(self, motion: Motion) -> None:
        self._motion = motion

    def step(self) -> Outcome | None:
        if self._motion is None:
            raise RuntimeError("step() without a started motion")
        motion, self._motion = self._motion, None
        result = motion.plan if isinstance(motion.plan, MoveResult) else \
            apply_action(self.state, motion.action, self.config.actions)
        self.state = result.state
        outcome = Outcome(result.status, result.reason, blocked_by=result.blocked_by)
        self.history.append((motion.action, outcome))
        return outcome

    def execute(self, action: Action) -> Outcome:
        return execute_now(self, action)

    def reset_arm(self) -> Outcome:
        return Outcome("done", "foss has no arm to reset")

    def true_state(self) -> ShelfState:
        """The exact state (for the oracle and evaluation; other policies never call it)."""
        return self.state

    def true_visibility(self) -> float:
        """Ground-truth visibility (for evaluation only; policies never call this)."""
        return target_visibility(self.state, self.camera)
