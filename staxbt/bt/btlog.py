"""BT.CPP's FileLogger2 format (``.btlog``): a recorded trial as Groot2 replays it.

The format, as BehaviorTree.CPP 4.10 writes it (``src/loggers/bt_file_logger_v2.cpp``)::

    "BTCPP4-FileLogger2"            18 bytes
    protocol                        1 byte, 1
    N                               int32, little endian
    the tree's XML                  N bytes (WriteTreeToXML with metadata and models)
    first timestamp                 int64 LE, microseconds since the Unix epoch
    transitions, 9 bytes each:      timestamp (µs after the first, 6 bytes LE),
                                    node uid (uint16 LE), status (0 IDLE, 1 RUNNING,
                                    2 SUCCESS, 3 FAILURE, 4 SKIPPED)

The XML is the tree as instantiated: one ``<BehaviorTree ID=... _fullpath=...>`` per SubTree
instance (the main tree first, ``_fullpath=""``), every node with its ``_uid`` — numbered in
creation order, a SubTree's own nodes right after it — and its ports, defaults included, then
the ``<TreeNodesModel>`` of every node type used.

A recording keeps, per tick, each ticked node's status as it ran and every node's status
after the tick; the transitions are the changes between them, in tree order, one microsecond
apart within a tick (BT.CPP stamps each as it happens; staxbt knows them per tick).

Holds: :func:`preorder`, :class:`Transition`, :func:`transitions`, :func:`btcpp_xml`,
:func:`from_recording` and :func:`write_btlog`.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from py_trees.behaviour import Behaviour

from staxbt.bt.loader import (
    SUBTREE_OWN_ATTRIBUTES,
    XmlElement,
    condition_scripts,
    element_type,
    load_tree,
    parse_xml,
    port_attributes,
)
from staxbt.bt.ports import PortDirection
from staxbt.bt.registry import NodeRegistry, add_model_element

MAGIC = b"BTCPP4-FileLogger2"
PROTOCOL = 1
#: BT.CPP's NodeStatus codes; py_trees' INVALID is IDLE.
STATUS_CODES = {"INVALID": 0, "RUNNING": 1, "SUCCESS": 2, "FAILURE": 3, "SKIPPED": 4}
_TIMESTAMP_LIMIT = 2**48  # six bytes


class BtlogError(ValueError):
    """A recording that cannot become a .btlog (what is missing, and what to do)."""


def preorder(root: Behaviour) -> list[Behaviour]:
    """The nodes in BT.CPP's uid order (a parent before its children), uid = index + 1."""
    order: list[Behaviour] = []

    def visit(node: Behaviour) -> None:
        order.append(node)
        for child in node.children:
            visit(child)

    visit(root)
    return order


@dataclass(frozen=True)
class Transition:
    """One status change: when (µs after the first timestamp), which node, to what."""

    usec: int
    uid: int
    status: int


# BT.CPP's controls and decorators go RUNNING at the top of their tick(); its Precondition
# does not (include/behaviortree_cpp/decorators/script_precondition.h).
_NO_RUNNING_START = frozenset({"Precondition"})


def transitions(ticks: Iterable[Mapping[str, Any]], children: Mapping[int, Sequence[int]],
                starts_running: Collection[int] = ()) -> list[Transition]:
    """The status changes a BT.CPP logger would have seen in these recorded ticks.

    ``children`` maps each uid to its children's uids (the tree's shape); ``starts_running``
    holds the uids of the nodes that go RUNNING as they start a tick.
    """
    state: dict[int, int] = {}  # uid -> status code; absent = IDLE
    out: list[Transition] = []
    for tick in ticks:
        if "after" not in tick:
            raise BtlogError("this recording has no per-tick node statuses (made before "
                             "staxbt recorded them) — record the trial again")
        base = round(float(tick["t"]) * 1e6)
        changes = _TickReplay(tick, state, children, starts_running).changes()
        out.extend(Transition(base + i, uid, code) for i, (uid, code) in enumerate(changes))
    return out


_IDLE, _RUNNING, _SUCCESS, _FAILURE = 0, 1, 2, 3


class _TickReplay:
    """One tick's transitions in BT.CPP's order, from what the recording kept of it.

    A control or decorator goes RUNNING as it starts; its ticked children follow in the order
    they finished; then the children it reset go IDLE, in child order, a halted one after its
    own descendants (BT.CPP's ``resetChildren`` and ``halt``); then its own status changes.
    One that was skipped stays RUNNING, as in BT.CPP. The root, once finished, is reset to
    IDLE, as BT.CPP's ``tickRoot`` does.
    """

    def __init__(self, tick: Mapping[str, Any], state: dict[int, int],
                 children: Mapping[int, Sequence[int]], starts_running: Collection[int]) -> None:
        self.ran = {node["uid"]: (node["order"], STATUS_CODES[node["status"]])
                    for node in tick["nodes"]}
        self.decided = {node["uid"]: node["pre"] for node in tick["nodes"] if node.get("pre")}
        self.after = {int(uid): STATUS_CODES[status] for uid, status in tick["after"].items()}
        self.state = state
        self.children = children
        self.starts_running = starts_running
        self.skipped: set[int] = set()
        self.out: list[tuple[int, int]] = []

    def changes(self) -> list[tuple[int, int]]:
        if 1 in self.ran:
            self._tick(1)
        for uid in sorted(set(self.state) | set(self.after)):  # what no parent explains
            if uid not in self.skipped:
                self._set(uid, self.after.get(uid, _IDLE))
        if self.state.get(1, _IDLE) in (_SUCCESS, _FAILURE):
            self._set(1, _IDLE)
        return self.out

    def _set(self, uid: int, code: int) -> None:
        if self.state.get(uid, _IDLE) != code:
            self.out.append((uid, code))
            self.state[uid] = code

    def _reset(self, uid: int) -> None:
        if self.state.get(uid, _IDLE) == _RUNNING:
            for child in self.children.get(uid, ()):
                self._reset(child)
        self._set(uid, _IDLE)

    def _tick(self, uid: int) -> None:
        code = self.ran[uid][1]
        if uid in self.decided:  # a pre-condition replaced the tick
            if self.decided[uid] == "_while":
                self._reset(uid)  # halted while RUNNING
            elif code != _IDLE:
                self._set(uid, code)
            return
        kids = self.children.get(uid, ())
        if uid in self.starts_running:
            self._set(uid, _RUNNING)
        for child in sorted((k for k in kids if k in self.ran), key=lambda k: self.ran[k][0]):
            self._tick(child)
        finished = code in (_SUCCESS, _FAILURE)
        for child in kids:
            if self.after.get(child, _IDLE) == _IDLE and (finished or child not in self.skipped):
                self._reset(child)
        if code != _IDLE:
            self._set(uid, code)
        elif uid in self.starts_running:
            self.skipped.add(uid)  # it returned SKIPPED: BT.CPP leaves it RUNNING


# ---------------------------------------------------------------------------------------------
# The tree as BT.CPP's WriteTreeToXML(tree, add_metadata=true, add_builtin_models=true) has it.


@dataclass
class _Instance:
    tree_id: str
    fullpath: str
    element: ET.Element


class _Expander:
    """Expands the main tree's SubTrees into instances, numbering nodes in creation order."""

    def __init__(self, trees: Mapping[str, XmlElement], registry: NodeRegistry) -> None:
        self.trees = trees
        self.registry = registry
        self.uid = 0
        self.instances: list[_Instance] = []
        self.types: list[str] = []

    def instance(self, tree_id: str, fullpath: str) -> None:
        element = ET.Element("BehaviorTree", {"ID": tree_id, "_fullpath": fullpath})
        self.instances.append(_Instance(tree_id, fullpath, element))
        self.node(self.trees[tree_id].children[0], element, fullpath)

    def node(self, source: XmlElement, parent: ET.Element, path: str) -> None:
        self.uid += 1
        uid = self.uid
        if source.tag == "SubTree":
            self._subtree(source, parent, path, uid)
            return
        type_name = element_type(source)
        self.types.append(type_name)
        element = ET.SubElement(parent, type_name, {"name": source.attrs.get("name", type_name),
                                                    "_uid": str(uid)})
        for name, value in self._ports(type_name, source):
            element.set(name, value)
        _copy_conditions(source, element)
        for child in source.children:
            self.node(child, element, path)

    def _subtree(self, source: XmlElement, parent: ET.Element, path: str, uid: int) -> None:
        target = source.attrs["ID"]
        name = source.attrs.get("name", f"{target}::{uid}")
        fullpath = f"{path}/{name}" if path else name
        self.types.append("SubTree")
        element = ET.SubElement(parent, "SubTree", {"ID": target, "_fullpath": fullpath,
                                                    "_uid": str(uid)})
        for key, value in sorted(source.attrs.items()):
            if key not in SUBTREE_OWN_ATTRIBUTES:  # its remappings and literals
                element.set(key, value)
        _copy_conditions(source, element)
        self.instance(target, fullpath)

    def _ports(self, type_name: str, source: XmlElement) -> list[tuple[str, str]]:
        """Input ports (defaults included), then the outputs that are not also inputs, each
        by name, as BT.CPP's std::map orders them."""
        ports = self.registry.get(type_name).ports
        given = port_attributes(source)
        values = {port.name: given.get(port.name, port.default_text()) for port in ports}
        inputs = sorted(p.name for p in ports if p.direction is not PortDirection.OUTPUT)
        outputs = sorted(p.name for p in ports if p.direction is PortDirection.OUTPUT)
        return [(name, values[name]) for name in inputs + outputs if values[name] is not None]


def _copy_conditions(source: XmlElement, element: ET.Element) -> None:
    for key, script in sorted(condition_scripts(source).items()):
        element.set(key, script)


def btcpp_xml(tree_xml: str, registry: NodeRegistry,
              node_types: Sequence[str] | None = None) -> str:
    """The XML a FileLogger2 would write for this tree file (instances expanded, uids set).

    ``node_types``, the loaded tree's node types in :func:`preorder` order, is checked against
    the expansion, so the uids are the ones the recording used.
    """
    root = parse_xml(tree_xml)
    trees = {t.attrs["ID"]: t for t in root.children if t.tag == "BehaviorTree"}
    main = root.attrs.get("main_tree_to_execute") or next(iter(trees))
    expander = _Expander(trees, registry)
    expander.instance(main, "")
    if node_types is not None and list(node_types) != expander.types:
        raise BtlogError("the recorded tree and its XML do not expand to the same nodes — "
                         "was the recording made with another staxbt?")
    out = ET.Element("root", {"BTCPP_format": "4"})
    out.extend(instance.element for instance in expander.instances)
    out.append(_models(registry, sorted(set(expander.types) - {"SubTree"})))
    ET.indent(out, space="    ")
    return ET.tostring(out, encoding="unicode")


def _models(registry: NodeRegistry, names: Iterable[str]) -> ET.Element:
    models = ET.Element("TreeNodesModel")
    for name in names:
        add_model_element(models, registry.get(name))
    return models


def write_btlog(path: str | Path, xml: str, first_usec: int,
                changes: Sequence[Transition]) -> int:
    """Write a FileLogger2 file; the number of transitions written."""
    path = Path(path)
    if path.suffix != ".btlog":
        raise BtlogError(f"{path}: Groot2 reads only files ending in .btlog — name it "
                         f"{path.with_suffix('.btlog').name}")
    data = xml.encode("utf-8")
    with path.open("wb") as handle:
        handle.write(MAGIC + bytes([PROTOCOL]))
        handle.write(struct.pack("<i", len(data)))
        handle.write(data)
        handle.write(struct.pack("<q", first_usec))
        handle.write(b"".join(_record(change) for change in changes))
    return len(changes)


def _record(change: Transition) -> bytes:
    if not 0 <= change.usec < _TIMESTAMP_LIMIT:
        raise BtlogError(f"a transition at {change.usec} µs does not fit the format's 6 bytes")
    return (change.usec.to_bytes(6, "little") + struct.pack("<H", change.uid)
            + bytes([change.status]))


def from_recording(start: Mapping[str, Any], ticks: Sequence[Mapping[str, Any]],
                   registry: NodeRegistry) -> tuple[str, int, list[Transition]]:
    """The XML, first timestamp (µs since the epoch) and transitions of a recorded trial."""
    if "tree_xml" not in start:
        raise BtlogError("the recording does not hold its tree's XML — record it again")
    loaded = load_tree(start["tree_xml"], registry)
    order = preorder(loaded.root)
    xml = btcpp_xml(start["tree_xml"], registry,
                    [loaded.source_of(node).node_type for node in order])
    if "unix_time" not in start:
        raise BtlogError("the recording does not say when it began (made before staxbt "
                         "recorded it) — record the trial again")
    uid = {node.id: k for k, node in enumerate(order, 1)}
    children = {uid[node.id]: [uid[child.id] for child in node.children] for node in order}
    starts = {uid[node.id] for node in order if node.children
              and loaded.source_of(node).node_type not in _NO_RUNNING_START}
    return xml, round(float(start["unix_time"]) * 1e6), transitions(ticks, children, starts)
