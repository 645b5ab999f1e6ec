"""Control nodes, tick by tick, against BehaviorTree.CPP v4 (src/controls/) and nav2."""

from __future__ import annotations

import py_trees

from bt_support import IDLE, F, R, S, tree_xml


def tk(*names: str) -> list[tuple[str, str]]:
    return [("tick", name) for name in names]


def test_sequence_resumes_at_running_child_without_reticking_earlier_ones(run):
    runner = run(tree_xml("""
        <Sequence name="seq">
          <Scripted name="a" script="S"/>
          <Scripted name="b" script="R,R,S,R"/>
          <Scripted name="c" script="S"/>
        </Sequence>"""))
    assert runner.tick() == (R, tk("a", "b"))
    assert runner.tick() == (R, tk("b"))
    assert runner.tick() == (S, tk("b", "c"))
    # Finished: every child is reset to IDLE, and the next tick starts over.
    assert runner.statuses("a", "b", "c") == [IDLE, IDLE, IDLE]
    assert runner.tick() == (R, tk("a", "b"))


def test_sequence_failure_resets_and_restarts_at_first_child(run):
    runner = run(tree_xml("""
        <Sequence>
          <Scripted name="a" script="S"/>
          <Scripted name="b" script="F,R"/>
          <Scripted name="c"/>
        </Sequence>"""))
    assert runner.tick() == (F, tk("a", "b"))
    assert runner.statuses("a", "b", "c") == [IDLE, IDLE, IDLE]
    assert runner.tick() == (R, tk("a", "b"))


def test_halting_a_sequence_halts_its_running_child_and_forgets_progress(run):
    runner = run(tree_xml("""
        <Sequence>
          <Scripted name="a" script="S"/>
          <Scripted name="b" script="R"/>
        </Sequence>"""))
    runner.tick()
    runner.log.take()
    runner.loaded.root.stop(IDLE)
    assert runner.log.take() == [("halt", "b")]
    assert runner.statuses("a", "b") == [IDLE, IDLE]
    assert runner.tick() == (R, tk("a", "b"))


def test_fallback_resumes_at_running_child_and_stops_at_first_success(run):
    runner = run(tree_xml("""
        <Fallback>
          <Scripted name="a" script="F"/>
          <Scripted name="b" script="R,S"/>
          <Scripted name="c"/>
        </Fallback>"""))
    assert runner.tick() == (R, tk("a", "b"))
    assert runner.tick() == (S, tk("b"))
    assert runner.statuses("a", "b", "c") == [IDLE, IDLE, IDLE]


def test_fallback_fails_when_all_children_fail(run):
    runner = run(tree_xml("""
        <Fallback name="fb">
          <Scripted name="a" script="F"/>
          <Scripted name="b" script="F"/>
        </Fallback>"""))
    assert runner.tick() == (F, tk("a", "b"))
    assert runner.node("fb").feedback_message == "all 2 children failed"


def test_reactive_sequence_rechecks_condition_and_halts_running_action(run):
    runner = run(tree_xml("""
        <ReactiveSequence name="rs">
          <ScriptedCondition name="cond" script="S,S,F"/>
          <Scripted name="act" script="R"/>
        </ReactiveSequence>"""))
    assert runner.tick() == (R, tk("cond", "act"))
    assert runner.tick() == (R, tk("cond", "act"))
    status, events = runner.tick()
    assert status == F
    assert events == [("tick", "cond"), ("halt", "act")]
    assert "'cond' failed" in runner.node("rs").feedback_message


def test_reactive_sequence_halts_later_running_child_when_earlier_one_runs(run):
    runner = run(tree_xml("""
        <ReactiveSequence>
          <Scripted name="first" script="S,R"/>
          <Scripted name="second" script="R"/>
        </ReactiveSequence>"""))
    assert runner.tick() == (R, tk("first", "second"))
    assert runner.tick() == (R, [("tick", "first"), ("halt", "second")])
    assert runner.statuses("first", "second") == [R, IDLE]


def test_reactive_fallback_success_of_earlier_child_halts_running_one(run):
    runner = run(tree_xml("""
        <ReactiveFallback>
          <ScriptedCondition name="done" script="F,S"/>
          <Scripted name="work" script="R"/>
        </ReactiveFallback>"""))
    assert runner.tick() == (R, tk("done", "work"))
    assert runner.tick() == (S, [("tick", "done"), ("halt", "work")])


def test_parallel_default_needs_all_successes_and_skips_finished_children(run):
    runner = run(tree_xml("""
        <Parallel>
          <Scripted name="a" script="R,S"/>
          <Scripted name="b" script="S"/>
        </Parallel>"""))
    assert runner.tick() == (R, tk("a", "b"))
    assert runner.tick() == (S, tk("a"))


def test_parallel_success_count_stops_early_and_halts_the_rest(run):
    runner = run(tree_xml("""
        <Parallel success_count="1" failure_count="-1">
          <Scripted name="a" script="R"/>
          <Scripted name="b" script="R,S"/>
          <Scripted name="c" script="R"/>
        </Parallel>"""))
    assert runner.tick() == (R, tk("a", "b", "c"))
    # b's success meets the threshold: c is not ticked, a and c are halted.
    assert runner.tick() == (S, [("tick", "a"), ("tick", "b"), ("halt", "a"), ("halt", "c")])
    assert runner.statuses("a", "b", "c") == [IDLE, IDLE, IDLE]


def test_parallel_failure_count_threshold(run):
    runner = run(tree_xml("""
        <Parallel success_count="1" failure_count="2">
          <Scripted name="a" script="F"/>
          <Scripted name="b" script="R,F"/>
          <Scripted name="c" script="R"/>
        </Parallel>"""))
    assert runner.tick() == (R, tk("a", "b", "c"))
    assert runner.tick() == (F, [("tick", "b"), ("halt", "c")])


def test_parallel_fails_as_soon_as_success_is_impossible(run):
    runner = run(tree_xml("""
        <Parallel name="par" success_count="2" failure_count="3">
          <Scripted name="a" script="F"/>
          <Scripted name="b" script="F"/>
          <Scripted name="c" script="R"/>
        </Parallel>"""))
    assert runner.tick() == (F, tk("a", "b"))
    assert runner.node("c").ticks == 0


def test_parallel_negative_threshold_counts_from_the_number_of_children(run):
    runner = run(tree_xml("""
        <Parallel success_count="-2">
          <Scripted name="a" script="S"/>
          <Scripted name="b" script="R"/>
          <Scripted name="c" script="S"/>
        </Parallel>"""))
    # -2 with three children: two successes needed.
    assert runner.tick() == (S, [("tick", "a"), ("tick", "b"), ("tick", "c"), ("halt", "b")])


def test_recovery_node_recovers_and_retries_within_one_tick(run):
    runner = run(tree_xml("""
        <RecoveryNode name="rec" number_of_retries="2">
          <Scripted name="work" script="F,F,S"/>
          <Scripted name="fix" script="S"/>
        </RecoveryNode>"""))
    assert runner.tick() == (S, tk("work", "fix", "work", "fix", "work"))


def test_recovery_node_fails_when_retries_are_used_up(run):
    runner = run(tree_xml("""
        <RecoveryNode name="rec" number_of_retries="1">
          <Scripted name="work" script="F"/>
          <Scripted name="fix" script="S"/>
        </RecoveryNode>"""))
    assert runner.tick() == (F, tk("work", "fix", "work"))
    assert "after 1 of 1 retries" in runner.node("rec").feedback_message
    # Finishing reset the retry count: the next tick may recover again.
    assert runner.tick() == (F, tk("work", "fix", "work"))


def test_recovery_node_fails_when_the_recovery_fails(run):
    runner = run(tree_xml("""
        <RecoveryNode name="rec" number_of_retries="5">
          <Scripted name="work" script="F"/>
          <Scripted name="fix" script="F"/>
        </RecoveryNode>"""))
    assert runner.tick() == (F, tk("work", "fix"))
    assert "(recovery) failed" in runner.node("rec").feedback_message


def test_recovery_node_resumes_a_running_recovery_then_retries(run):
    runner = run(tree_xml("""
        <RecoveryNode>
          <Scripted name="work" script="F,S"/>
          <Scripted name="fix" script="R,S"/>
        </RecoveryNode>"""))
    assert runner.tick() == (R, tk("work", "fix"))
    assert runner.tick() == (S, tk("fix", "work"))


def test_recovery_node_default_allows_one_retry(run):
    runner = run(tree_xml("""
        <RecoveryNode>
          <Scripted name="work" script="F"/>
          <Scripted name="fix" script="S"/>
        </RecoveryNode>"""))
    assert runner.tick() == (F, tk("work", "fix", "work"))


def test_control_ports_can_read_the_blackboard(run):
    runner = run(tree_xml("""
        <Sequence>
          <SetBlackboard output_key="needed" value="1"/>
          <Parallel success_count="{needed}">
            <Scripted name="a" script="R"/>
            <Scripted name="b" script="S"/>
          </Parallel>
        </Sequence>"""))
    assert runner.tick() == (S, [("tick", "a"), ("tick", "b"), ("halt", "a")])


def test_visitors_see_each_status_before_the_parent_resets_it(run):
    # BT.CPP resets finished children to IDLE; a recorder must capture statuses during the tick.
    runner = run(tree_xml("""
        <Sequence>
          <Scripted name="a" script="S"/>
          <Scripted name="b" script="S"/>
        </Sequence>"""))
    snapshot = py_trees.visitors.SnapshotVisitor()
    runner.loaded.tree.add_visitor(snapshot)
    runner.tick()
    names = {node.id: node.name for node in runner.loaded.root.iterate()}
    assert {names[i]: s for i, s in snapshot.visited.items()} == {"a": S, "b": S, "Sequence": S}
    assert runner.statuses("a", "b") == [IDLE, IDLE]


def test_explicit_notation_names_the_type_in_the_id(run):
    runner = run(tree_xml("""
        <Control ID="Sequence" name="seq">
          <Action ID="Scripted" name="a" script="F"/>
        </Control>"""))
    assert runner.tick() == (F, tk("a"))
