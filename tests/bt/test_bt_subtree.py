"""SubTree instances: BT.CPP blackboard scoping, remapping, _autoremap, sources."""

from __future__ import annotations

import pytest
from py_trees.blackboard import Blackboard

from staxbt.bt.decorators import SubTree
from staxbt.bt.loader import load_tree
from staxbt.bt.ports import PortError

from bt_support import S, line_of, tree_xml

WRITER_TREE = """<BehaviorTree ID="Writer">
  <Write value="inner" out="{x}"/>
</BehaviorTree>
"""


def storage() -> dict:
    return dict(Blackboard.storage)


def test_a_key_written_in_a_subtree_stays_in_its_scope(run):
    runner = run(tree_xml("""
        <Sequence>
          <SubTree ID="Writer"/>
          <Read name="outer" inp="{x}"/>
        </Sequence>""", extra_trees=WRITER_TREE))
    with pytest.raises(PortError, match=r"reads /x, which no node has written yet"):
        runner.tick()
    assert storage() == {"/Writer/x": "inner"}


def test_remapping_exposes_a_subtree_key_under_the_parent_name(run):
    runner = run(tree_xml("""
        <Sequence>
          <SubTree ID="Writer" x="{result}"/>
          <Read name="outer" inp="{result}"/>
        </Sequence>""", extra_trees=WRITER_TREE))
    assert runner.tick()[0] == S
    assert runner.node("outer").seen == ["inner"]
    assert storage() == {"/result": "inner"}


def test_remapping_feeds_a_parent_value_into_the_subtree(run):
    runner = run(tree_xml("""
        <Sequence>
          <Write value="shelf" out="{goal}"/>
          <SubTree ID="Reader" target="{goal}"/>
        </Sequence>""", extra_trees="""<BehaviorTree ID="Reader">
          <Read name="inner" inp="{target}"/>
        </BehaviorTree>"""))
    runner.tick()
    assert runner.node("inner").seen == ["shelf"]


def test_autoremap_shares_public_keys_but_not_private_ones(run):
    runner = run(tree_xml("""
        <Sequence>
          <SubTree ID="Both" _autoremap="true"/>
          <Read name="outer" inp="{x}"/>
        </Sequence>""", extra_trees="""<BehaviorTree ID="Both">
          <Sequence>
            <Write value="shared" out="{x}"/>
            <Write value="mine" out="{_scratch}"/>
          </Sequence>
        </BehaviorTree>"""))
    runner.tick()
    assert runner.node("outer").seen == ["shared"]
    assert storage() == {"/x": "shared", "/Both/_scratch": "mine"}


def test_autoremap_false_is_the_default_scope(run):
    runner = run(tree_xml('<SubTree ID="Writer" _autoremap="false"/>', extra_trees=WRITER_TREE))
    runner.tick()
    assert storage() == {"/Writer/x": "inner"}


def test_subtree_literal_is_written_into_its_scope_and_converted_by_typed_ports(run):
    runner = run(tree_xml('<SubTree ID="Count" n="3"/>', extra_trees="""
        <BehaviorTree ID="Count"><ReadInt name="count" n="{n}"/></BehaviorTree>"""))
    assert storage() == {"/Count/n": "3"}  # BT.CPP stores SubTree literals as strings
    runner.tick()
    assert runner.node("count").seen == [3]


def test_two_instances_of_one_subtree_get_separate_scopes(run):
    runner = run(tree_xml("""
        <Sequence>
          <SubTree ID="Writer"/>
          <SubTree ID="Writer"/>
          <SubTree ID="Writer" name="third"/>
        </Sequence>""", extra_trees=WRITER_TREE))
    runner.tick()
    assert set(storage()) == {"/Writer/x", "/Writer_2/x", "/third/x"}


def test_remapping_chains_through_nested_subtrees(run):
    runner = run(tree_xml("""
        <Sequence>
          <SubTree ID="Middle" mid="{top}"/>
          <Read name="outer" inp="{top}"/>
        </Sequence>""", extra_trees="""
        <BehaviorTree ID="Middle"><SubTree ID="Writer" x="{mid}"/></BehaviorTree>
        """ + WRITER_TREE))
    runner.tick()
    assert runner.node("outer").seen == ["inner"]
    assert storage() == {"/top": "inner"}


def test_at_prefix_addresses_the_root_blackboard(run):
    runner = run(tree_xml("""
        <Sequence>
          <SubTree ID="Global"/>
          <Read name="outer" inp="{flag}"/>
        </Sequence>""", extra_trees="""
        <BehaviorTree ID="Global"><Write value="on" out="{@flag}"/></BehaviorTree>"""))
    runner.tick()
    assert runner.node("outer").seen == ["on"]


def test_blackboard_root_namespaces_the_whole_tree(registry):
    xml = tree_xml("""
        <Sequence>
          <Write value="a" out="{k}"/>
          <SubTree ID="Writer"/>
        </Sequence>""", extra_trees=WRITER_TREE)
    loaded = load_tree(xml, registry, blackboard_root="/run1")
    loaded.tree.tick()
    assert storage() == {"/run1/k": "a", "/run1/Writer/x": "inner"}


def test_default_output_reference_resolves_in_the_node_scope(run):
    # RankActions' "actions" port defaults to {=}: the key named like the port.
    runner = run(tree_xml("""
        <Sequence>
          <MakeBelief belief="{b}"/>
          <RankActions belief="{b}"/>
        </Sequence>"""))
    runner.tick()
    assert storage() == {"/b": {"objects": 3}, "/actions": ["push"]}


def test_sources_give_line_and_path_of_every_instance(run):
    xml = tree_xml("""
        <Sequence>
          <SubTree ID="Writer" name="first"/>
          <SubTree ID="Writer" name="second"/>
        </Sequence>""", extra_trees=WRITER_TREE)
    loaded = run(xml).loaded
    writes = [node for node in loaded.root.iterate() if node.name == "Write"]
    sources = [loaded.source_of(node) for node in writes]
    assert [s.path for s in sources] == ["Main/Sequence/first/Write", "Main/Sequence/second/Write"]
    assert {s.line for s in sources} == {line_of(xml, "<Write ")}
    assert {s.tree_id for s in sources} == {"Writer"}
    subtree = loaded.find("second")[0]
    assert isinstance(subtree, SubTree) and subtree.tree_id == "Writer"
    line = line_of(xml, 'name="second"')
    assert loaded.source_of(subtree).line == line
    assert str(loaded.source_of(subtree)) == f"SubTree 'Main/Sequence/second' at <string>:{line}"


def test_sibling_paths_are_unique(run):
    loaded = run(tree_xml("""
        <Sequence>
          <Scripted/>
          <Scripted/>
        </Sequence>""")).loaded
    paths = [loaded.source_of(n).path for n in loaded.root.iterate()]
    assert paths == ["Main/Sequence/Scripted[0]", "Main/Sequence/Scripted[1]", "Main/Sequence"]
