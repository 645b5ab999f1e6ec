"""Ports: the data a node reads and writes, declared once, reached only through the declaration.

As in BehaviorTree.CPP's ``providedPorts()``, every node class lists its ports in one static
place, ``PORTS``: name, direction, type, default and description. Everything else is derived
from that tuple — load-time validation of the XML, the Groot2 ``<TreeNodesModel>`` and the
Markdown node table (see :mod:`staxbt.bt.registry`).

In the XML a port is given either a literal (``num_attempts="3"``), converted to the port's
type when the tree is loaded, or a blackboard reference (``belief="{belief}"``), resolved to an
absolute py_trees blackboard key after SubTree remapping. A node never touches the blackboard
itself: it calls :meth:`PortBehaviour.get_input` and :meth:`PortBehaviour.set_output`.

Types are ``str``, ``int``, ``float``, ``bool``, ``any`` (no check, like BT.CPP's
``AnyTypeAllowed``) or the name of a blackboard-only type such as ``"Belief"``; a port of a
named type only accepts a ``{key}`` reference, since no literal can spell a belief.

Holds: :class:`PortDirection`, :class:`NodeKind`, :class:`Port` (and the :func:`input_port`,
:func:`output_port`, :func:`inout_port` shorthands), the bindings :class:`Literal` and
:class:`KeyRef`, :func:`bind_attributes`, :class:`PortBehaviour`, and the errors
:class:`PortValueError` (a bad declaration or XML value) and :class:`PortError` (at run time).
"""

from __future__ import annotations

import enum
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from difflib import get_close_matches
from types import MappingProxyType
from typing import Any, ClassVar

import py_trees
from py_trees.common import Access

PRIMITIVE_TYPES: tuple[str, ...] = ("str", "int", "float", "bool", "any")

# A blackboard key as written inside braces; '@' addresses the root blackboard (BT.CPP 4.5+).
KEY_PATTERN = re.compile(r"@?[A-Za-z_][A-Za-z0-9_]*")
PORT_NAME_PATTERN = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
# BT.CPP's convertFromString<int> is std::from_chars: an optional '-' and digits at the very
# start (no '+', no blank), whatever follows ignored ("3.9" is 3, "2abc" 2), within int32.
_INT_PREFIX = re.compile(r"-?\d+")
_INT32 = (-(2**31), 2**31 - 1)
# BT.CPP's convertFromString<bool>: these words exactly, nothing else (" true", "yes" fail).
_TRUE_WORDS = ("1", "true", "TRUE", "True")
_FALSE_WORDS = ("0", "false", "FALSE", "False")
# Attribute names the XML format reserves on every node.
RESERVED_ATTRIBUTES = frozenset({"name", "ID"})


def parse_bool(text: str) -> bool | None:
    """An XML boolean as BT.CPP reads one (1, 0, true, True, TRUE, false, ...), or None."""
    if text in _TRUE_WORDS + _FALSE_WORDS:
        return text in _TRUE_WORDS
    return None


def parse_int(text: str) -> int | None:
    """An XML integer as BT.CPP reads one (see ``_INT_PREFIX``), or None if it is not one."""
    match = _INT_PREFIX.match(text)
    if match is None:
        return None
    value = int(match.group())
    return value if _INT32[0] <= value <= _INT32[1] else None


class PortDirection(enum.Enum):
    """Which way data flows through a port (BT.CPP's InputPort / OutputPort / BidirectionalPort)."""

    INPUT = "input"
    OUTPUT = "output"
    INOUT = "inout"


class NodeKind(enum.Enum):
    """The four node categories of BehaviorTree.CPP and Groot2."""

    ACTION = "Action"
    CONDITION = "Condition"
    CONTROL = "Control"
    DECORATOR = "Decorator"


class PortValueError(ValueError):
    """A port declaration or an XML port value is wrong; says what, and what to do."""

    def __init__(self, problem: str, fix: str) -> None:
        super().__init__(f"{problem} — {fix}")
        self.problem = problem
        self.fix = fix


class PortError(RuntimeError):
    """A port could not be read or written while the tree ticks."""


class PortUnsetError(PortError):
    """An input port's blackboard key has not been written yet."""


@dataclass(frozen=True)
class Port:
    """One port of a node type.

    Args:
        name: attribute name in the XML.
        direction: input, output or inout.
        type: ``str``, ``int``, ``float``, ``bool``, ``any`` or a blackboard type name.
        default: value used when the XML omits the port; ``None`` makes the port required.
            A ``"{key}"`` string is a default blackboard reference (``"{=}"``: the port's name).
        description: one line shown in Groot2 and in the node table.
        minimum: smallest accepted number, for ``int`` and ``float`` ports.
        literal_is_key: a literal value names a blackboard key (BT.CPP SetBlackboard's
            ``output_key="answer"``) instead of being a value.
        maximum: largest accepted number, for ``int`` and ``float`` ports.
        check: validates a converted literal (a policy spec), raising :class:`PortValueError`;
            ``trees check`` and the loader run it, so a bad literal is refused at load.
    """

    name: str
    direction: PortDirection = PortDirection.INPUT
    type: str = "str"
    default: str | int | float | bool | None = None
    description: str = ""
    minimum: int | float | None = None
    literal_is_key: bool = False
    maximum: int | float | None = None
    check: Callable[[Any], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not PORT_NAME_PATTERN.fullmatch(self.name) or self.name in RESERVED_ATTRIBUTES:
            raise PortValueError(
                f"port name {self.name!r} is not allowed",
                "use letters, digits and underscores, starting with a letter, and not name/ID",
            )
        if not self.type or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_:<>, ]*", self.type):
            raise PortValueError(f"port {self.name!r} has a bad type {self.type!r}",
                                 "use str, int, float, bool, any or a type name")
        if self.default is not None and parse_reference(str(self.default), self.name) is None:
            self._check_default()

    def _check_default(self) -> None:
        if self.is_blackboard_type or self.writes:
            raise PortValueError(
                f"port {self.name!r} has the literal default {self.default!r}",
                "a blackboard-typed or output port can only default to a '{key}' reference",
            )
        text = format_value(self.default)
        self.parse_literal(text)

    @property
    def required(self) -> bool:
        """Whether the XML must give this port (it has no default)."""
        return self.default is None

    @property
    def is_blackboard_type(self) -> bool:
        """Whether values of this type only live on the blackboard (a named type)."""
        return self.type not in PRIMITIVE_TYPES

    @property
    def reads(self) -> bool:
        """Whether the node may read this port."""
        return self.direction is not PortDirection.OUTPUT

    @property
    def writes(self) -> bool:
        """Whether the node may write this port."""
        return self.direction is not PortDirection.INPUT

    def default_text(self) -> str | None:
        """The default as it would be written in XML, or ``None`` when required."""
        return None if self.default is None else format_value(self.default)

    def parse_literal(self, text: str) -> Any:
        """Convert an XML literal to this port's type, or raise :class:`PortValueError`."""
        value = self._convert_text(text)
        self._check_minimum(value, text)
        if self.maximum is not None and value > self.maximum:
            raise PortValueError(
                f"port '{self.name}' must be at most {format_value(self.maximum)}, got {text!r}",
                f"use a value <= {format_value(self.maximum)}",
            )
        if self.check is not None:
            self.check(value)
        return value

    def _convert_text(self, text: str) -> Any:
        stripped = text.strip()
        if self.type == "int" and parse_int(text) is not None:
            return parse_int(text)
        if self.type == "float":
            try:
                value = float(stripped)
            except ValueError:
                value = math.nan
            if math.isfinite(value):
                return value
        if self.type == "bool" and parse_bool(text) is not None:
            return parse_bool(text)
        if self.type in ("str", "any"):
            return text
        raise PortValueError(
            f"port '{self.name}' expects {_TYPE_WORDS[self.type]}, got {text!r}",
            f"write {_TYPE_EXAMPLES[self.type]}, or a blackboard reference such as "
            f"{{{self.name}}}",
        )

    def _check_minimum(self, value: Any, text: str) -> None:
        if self.minimum is not None and value < self.minimum:
            raise PortValueError(
                f"port '{self.name}' must be at least {format_value(self.minimum)}, got {text!r}",
                f"use a value >= {format_value(self.minimum)}",
            )

    def coerce(self, value: Any) -> Any:
        """Check a blackboard value against this port's type at run time.

        Strings are converted like XML literals, as BT.CPP converts string entries (a SubTree
        literal reaches its subtree as a string). Raises :class:`PortError` on a mismatch.
        """
        if self.is_blackboard_type or self.type == "any":
            return value
        if isinstance(value, str) and self.type != "str":
            try:
                return self.parse_literal(value)
            except PortValueError as error:
                raise PortError(error.problem) from error
        if self._accepts(value):
            return float(value) if self.type == "float" else value
        converted = _number_as(self.type, value)
        if converted is not None:
            return converted
        raise PortError(
            f"port '{self.name}' expects {_TYPE_WORDS[self.type]}, "
            f"but the blackboard holds a {type(value).__name__}: {value!r}"
        )

    def _accepts(self, value: Any) -> bool:
        if self.type == "str":
            return isinstance(value, str)
        if self.type == "bool":
            return isinstance(value, bool)
        numeric = (int, float) if self.type == "float" else (int,)
        return isinstance(value, numeric) and not isinstance(value, bool)


def _number_as(type_name: str, value: Any) -> Any:
    """A script's number as an int or bool port reads it (BT.CPP ``Any::cast``): a real
    without fraction is an int, 0 and 1 are booleans; None if it does not convert."""
    if not isinstance(value, int | float):
        return None
    if type_name == "int" and float(value).is_integer():
        return int(value)
    if type_name == "bool" and value in (0, 1):
        return bool(value)
    return None


_TYPE_WORDS = {"int": "a whole number", "float": "a number", "bool": "true or false",
               "str": "a string", "any": "a value"}
_TYPE_EXAMPLES = {"int": "a whole number such as 3", "float": "a number such as 0.5",
                  "bool": "true or false", "str": "text", "any": "a value"}


def input_port(name: str, type: str = "str", *, default: str | int | float | bool | None = None,
               description: str = "", minimum: int | float | None = None,
               maximum: int | float | None = None,
               check: Callable[[Any], None] | None = None) -> Port:
    """Declare an input port (BT.CPP ``InputPort<T>``)."""
    return Port(name, PortDirection.INPUT, type, default, description, minimum,
                maximum=maximum, check=check)


def output_port(name: str, type: str = "any", *, default: str | None = None,
                description: str = "") -> Port:
    """Declare an output port (BT.CPP ``OutputPort<T>``); its XML value must be a ``{key}``."""
    return Port(name, PortDirection.OUTPUT, type, default, description)


def inout_port(name: str, type: str = "any", *, default: str | None = None,
               description: str = "") -> Port:
    """Declare a port the node both reads and writes (BT.CPP ``BidirectionalPort<T>``)."""
    return Port(name, PortDirection.INOUT, type, default, description)


def format_value(value: object) -> str:
    """Write a Python value the way the XML spells it (``True`` → ``true``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def parse_reference(text: str, port_name: str) -> str | None:
    """Return the key named by a ``{key}`` value (``{=}`` names the port itself), else None."""
    if len(text) >= 2 and text.startswith("{") and text.endswith("}"):
        key = text[1:-1].strip()
        return port_name if key == "=" else key
    return None


# ---------------------------------------------------------------------------------------------
# Bindings: what each port of one node instance is connected to.


@dataclass(frozen=True)
class Literal:
    """A port given a value in the XML, already converted to the port's type."""

    value: Any


@dataclass(frozen=True)
class KeyRef:
    """A port connected to an absolute py_trees blackboard key (after SubTree remapping)."""

    key: str


Binding = Literal | KeyRef


def bind_attributes(
    node_type: str,
    ports: Sequence[Port],
    attributes: Mapping[str, str],
    resolve: Callable[[str], str],
) -> dict[str, Binding]:
    """Turn a node's XML attributes into port bindings.

    Args:
        node_type: registered name of the node, for messages.
        ports: the node's declared ports.
        attributes: XML attributes without the reserved ``name`` / ``ID``.
        resolve: maps a key written in the XML to its absolute blackboard key.

    Raises:
        PortValueError: on the first unknown port, missing required port, bad literal or
            bad reference.
    """
    by_name = {port.name: port for port in ports}
    for attribute in attributes:
        if attribute not in by_name:
            raise _unknown_port(node_type, attribute, list(by_name))
    bindings: dict[str, Binding] = {}
    for port in ports:
        text = attributes.get(port.name)
        if text is None:
            if port.required:
                raise PortValueError(
                    f"<{node_type}> is missing the required port '{port.name}'",
                    f"add {port.name}=\"...\" ({port.description or port.type})",
                )
            text = port.default_text()
            assert text is not None  # a port with a default is not required
        bindings[port.name] = _bind_one(node_type, port, text, resolve)
    return bindings


def _bind_one(node_type: str, port: Port, text: str, resolve: Callable[[str], str]) -> Binding:
    key = parse_reference(text, port.name)
    if key is None and port.literal_is_key:
        key = text.strip()
    if key is not None:
        check_key(key, text)
        return KeyRef(resolve(key))
    if port.is_blackboard_type:
        raise PortValueError(
            f"port '{port.name}' of <{node_type}> carries a {port.type}, which only a "
            f"blackboard entry can hold, but got the literal {text!r}",
            f"connect it to a key, e.g. {port.name}=\"{{{port.name}}}\"",
        )
    if port.writes:
        suggestion = text if KEY_PATTERN.fullmatch(text) else port.name
        raise PortValueError(
            f"output port '{port.name}' of <{node_type}> needs a blackboard key to write to, "
            f"but got the literal {text!r}",
            f"write {port.name}=\"{{{suggestion}}}\"",
        )
    try:
        return Literal(port.parse_literal(text))
    except PortValueError as error:
        raise PortValueError(f"{error.problem} on <{node_type}>", error.fix) from error


def check_key(key: str, text: str) -> None:
    """Raise :class:`PortValueError` unless ``key`` is a usable blackboard key name."""
    if not KEY_PATTERN.fullmatch(key):
        raise PortValueError(
            f"{text!r} is not a valid blackboard reference",
            "write {name} with letters, digits and underscores (and an optional leading @ for "
            "the root blackboard)",
        )


def _unknown_port(node_type: str, attribute: str, names: list[str]) -> PortValueError:
    close = get_close_matches(attribute, names, n=1)
    if close:
        hint = f"did you mean '{close[0]}'? Its ports are: {', '.join(names)}"
    elif names:
        hint = f"remove it; its ports are: {', '.join(names)}"
    else:
        hint = f"remove it; <{node_type}> has no ports"
    return PortValueError(f"<{node_type}> has no port '{attribute}'", hint)


# ---------------------------------------------------------------------------------------------
# The behaviour side.


class PortBehaviour(py_trees.behaviour.Behaviour):
    """A py_trees behaviour with declared ports; the base of every staxbt node.

    Leaves subclass it directly and set ``PORTS``, ``KIND`` and ``DESCRIPTION``; controls and
    decorators reach it through :class:`staxbt.bt.controls.ControlNode` and
    :class:`staxbt.bt.decorators.DecoratorNode`. The registry's factory builds the node and
    then calls :meth:`bind_ports` with what the XML connected.
    """

    PORTS: ClassVar[tuple[Port, ...]] = ()
    KIND: ClassVar[NodeKind] = NodeKind.ACTION
    DESCRIPTION: ClassVar[str] = ""

    _bindings: Mapping[str, Binding] = MappingProxyType({})
    _port_client: py_trees.blackboard.Client | None = None

    @classmethod
    def ports(cls) -> tuple[Port, ...]:
        """The declared ports, in declaration order."""
        return tuple(cls.PORTS)

    @classmethod
    def port(cls, name: str) -> Port:
        """The declared port called ``name``; raises :class:`PortError` if there is none."""
        for port in cls.ports():
            if port.name == name:
                return port
        raise PortError(f"{cls.__name__} declares no port '{name}'")

    @classmethod
    def check_config(cls, literals: Mapping[str, Any], child_count: int) -> tuple[str, str] | None:
        """Hook for load-time checks across ports and children: ``(problem, fix)`` or None.

        ``literals`` holds the ports given as literals (or defaulted), already converted.
        """
        return None

    def bind_ports(self, bindings: Mapping[str, Binding]) -> None:
        """Connect the ports; registers each blackboard key with the access its port needs."""
        declared = {port.name: port for port in self.ports()}
        missing = set(declared) - set(bindings)
        extra = set(bindings) - set(declared)
        if missing or extra:
            raise PortError(f"{self.name}: bindings do not match ports (missing {sorted(missing)}"
                            f", unknown {sorted(extra)})")
        client = py_trees.blackboard.Client(name=self.name)
        for name, binding in bindings.items():
            if isinstance(binding, KeyRef):
                port = declared[name]
                if port.reads:
                    client.register_key(key=binding.key, access=Access.READ)
                if port.writes:
                    client.register_key(key=binding.key, access=Access.WRITE)
        self.blackboards.append(client)
        self._port_client = client
        self._bindings = MappingProxyType(dict(bindings))

    def binding(self, name: str) -> Binding:
        """What port ``name`` is connected to (a recorder shows this next to the value)."""
        try:
            return self._bindings[name]
        except KeyError:
            raise PortError(f"{self.name}: port '{name}' is not bound; build the node through "
                            "NodeRegistry or load_tree") from None

    def get_input(self, name: str) -> Any:
        """Read input port ``name``: its literal, or the blackboard value its key holds now."""
        port = self.port(name)
        if not port.reads:
            raise PortError(f"{self.name}: '{name}' is an output port; it cannot be read")
        binding = self.binding(name)
        if isinstance(binding, Literal):
            return binding.value
        assert self._port_client is not None  # set together with the bindings
        try:
            value = self._port_client.get(binding.key)
        except KeyError:
            raise PortUnsetError(f"{self.name}: input port '{name}' reads {binding.key}, which no "
                            "node has written yet") from None
        try:
            return port.coerce(value)
        except PortError as error:
            raise PortError(f"{self.name}: {error} (key {binding.key})") from error

    def get_optional(self, name: str) -> Any:
        """Read input port ``name``, or None while no node has written its key (a wrong value
        is still an error)."""
        try:
            return self.get_input(name)
        except PortUnsetError:
            return None

    def set_output(self, name: str, value: Any) -> None:
        """Write ``value`` to the blackboard key that output port ``name`` is connected to."""
        port = self.port(name)
        if not port.writes:
            raise PortError(f"{self.name}: '{name}' is an input port; it cannot be written")
        binding = self.binding(name)
        assert isinstance(binding, KeyRef) and self._port_client is not None  # loader-enforced
        if not (port.is_blackboard_type or port.type == "any" or port._accepts(value)):
            raise PortError(f"{self.name}: output port '{name}' expects "
                            f"{_TYPE_WORDS[port.type]}, got {type(value).__name__}: {value!r}")
        self._port_client.set(binding.key, value)
