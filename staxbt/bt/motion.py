"""Motion nodes: plan an action, execute it, reset the arm.

* **PlanMotion** turns the action into the robot's motion; a kinematic failure fails the node
  and says which segment in ``error`` (the tree, not the node, decides the recovery).
* **ExecuteMotion** starts the motion in ``initialise()`` and reports RUNNING while the robot
  moves, one robot step per tick; it ends with the robot's outcome.
* **ResetArm** sends the arm home, RUNNING while it moves.
* **IsKinematicFailure** is a condition on ``error``, for the recovery branch.

    <PlanMotion action="{action}" motion="{motion}" error="{error}"/>
    <ExecuteMotion motion="{motion}" outcome="{outcome}" error="{error}"/>
"""

from __future__ import annotations

from py_trees.common import Status

from staxbt.bt.context import TrialContext
from staxbt.bt.ports import NodeKind, PortBehaviour, input_port, output_port
from staxbt.robots.base import KINEMATIC_FAILURE, Outcome


class PlanMotion(PortBehaviour):
    """Plan the action into a motion; FAILURE with ``error`` on a kinematic failure."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Plan the action's motion; FAILURE (error says why) when the arm cannot."
    PORTS = (input_port("action", "Action", description="the action to plan"),
             output_port("motion", "Motion", description="the planned motion"),
             output_port("error", "str", description="why planning failed, else empty"))

    def __init__(self, name: str, context: TrialContext) -> None:
        super().__init__(name)
        self.context = context

    def update(self) -> Status:
        action = self.get_optional("action")
        if action is None:
            self.set_output("error", "no action to plan")
            self.feedback_message = "no action to plan"
            return Status.FAILURE
        planned = self.context.robot.plan(action)
        if isinstance(planned, Outcome):
            self.context.notify("outcome", (action, planned))
            self.set_output("error", f"{planned.status}: {planned.reason}")
            self.feedback_message = f"{planned.status} in segment {planned.segment}: " \
                                    f"{planned.reason}"
            return Status.FAILURE
        self.set_output("motion", planned)
        self.context.notify("motion", planned)
        self.set_output("error", "")
        self.feedback_message = f"planned {action.describe()} ({planned.duration:.1f} s)"
        return Status.SUCCESS


class _RobotMotion(PortBehaviour):
    """A node that keeps a robot motion going, one robot step per tick.

    Pre-empted mid-motion it lets the robot finish the motion it started (a physical arm
    cannot stop mid-carry), so the next motion starts from rest.
    """

    def __init__(self, name: str, context: TrialContext) -> None:
        super().__init__(name)
        self.context = context
        self._running = False

    def _step(self) -> Outcome | None:
        outcome = self.context.robot.step()
        if outcome is not None:
            self._running = False
        return outcome

    def terminate(self, new_status: Status) -> None:
        if self._running and new_status == Status.INVALID:
            while self._step() is None:
                pass


class ExecuteMotion(_RobotMotion):
    """Execute the motion, RUNNING while the robot moves; ends with its outcome."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Execute the motion (RUNNING while the robot moves); FAILURE if not executed."
    PORTS = (input_port("motion", "Motion", description="the planned motion"),
             output_port("outcome", "Outcome", description="what happened"),
             output_port("error", "str", description="why it failed, else empty"))

    def initialise(self) -> None:
        self.context.robot.start(self.get_input("motion"))
        self._running = True

    def update(self) -> Status:
        outcome = self._step()
        if outcome is None:
            self.feedback_message = "moving"
            return Status.RUNNING
        self.context.notify("outcome", (self.get_input("motion").action, outcome))
        self.set_output("outcome", outcome)
        self.set_output("error", "" if outcome.executed else f"{outcome.status}: "
                        f"{outcome.reason}")
        self.feedback_message = f"{outcome.status}" + (f": {outcome.reason}" if outcome.reason
                                                       else "")
        return Status.SUCCESS if outcome.executed else Status.FAILURE


class ResetArm(_RobotMotion):
    """Send the arm home, RUNNING while it moves."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Move the arm home (the recovery after a kinematic failure)."
    PORTS = ()

    def initialise(self) -> None:
        self.context.robot.start_reset()
        self._running = True

    def update(self) -> Status:
        outcome = self._step()
        if outcome is None:
            self.feedback_message = "moving home"
            return Status.RUNNING
        self.feedback_message = f"arm home: {outcome.status}"
        return Status.SUCCESS if outcome.status == "done" else Status.FAILURE


class IsKinematicFailure(PortBehaviour):
    """Condition: the last error was a kinematic failure."""

    KIND = NodeKind.CONDITION
    DESCRIPTION = "SUCCESS when the last error is a kinematic failure."
    PORTS = (input_port("error", "str", default="", description="the last error"),)

    def update(self) -> Status:
        error = self.get_optional("error") or ""
        self.feedback_message = error or "no error"
        return Status.SUCCESS if error.startswith(KINEMATIC_FAILURE) else Status.FAILURE

