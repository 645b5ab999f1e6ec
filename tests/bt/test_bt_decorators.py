"""Decorators, tick by tick, against BehaviorTree.CPP v4 (src/decorators/)."""

from __future__ import annotations

import pytest

from bt_support import IDLE, F, R, S, tree_xml

TICK_W = [("tick", "w")]


@pytest.mark.parametrize(("script", "expected"), [("S", F), ("F", S), ("R", R)])
def test_inverter(run, script, expected):
    runner = run(tree_xml(f'<Inverter><Scripted name="w" script="{script}"/></Inverter>'))
    assert runner.tick() == (expected, TICK_W)


@pytest.mark.parametrize(("decorator", "script", "expected"), [
    ("ForceSuccess", "F", S), ("ForceSuccess", "R", R),
    ("ForceFailure", "S", F), ("ForceFailure", "R", R),
])
def test_force_success_and_failure(run, decorator, script, expected):
    runner = run(tree_xml(f'<{decorator}><Scripted name="w" script="{script}"/></{decorator}>'))
    assert runner.tick() == (expected, TICK_W)


def test_retry_gives_a_synchronous_child_one_attempt_per_tick(run):
    runner = run(tree_xml("""
        <RetryUntilSuccessful name="retry" num_attempts="3">
          <Scripted name="w" script="F,F,F,F"/>
        </RetryUntilSuccessful>"""))
    assert runner.tick() == (R, TICK_W)
    # Between attempts the child is reset to IDLE.
    assert runner.node("w").status == IDLE
    assert runner.tick() == (R, TICK_W)
    assert runner.tick() == (F, TICK_W)
    assert "on all 3 attempts" in runner.node("retry").feedback_message
    # The attempt count starts again after the node finished.
    assert runner.tick() == (R, TICK_W)


def test_retry_succeeds_on_a_later_attempt(run):
    runner = run(tree_xml("""
        <RetryUntilSuccessful num_attempts="3">
          <Scripted name="w" script="F,S"/>
        </RetryUntilSuccessful>"""))
    assert runner.tick() == (R, TICK_W)
    assert runner.tick() == (S, TICK_W)


def test_retry_reticks_in_the_same_tick_a_child_that_had_been_running(run):
    runner = run(tree_xml("""
        <RetryUntilSuccessful num_attempts="2">
          <Scripted name="w" script="R,F,R,S"/>
        </RetryUntilSuccessful>"""))
    assert runner.tick() == (R, TICK_W)
    assert runner.tick() == (R, TICK_W * 2)
    assert runner.node("w").initialises == 2  # the second attempt started afresh
    assert runner.tick() == (S, TICK_W)


def test_retry_minus_one_retries_forever(run):
    runner = run(tree_xml("""
        <RetryUntilSuccessful num_attempts="-1">
          <Scripted name="w" script="F,F,F,F,F,F,F,F,F,S"/>
        </RetryUntilSuccessful>"""))
    statuses = [runner.tick()[0] for _ in range(10)]
    assert statuses == [R] * 9 + [S]


def test_retry_is_interruptible_between_attempts(run):
    # BT.CPP's gtest_retry: a reactive parent halts the retry between two attempts.
    runner = run(tree_xml("""
        <ReactiveSequence>
          <ScriptedCondition name="ok" script="S,F"/>
          <RetryUntilSuccessful num_attempts="2">
            <Scripted name="w" script="F,S"/>
          </RetryUntilSuccessful>
        </ReactiveSequence>"""))
    assert runner.tick() == (R, [("tick", "ok"), ("tick", "w")])
    assert runner.tick() == (F, [("tick", "ok")])


def test_halted_retry_forgets_its_attempts(run):
    runner = run(tree_xml("""
        <RetryUntilSuccessful num_attempts="2">
          <Scripted name="w" script="F,R,F,F"/>
        </RetryUntilSuccessful>"""))
    runner.tick()
    runner.tick()
    runner.log.take()
    runner.loaded.root.stop(IDLE)
    assert runner.log.take() == [("halt", "w")]
    # Two fresh attempts remain after the halt.
    assert runner.tick() == (R, TICK_W)
    assert runner.tick() == (F, TICK_W)


def test_repeat_num_cycles(run):
    runner = run(tree_xml("""
        <Repeat num_cycles="3">
          <Scripted name="w" script="S"/>
        </Repeat>"""))
    assert [runner.tick() for _ in range(3)] == [(R, TICK_W), (R, TICK_W), (S, TICK_W)]


def test_repeat_stops_at_the_first_failure(run):
    runner = run(tree_xml("""
        <Repeat num_cycles="5">
          <Scripted name="w" script="S,F"/>
        </Repeat>"""))
    assert runner.tick() == (R, TICK_W)
    assert runner.tick() == (F, TICK_W)


def test_timeout_halts_a_child_still_running_after_msec(run, clock):
    runner = run(tree_xml("""
        <Timeout name="to" msec="100">
          <Scripted name="w" script="R"/>
        </Timeout>"""))
    assert runner.tick() == (R, TICK_W)
    clock.advance_ms(99)
    assert runner.tick() == (R, TICK_W)
    clock.advance_ms(1)
    # Deadline reached: the child is halted, not ticked again.
    assert runner.tick() == (F, [("halt", "w")])
    assert "still running after 100 ms" in runner.node("to").feedback_message
    # The next start gets a fresh 100 ms.
    assert runner.tick() == (R, TICK_W)
    clock.advance_ms(50)
    assert runner.tick() == (R, TICK_W)


def test_timeout_passes_through_a_child_finishing_in_time(run, clock):
    runner = run(tree_xml("""
        <Timeout msec="100"><Scripted name="w" script="R,S,R"/></Timeout>"""))
    assert runner.tick() == (R, TICK_W)
    clock.advance_ms(60)
    assert runner.tick() == (S, TICK_W)
    clock.advance_ms(60)
    assert runner.tick() == (R, TICK_W)  # a new deadline, 100 ms from now


def test_timeout_zero_never_expires(run, clock):
    runner = run(tree_xml('<Timeout msec="0"><Scripted name="w" script="R"/></Timeout>'))
    runner.tick()
    clock.advance_ms(10_000)
    assert runner.tick() == (R, TICK_W)


def test_delay_waits_before_ticking_the_child(run, clock):
    runner = run(tree_xml('<Delay delay_msec="50"><Scripted name="w" script="S"/></Delay>'))
    assert runner.tick() == (R, [])
    clock.advance_ms(49)
    assert runner.tick() == (R, [])
    clock.advance_ms(1)
    assert runner.tick() == (S, TICK_W)
    assert runner.tick() == (R, [])  # finished: the next start waits again


def test_keep_running_until_failure(run):
    runner = run(tree_xml("""
        <KeepRunningUntilFailure>
          <Scripted name="w" script="S,S,F"/>
        </KeepRunningUntilFailure>"""))
    assert [runner.tick() for _ in range(3)] == [(R, TICK_W), (R, TICK_W), (F, TICK_W)]
    assert runner.node("w").initialises == 3


def test_deprecated_retry_typo_still_loads_with_a_warning(run):
    runner = run(tree_xml("""
        <RetryUntilSuccesful num_attempts="1">
          <Scripted name="w" script="F"/>
        </RetryUntilSuccesful>"""))
    assert runner.tick() == (F, TICK_W)
    (warning,) = runner.loaded.warnings
    assert "<RetryUntilSuccesful> is deprecated — use <RetryUntilSuccessful>" in warning
