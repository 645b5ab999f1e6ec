"""Selection nodes: rank the actions and walk down the ranking.

* **SelectAction** ranks the belief's generated actions with a policy (any registry name with
  its parameters, ``mctsss:k=2,m=500``) and writes the ranked list.
* **NextFeasibleAction** takes the next action of the ranking (FAILURE when none is left).
* **MarkActionInfeasible** records why the current action failed and clears it, so the tree
  can move on; with no current action (the ranking ran out) it fails.

    <SelectAction policy="darss" belief="{belief}" ranked="{ranked}"/>
    <NextFeasibleAction ranked="{ranked}" action="{action}"/>
"""

from __future__ import annotations

import time

from py_trees.common import Status

from staxbt.bt.context import TrialContext
from staxbt.bt.ports import (
    NodeKind,
    PortBehaviour,
    PortValueError,
    inout_port,
    input_port,
    output_port,
)
from staxbt.policies.base import PolicyError, parse_spec


def _policy_spec(text: str) -> None:
    """A literal policy is checked at load, as the benchmark checks its --policies."""
    try:
        parse_spec(text)
    except PolicyError as exc:
        raise PortValueError(f"port 'policy': {exc}", "e.g. darss or mctsss:k=2,m=500") from None


class SelectAction(PortBehaviour):
    """Rank the generated actions of the belief with a policy, best first."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Rank the belief's actions with a policy (a registry name and parameters)."
    PORTS = (input_port("policy", "str", default="darss",
                        description="policy, e.g. darss or mctsss:k=2,m=500",
                        check=_policy_spec),
             input_port("belief", "Belief", description="the current belief"),
             output_port("ranked", "ActionList", description="the actions, best first"),
             output_port("decision_s", "float", description="seconds the ranking took"))

    def __init__(self, name: str, context: TrialContext) -> None:
        super().__init__(name)
        self.context = context

    def update(self) -> Status:
        policy = self.context.policy(self.get_input("policy"))
        start = time.perf_counter()
        ranked = policy.rank(self.get_input("belief"))
        seconds = time.perf_counter() - start
        self.set_output("ranked", list(ranked))
        self.context.notify("ranked", ranked)
        self.set_output("decision_s", seconds)
        self.feedback_message = (f"{policy.name}: {len(ranked)} actions ranked in "
                                 f"{1000 * seconds:.0f} ms")
        return Status.SUCCESS if ranked else Status.FAILURE


class NextFeasibleAction(PortBehaviour):
    """Take the next action of the ranking into ``action`` (FAILURE: none left)."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Pop the next ranked action; FAILURE when the ranking is exhausted."
    PORTS = (inout_port("ranked", "ActionList", description="the remaining ranked actions"),
             output_port("action", "Action", description="the action to try, or None"),
             output_port("kind", "str", default="{action_kind}",
                         description="its kind (push, rearrange, destack, stack), for "
                                     "scripts"))

    def update(self) -> Status:
        ranked = list(self.get_optional("ranked") or [])
        if not ranked:
            self.set_output("action", None)
            self.set_output("kind", "")
            self.feedback_message = "no feasible action left"
            return Status.FAILURE
        action = ranked.pop(0)
        self.set_output("ranked", ranked)
        self.set_output("action", action)
        self.set_output("kind", action.kind)
        self.feedback_message = f"try: {action.describe()} ({len(ranked)} left)"
        return Status.SUCCESS


class MarkActionInfeasible(PortBehaviour):
    """Record the current action as infeasible (with why) and clear it."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Mark the current action infeasible so the next ranked one is tried."
    PORTS = (inout_port("action", "Action", description="the action that failed"),
             input_port("error", "str", default="", description="why it failed"),
             inout_port("infeasible", "ActionList", description="actions marked so far"))

    def update(self) -> Status:
        action = self.get_optional("action")
        if action is None:
            self.feedback_message = "no current action: the ranking is exhausted"
            return Status.FAILURE
        marked = list(self.get_optional("infeasible") or [])
        marked.append(action)
        self.set_output("infeasible", marked)
        self.set_output("action", None)
        self.feedback_message = f"infeasible: {action.describe()} ({self.get_input('error')})"
        return Status.SUCCESS
