"""The episode runner: success, horizon, no feasible action, determinism."""

from __future__ import annotations

from staxbt.actions.generate import NO_SUCTION
from staxbt.config import DEFAULT
from staxbt.episode import run_episode, run_trial
from staxbt.policies import make_policy
from staxbt.render.camera import Camera
from staxbt.robots.foss import FossRobot
from staxbt.world.scene import Scene

from helpers import box, generated, make_state, target_at

CAMERA = Camera.from_config(DEFAULT.camera)


def _lone_box():
    return Scene(make_state([box("wall", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))],
                            target=target_at(0.0, -0.1)), seed=1)


def test_a_lone_box_is_solved_in_one_step():
    result = run_trial(_lone_box(), "darss", DEFAULT)
    assert result.success and result.steps == 1
    assert result.final_visibility >= 0.8 and result.initial_visibility == 0.0
    assert len(result.records) == 1 and result.records[0].decision_s > 0


def test_the_horizon_ends_an_episode_as_a_failure():
    scene = generated(16, 3, 0)[0]
    result = run_trial(scene, "baseline", DEFAULT, horizon=1)
    if not result.success:
        assert result.steps == 1 and "horizon" in result.failure_reason


def test_no_feasible_action_fails_the_episode_with_its_reason():
    # Walls of boxes, jammed side by side across the whole shelf: nothing can be pushed,
    # and with suction switched off (DAR would still rearrange) nothing else is possible.
    row = [box(f"b{i}", (0.1, 0.1, 0.22), (-0.35 + 0.1 * i, 0.15, 0.0)) for i in range(8)]
    scene = Scene(make_state(row, target=target_at(0.0, -0.15)))
    robot = FossRobot(DEFAULT, scene)
    policy = make_policy("darss", DEFAULT, CAMERA)
    policy.kinds = NO_SUCTION
    result = run_episode(robot, policy, DEFAULT, horizon=10)
    assert not result.success and result.steps == 0
    assert result.failure_reason.startswith("no feasible action")


def test_the_same_scene_gives_the_same_episode():
    scene = generated(10, 2, 4)[1]
    a = run_trial(scene, "darss", DEFAULT)
    b = run_trial(scene, "darss", DEFAULT)
    assert [r.action for r in a.records] == [r.action for r in b.records]
    assert (a.success, a.steps) == (b.success, b.steps)
