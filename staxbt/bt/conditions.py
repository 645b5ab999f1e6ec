"""The trial's bookkeeping: steps, the horizon and giving up.

* **WithinHorizon** is a condition: fewer than ``horizon`` steps taken; when it fails it
  writes the reason to ``failure``.
* **CountStep** adds one executed action to ``steps``.
* **FailTrial** ends a branch with FAILURE and writes why the trial failed.

    <WithinHorizon steps="{steps}" horizon="{horizon}" failure="{failure}"/>
"""

from __future__ import annotations

from py_trees.common import Status

from staxbt.bt.ports import NodeKind, PortBehaviour, inout_port, input_port, output_port


class WithinHorizon(PortBehaviour):
    """Condition: fewer than ``horizon`` steps taken (else writes the failure reason)."""

    KIND = NodeKind.CONDITION
    DESCRIPTION = "SUCCESS while fewer than horizon steps have been taken."
    PORTS = (input_port("steps", "int", default=0, description="steps taken so far"),
             input_port("horizon", "int", minimum=0, description="H, the most steps allowed"),
             output_port("failure", "str", description="why the trial failed, when it did"))

    def update(self) -> Status:
        steps = self.get_optional("steps") or 0
        horizon = self.get_input("horizon")
        self.feedback_message = f"{steps} of {horizon} steps"
        if steps < horizon:
            return Status.SUCCESS
        self.set_output("failure", f"horizon of {horizon} steps reached")
        return Status.FAILURE


class CountStep(PortBehaviour):
    """Count one executed action."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Add one to the number of steps taken."
    PORTS = (inout_port("steps", "int", description="steps taken so far"),)

    def update(self) -> Status:
        steps = (self.get_optional("steps") or 0) + 1
        self.set_output("steps", steps)
        self.feedback_message = f"step {steps}"
        return Status.SUCCESS


class FailTrial(PortBehaviour):
    """Give up: FAILURE, with the reason written to ``failure``."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Fail the trial with a reason."
    PORTS = (input_port("reason", "str", description="why the trial fails"),
             output_port("failure", "str", description="where the reason goes"))

    def update(self) -> Status:
        reason = self.get_input("reason")
        self.set_output("failure", reason)
        self.feedback_message = reason
        return Status.FAILURE
