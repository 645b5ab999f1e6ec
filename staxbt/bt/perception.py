"""Perception nodes: look at the shelf and judge what is seen.

* **Perceive** observes through the robot and updates the belief (the occupancy history lives
  in it, so the previous belief is read from the same port).
* **TargetVisible** is a condition: the belief's target visibility reached a threshold.
* **VerifyVisibility** does the same check as an action and writes the visibility out, for a
  tree that wants the number (a log, a report).

    <Perceive belief="{belief}"/>
    <TargetVisible belief="{belief}" threshold="0.8"/>
"""

from __future__ import annotations

import time

from py_trees.common import Status

from staxbt.bt.context import TrialContext
from staxbt.bt.ports import NodeKind, PortBehaviour, inout_port, input_port, output_port
from staxbt.perception.belief import perceive
from staxbt.perception.depth import NoUsableDepthError


class Perceive(PortBehaviour):
    """Observe the shelf and update the belief (estimates, visibility, occupancy, history)."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Observe through the robot's camera and update the belief."
    PORTS = (inout_port("belief", "Belief", description="the belief, updated in place"),
             input_port("outcome", "Outcome", default="{outcome}",
                        description="the last step's outcome: where a blocked move met "
                        "something joins the belief"),
             input_port("action", "Action", default="{action}",
                        description="the last step's action: one that was blocked or lost "
                        "its object is not proposed again"),
             output_port("error", "str", default="{failure}",
                         description="why the frame could not be used (no usable depth)"))

    def __init__(self, name: str, context: TrialContext) -> None:
        super().__init__(name)
        self.context = context

    def update(self) -> Status:
        start = time.perf_counter()
        previous = self.get_optional("belief")
        outcome = self.get_optional("outcome")
        action = self.get_optional("action")
        blocked = action if getattr(outcome, "not_again", False) else None
        lost = action if getattr(outcome, "lost_grasp", False) else None
        known = getattr(outcome, "known_move", None)
        done = known(action) if known is not None and action is not None else None
        try:
            belief = perceive(self.context.robot.observe(), self.context.config, previous,
                              felt=getattr(outcome, "felt", None), blocked=blocked, done=done,
                              lost=lost)
        except NoUsableDepthError as exc:  # the tree decides what to do about a blind frame
            self.set_output("error", str(exc))
            self.feedback_message = str(exc)
            return Status.FAILURE
        self.set_output("belief", belief)
        self.context.notify("belief", belief)
        self.feedback_message = (f"visibility {belief.visibility:.2f}, "
                                 f"{len(belief.objects)} objects seen "
                                 f"({1000 * (time.perf_counter() - start):.0f} ms)")
        return Status.SUCCESS


class TargetVisible(PortBehaviour):
    """Condition: the target's visibility in the belief is at least ``threshold``."""

    KIND = NodeKind.CONDITION
    DESCRIPTION = "SUCCESS when the belief's target visibility reaches the threshold."
    PORTS = (input_port("belief", "Belief", description="the current belief"),
             input_port("threshold", "float", default=0.8, minimum=0.0, maximum=1.0,
                        description="visibility V that counts as revealed"))

    def update(self) -> Status:
        belief = self.get_optional("belief")
        v = belief.visibility if belief is not None else 0.0
        threshold = self.get_input("threshold")
        self.feedback_message = f"visibility {v:.2f} {'>=' if v >= threshold else '<'} " \
                                f"{threshold:.2f}"
        return Status.SUCCESS if v >= threshold else Status.FAILURE


class VerifyVisibility(TargetVisible):
    """Write the belief's target visibility out; SUCCESS when it reaches ``threshold``."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Report the target visibility; SUCCESS when it reaches the threshold."
    PORTS = (*TargetVisible.PORTS,
             output_port("visibility", "float", description="the target visibility, 0-1"))

    def update(self) -> Status:
        status = super().update()
        belief = self.get_optional("belief")
        self.set_output("visibility", belief.visibility if belief is not None else 0.0)
        return status
