"""What the staxbt nodes of one trial share: the robot and the services around it.

Nodes exchange *data* only through blackboard ports; the context gives them *services* — the
robot to observe and move, the config, the policies (built once per trial so that a policy
may keep state across steps) — and is handed to every node at registration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from staxbt.config import Config
from staxbt.episode import pair
from staxbt.policies.base import PolicyBase, make_policy
from staxbt.render.camera import Camera
from staxbt.robots.base import Robot


@dataclass
class TrialContext:
    """The robot, the config and the policies of one trial."""

    robot: Robot
    config: Config
    seed: int = 0
    policy_override: str | None = None  # --policy: replaces every SelectAction's policy
    camera: Camera = field(init=False)
    listeners: list[Callable[[str, Any], None]] = field(default_factory=list)
    _policies: dict[str, PolicyBase] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        self.camera = Camera.from_config(self.config.camera)
        # A robot that plans from the belief (the Fetch: no hidden truth) hears the events.
        on_event = getattr(self.robot, "on_event", None)
        if on_event is not None:
            self.listeners.append(on_event)

    def notify(self, event: str, value: Any) -> None:
        """Tell the listeners (a recorder) what a node produced: "belief", "ranked", "motion",
        "outcome" (an action and the robot's outcome of planning or executing it)."""
        for listener in self.listeners:
            listener(event, value)

    def policy(self, spec: str) -> PolicyBase:
        """The trial's policy for ``spec``, built and reset on first use."""
        spec = self.policy_override or spec
        if spec not in self._policies:
            policy = make_policy(spec, self.config, self.camera)
            policy.reset(truth=getattr(self.robot, "true_state", None), seed=self.seed)
            pair(policy, self.robot)
            self._policies[spec] = policy
        return self._policies[spec]
