"""The registry and what it derives from port declarations: model, table, factory, checks."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import py_trees
import pytest
from py_trees.common import Status

from staxbt.bt import controls
from staxbt.bt.loader import load_tree
from staxbt.bt.ports import (
    NodeKind,
    PortBehaviour,
    PortError,
    PortValueError,
    input_port,
    output_port,
)
from staxbt.bt.registry import NodeRegistry, builtin_registry, node_table_markdown, tree_nodes_model

from bt_support import MakeBelief, RankActions, Read, Scripted, tree_xml


def model_entries(text: str) -> dict[str, ET.Element]:
    root = ET.fromstring(text)
    assert root.tag == "root" and root.attrib == {"BTCPP_format": "4"}
    (model,) = root
    assert model.tag == "TreeNodesModel"
    return {entry.attrib["ID"]: entry for entry in model}


def test_tree_nodes_model_lists_every_node_with_its_ports(registry):
    entries = model_entries(tree_nodes_model(registry, include_builtin=True))
    assert sorted(entries) == registry.names()
    for name, entry in entries.items():
        model = registry.get(name)
        assert entry.tag == model.kind.value
        ports = [(p.tag, p.attrib["name"]) for p in entry if p.tag.endswith("_port")]
        assert ports == [(f"{p.direction.value}_port", p.name) for p in model.ports]
        (metadata,) = entry.iter("Metadata")
        assert metadata.attrib["description"] == model.description


def test_tree_nodes_model_port_details(registry):
    entries = model_entries(tree_nodes_model(registry, include_builtin=True))
    (retry_port,) = entries["RetryUntilSuccessful"].iter("input_port")
    assert retry_port.attrib == {"name": "num_attempts", "type": "int"}
    assert "Use -1 to create an infinite loop" in (retry_port.text or "")
    success, failure = entries["Parallel"].iter("input_port")
    assert success.attrib["default"] == "-1" and failure.attrib["default"] == "1"
    belief, actions = (e for e in entries["RankActions"] if e.tag.endswith("_port"))
    assert (belief.tag, belief.attrib["type"]) == ("input_port", "Belief")
    assert (actions.tag, actions.attrib) == ("output_port", {"name": "actions",
                                                             "type": "ActionList",
                                                             "default": "{=}"})


def test_tree_nodes_model_leaves_out_builtins_groot_knows(registry):
    entries = model_entries(tree_nodes_model(registry))
    assert "Sequence" not in entries and "Timeout" not in entries
    assert {"RecoveryNode", "Scripted", "RankActions"} <= set(entries)


def test_node_table_has_a_row_per_node_with_its_ports(registry):
    table = node_table_markdown(registry)
    rows = [line for line in table.splitlines() if line.startswith("| `")]
    assert len(rows) == len(registry.names())
    (retry,) = [row for row in rows if row.startswith("| `RetryUntilSuccessful`")]
    assert "| Decorator |" in retry
    assert "`num_attempts` (in, int, required): Execute again a failing child" in retry
    (parallel,) = [row for row in rows if row.startswith("| `Parallel`")]
    assert "`success_count` (in, int, default `-1`)" in parallel


def test_registering_twice_needs_replace():
    registry = NodeRegistry()
    registry.register(Read)
    with pytest.raises(ValueError, match="already registered"):
        registry.register(Read)
    registry.register(Read, replace=True)


def test_kind_must_match_the_base_class():
    class NotAControl(PortBehaviour):
        KIND = NodeKind.CONTROL
        DESCRIPTION = "claims to be a control"

        def update(self) -> Status:
            return Status.SUCCESS

    with pytest.raises(TypeError, match="does not match its base class"):
        NodeRegistry().register(NotAControl)


def test_constructor_arguments_are_checked_at_registration():
    with pytest.raises(TypeError, match="cannot be built with"):
        NodeRegistry().register(Scripted, robot=None)  # Scripted wants log=


def test_description_is_required():
    class Mute(Read):
        DESCRIPTION = ""

    with pytest.raises(ValueError, match="DESCRIPTION"):
        NodeRegistry().register(Mute)


def test_reserved_tags_cannot_be_registered():
    with pytest.raises(ValueError, match="cannot be a node name"):
        NodeRegistry().register(Read, name="SubTree")


def test_port_declaration_rejects_a_default_of_the_wrong_type():
    with pytest.raises(PortValueError, match="expects a whole number"):
        input_port("n", "int", default="many")
    with pytest.raises(PortValueError, match=r"only default to a '\{key\}'"):
        output_port("out", "Belief", default="literal")
    with pytest.raises(PortValueError, match="not allowed"):
        input_port("name")


def test_build_makes_a_node_from_attributes(log):
    registry = builtin_registry()
    registry.register(Scripted, log=log)
    node = registry.build("Scripted", {"name": "s", "script": "F"})
    node.tick_once()
    assert (node.name, node.status, log.take()) == ("s", Status.FAILURE, [("tick", "s")])
    with pytest.raises(PortValueError, match="has no port 'scirpt'"):
        registry.build("Scripted", {"scirpt": "F"})


def test_closest_name_is_case_insensitive_as_a_last_resort(registry):
    assert registry.closest("recoverynode") == "RecoveryNode"
    assert registry.closest("Xyzzy") is None


def test_inputs_from_the_blackboard_are_type_checked_at_run_time(registry):
    loaded = load_tree(tree_xml("""
        <Sequence>
          <Write value="not a number" out="{n}"/>
          <ReadInt n="{n}"/>
        </Sequence>"""), registry)
    with pytest.raises(PortError, match=r"port 'n' expects a whole number, got 'not a number'"):
        loaded.tree.tick()


def test_outputs_are_type_checked_for_primitive_ports():
    class BadWriter(PortBehaviour):
        KIND = NodeKind.ACTION
        DESCRIPTION = "writes a str into an int port"
        PORTS = (output_port("count", "int"),)

        def update(self) -> Status:
            self.set_output("count", "three")
            return Status.SUCCESS

    registry = NodeRegistry()
    registry.register(BadWriter)
    node = registry.build("BadWriter", {"count": "{count}"})
    with pytest.raises(PortError, match="expects a whole number, got str"):
        node.tick_once()


def test_ports_enforce_their_direction():
    registry = NodeRegistry()
    registry.register(MakeBelief)
    registry.register(RankActions)
    maker = registry.build("MakeBelief", {"belief": "{b}"})
    with pytest.raises(PortError, match="is an output port"):
        maker.get_input("belief")
    ranker = registry.build("RankActions", {"belief": "{b}"})
    with pytest.raises(PortError, match="is an input port"):
        ranker.set_output("belief", 1)


def test_set_blackboard_accepts_a_bare_or_braced_key_and_copies_entries(registry):
    loaded = load_tree(tree_xml("""
        <Sequence>
          <SetBlackboard output_key="a" value="1"/>
          <SetBlackboard output_key="{b}" value="{a}"/>
          <ReadInt name="reader" n="{b}"/>
        </Sequence>"""), registry)
    loaded.tree.tick()
    (reader,) = loaded.find("reader")
    assert reader.seen == [1]
    assert loaded.root.status == Status.SUCCESS


def test_every_builtin_sets_a_feedback_message(registry):
    loaded = load_tree(tree_xml("""
        <Sequence>
          <Inverter><AlwaysFailure/></Inverter>
          <ForceSuccess><AlwaysFailure/></ForceSuccess>
          <Parallel><AlwaysSuccess/></Parallel>
          <SetBlackboard output_key="k" value="v"/>
        </Sequence>"""), registry)
    loaded.tree.tick()
    assert all(node.feedback_message for node in loaded.root.iterate())
    (inverter,) = loaded.find("Inverter")
    assert inverter.feedback_message == ("'AlwaysFailure' returned FAILURE: always fails; "
                                         "inverted to SUCCESS")


def test_controls_are_py_trees_composites(registry):
    loaded = load_tree(tree_xml("<Sequence><AlwaysSuccess/></Sequence>"), registry)
    assert isinstance(loaded.root, controls.ControlNode)
    assert isinstance(loaded.root, py_trees.composites.Composite)
    assert py_trees.display.unicode_tree(loaded.root)  # py_trees' tools still work
