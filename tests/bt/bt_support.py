"""Test doubles for the behaviour-tree tests: scripted leaves, an event log, a fake clock."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from py_trees.common import Status

from staxbt.bt.loader import LoadedTree, load_tree
from staxbt.bt.ports import NodeKind, PortBehaviour, input_port, output_port
from staxbt.bt.registry import NodeRegistry, builtin_registry

# IDLE: BT.CPP name of the status py_trees calls INVALID.
S, F, R, IDLE = Status.SUCCESS, Status.FAILURE, Status.RUNNING, Status.INVALID
_LETTERS = {"S": S, "F": F, "R": R}


@dataclass
class EventLog:
    """Ordered ("tick" | "halt", node name) events; :meth:`take` returns and clears them."""

    events: list[tuple[str, str]] = field(default_factory=list)

    def add(self, event: str, name: str) -> None:
        self.events.append((event, name))

    def take(self) -> list[tuple[str, str]]:
        taken, self.events = self.events, []
        return taken


class FakeClock:
    """A monotonic clock the test moves by hand (seconds)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def advance_ms(self, msec: float) -> None:
        self.now += msec / 1000.0


class Scripted(PortBehaviour):
    """Returns the statuses of ``script`` ("R,R,S"), one per tick; repeats the last one."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Test double: return the scripted statuses, one per tick."
    PORTS = (input_port("script", "str", default="S", description="comma-separated S/F/R"),)

    def __init__(self, name: str, log: EventLog) -> None:
        super().__init__(name)
        self.log = log
        self.ticks = 0
        self.initialises = 0
        self.halts = 0

    def initialise(self) -> None:
        self.initialises += 1

    def update(self) -> Status:
        script = self.get_input("script").split(",")
        status = _LETTERS[script[min(self.ticks, len(script) - 1)].strip()]
        self.ticks += 1
        self.log.add("tick", self.name)
        self.feedback_message = f"scripted {status.value}"
        return status

    def terminate(self, new_status: Status) -> None:
        if new_status == IDLE:
            self.halts += 1
            self.log.add("halt", self.name)


class ScriptedCondition(Scripted):
    """A :class:`Scripted` registered as a Condition."""

    KIND = NodeKind.CONDITION
    DESCRIPTION = "Test double condition: return the scripted statuses."


class Write(PortBehaviour):
    """Writes its ``value`` input to its ``out`` output and succeeds."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Test double: copy value to out."
    PORTS = (input_port("value", "any", default="written"), output_port("out", "any"))

    def update(self) -> Status:
        self.set_output("out", self.get_input("value"))
        return S


class Read(PortBehaviour):
    """Reads ``inp`` every tick into :attr:`seen` and succeeds."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Test double: read inp."
    PORTS = (input_port("inp", "any"),)

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.seen: list[Any] = []

    def update(self) -> Status:
        self.seen.append(self.get_input("inp"))
        return S


class ReadInt(Read):
    """Reads an int port ``n``."""

    DESCRIPTION = "Test double: read an int."
    PORTS = (input_port("n", "int"),)

    def update(self) -> Status:
        self.seen.append(self.get_input("n"))
        return S


class MakeBelief(PortBehaviour):
    """Writes a Belief-typed output."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Test double: produce a belief."
    PORTS = (output_port("belief", "Belief", description="the perceived shelf"),)

    def update(self) -> Status:
        self.set_output("belief", {"objects": 3})
        return S


class RankActions(PortBehaviour):
    """Reads a Belief, writes an ActionList."""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Test double: rank actions."
    PORTS = (
        input_port("belief", "Belief", description="what the robot believes"),
        output_port("actions", "ActionList", default="{=}", description="best first"),
    )

    def update(self) -> Status:
        self.set_output("actions", ["push"])
        return S


def make_registry(log: EventLog, clock: FakeClock) -> NodeRegistry:
    """The built-ins (on the fake clock) plus every test double above."""
    registry = builtin_registry(clock=clock)
    registry.register(Scripted, log=log)
    registry.register(ScriptedCondition, log=log)
    for node_class in (Write, Read, ReadInt, MakeBelief, RankActions):
        registry.register(node_class)
    return registry


def tree_xml(body: str, *, extra_trees: str = "", main: str = "Main") -> str:
    """Wrap ``body`` as the main tree of a v4 document."""
    return (f'<root BTCPP_format="4" main_tree_to_execute="{main}">\n'
            f'<BehaviorTree ID="Main">\n{body}\n</BehaviorTree>\n{extra_trees}</root>\n')


def line_of(xml: str, marker: str) -> int:
    """1-based line of the first line of ``xml`` containing ``marker``."""
    for number, line in enumerate(xml.splitlines(), start=1):
        if marker in line:
            return number
    raise AssertionError(f"{marker!r} not in the XML")


class Runner:
    """Loads a tree and ticks it, returning (root status, events of that tick)."""

    def __init__(self, xml: str, registry: NodeRegistry, log: EventLog) -> None:
        self.loaded: LoadedTree = load_tree(xml, registry)
        self.log = log

    def tick(self) -> tuple[Status, list[tuple[str, str]]]:
        self.log.take()
        self.loaded.tree.tick()
        return self.loaded.root.status, self.log.take()

    def node(self, name: str) -> Any:
        (found,) = self.loaded.find(name)
        return found

    def statuses(self, *names: str) -> list[Status]:
        return [self.node(name).status for name in names]
