"""Decorators with BehaviorTree.CPP v4 semantics, as py_trees decorators.

A decorator has exactly one child and changes how, or how often, it runs: invert its result,
retry it, repeat it, bound its running time. The ones here follow BT.CPP 4's
``src/decorators/`` tick for tick; py_trees' own decorators tick the child exactly once per
tick, which Retry, Repeat, Timeout and Delay cannot do.

As in :mod:`staxbt.bt.controls`, a decorator resets its child whenever it finishes or is
halted, and halting a RUNNING child is py_trees' ``stop(INVALID)``.

**Loops and ticks.** BT.CPP 4 gives every node of a factory-built tree a wake-up signal, and
then RetryUntilSuccessful and Repeat return RUNNING between two attempts of a child that
finished in the tick it started (a synchronous child) — one attempt per tick, so a reactive
parent can interrupt the loop and ``num_attempts="-1"`` cannot spin forever inside one tick.
A child that had been RUNNING before it finished is re-ticked in the same tick. staxbt trees
always come from XML, so that is the behaviour implemented here.

**Time.** Timeout and Delay read an injectable clock (seconds, monotonic), so tests can step
time instead of sleeping; a deadline is checked when the node is ticked, where BT.CPP's timer
thread would have halted the child in between.

Example::

    <Timeout msec="5000">
        <RetryUntilSuccessful num_attempts="3"> <Grasp/> </RetryUntilSuccessful>
    </Timeout>

Holds: :class:`DecoratorNode` (base), :class:`Inverter`, :class:`ForceSuccess`,
:class:`ForceFailure`, :class:`KeepRunningUntilFailure`, :class:`RetryUntilSuccessful`,
:class:`Repeat`, :class:`Timeout`, :class:`Delay` and :class:`SubTree`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from typing import ClassVar

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from staxbt.bt.controls import (
    FAILURE,
    INVALID,
    RUNNING,
    SKIPPED,
    SUCCESS,
    RunGenerator,
    describe,
    drive,
    halt,
    tick_child,
)
from staxbt.bt.ports import NodeKind, PortBehaviour, input_port

#: A monotonic clock in seconds, like :func:`time.monotonic`.
Clock = Callable[[], float]


class DecoratorNode(PortBehaviour, py_trees.decorators.Decorator):
    """Base of the decorators: BT.CPP reset rules on top of a py_trees decorator."""

    KIND: ClassVar[NodeKind] = NodeKind.DECORATOR

    def __init__(self, name: str, child: Behaviour) -> None:
        super().__init__(name=name, child=child)
        self.reset_state()

    @property
    def child(self) -> Behaviour:
        """The decorated child."""
        return self.decorated

    def reset_state(self) -> None:
        """Forget progress (attempt counters, timers); called on finish and on halt."""

    def tick(self) -> Iterator[Behaviour]:
        """Tick with BT.CPP semantics; yields every ticked node, then itself."""
        return drive(self, self._run)

    def _run(self) -> RunGenerator:
        raise NotImplementedError

    def update(self) -> Status:
        """Unused: :meth:`tick` drives the child directly."""
        return self.status

    def stop(self, new_status: Status = INVALID) -> None:
        """Finish or halt: reset the child (halting it if running), then this node."""
        halt(self.decorated)
        self.reset_state()
        self.terminate(new_status)
        self.status = new_status
        self.iterator = self.tick()


class Inverter(DecoratorNode):
    """SUCCESS becomes FAILURE and FAILURE becomes SUCCESS; RUNNING stays RUNNING.

    ``<Inverter> <TargetVisible/> </Inverter>``
    """

    DESCRIPTION = "Swap the child's SUCCESS and FAILURE."

    def _run(self) -> RunGenerator:
        status = yield from tick_child(self.child)
        if status == RUNNING or status is SKIPPED:
            self.feedback_message = describe(self.child, f"returned {status.value}")
            return status
        inverted = FAILURE if status == SUCCESS else SUCCESS
        self.feedback_message = (describe(self.child, f"returned {status.value}")
                                 + f"; inverted to {inverted.value}")
        return inverted


class ForceSuccess(DecoratorNode):
    """Return SUCCESS whenever the child finishes; RUNNING while it runs.

    ``<ForceSuccess> <LogAttempt/> </ForceSuccess>``
    """

    DESCRIPTION = "Return SUCCESS whatever the child's result."

    def _run(self) -> RunGenerator:
        status = yield from tick_child(self.child)
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return status if status == RUNNING or status is SKIPPED else SUCCESS


class ForceFailure(DecoratorNode):
    """Return FAILURE whenever the child finishes; RUNNING while it runs.

    ``<ForceFailure> <LogAttempt/> </ForceFailure>``
    """

    DESCRIPTION = "Return FAILURE whatever the child's result."

    def _run(self) -> RunGenerator:
        status = yield from tick_child(self.child)
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return status if status == RUNNING or status is SKIPPED else FAILURE


class KeepRunningUntilFailure(DecoratorNode):
    """Return RUNNING while the child succeeds or runs; FAILURE when it fails.

    ``<KeepRunningUntilFailure> <TrackTarget/> </KeepRunningUntilFailure>``
    """

    DESCRIPTION = "Keep ticking the child until it fails; never succeeds."

    def _run(self) -> RunGenerator:
        status = yield from tick_child(self.child)
        if status == SUCCESS:
            # The child restarts from IDLE on the next tick, as BT.CPP's resetChild().
            halt(self.child)
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return FAILURE if status == FAILURE else RUNNING


class _Loop(DecoratorNode):
    """Tick the child again while it returns ``AGAIN``, up to the ``COUNT`` port's number of
    times (-1: forever); the shared body of :class:`RetryUntilSuccessful` and :class:`Repeat`.

    Between rounds the child is reset. A child that had been RUNNING and then finishes is
    ticked again at once (BT.CPP loops within the tick); one that finished synchronously
    is ticked again on the next tick (see the module notes).
    """

    COUNT: ClassVar[str] = "num_attempts"
    AGAIN: ClassVar[Status] = FAILURE
    ROUND: ClassVar[str] = "attempt"
    REREAD_COUNT: ClassVar[bool] = False  # read the port again after each round

    def reset_state(self) -> None:
        self._rounds = 0

    def _more(self, limit: int) -> bool:
        return limit == -1 or self._rounds < limit

    def _run(self) -> RunGenerator:
        limit = self.get_input(self.COUNT)
        again = "failed" if self.AGAIN == FAILURE else "succeeded"
        while self._more(limit):
            was_idle = self.child.status != RUNNING
            status = yield from tick_child(self.child)
            if status == RUNNING:
                self.feedback_message = describe(self.child, "is running") + \
                    f" ({self.ROUND} {self._rounds + 1})"
                return RUNNING
            if status is SKIPPED:
                self.feedback_message = describe(self.child, "was skipped")
                return SKIPPED
            if status != self.AGAIN:
                self.feedback_message = self._ended(status)
                return status
            self._rounds += 1
            if self.REREAD_COUNT:
                limit = self.get_input(self.COUNT)
            halt(self.child)
            self.feedback_message = describe(self.child, again) + \
                f" ({self.ROUND} {self._rounds} of {'∞' if limit == -1 else limit})"
            if was_idle and self._more(limit):
                return RUNNING
        self.feedback_message = self._exhausted()
        return self.AGAIN

    def _ended(self, status: Status) -> str:
        raise NotImplementedError

    def _exhausted(self) -> str:
        raise NotImplementedError


class RetryUntilSuccessful(_Loop):
    """Tick a failing child again, up to ``num_attempts`` times (-1: forever).

    BT.CPP ``RetryNode``. SUCCESS of the child is SUCCESS; after the last failed attempt the
    node fails. Between attempts the child is reset; see the module notes for why a child
    that fails synchronously is retried on the next tick.

    ``<RetryUntilSuccessful num_attempts="3"> <Grasp/> </RetryUntilSuccessful>``
    """

    DESCRIPTION = "Retry a failing child up to num_attempts times."
    PORTS = (
        input_port("num_attempts", "int", minimum=-1,
                   description="Execute again a failing child up to N times. "
                               "Use -1 to create an infinite loop."),
    )
    REREAD_COUNT = True  # BT.CPP re-reads it: a child may change it

    def _ended(self, status: Status) -> str:
        return describe(self.child, "succeeded") + f" on attempt {self._rounds + 1}"

    def _exhausted(self) -> str:
        return describe(self.child, "failed") + f" on all {self._rounds} attempts"


class Repeat(_Loop):
    """Tick a succeeding child again, ``num_cycles`` times in all (-1: forever).

    BT.CPP ``RepeatNode``: FAILURE of the child is FAILURE; after ``num_cycles`` successes
    the node succeeds. Loop-and-tick rules as :class:`RetryUntilSuccessful`.

    ``<Repeat num_cycles="3"> <Observe/> </Repeat>``
    """

    DESCRIPTION = "Repeat a succeeding child num_cycles times."
    PORTS = (
        input_port("num_cycles", "int", minimum=-1,
                   description="Repeat a successful child up to N times. "
                               "Use -1 to create an infinite loop."),
    )
    COUNT = "num_cycles"
    AGAIN = SUCCESS
    ROUND = "cycle"

    def _ended(self, status: Status) -> str:
        return describe(self.child, "failed") + f" in cycle {self._rounds + 1}"

    def _exhausted(self) -> str:
        return f"'{self.child.name}' succeeded {self._rounds} times"


class Timeout(DecoratorNode):
    """Halt the child and fail if it is still RUNNING ``msec`` milliseconds after it started.

    BT.CPP ``TimeoutNode``: the clock starts on the first tick; ``msec="0"`` never times out.
    When the deadline has passed the child is halted without being ticked again.

    ``<Timeout msec="5000"> <ExecuteMotion/> </Timeout>``
    """

    DESCRIPTION = "Fail, halting the child, if it runs longer than msec milliseconds."
    PORTS = (
        input_port("msec", "int", minimum=0,
                   description="After a certain amount of time, halt() the child if it is "
                               "still running."),
    )

    def __init__(self, name: str, child: Behaviour, clock: Clock = time.monotonic) -> None:
        self._clock = clock
        super().__init__(name, child)

    def reset_state(self) -> None:
        self._deadline: float | None = None
        self._started = False

    def _run(self) -> RunGenerator:
        msec = self.get_input("msec")
        if not self._started:
            self._started = True
            self._deadline = self._clock() + msec / 1000.0 if msec > 0 else None
        expired = self._deadline is not None and self._clock() >= self._deadline
        if expired and self.child.status == RUNNING:
            halt(self.child)
            self.feedback_message = f"'{self.child.name}' still running after {msec} ms: halted"
            return FAILURE
        status = yield from tick_child(self.child)
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return status


class Delay(DecoratorNode):
    """Wait ``delay_msec`` milliseconds (returning RUNNING), then tick the child.

    BT.CPP ``DelayNode``; the wait restarts each time the node starts afresh.

    ``<Delay delay_msec="200"> <Observe/> </Delay>``
    """

    DESCRIPTION = "Wait delay_msec milliseconds before ticking the child."
    PORTS = (
        input_port("delay_msec", "int", minimum=0,
                   description="Tick the child after a few milliseconds"),
    )

    def __init__(self, name: str, child: Behaviour, clock: Clock = time.monotonic) -> None:
        self._clock = clock
        super().__init__(name, child)

    def reset_state(self) -> None:
        self._ready_at: float | None = None

    def _run(self) -> RunGenerator:
        msec = self.get_input("delay_msec")
        if self._ready_at is None:
            self._ready_at = self._clock() + msec / 1000.0
        if self._clock() < self._ready_at:
            self.feedback_message = f"waiting {msec} ms before ticking '{self.child.name}'"
            return RUNNING
        status = yield from tick_child(self.child)
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return status


class SubTree(DecoratorNode):
    """The instance of a ``<SubTree ID="...">``: passes its child's status through.

    BT.CPP ``SubTreeNode``. Its only job is to stand in the tree where the XML named the
    subtree, so a recorder can say which instance of which subtree is running. Built by the
    loader, not registered: the blackboard scoping happens at load time.

    ``<SubTree ID="Grasp" target="{target}" _autoremap="false"/>``
    """

    DESCRIPTION = "An instance of another BehaviorTree of the file."

    def __init__(self, name: str, child: Behaviour, tree_id: str = "") -> None:
        super().__init__(name, child)
        self.tree_id = tree_id

    def _run(self) -> RunGenerator:
        status = yield from tick_child(self.child)
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return status
