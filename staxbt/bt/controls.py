"""Control nodes with BehaviorTree.CPP v4 semantics, as py_trees composites.

A control node decides which of its children to tick and what its own status is. The ones
here follow BT.CPP 4's ``src/controls/`` (and nav2's ``RecoveryNode``) tick for tick, which
py_trees' own composites do not quite do (its Parallel knows no thresholds, its Sequence keeps
finished children's statuses):

* every time a control node finishes (SUCCESS or FAILURE) or is halted it resets all its
  children, halting those still RUNNING — BT.CPP's ``resetChildren()``;
* "halt" is py_trees' ``stop(INVALID)``, and BT.CPP's IDLE is py_trees' INVALID;
* a child that is not RUNNING is reset by setting its status to INVALID, without calling its
  ``terminate()``: BT.CPP only calls ``halt()`` on a RUNNING node.

Example::

    <RecoveryNode name="GraspWithRecovery" number_of_retries="2">
        <Grasp/>
        <ResetArm/>
    </RecoveryNode>

Holds: :class:`ControlNode` (base), :class:`Sequence`, :class:`ReactiveSequence`,
:class:`Fallback`, :class:`ReactiveFallback`, :class:`Parallel`, :class:`RecoveryNode`,
:class:`TreeLogicError`, and the helpers :func:`halt`, :func:`tick_child` and :func:`drive`
shared with :mod:`staxbt.bt.decorators`.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Generator, Iterator, Mapping
from collections.abc import Sequence as SequenceOf
from typing import Any, ClassVar

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from staxbt.bt.ports import NodeKind, PortBehaviour, input_port

RUNNING, SUCCESS, FAILURE, INVALID = Status.RUNNING, Status.SUCCESS, Status.FAILURE, Status.INVALID


class TreeLogicError(RuntimeError):
    """The tree broke a rule while ticking (BT.CPP ``LogicError``), e.g. a child returned IDLE."""


class Skipped(enum.Enum):
    """BT.CPP's SKIPPED, which py_trees' Status lacks: a node a pre-condition (``_skipIf``,
    ``_while``) passed over. Its status stays INVALID (IDLE); its parent reads SKIPPED."""

    SKIPPED = "SKIPPED"


SKIPPED = Skipped.SKIPPED
#: What a parent can read from a ticked child.
ChildStatus = Status | Skipped
#: What a node's ``_run`` returns: yields the nodes it ticks, returns its own new status.
RunGenerator = Generator[Behaviour, None, ChildStatus]


def halt(node: Behaviour) -> None:
    """BT.CPP ``haltChild()``: halt ``node`` if it is RUNNING, then reset it to INVALID (IDLE)."""
    if node.status == RUNNING:
        node.stop(INVALID)
        on_halted = getattr(node, "on_halted", None)  # a node's _onHalted script
        if on_halted is not None:
            on_halted()
    else:
        # Nothing to cancel: a finished node only needs its status cleared.
        node.status = INVALID


def was_skipped(node: Behaviour) -> bool:
    """Whether ``node``'s last tick was SKIPPED (BT.CPP: the status it told its parent)."""
    return getattr(node, "skipped", False)


def tick_child(child: Behaviour) -> RunGenerator:
    """Tick ``child`` (yielding every node it ticks, for visitors) and return its status."""
    child.skipped = False
    yield from child.tick()
    if child.skipped:
        return SKIPPED
    if child.status == INVALID:
        raise TreeLogicError(f"'{child.name}' returned INVALID; a ticked node must return "
                        "SUCCESS, FAILURE or RUNNING")
    return child.status


def drive(node: Behaviour, run: Callable[[], RunGenerator]) -> Iterator[Behaviour]:
    """The py_trees tick lifecycle around a ``_run`` generator (shared with decorators)."""
    if node.status != RUNNING:
        node.initialise()
    status = yield from run()
    if status == RUNNING:
        node.status = RUNNING
    elif status is SKIPPED:
        node.stop(INVALID)
        node.skipped = True
    else:
        node.stop(status)
    yield node


def describe(child: Behaviour, verb: str) -> str:
    """``"'child' failed: its own reason"`` — the reason chain a replay reads."""
    reason = f": {child.feedback_message}" if child.feedback_message else ""
    return f"'{child.name}' {verb}{reason}"


class ControlNode(PortBehaviour, py_trees.composites.Composite):
    """Base of the control nodes: BT.CPP reset rules on top of a py_trees composite."""

    KIND: ClassVar[NodeKind] = NodeKind.CONTROL
    #: Child-count rule checked by the loader.
    MIN_CHILDREN: ClassVar[int] = 1
    MAX_CHILDREN: ClassVar[int | None] = None

    def __init__(self, name: str, children: SequenceOf[Behaviour]) -> None:
        super().__init__(name, children)
        self.reset_state()

    def reset_state(self) -> None:
        """Forget progress (running child index, counters); called on finish and on halt."""

    def tick(self) -> Iterator[Behaviour]:
        """Tick with BT.CPP semantics; yields every ticked node, then itself."""
        return drive(self, self._run)

    def _run(self) -> RunGenerator:
        raise NotImplementedError

    def stop(self, new_status: Status = INVALID) -> None:
        """Finish or halt: reset every child (halting running ones), then this node."""
        for child in self.children:
            halt(child)
        self.reset_state()
        if new_status == INVALID:
            self.current_child = None
        self.terminate(new_status)
        self.status = new_status
        self.iterator = self.tick()

    def _tick(self, child: Behaviour) -> RunGenerator:
        self.current_child = child
        return tick_child(child)


class _InOrder(ControlNode):
    """Tick children in order until one returns ``STOP``; resume at a RUNNING child.

    The shared body of :class:`Sequence` (stops on FAILURE) and :class:`Fallback` (stops on
    SUCCESS): RUNNING keeps the index, so earlier children are not re-ticked.
    """

    STOP: ClassVar[Status] = FAILURE
    STOPPED: ClassVar[str] = "failed"
    ALL: ClassVar[str] = "succeeded"

    def reset_state(self) -> None:
        self._index = 0
        self._skipped = 0

    def _run(self) -> RunGenerator:
        while self._index < len(self.children):
            child = self.children[self._index]
            status = yield from self._tick(child)
            if status == RUNNING:
                self.feedback_message = describe(child, "is running")
                return RUNNING
            if status == self.STOP:
                self.feedback_message = describe(child, self.STOPPED)
                return self.STOP
            self._skipped += status is SKIPPED
            self._index += 1
        if self._skipped == len(self.children):
            self.feedback_message = f"all {len(self.children)} children skipped"
            return SKIPPED
        self.feedback_message = f"all {len(self.children)} children {self.ALL}"
        return SUCCESS if self.STOP == FAILURE else FAILURE


class Sequence(_InOrder):
    """Tick children in order while they succeed; resume at a RUNNING child on the next tick.

    BT.CPP ``SequenceNode``: a FAILURE resets the sequence (the next tick starts again at the
    first child); RUNNING keeps the index, so earlier children are not re-ticked.

    ``<Sequence> <Detect/> <Grasp/> </Sequence>``
    """

    DESCRIPTION = "Tick children in order until one fails; resumes at the running child."


class Fallback(_InOrder):
    """Tick children in order until one succeeds; resume at a RUNNING child on the next tick.

    BT.CPP ``FallbackNode``, the mirror image of :class:`Sequence`.

    ``<Fallback> <IsGrasped/> <Grasp/> </Fallback>``
    """

    DESCRIPTION = "Tick children in order until one succeeds; resumes at the running child."
    STOP = SUCCESS
    STOPPED = "succeeded"
    ALL = "failed"


class _Reactive(ControlNode):
    """Tick every child from the first on every tick until one returns ``STOP``.

    The shared body of :class:`ReactiveSequence` (stops on FAILURE) and
    :class:`ReactiveFallback` (stops on SUCCESS): a RUNNING child halts every other one.
    """

    STOP: ClassVar[Status] = FAILURE
    STOPPED: ClassVar[str] = "failed"
    ALL: ClassVar[str] = "succeeded"

    def _run(self) -> RunGenerator:
        skipped = 0
        for child in self.children:
            status = yield from self._tick(child)
            if status == RUNNING:
                for other in self.children:
                    if other is not child:
                        halt(other)
                self.feedback_message = describe(child, "is running")
                return RUNNING
            if status == self.STOP:
                self.feedback_message = describe(child, self.STOPPED)
                return self.STOP
            skipped += status is SKIPPED
        if skipped == len(self.children):
            self.feedback_message = f"all {len(self.children)} children skipped"
            return SKIPPED
        self.feedback_message = f"all {len(self.children)} children {self.ALL}"
        return SUCCESS if self.STOP == FAILURE else FAILURE


class ReactiveSequence(_Reactive):
    """Tick every child from the first on every tick, so earlier conditions are re-checked.

    BT.CPP ``ReactiveSequence``: when a child is RUNNING every other child is halted (a later
    child that was running is pre-empted); a FAILURE resets all children.

    ``<ReactiveSequence> <TargetStillHidden/> <ExecuteMotion/> </ReactiveSequence>``
    """

    DESCRIPTION = "Re-tick all children from the first each tick; fails as soon as one fails."


class ReactiveFallback(_Reactive):
    """Tick every child from the first on every tick until one succeeds.

    BT.CPP ``ReactiveFallback``: when a child is RUNNING every other child is halted; a
    SUCCESS resets all children.

    ``<ReactiveFallback> <TargetVisible/> <SearchStep/> </ReactiveFallback>``
    """

    DESCRIPTION = "Re-tick all children from the first each tick; succeeds as soon as one does."
    STOP = SUCCESS
    STOPPED = "succeeded"
    ALL = "failed"


def threshold(value: int, child_count: int) -> int:
    """BT.CPP Parallel threshold: negative counts from the end, so -1 means all children."""
    return max(child_count + value + 1, 0) if value < 0 else value


class Parallel(ControlNode):
    """Tick all unfinished children each tick; succeed or fail on count thresholds.

    BT.CPP ``ParallelNode``: a child that finished is not ticked again until the parallel
    itself finishes. After each child the parallel succeeds once ``success_count`` children
    succeeded, and fails once ``failure_count`` children failed or success has become
    impossible; it then halts the children still running (later ones are not ticked).

    ``<Parallel success_count="1" failure_count="1"> <Move/> <WatchSuction/> </Parallel>``
    """

    DESCRIPTION = "Tick children concurrently; finish on success_count / failure_count."
    PORTS = (
        input_port("success_count", "int", default=-1,
                   description="number of children that need to succeed to trigger a "
                               "SUCCESS (-1: all)"),
        input_port("failure_count", "int", default=1,
                   description="number of children that need to fail to trigger a "
                               "FAILURE (-1: all)"),
    )

    @classmethod
    def check_config(cls, literals: Mapping[str, Any], child_count: int) -> tuple[str, str] | None:
        for port in ("success_count", "failure_count"):
            if port in literals and threshold(literals[port], child_count) > child_count:
                verb = "succeed" if port == "success_count" else "fail"
                return (f"<Parallel> has {child_count} children but {port}="
                        f"\"{literals[port]}\", so it could never {verb}",
                        f"use at most {child_count}, or -1 for all children")
        return None

    def reset_state(self) -> None:
        self._completed: set[int] = set()
        self._successes = 0
        self._failures = 0

    def _thresholds(self) -> tuple[int, int]:
        count = len(self.children)
        needed = threshold(self.get_input("success_count"), count)
        allowed = threshold(self.get_input("failure_count"), count)
        if needed > count or allowed > count:
            raise TreeLogicError(f"{self.name}: thresholds ({needed} successes, {allowed} "
                                 f"failures) exceed the {count} children")
        return needed, allowed

    def _run(self) -> RunGenerator:
        needed, allowed = self._thresholds()
        # BT.CPP: with success_count="-1" (all), a skipped child counts as a success.
        all_needed = self.get_input("success_count") < 0
        count = len(self.children)
        skipped = 0
        for index, child in enumerate(self.children):
            if index not in self._completed:
                status = yield from self._tick(child)
                if status == SUCCESS:
                    self._successes += 1
                if status == FAILURE:
                    self._failures += 1
                if status is SKIPPED:
                    skipped += 1  # not completed: ticked again next time
                elif status != RUNNING:
                    self._completed.add(index)
            if self._successes >= needed or (all_needed and self._successes + skipped >= needed):
                self.feedback_message = f"{self._successes} of {count} children succeeded"
                return SUCCESS
            if count - self._failures < needed or self._failures == allowed:
                self.feedback_message = (f"{self._failures} of {count} children failed "
                                         f"({needed} successes needed)")
                return FAILURE
        if skipped == count:
            self.feedback_message = f"all {count} children skipped"
            return SKIPPED
        self.feedback_message = (f"{self._successes} succeeded, {self._failures} failed, "
                                 f"{count - len(self._completed)} running")
        return RUNNING


class RecoveryNode(ControlNode):
    """Tick the first child; on its failure run the recovery (second child) and retry.

    nav2 ``RecoveryNode``: SUCCESS of the first child is SUCCESS. On its FAILURE the recovery
    is ticked; if the recovery succeeds the first child is retried (in the same tick), at most
    ``number_of_retries`` times; if the recovery fails, or the retries are used up, the node
    fails. RUNNING from either child is RUNNING and resumes that child on the next tick.

    ``<RecoveryNode number_of_retries="1"> <ExecuteMotion/> <ResetArm/> </RecoveryNode>``
    """

    DESCRIPTION = "Run a recovery when the first child fails, then retry it (nav2 semantics)."
    MIN_CHILDREN = 2
    MAX_CHILDREN = 2
    PORTS = (
        input_port("number_of_retries", "int", default=1, minimum=0,
                   description="Number of retries"),
    )

    def reset_state(self) -> None:
        self._current = 0
        self._retries = 0

    def _run(self) -> RunGenerator:
        allowed = self.get_input("number_of_retries")
        first, recovery = self.children
        while self._retries <= allowed:
            if self._current == 0:
                status = yield from self._tick(first)
                if status != FAILURE:
                    self.feedback_message = describe(first, "succeeded" if status == SUCCESS
                                                     else "is running")
                    return status
                if self._retries >= allowed:
                    self.feedback_message = (describe(first, "failed")
                                             + f" after {self._retries} of {allowed} retries")
                    return FAILURE
                halt(first)
                self._current = 1
            else:
                status = yield from self._tick(recovery)
                if status == RUNNING:
                    self.feedback_message = describe(recovery, "(recovery) is running")
                    return RUNNING
                if status == FAILURE:
                    self.feedback_message = describe(recovery, "(recovery) failed")
                    return FAILURE
                halt(recovery)
                self._retries += 1
                self._current = 0
        # Only reached when number_of_retries (a {key}) dropped below the retries made so far.
        self.feedback_message = f"{self._retries} retries made, only {allowed} allowed"
        return FAILURE
