"""BT.CPP v4 scripting in a tree: the Script nodes and the pre/post-condition attributes.

Nodes (built in, as in BT.CPP's factory)::

    <Script code="attempts := 0; skip_destack := false"/>
    <ScriptCondition code="attempts &lt; 3"/>
    <Precondition if="skip_destack == false" else="SUCCESS"> <Destack/> </Precondition>
    <Sleep msec="200"/>

Attributes every node accepts (BT.CPP ``tree_node.cpp``)::

    <Destack _skipIf="skip_destack" _onSuccess="destacked += 1" _post="steps += 1"/>

Pre-conditions are read in the order ``_failureIf``, ``_successIf``, ``_skipIf``, ``_while``,
and only while the node is IDLE (INVALID), except ``_while``, which is read on every tick: when
it turns false under a RUNNING node the node is halted and SKIPPED. A pre-condition that
decides the status replaces the node's tick. When the node finishes, ``_onSuccess`` or
``_onFailure`` runs, then ``_post``; ``_onHalted`` runs when a parent halts the node while it
is RUNNING.

Every script is parsed when the tree loads (:mod:`staxbt.bt.script`); its names are resolved
in the node's SubTree scope then, as the node's ``{key}`` ports are.

Holds: :class:`ScriptScope`, :class:`TreeScriptError`, :data:`CONDITION_ATTRIBUTES`,
:func:`attach_conditions`, and the nodes :class:`Script`, :class:`ScriptCondition`,
:class:`Precondition` and :class:`Sleep`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

import py_trees
from py_trees.behaviour import Behaviour
from py_trees.common import Status

from staxbt.bt.controls import (
    FAILURE,
    INVALID,
    RUNNING,
    SKIPPED,
    SUCCESS,
    ChildStatus,
    RunGenerator,
    TreeLogicError,
    describe,
    halt,
    tick_child,
    was_skipped,
)
from staxbt.bt.decorators import Clock, DecoratorNode
from staxbt.bt.ports import KeyRef, NodeKind, PortBehaviour, PortValueError, input_port
from staxbt.bt.script import (
    Environment,
    Program,
    ScriptRuntimeError,
    ScriptSyntaxError,
    parse_script,
)

PRE_CONDITIONS = ("_failureIf", "_successIf", "_skipIf", "_while")
POST_CONDITIONS = ("_onSuccess", "_onFailure", "_post", "_onHalted")
#: The script attributes any node may carry.
CONDITION_ATTRIBUTES = frozenset(PRE_CONDITIONS + POST_CONDITIONS)
_STATUS_NAMES = {"SUCCESS": SUCCESS, "FAILURE": FAILURE, "RUNNING": RUNNING,
                 "SKIPPED": SKIPPED}
# What a true pre-condition returns instead of the tick (a false _while: SKIPPED).
_DECIDES = {"_failureIf": FAILURE, "_successIf": SUCCESS, "_skipIf": SKIPPED}


class TreeScriptError(TreeLogicError):
    """A script that failed while the tree ticked (BT.CPP throws): where, which, and why."""


@dataclass(frozen=True)
class ScriptScope:
    """Where a node's scripts run: its SubTree scope's key resolver, the enums, its source."""

    resolve: Callable[[str], str]
    enums: Mapping[str, int]
    where: str  # "FILE:LINE" of the node

    def run(self, program: Program, what: str) -> Any:
        """Run ``program`` on the blackboard; a failure is a :class:`TreeScriptError`."""
        return self._guarded(program, what, program.run)

    def test(self, program: Program, what: str) -> bool:
        """Run ``program`` and read its value as a condition."""
        return self._guarded(program, what, program.test)

    def _guarded(self, program: Program, what: str, call: Callable[[Environment], Any]) -> Any:
        try:
            return call(self._environment())
        except ScriptRuntimeError as error:
            raise TreeScriptError(f"{self.where}: {what} \"{program.text}\": {error}") from None

    def _environment(self) -> Environment:
        # Scripts read and write the blackboard's storage directly, as BT.CPP's do; the
        # recorder reads that storage for its blackboard changes.
        return Environment(py_trees.blackboard.Blackboard.storage, self.resolve, self.enums)


class Scripted:
    """Mixin of the nodes whose ports hold scripts; the loader parses them and calls
    :meth:`bind_scripts` with the node's scope."""

    #: Ports whose text is a script.
    SCRIPT_PORTS: ClassVar[tuple[str, ...]] = ()
    _scope: ScriptScope | None = None
    _programs: Mapping[str, Program] = MappingProxyType({})
    name: str
    binding: Callable[[str], Any]
    get_input: Callable[[str], Any]

    def bind_scripts(self, scope: ScriptScope) -> None:
        """Keep the scope and parse the literal scripts (the loader has checked them)."""
        self._scope = scope
        self._programs = {port: parse_script(self.binding(port).value)
                          for port in self.SCRIPT_PORTS
                          if not isinstance(self.binding(port), KeyRef)}

    def program(self, port: str) -> Program:
        """The script of ``port``: parsed at load, or parsed now from its blackboard entry."""
        if port in self._programs:
            return self._programs[port]
        try:
            return parse_script(str(self.get_input(port)))
        except ScriptSyntaxError as error:
            raise TreeScriptError(f"{self.scope.where}: the script in port '{port}' does not "
                                  f"parse: {error}") from None

    @property
    def scope(self) -> ScriptScope:
        """Where the scripts run; set by the loader."""
        if self._scope is None:
            raise TreeLogicError(f"{self.name}: its scripts were not bound; load the tree "
                                 "with load_tree")
        return self._scope


class Script(Scripted, PortBehaviour):
    """Run a script, then succeed. ``<Script code="attempts := 0"/>``"""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Run a script (BT.CPP scripting language), then return SUCCESS."
    PORTS = (input_port("code", "str", description="Piece of code that can be parsed"),)
    SCRIPT_PORTS = ("code",)

    def update(self) -> Status:
        """Run the code."""
        program = self.program("code")
        value = self.scope.run(program, "Script")
        self.feedback_message = f"ran {program.text!r} -> {value!r}"
        return SUCCESS


class ScriptCondition(Scripted, PortBehaviour):
    """SUCCESS if the script's value is true, else FAILURE. ``<ScriptCondition code="n > 2"/>``"""

    KIND = NodeKind.CONDITION
    DESCRIPTION = "Return SUCCESS if the script's value is true, FAILURE otherwise."
    PORTS = (input_port("code", "str",
                        description="Piece of code that can be parsed. Must return false "
                                    "or true"),)
    SCRIPT_PORTS = ("code",)

    def update(self) -> Status:
        """Evaluate the condition."""
        program = self.program("code")
        truth = self.scope.test(program, "ScriptCondition")
        self.feedback_message = f"{program.text!r} is {'true' if truth else 'false'}"
        return SUCCESS if truth else FAILURE


def _else_status(value: str) -> None:
    if value not in _STATUS_NAMES:
        raise PortValueError(f"else=\"{value}\" is not a status",
                             "write SUCCESS, FAILURE, RUNNING or SKIPPED")


class Precondition(Scripted, DecoratorNode):
    """Tick the child only if the ``if`` script is true; else return ``else``.

    BT.CPP ``PreconditionNode``: once the child is RUNNING it is ticked on until it finishes
    without the script being read again (a halt does not forget that, as in BT.CPP).

    ``<Precondition if="skip_destack == false" else="SUCCESS"> <Destack/> </Precondition>``
    """

    DESCRIPTION = "Tick the child if the script 'if' is true, else return the 'else' status."
    PORTS = (
        input_port("if", "str", description="the condition, a script"),
        input_port("else", "str", default="FAILURE", check=_else_status,
                   description="Return status if condition is false"),
    )
    SCRIPT_PORTS = ("if",)

    def __init__(self, name: str, child: Behaviour) -> None:
        super().__init__(name, child)
        self._child_running = False

    def _run(self) -> RunGenerator:
        program = self.program("if")
        if not self._child_running:
            self._child_running = self.scope.test(program, "Precondition")
        if not self._child_running:
            verdict = self.get_input("else")
            self.feedback_message = f"{program.text!r} is false: {verdict}"
            return _STATUS_NAMES[verdict]
        status = yield from tick_child(self.child)
        if status != RUNNING:
            self._child_running = False
        self.feedback_message = describe(self.child, f"returned {status.value}")
        return status


class Sleep(PortBehaviour):
    """RUNNING for ``msec`` milliseconds, then SUCCESS. ``<Sleep msec="200"/>``

    BT.CPP ``SleepNode``: ``msec="0"`` succeeds at once; the clock is injectable, as
    :class:`staxbt.bt.decorators.Delay`'s.
    """

    KIND = NodeKind.ACTION
    DESCRIPTION = "Return RUNNING for msec milliseconds, then SUCCESS."
    PORTS = (input_port("msec", "int", minimum=0, description="milliseconds to sleep"),)

    def __init__(self, name: str, clock: Clock = time.monotonic) -> None:
        super().__init__(name)
        self._clock = clock
        self._until = 0.0

    def initialise(self) -> None:
        """Start the wait."""
        self._until = self._clock() + self.get_input("msec") / 1000.0

    def update(self) -> Status:
        """Wait until the time is up."""
        if self._clock() < self._until:
            self.feedback_message = f"sleeping {self.get_input('msec')} ms"
            return RUNNING
        self.feedback_message = f"slept {self.get_input('msec')} ms"
        return SUCCESS


# ---------------------------------------------------------------------------------------------
# Pre- and post-conditions on any node.


@dataclass(frozen=True)
class _Conditions:
    """A node's condition scripts, by attribute, and where they run."""

    programs: Mapping[str, Program]
    scope: ScriptScope

    def before(self, node: Behaviour) -> tuple[ChildStatus, str] | None:
        """BT.CPP ``checkPreConditions``: the status that replaces the tick and the attribute
        that decided it, or None."""
        for attribute in PRE_CONDITIONS:
            program = self.programs.get(attribute)
            if program is None:
                continue
            if node.status == INVALID:
                truth = self.scope.test(program, attribute)
                if truth and attribute != "_while":
                    return _DECIDES[attribute], attribute
                if not truth and attribute == "_while":
                    return SKIPPED, attribute
            elif (node.status == RUNNING and attribute == "_while"
                  and not self.scope.test(program, attribute)):
                halt(node)
                return SKIPPED, attribute
        return None

    def after(self, status: Status) -> None:
        """BT.CPP ``checkPostConditions``: ``_onSuccess`` / ``_onFailure``, then ``_post``."""
        which = "_onSuccess" if status == SUCCESS else "_onFailure"
        for attribute in (which, "_post"):
            if attribute in self.programs:
                self.scope.run(self.programs[attribute], attribute)

    def halted(self) -> None:
        """BT.CPP ``haltNode``'s ``_onHalted``."""
        if "_onHalted" in self.programs:
            self.scope.run(self.programs["_onHalted"], "_onHalted")


def attach_conditions(node: Behaviour, programs: Mapping[str, Program],
                      scope: ScriptScope) -> None:
    """Give ``node`` its condition scripts: its tick checks them as BT.CPP's
    ``executeTick`` does, and a halt while RUNNING runs ``_onHalted``."""
    conditions = _Conditions(dict(programs), scope)
    own_tick = node.tick

    def tick() -> Iterator[Behaviour]:
        decided = conditions.before(node)
        # Which pre-condition decided this tick, for the recorder (BT.CPP skips tick()).
        node.decided_by = None if decided is None else decided[1]
        if decided is None:
            yield from own_tick()
            status: ChildStatus = SKIPPED if was_skipped(node) else node.status
        else:
            status = decided[0]
            if status is SKIPPED:
                node.skipped = True
            else:
                node.status = status
            node.feedback_message = f"{node.decided_by} decided {status.value}"
            yield node
        if status in (SUCCESS, FAILURE):
            conditions.after(status)

    node.tick = tick  # the instance's tick: parents and the tree call node.tick()
    node.on_halted = conditions.halted
