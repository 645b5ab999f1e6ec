"""Every load-time problem: one TreeLoadError, ``FILE:LINE: what — what to do``, right line."""

from __future__ import annotations

import pytest

from staxbt.bt.loader import TreeLoadError, check_tree, load_tree

from bt_support import line_of, tree_xml

TEXT = "<string>"


def load_error(xml: str, registry) -> TreeLoadError:
    with pytest.raises(TreeLoadError) as caught:
        load_tree(xml, registry)
    return caught.value


def assert_error(xml: str, registry, marker: str, message: str) -> None:
    """The load fails at the line holding ``marker`` with exactly ``message``."""
    error = load_error(xml, registry)
    line = line_of(xml, marker)
    assert (error.file, error.line) == (TEXT, line)
    assert str(error) == f"{TEXT}:{line}: {message}"


def test_malformed_xml_reports_the_parser_line(registry):
    xml = tree_xml("""<Sequence>
          <Scripted name="a">
        </Sequence>""")
    error = load_error(xml, registry)
    assert error.line == line_of(xml, "</Sequence>")
    assert error.problem == "malformed XML: mismatched tag (column 11)"
    assert error.fix == "fix the XML syntax at this line"


def test_missing_format_attribute(registry):
    xml = '<root main_tree_to_execute="M">\n<BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree>'\
          '</root>'
    assert_error(xml, registry, "<root", '<root> has no BTCPP_format attribute — add '
                 'BTCPP_format="4" (staxbt reads BehaviorTree.CPP v4 files)')


def test_version_3_file(registry):
    xml = '<root BTCPP_format="3">\n<BehaviorTree ID="M"><AlwaysSuccess/></BehaviorTree></root>'
    assert_error(xml, registry, "<root", 'BTCPP_format="3" is not supported — convert the file '
                 'to the v4 format (Groot2 can) and set BTCPP_format="4"')


def test_wrong_root_element(registry):
    xml = '<?xml version="1.0"?>\n<trees BTCPP_format="4"/>'
    assert_error(xml, registry, "<trees", 'the top element is <trees>, not <root> — wrap the '
                 'trees in <root BTCPP_format="4">')


def test_unknown_node_type_suggests_the_closest_name(registry):
    xml = tree_xml("""<Sequence>
          <Fallbak><AlwaysSuccess/></Fallbak>
        </Sequence>""")
    assert_error(xml, registry, "<Fallbak>",
                 "unknown node type <Fallbak> — did you mean <Fallback>?")


def test_unknown_node_type_in_explicit_notation(registry):
    xml = tree_xml('<Action ID="Scriptd"/>')
    assert_error(xml, registry, "Scriptd",
                 "unknown node type <Scriptd> — did you mean <Scripted>?")


def test_unknown_port_suggests_the_closest_port(registry):
    xml = tree_xml("""<RetryUntilSuccessful num_attempt="3">
          <AlwaysSuccess/>
        </RetryUntilSuccessful>""")
    assert_error(xml, registry, "num_attempt=",
                 "<RetryUntilSuccessful> has no port 'num_attempt' — did you mean "
                 "'num_attempts'? Its ports are: num_attempts")


def test_missing_required_port(registry):
    xml = tree_xml("""<Sequence>
          <Timeout><AlwaysSuccess/></Timeout>
        </Sequence>""")
    assert_error(xml, registry, "<Timeout>",
                 "<Timeout> is missing the required port 'msec' — add msec=\"...\" (After a "
                 "certain amount of time, halt() the child if it is still running.)")


# BT.CPP 4.10 refuses these at load (its convertFromString<int> is std::from_chars).
@pytest.mark.parametrize(("value", "expected"), [("three", "'three'"), ("+3", "'+3'"),
                                                 (" 3", "' 3'"), ("2147483648", "'2147483648'")])
def test_wrong_literal_type_for_an_int_port(registry, value, expected):
    xml = tree_xml(f"""<RetryUntilSuccessful num_attempts="{value}">
          <AlwaysSuccess/>
        </RetryUntilSuccessful>""")
    assert_error(xml, registry, "num_attempts=",
                 f"port 'num_attempts' expects a whole number, got {expected} on "
                 "<RetryUntilSuccessful> — write a whole number such as 3, or a blackboard "
                 "reference such as {num_attempts}")


def test_negative_msec(registry):
    xml = tree_xml('<Timeout msec="-5"><AlwaysSuccess/></Timeout>')
    assert_error(xml, registry, "<Timeout", "port 'msec' must be at least 0, got '-5' on "
                 "<Timeout> — use a value >= 0")


def test_literal_for_a_blackboard_typed_port(registry):
    xml = tree_xml("""<Sequence>
          <RankActions belief="full shelf"/>
        </Sequence>""")
    assert_error(xml, registry, "<RankActions",
                 "port 'belief' of <RankActions> carries a Belief, which only a blackboard "
                 "entry can hold, but got the literal 'full shelf' — connect it to a key, e.g. "
                 'belief="{belief}"')


def test_literal_for_an_output_port(registry):
    xml = tree_xml('<Write out="result"/>')
    assert_error(xml, registry, "<Write", "output port 'out' of <Write> needs a blackboard key "
                 "to write to, but got the literal 'result' — write out=\"{result}\"")


def test_bad_blackboard_reference(registry):
    xml = tree_xml('<Read inp="{two words}"/>')
    assert_error(xml, registry, "<Read", "'{two words}' is not a valid blackboard reference — "
                 "write {name} with letters, digits and underscores (and an optional leading @ "
                 "for the root blackboard)")


def test_decorator_with_two_children(registry):
    xml = tree_xml("""<Inverter>
          <AlwaysSuccess/>
          <AlwaysFailure/>
        </Inverter>""")
    assert_error(xml, registry, "<Inverter>", "Decorator <Inverter> needs exactly 1 child, but "
                 "has 2 — give it exactly 1 child (wrap several in a <Sequence>)")


def test_decorator_without_child(registry):
    xml = tree_xml('<ForceSuccess/>')
    assert_error(xml, registry, "<ForceSuccess", "Decorator <ForceSuccess> needs exactly 1 "
                 "child, but has 0 — give it exactly 1 child (wrap several in a <Sequence>)")


def test_recovery_node_needs_exactly_two_children(registry):
    xml = tree_xml("""<RecoveryNode>
          <AlwaysFailure/><AlwaysSuccess/><AlwaysSuccess/>
        </RecoveryNode>""")
    assert_error(xml, registry, "<RecoveryNode>", "Control <RecoveryNode> needs exactly 2 "
                 "children, but has 3 — give it exactly 2 children")


def test_control_without_children(registry):
    xml = tree_xml('<Sequence>\n<Fallback/>\n</Sequence>')
    assert_error(xml, registry, "<Fallback/>", "Control <Fallback> needs at least 1 child, but "
                 "has 0 — add a child node or remove the control node")


def test_leaf_with_children(registry):
    xml = tree_xml('<AlwaysSuccess>\n<AlwaysFailure/>\n</AlwaysSuccess>')
    assert_error(xml, registry, "<AlwaysSuccess>", "Action <AlwaysSuccess> cannot have "
                 "children, but has 1 — move the children under a control node")


def test_parallel_threshold_above_the_number_of_children(registry):
    xml = tree_xml('<Parallel success_count="3">\n<AlwaysSuccess/><AlwaysSuccess/>\n</Parallel>')
    assert_error(xml, registry, "<Parallel", '<Parallel> has 2 children but success_count="3", '
                 "so it could never succeed — use at most 2, or -1 for all children")


def test_subtree_id_that_does_not_exist(registry):
    xml = tree_xml('<SubTree ID="Grap"/>', extra_trees="""<BehaviorTree ID="Grasp">
        <AlwaysSuccess/>
        </BehaviorTree>""")
    assert_error(xml, registry, "<SubTree", "<SubTree> refers to 'Grap', which is not a "
                 "BehaviorTree of this file — did you mean 'Grasp'?")


def test_subtree_cycle_is_named(registry):
    xml = tree_xml('<SubTree ID="A"/>', extra_trees="""<BehaviorTree ID="A">
        <Sequence>
          <SubTree ID="B"/>
        </Sequence>
        </BehaviorTree>
        <BehaviorTree ID="B">
          <SubTree ID="A"/>
        </BehaviorTree>""")
    error = load_error(xml, registry)
    assert error.problem == "SubTree cycle: A -> B -> A"
    # Reported where the loop closes: the <SubTree ID="A"> inside tree B.
    assert error.line == xml.splitlines().index('          <SubTree ID="A"/>') + 1
    assert error.fix.startswith('a tree cannot contain itself; remove this <SubTree ID="A">')


def test_tree_that_contains_itself(registry):
    xml = tree_xml('<Sequence>\n<AlwaysSuccess/>\n<SubTree ID="Main"/>\n</Sequence>')
    error = load_error(xml, registry)
    assert (error.line, error.problem) == (line_of(xml, '<SubTree ID="Main"'),
                                           "SubTree cycle: Main -> Main")


def test_main_tree_to_execute_naming_no_tree(registry):
    xml = tree_xml("<AlwaysSuccess/>", main="Mian")
    assert_error(xml, registry, "<root", "main_tree_to_execute names 'Mian', which is not a "
                 "BehaviorTree of this file — did you mean 'Main'?")


def test_several_trees_and_no_main_tree(registry):
    xml = ('<root BTCPP_format="4">\n<BehaviorTree ID="A"><AlwaysSuccess/></BehaviorTree>\n'
           '<BehaviorTree ID="B"><AlwaysSuccess/></BehaviorTree>\n</root>')
    assert_error(xml, registry, "<root", "<root> has 2 trees and no main_tree_to_execute — add "
                 'main_tree_to_execute="ID of the tree to run"')


def test_single_tree_needs_no_main_tree_attribute(registry):
    xml = '<root BTCPP_format="4"><BehaviorTree ID="Only"><AlwaysSuccess/></BehaviorTree></root>'
    assert load_tree(xml, registry).main_tree_id == "Only"


def test_duplicate_behavior_tree_ids(registry):
    xml = tree_xml("<AlwaysSuccess/>", extra_trees="""<BehaviorTree ID="Main">
          <AlwaysFailure/>
        </BehaviorTree>""")
    first = line_of(xml, '<BehaviorTree ID="Main">')
    second = xml.splitlines().index('<BehaviorTree ID="Main">', first) + 1
    error = load_error(xml, registry)
    assert str(error) == (f"{TEXT}:{second}: BehaviorTree ID 'Main' is already used at line "
                          f"{first} — give each BehaviorTree a unique ID")


def test_behavior_tree_with_two_root_nodes(registry):
    xml = tree_xml("<AlwaysSuccess/>\n<AlwaysFailure/>")
    assert_error(xml, registry, "<BehaviorTree", "BehaviorTree 'Main' has 2 root nodes, not "
                 "one — put exactly one node (e.g. a <Sequence>) directly inside <BehaviorTree>")


def test_ports_sharing_a_key_must_agree_on_its_type(registry):
    xml = tree_xml("""<Sequence>
          <MakeBelief belief="{plan}"/>
          <RankActions belief="{b}" actions="{plan}"/>
        </Sequence>""")
    assert_error(xml, registry, "<RankActions", "blackboard key /plan holds Belief for "
                 f"<MakeBelief> port 'belief' (line {line_of(xml, '<MakeBelief')}) but "
                 "<RankActions> port 'actions' uses it as ActionList — connect ports of the "
                 "same type to a key, or use another key")


def test_subtree_literal_must_fit_the_ports_reading_it(registry):
    xml = tree_xml('<SubTree ID="Count" n="three"/>', extra_trees="""<BehaviorTree ID="Count">
          <ReadInt n="{n}"/>
        </BehaviorTree>""")
    error = load_error(xml, registry)
    assert error.line == line_of(xml, '<SubTree ID="Count"')
    assert error.problem == ("<SubTree> passes 'three' to <ReadInt> port 'n' (line "
                             f"{line_of(xml, '<ReadInt')}): port 'n' expects a whole number, "
                             "got 'three'")


def test_subtree_literal_for_a_blackboard_typed_port(registry):
    xml = tree_xml('<SubTree ID="Rank" belief="x"/>', extra_trees="""<BehaviorTree ID="Rank">
          <RankActions belief="{belief}"/>
        </BehaviorTree>""")
    error = load_error(xml, registry)
    assert error.line == line_of(xml, '<SubTree ID="Rank"')
    assert "needs a Belief" in error.problem and error.fix.startswith("pass a blackboard")


def test_a_script_that_does_not_parse_is_refused_at_load_with_its_column(registry):
    xml = tree_xml('<AlwaysSuccess _skipIf="done &amp;&amp; (n &gt; 3"/>')
    assert_error(xml, registry, "_skipIf", '<AlwaysSuccess> _skipIf="done && (n > 3": script '
                 "error at column 15: unexpected the end of the script (expected ')') — fix the "
                 "script (trees/README.md, 'Scripting', has the language)")


def test_bad_autoremap_value(registry):
    xml = tree_xml('<SubTree ID="S" _autoremap="yes"/>',
                   extra_trees='<BehaviorTree ID="S"><AlwaysSuccess/></BehaviorTree>')
    assert_error(xml, registry, "_autoremap", '_autoremap="yes" is not true or false — write '
                 '_autoremap="true" or _autoremap="false"')


def test_unexpected_top_level_element(registry):
    xml = tree_xml("<AlwaysSuccess/>", extra_trees='<include path="other.xml"/>\n')
    error = load_error(xml, registry)
    assert error.line == line_of(xml, "<include")
    assert error.problem == "<include> is not allowed under <root>"


def test_missing_file(registry, tmp_path):
    path = tmp_path / "nope.xml"
    error = load_error(str(path), registry)
    assert str(error) == f"{path}: cannot read the tree file (No such file or directory) — "\
                         "check the path"


def test_file_errors_name_the_file(registry, tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text(tree_xml("<Sequence>\n<Nope/>\n</Sequence>"))
    error = load_error(str(path), registry)
    assert str(error).startswith(f"{path}:{line_of(path.read_text(), '<Nope/>')}: unknown node")


def test_check_tree_lists_every_problem_sorted_by_line(registry):
    xml = tree_xml("""<Sequence>
          <Timeout msec="soon"><AlwaysSuccess/></Timeout>
          <Unknown/>
          <SubTree ID="Missing"/>
        </Sequence>""")
    problems = check_tree(xml, registry)
    assert [p.line for p in problems] == [line_of(xml, "<Timeout"), line_of(xml, "<Unknown"),
                                          line_of(xml, "<SubTree")]
    assert check_tree(tree_xml("<AlwaysSuccess/>"), registry) == []


def test_tree_nodes_model_section_is_ignored(registry):
    xml = tree_xml("<AlwaysSuccess/>", extra_trees="""<TreeNodesModel>
          <Action ID="SomethingUnregistered"><input_port name="x"/></Action>
        </TreeNodesModel>""")
    assert check_tree(xml, registry) == []
