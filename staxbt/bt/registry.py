"""The node registry: which XML tags exist, how to build them, and what they declare.

Like BehaviorTree.CPP's factory, a :class:`NodeRegistry` maps a registration name (the XML
tag) to a node class. The class carries everything else — ``KIND``, ``DESCRIPTION`` and the
``PORTS`` declaration — so the loader's validation, the Groot2 ``<TreeNodesModel>``
(:func:`tree_nodes_model`) and the Markdown node table (:func:`node_table_markdown`) all come
from one place. Constructor arguments a node needs besides its name (a robot, a policy, a
clock) are given once, at registration::

    registry = builtin_registry()
    registry.register(ExecuteMotion, robot=robot)

The built-in leaves of BT.CPP that staxbt uses live here too: :class:`AlwaysSuccess`,
:class:`AlwaysFailure` and :class:`SetBlackboard`.

Holds: :class:`NodeModel`, :class:`NodeRegistry`, :func:`builtin_registry`,
:func:`tree_nodes_model`, :func:`node_table_markdown` and the built-in leaves.
"""

from __future__ import annotations

import inspect
import re
import time
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from difflib import get_close_matches
from types import MappingProxyType
from typing import Any

from py_trees.behaviour import Behaviour
from py_trees.common import Status

from staxbt.bt import controls, decorators, scripting
from staxbt.bt.ports import (
    Binding,
    NodeKind,
    Port,
    PortBehaviour,
    PortDirection,
    bind_attributes,
    input_port,
)
from staxbt.bt.script import NODE_STATUS_ENUMS

# Tags the XML format itself uses; no node may be registered under them.
RESERVED_TAGS = frozenset({"root", "BehaviorTree", "TreeNodesModel", "SubTree", "SubTreePlus",
                           "Action", "Condition", "Control", "Decorator", "include"})
_TAG_PATTERN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# How Groot2 / BT.CPP spell the primitive port types in a <TreeNodesModel>.
_GROOT_TYPES = {"str": "std::string", "int": "int", "float": "double", "bool": "bool",
                "any": "BT::AnyTypeAllowed"}
_KIND_ORDER = {kind: index for index, kind in enumerate(NodeKind)}


@dataclass(frozen=True)
class NodeModel:
    """One registration: a name, the class, and the constructor arguments it is built with."""

    name: str
    node_class: type[PortBehaviour]
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    builtin: bool = False

    @property
    def kind(self) -> NodeKind:
        """Action, Condition, Control or Decorator."""
        return self.node_class.KIND

    @property
    def description(self) -> str:
        """The node's one-line description."""
        return self.node_class.DESCRIPTION

    @property
    def ports(self) -> tuple[Port, ...]:
        """The node's declared ports."""
        return self.node_class.ports()

    @property
    def child_range(self) -> tuple[int, int | None]:
        """Smallest and largest number of children (``None``: no limit)."""
        if self.kind is NodeKind.CONTROL:
            control = self.node_class
            assert issubclass(control, controls.ControlNode)
            return control.MIN_CHILDREN, control.MAX_CHILDREN
        if self.kind is NodeKind.DECORATOR:
            return 1, 1
        return 0, 0


class NodeRegistry:
    """Registered node types, by XML tag; builds behaviours from bindings or attributes."""

    def __init__(self) -> None:
        self._models: dict[str, NodeModel] = {}
        self._aliases: dict[str, str] = {}
        #: Names scripts may use for numbers (BT.CPP ``registerScriptingEnum``).
        self.enums: dict[str, int] = dict(NODE_STATUS_ENUMS)

    def register_enum(self, name: str, value: int) -> None:
        """Let scripts write ``name`` for ``value`` (BT.CPP ``registerScriptingEnum``)."""
        if not _TAG_PATTERN.fullmatch(name) or name in ("true", "false"):
            raise ValueError(f"{name!r} cannot be a script name")
        self.enums[name] = int(value)

    def register(self, node_class: type[PortBehaviour], *, name: str | None = None,
                 builtin: bool = False, replace: bool = False, **kwargs: Any) -> NodeModel:
        """Register ``node_class`` under ``name`` (default: the class name).

        Args:
            node_class: a :class:`PortBehaviour` subclass with ``KIND`` and ``DESCRIPTION``.
            name: the XML tag.
            builtin: one BT.CPP / Groot2 already know (left out of the Groot2 model).
            replace: allow replacing an existing registration (e.g. a test double).
            **kwargs: extra constructor arguments, passed every time the node is built.

        Raises:
            ValueError / TypeError: the class or its declaration is not usable.
        """
        name = name or node_class.__name__
        _check_class(node_class, name)
        if (name in self._models or name in self._aliases) and not replace:
            raise ValueError(f"node type '{name}' is already registered; pass replace=True")
        _check_kwargs(node_class, kwargs)
        model = NodeModel(name, node_class, MappingProxyType(dict(kwargs)), builtin)
        self._models[name] = model
        self._aliases.pop(name, None)
        return model

    def register_alias(self, old_name: str, new_name: str) -> None:
        """Keep ``old_name`` loadable as ``new_name``; the loader warns that it is deprecated."""
        if new_name not in self._models:
            raise ValueError(f"cannot alias '{old_name}' to unregistered '{new_name}'")
        self._aliases[old_name] = new_name

    def __contains__(self, name: object) -> bool:
        return name in self._models or name in self._aliases

    def names(self) -> list[str]:
        """Registered names (aliases excluded), sorted."""
        return sorted(self._models)

    def models(self) -> list[NodeModel]:
        """Registrations sorted by kind (Action, Condition, Control, Decorator), then name."""
        return sorted(self._models.values(), key=lambda m: (_KIND_ORDER[m.kind], m.name))

    def get(self, name: str) -> NodeModel:
        """The registration for ``name`` (aliases resolved); raises KeyError if unknown."""
        return self._models[self._aliases.get(name, name)]

    def deprecation(self, name: str) -> str | None:
        """The name to use instead, when ``name`` is a deprecated alias."""
        return self._aliases.get(name)

    def closest(self, name: str) -> str | None:
        """The registered name closest to a misspelt ``name``, if any is close."""
        matches = get_close_matches(name, list(self._models) + list(self._aliases), n=1)
        if not matches:
            lowered = {known.lower(): known for known in self._models}
            matches = [lowered[name.lower()]] if name.lower() in lowered else []
        return matches[0] if matches else None

    def create(self, name: str, instance_name: str, bindings: Mapping[str, Binding],
               children: Sequence[Behaviour] = ()) -> PortBehaviour:
        """Build a node from already-resolved port bindings (the loader's factory)."""
        model = self.get(name)
        cls: Any = model.node_class
        if model.kind is NodeKind.CONTROL:
            node = cls(name=instance_name, children=list(children), **model.kwargs)
        elif model.kind is NodeKind.DECORATOR:
            if len(children) != 1:
                raise ValueError(f"decorator '{name}' needs exactly one child")
            node = cls(name=instance_name, child=children[0], **model.kwargs)
        else:
            node = cls(name=instance_name, **model.kwargs)
        node.bind_ports(bindings)
        return node

    def build(self, name: str, attributes: Mapping[str, str] | None = None,
              children: Sequence[Behaviour] = (), *, namespace: str = "/") -> PortBehaviour:
        """Build one node from XML-style attributes, keys placed under ``namespace``.

        A quick way to test a leaf without an XML file; raises :class:`PortValueError` on a
        bad attribute, like the loader would.
        """
        attributes = dict(attributes or {})
        instance_name = attributes.pop("name", name)
        prefix = namespace.rstrip("/")

        def resolve(key: str) -> str:
            return f"{prefix}/{key.lstrip('@')}"

        bindings = bind_attributes(name, self.get(name).ports, attributes, resolve)
        return self.create(name, instance_name, bindings, children)


def _check_class(node_class: type, name: str) -> None:
    if not (isinstance(node_class, type) and issubclass(node_class, PortBehaviour)):
        raise TypeError(f"{node_class!r} is not a PortBehaviour subclass")
    if not _TAG_PATTERN.fullmatch(name) or name in RESERVED_TAGS:
        raise ValueError(f"'{name}' cannot be a node name (reserved or not an XML tag)")
    kind = getattr(node_class, "KIND", None)
    if not isinstance(kind, NodeKind):
        raise TypeError(f"{name}: KIND must be a NodeKind, got {kind!r}")
    is_control = issubclass(node_class, controls.ControlNode)
    is_decorator = issubclass(node_class, decorators.DecoratorNode)
    if (kind is NodeKind.CONTROL) != is_control or (kind is NodeKind.DECORATOR) != is_decorator:
        raise TypeError(f"{name}: KIND {kind.value} does not match its base class (controls "
                        "derive from ControlNode, decorators from DecoratorNode)")
    description = node_class.DESCRIPTION
    if not description or "\n" in description:
        raise ValueError(f"{name}: DESCRIPTION must be one non-empty line")
    port_names = [port.name for port in node_class.ports()]
    if len(set(port_names)) != len(port_names):
        raise ValueError(f"{name}: duplicate port names in {port_names}")


def _check_kwargs(node_class: type, kwargs: Mapping[str, Any]) -> None:
    placeholder: dict[str, Any] = {"name": "check"}
    if issubclass(node_class, controls.ControlNode):
        placeholder["children"] = []
    if issubclass(node_class, decorators.DecoratorNode):
        placeholder["child"] = None
    try:
        inspect.signature(node_class).bind(**placeholder, **kwargs)
    except TypeError as error:
        raise TypeError(f"{node_class.__name__} cannot be built with {sorted(kwargs)}: "
                        f"{error}") from error


# ---------------------------------------------------------------------------------------------
# Built-in leaves.


class AlwaysSuccess(PortBehaviour):
    """Return SUCCESS. ``<AlwaysSuccess/>``"""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Return SUCCESS."

    def update(self) -> Status:
        """Succeed."""
        self.feedback_message = "always succeeds"
        return Status.SUCCESS


class AlwaysFailure(PortBehaviour):
    """Return FAILURE. ``<AlwaysFailure/>``"""

    KIND = NodeKind.ACTION
    DESCRIPTION = "Return FAILURE."

    def update(self) -> Status:
        """Fail."""
        self.feedback_message = "always fails"
        return Status.FAILURE


class SetBlackboard(PortBehaviour):
    """Write ``value`` to the blackboard entry ``output_key``, then succeed.

    As in BT.CPP, ``output_key`` may name the key bare (``output_key="answer"``) or as a
    reference (``output_key="{answer}"``), and ``value`` may copy another entry
    (``value="{other}"``). A literal value is written as the string the XML holds; typed
    ports reading it convert it.

    ``<SetBlackboard output_key="attempts" value="0"/>``
    """

    KIND = NodeKind.ACTION
    DESCRIPTION = "Write value into the blackboard entry output_key."
    PORTS = (
        input_port("value", "any", description="Value to be written into the output_key"),
        Port("output_key", PortDirection.INOUT, "any", literal_is_key=True,
             description="Name of the blackboard entry where the value should be written"),
    )

    def update(self) -> Status:
        """Copy the value and succeed."""
        value = self.get_input("value")
        self.set_output("output_key", value)
        self.feedback_message = f"wrote {value!r} to {self.binding('output_key')}"
        return Status.SUCCESS


# ---------------------------------------------------------------------------------------------
# The standard set.

_BUILTIN_CONTROLS: tuple[type[PortBehaviour], ...] = (
    controls.Sequence, controls.ReactiveSequence, controls.Fallback, controls.ReactiveFallback,
    controls.Parallel,
)
_BUILTIN_DECORATORS: tuple[type[PortBehaviour], ...] = (
    decorators.Inverter, decorators.ForceSuccess, decorators.ForceFailure,
    decorators.KeepRunningUntilFailure, decorators.RetryUntilSuccessful, decorators.Repeat,
)


def builtin_registry(*, clock: decorators.Clock = time.monotonic) -> NodeRegistry:
    """A registry holding the BT.CPP built-ins staxbt uses, plus nav2's RecoveryNode.

    Args:
        clock: monotonic seconds for Timeout and Delay; tests pass a fake one.
    """
    registry = NodeRegistry()
    for node_class in (*_BUILTIN_CONTROLS, *_BUILTIN_DECORATORS, AlwaysSuccess, AlwaysFailure,
                       SetBlackboard, scripting.Script, scripting.ScriptCondition,
                       scripting.Precondition):
        registry.register(node_class, builtin=True)
    registry.register(decorators.Timeout, builtin=True, clock=clock)
    registry.register(decorators.Delay, builtin=True, clock=clock)
    registry.register(scripting.Sleep, builtin=True, clock=clock)
    # nav2's node: Groot2 does not know it, so it goes into the generated model.
    registry.register(controls.RecoveryNode)
    registry.register_alias("RetryUntilSuccesful", "RetryUntilSuccessful")  # BT.CPP's old typo
    return registry


# ---------------------------------------------------------------------------------------------
# Derived documents.


def _selected(registry: NodeRegistry, include_builtin: bool) -> Iterable[NodeModel]:
    return (m for m in registry.models() if include_builtin or not m.builtin)


def groot_type(port: Port) -> str:
    """The type name written in a Groot2 model for ``port``."""
    return _GROOT_TYPES.get(port.type, port.type)


def add_model_element(models: ET.Element, model: NodeModel) -> ET.Element:
    """One node's entry of a ``<TreeNodesModel>`` (BT.CPP's ``addNodeModelToXML``): its ports
    with type, default and description, and its description as metadata."""
    element = ET.SubElement(models, model.kind.value, {"ID": model.name})
    for port in model.ports:
        attributes = {"name": port.name, "type": groot_type(port)}
        default = port.default_text()
        if default is not None:
            attributes["default"] = default
        port_element = ET.SubElement(element, f"{port.direction.value}_port", attributes)
        port_element.text = port.description or None
    metadata = ET.SubElement(element, "MetadataFields")
    ET.SubElement(metadata, "Metadata", {"description": model.description})
    return element


def tree_nodes_model(registry: NodeRegistry, *, include_builtin: bool = False) -> str:
    """The Groot2 ``<TreeNodesModel>`` document for the registered nodes.

    Same layout as BT.CPP's ``writeTreeNodesModelXML``: one ``<Action|Condition|Control|
    Decorator ID=...>`` per node, one ``<input_port|output_port|inout_port>`` per port with
    its type, default and description, and the node description as metadata. Like BT.CPP,
    built-ins that Groot2 already knows are left out unless ``include_builtin``.
    """
    root = ET.Element("root", {"BTCPP_format": "4"})
    model_root = ET.SubElement(root, "TreeNodesModel")
    for model in _selected(registry, include_builtin):
        add_model_element(model_root, model)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _markdown_cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _port_line(port: Port) -> str:
    default = port.default_text()
    need = "required" if default is None else f"default `{default}`"
    direction = {PortDirection.INPUT: "in", PortDirection.OUTPUT: "out",
                 PortDirection.INOUT: "inout"}[port.direction]
    text = f"`{port.name}` ({direction}, {port.type}, {need})"
    return f"{text}: {port.description}" if port.description else text


def node_table_markdown(registry: NodeRegistry, *, include_builtin: bool = True) -> str:
    """A Markdown table of the registered nodes, their kinds, descriptions and ports."""
    lines = ["| Node | Kind | Description | Ports |", "|---|---|---|---|"]
    for model in _selected(registry, include_builtin):
        ports = "<br>".join(_port_line(port) for port in model.ports) or "—"
        lines.append(f"| `{model.name}` | {model.kind.value} | "
                     f"{_markdown_cell(model.description)} | {_markdown_cell(ports)} |")
    return "\n".join(lines) + "\n"
