"""The verdict of a trial is the trial's: the target's visibility against V within the horizon,
whatever the tree's root says."""

from __future__ import annotations

import pytest

from staxbt.bt.trial import run_tree_trial
from staxbt.config import DEFAULT
from staxbt.robots.foss import FossRobot
from staxbt.run import main as run_main

from helpers import generated


def _tree(tmp_path, body: str):
    path = tmp_path / "tree.xml"
    path.write_text('<root BTCPP_format="4" main_tree_to_execute="M">\n'
                    f'<BehaviorTree ID="M">\n{body}\n</BehaviorTree>\n</root>\n')
    return path


@pytest.mark.parametrize(("body", "why"), [
    ('<CountStep steps="{steps}"/>', "without ever perceiving the shelf"),
    ('<ForceSuccess><Perceive belief="{belief}"/></ForceSuccess>',
     "the tree succeeded, but the target is not revealed (visibility 0.00 < V = 0.8)"),
    ('<Sequence><Perceive belief="{belief}"/>' + '<CountStep steps="{steps}"/>' * 40
     + "</Sequence>", "the tree went on past the horizon of 12 steps"),
])
def test_a_tree_that_succeeds_without_the_target_fails(tmp_path, body, why):
    scene = generated(6, 1, 5)[0]
    result = run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, _tree(tmp_path, body),
                            horizon=12)
    assert result.tree_status == "SUCCESS" or "horizon" in why
    assert not result.success and why in result.failure


def test_run_exits_1_on_a_false_success_and_says_why(tmp_path, capsys):
    tree = _tree(tmp_path, '<ForceSuccess><Perceive belief="{belief}"/></ForceSuccess>')
    assert run_main(["--robot", "foss", "--tree", str(tree), "--objects", "6"]) == 1
    out = capsys.readouterr().out
    assert "FAILURE: the tree succeeded, but the target is not revealed" in out
    assert "the tree's root: SUCCESS" in out


def test_a_missing_tree_is_refused_before_the_header(tmp_path, capsys):
    assert run_main(["--robot", "foss", "--tree", str(tmp_path / "none.xml")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "cannot read the tree file" in captured.err


def test_the_default_tree_verdict_is_the_visibility(capsys):
    assert run_main(["--robot", "foss", "--objects", "6"]) == 0
    out = capsys.readouterr().out
    assert "SUCCESS: the target is revealed" in out and "the tree's root: SUCCESS" in out
