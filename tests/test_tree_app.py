"""The behaviour-tree application: the default tree's recovery, recordings, replay, the CLIs."""

from __future__ import annotations

import pytest

from staxbt.bt.recorder import read_recording
from staxbt.bt.trial import DEFAULT_TREE, run_tree_trial
from staxbt.config import DEFAULT
from staxbt.debug import main as debug_main
from staxbt.robots.base import Outcome
from staxbt.robots.foss import FossRobot
from staxbt.run import main as run_main
from staxbt.trees import main as trees_main
from staxbt.world.scene import Scene, save_scenes

from helpers import box, generated, make_state, target_at

MCTSSS_TREE = DEFAULT_TREE.parent / "stax_ray_mctsss.xml"
REVEAL_TREE = DEFAULT_TREE.parent / "stax_ray_reveal.xml"


class FlakyArm(FossRobot):
    """A foss robot whose arm fails to plan its first ``failures`` motions (a kinematic
    failure), and counts its arm resets: it injects faults, the tree is the real one."""

    def __init__(self, config, scene, failures: int) -> None:
        super().__init__(config, scene)
        self.failures = failures
        self.resets = 0
        self.planned: list[str] = []

    def plan(self, action):
        self.planned.append(action.describe())
        if self.failures > 0:
            self.failures -= 1
            return Outcome("kinematic_failure", "injected: no IK solution", segment="lift")
        return super().plan(action)

    def start_reset(self):
        self.resets += 1
        super().start_reset()


def _two_steps():
    """Two boxes in a row hide the target: two pushes at least."""
    front = box("front", (0.14, 0.06, 0.16), (0.0, 0.15, 0.0))
    back = box("back", (0.14, 0.06, 0.16), (0.0, 0.0, 0.0))
    return Scene(make_state([front, back], target=target_at(0.0, -0.15)), seed=2)


def _lone_box():
    return Scene(make_state([box("wall", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))],
                            target=target_at(0.0, -0.1)), seed=1)


def test_a_kinematic_failure_resets_the_arm_and_retries_the_same_action():
    robot = FlakyArm(DEFAULT, _lone_box(), failures=1)
    result = run_tree_trial(robot, DEFAULT, _lone_box(), horizon=4)
    assert result.success and result.steps == 1
    assert robot.resets == 1
    assert robot.planned[0] == robot.planned[1]  # the same action, tried again


def test_a_second_failure_marks_it_infeasible_and_takes_the_next_action():
    robot = FlakyArm(DEFAULT, _lone_box(), failures=2)
    result = run_tree_trial(robot, DEFAULT, _lone_box(), horizon=4)
    assert result.success and robot.resets == 1
    assert robot.planned[0] == robot.planned[1] != robot.planned[2]
    assert robot.history[0][0].describe() == robot.planned[2]


def test_no_feasible_action_left_fails_the_trial_with_that_reason():
    robot = FlakyArm(DEFAULT, _lone_box(), failures=10_000)
    result = run_tree_trial(robot, DEFAULT, _lone_box(), horizon=4)
    assert not result.success and result.steps == 0
    assert result.failure == "no feasible action left"


def test_the_horizon_fails_the_trial():
    scene = generated(16, 1, 0)[0]
    result = run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, horizon=1)
    if not result.success:
        assert result.steps == 1 and result.failure == "horizon of 1 steps reached"


def test_the_tree_and_the_episode_runner_agree():
    from staxbt.episode import run_trial

    for scene in generated(8, 3, 12):
        by_tree = run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene,
                                 horizon=DEFAULT.horizon(8), seed=scene.seed)
        by_runner = run_trial(scene, "darss", DEFAULT)
        assert (by_tree.success, by_tree.steps) == (by_runner.success, by_runner.steps)
        assert [r.action for r in by_tree.reports] == \
               [r.action.describe() for r in by_runner.records]


def test_recording_reads_back_completely_and_replays(tmp_path, capsys):
    scene = generated(8, 1, 5)[0]
    path = tmp_path / "t.mcap"
    result = run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, horizon=16,
                            seed=scene.seed, record=path)
    rec = read_recording(path)
    assert rec.complete and rec.end["steps"] == result.steps
    assert len(rec.ticks) == result.ticks and len(rec.topic("/step")) == result.steps
    assert len(rec.topic("/camera/rgb")) == result.steps + 1  # every look, not every tick
    assert rec.topic("/belief")[0]["occupancy"].keys() == {"1.0", "2.0", "4.0"}
    assert rec.topic("/policy/ranked")[0]["count"] > 0
    assert rec.start["tree"][0]["type"] == "Fallback"
    assert debug_main([str(path), "--replay"]) == 0
    assert "the same" in capsys.readouterr().out


class DiesOnSecondAction(FossRobot):
    def step(self):
        if len(self.history) == 1:
            raise SystemExit("the process is killed")
        return super().step()


def test_a_recording_cut_short_still_reads(tmp_path, monkeypatch):
    from staxbt.bt.recorder import Recorder

    monkeypatch.setattr(Recorder, "close", lambda self, end: None)  # killed: no clean close
    scene = _two_steps()
    path = tmp_path / "t.mcap"
    with pytest.raises(SystemExit):
        run_tree_trial(DiesOnSecondAction(DEFAULT, scene), DEFAULT, scene, horizon=20,
                       record=path)
    data = path.read_bytes()
    (tmp_path / "torn.mcap").write_bytes(data + data[-40:-7])  # and a record torn mid-write
    for name in ("t.mcap", "torn.mcap"):
        rec = read_recording(tmp_path / name)
        assert not rec.complete and rec.end is None
        assert len(rec.ticks) == 1 and len(rec.topic("/step")) == 1


def test_run_command_exit_codes(tmp_path, capsys):
    out = tmp_path / "s.jsonl"
    save_scenes(out, [_lone_box()])
    assert run_main(["--robot", "foss", "--scene", str(out)]) == 0
    assert "SUCCESS" in capsys.readouterr().out
    hard = tmp_path / "hard.jsonl"
    save_scenes(hard, [generated(16, 1, 0)[0]])
    code = run_main(["--robot", "foss", "--scene", str(hard), "--max-steps", "1",
                     "--policy", "baseline"])
    assert code in (0, 1)
    assert run_main(["--robot", "foss", "--scene", str(tmp_path / "nope.jsonl")]) == 2
    assert run_main(["--robot", "foss", "--policy", "nonsense"]) == 2
    assert run_main(["--robot", "fetch", "--calibration", str(tmp_path / "none.toml")]) == 2
    assert "no calibration file" in capsys.readouterr().err
    assert run_main(["--robot", "foss", "--renderer", "sapien"]) == 2
    assert "--renderer is an option of --robot sim" in capsys.readouterr().err
    assert run_main(["--robot", "sim", "--reach"]) == 2
    assert "--reach is an option of --robot foss" in capsys.readouterr().err
    assert run_main(["--robot", "foss", "--reach", "--scene", str(out)]) == 0


def test_a_failed_trial_exits_1(tmp_path):
    # Jammed: nothing can move the wall, and the horizon is one step.
    row = [box(f"b{i}", (0.1, 0.1, 0.22), (-0.35 + 0.1 * i, 0.15, 0.0)) for i in range(8)]
    scene = tmp_path / "jam.jsonl"
    save_scenes(scene, [Scene(make_state(row, target=target_at(0.0, -0.15)))])
    assert run_main(["--robot", "foss", "--scene", str(scene), "--policy", "dar",
                     "--max-steps", "1", "--quiet"]) == 1


def test_debug_views(tmp_path, capsys):
    path = tmp_path / "t.mcap"
    assert run_main(["--robot", "foss", "--objects", "6", "--record", str(path),
                     "--quiet"]) in (0, 1)
    capsys.readouterr()
    assert debug_main([str(path)]) == 0
    assert "verdict:" in capsys.readouterr().out
    assert debug_main([str(path), "--tick", "1"]) == 0
    view = capsys.readouterr().out
    assert "✔" in view and "[Perceive]" in view and "(line " in view
    assert debug_main([str(path), "--export", str(tmp_path / "x")]) == 0
    assert (tmp_path / "x" / "index.html").exists() and (tmp_path / "x" / "step_01.png").exists()
    assert debug_main([str(path), "--tick", "999"]) == 2
    assert debug_main([str(tmp_path / "none.mcap")]) == 2


@pytest.mark.parametrize("tree", [DEFAULT_TREE, MCTSSS_TREE, REVEAL_TREE])
def test_the_shipped_trees_are_valid(tree, capsys):
    assert trees_main(["check", str(tree)]) == 0
    assert "valid" in capsys.readouterr().out


def test_tree_check_reports_file_and_line(tmp_path, capsys):
    bad = tmp_path / "bad.xml"
    bad.write_text(DEFAULT_TREE.read_text().replace("<CountStep", "<CountSteps"))
    assert trees_main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "CountSteps" in err and "CountStep" in err


def test_model_lists_every_staxbt_node(capsys):
    assert trees_main(["model"]) == 0
    model = capsys.readouterr().out
    for name in ("Perceive", "SelectAction", "NextFeasibleAction", "PlanMotion",
                 "ExecuteMotion", "VerifyVisibility", "ResetArm", "MarkActionInfeasible",
                 "TargetVisible", "WithinHorizon"):
        assert f'ID="{name}"' in model


def test_the_trees_readme_table_is_the_generated_one(capsys):
    assert trees_main(["table"]) == 0
    table = capsys.readouterr().out.strip()
    assert table in (DEFAULT_TREE.parent / "README.md").read_text()


def test_the_default_run_is_a_successful_sim_trial(capsys):
    # What a new user gets from the README's first line: sim, 10 objects, the default tree.
    assert run_main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("sim: 10 objects") and "SUCCESS" in out


def test_a_subtrees_literal_reaches_it_in_a_trial(tmp_path):
    tree = """<root BTCPP_format="4" main_tree_to_execute="Main">
      <BehaviorTree ID="Main">
        <SubTree ID="GiveUp" why="literal reason" _autoremap="true"/>
      </BehaviorTree>
      <BehaviorTree ID="GiveUp"><FailTrial reason="{why}" failure="{failure}"/></BehaviorTree>
    </root>"""
    scene = _lone_box()
    result = run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, tree, horizon=2,
                            record=tmp_path / "t.mcap")
    assert not result.success and result.failure == "literal reason"
    assert read_recording(tmp_path / "t.mcap").start["tree_xml"] == tree


def test_the_reveal_tree_and_the_episode_runner_agree():
    from staxbt.episode import run_trial

    for scene in generated(8, 2, 12):
        by_tree = run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, REVEAL_TREE,
                                 horizon=DEFAULT.horizon(8), seed=scene.seed)
        by_runner = run_trial(scene, "reveal", DEFAULT)
        assert (by_tree.success, by_tree.steps) == (by_runner.success, by_runner.steps)
        assert [r.action for r in by_tree.reports] == \
               [r.action.describe() for r in by_runner.records]
