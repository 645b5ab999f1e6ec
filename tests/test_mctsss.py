"""MCTSSS: outcome probabilities, predicted observations, fast equals reference, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.perception.occupancy import occupancy_model
from staxbt.policies import make_policy
from staxbt.policies.mctsss import (
    PHANTOM,
    SearchSettings,
    outcome_probabilities,
    predicted_images,
    prefix_sums,
    root_node,
    search_scores,
)
from staxbt.render.camera import Camera
from staxbt.render.renderer import render, shelf_background

from helpers import box, generated, make_state, observe, target_at
from mctsss_reference import reference_scores

CAMERA = Camera.from_config(DEFAULT.camera)
MODEL = occupancy_model(DEFAULT, CAMERA)


def test_outcome_probabilities_match_hand_computation():
    target = np.zeros(10)
    target[2:6] = [1, 2, 3, 4]  # total 10
    tall = np.zeros(10)
    tall[4:8] = 5.0  # total 20
    taller = np.zeros(10)
    taller[0] = 10.0  # total 10
    prefixes = {1.0: prefix_sums(target), 2.0: prefix_sums(tall), 4.0: prefix_sums(taller)}
    p1, p2, p3 = outcome_probabilities(prefixes, (3, 5), 1.0)
    # p1 = (2 + 3 + 4) / 10 = 0.9; p2 = 1 - (9 + 10 + 0) / (10 + 20 + 10) = 0.525, more than
    # the 1 - p1 = 0.1 left: clipped there, so that p3 = 1 - p1 - p2 is never negative.
    assert p1 == pytest.approx(0.9)
    assert p2 == pytest.approx(0.1)
    assert p1 + p2 + p3 == pytest.approx(1.0)
    assert p3 == pytest.approx(0.0)
    q1, q2, q3 = outcome_probabilities(prefixes, (6, 7), 1.0)
    assert (q1, q2, q3) == pytest.approx((0.0, 1 - 10 / 40, 10 / 40))
    assert outcome_probabilities(prefixes, None, 1.0) == (0.0, 1.0, 0.0)


def test_predicted_observations_of_outcomes_2_and_3():
    wall = box("wall", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))
    state = make_state([wall], target=target_at(0.3, -0.2))
    obs = observe(state)
    label = next(k for k, v in obs.labels.items() if v == "wall")
    background = shelf_background(CAMERA, DEFAULT.shelf)[0]
    moved = wall.prism.shifted(dx=-0.25)
    old = obs.segmentation == label
    alone = render([wall.moved_by(-0.25, 0, 0)], [label], CAMERA, DEFAULT.shelf, False)
    new = alone.segmentation == label
    depth2, seg2 = predicted_images(obs.depth, obs.segmentation, label, moved, 2, CAMERA,
                                    background)
    assert np.allclose(depth2[old & ~new], background[old & ~new])  # the back wall shows
    assert (seg2[old & ~new] == 0).all()
    assert np.allclose(depth2[new], alone.depth[new], atol=1e-6)  # reprojected there
    assert (seg2[new] == label).all()
    depth3, seg3 = predicted_images(obs.depth, obs.segmentation, label, moved, 3, CAMERA,
                                    background)
    halfway = (obs.depth[old & ~new] + background[old & ~new]) / 2
    assert np.allclose(depth3[old & ~new], halfway)  # an object halfway to the wall
    assert (seg3[old & ~new] == PHANTOM).all()
    untouched = ~old & ~new
    assert np.array_equal(depth2[untouched], obs.depth[untouched])


def _problem(scene):
    belief = perceive(observe(scene.state), DEFAULT)
    return belief, generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)


@pytest.mark.parametrize(("settings", "n", "seed"), [
    (SearchSettings(2, 120, 0.9, "stratified", "uniform"), 12, 1),
    (SearchSettings(2, 120, 0.8, "uniform", "support"), 16, 2),
    (SearchSettings(3, 60, 0.9, "stratified", "uniform"), 10, 3),
])
def test_fast_search_equals_the_reference(settings, n, seed):
    for scene in generated(n, 2, seed):
        belief, actions = _problem(scene)
        fast = search_scores(root_node(belief, actions, CAMERA, MODEL), settings,
                             np.random.default_rng(seed))
        slow = reference_scores(belief, actions, DEFAULT, CAMERA, settings,
                                np.random.default_rng(seed))
        assert np.array_equal(fast, slow)
        assert fast.sum() > 0


def test_the_same_seed_ranks_the_same():
    scene = generated(10, 1, 6)[0]
    belief = perceive(observe(scene.state), DEFAULT)

    def ranking(seed):
        policy = make_policy("mctsss:k=2,m=200", DEFAULT, CAMERA)
        policy.reset(seed=seed)
        return [a.key for a in policy.rank(belief)]

    assert ranking(4) == ranking(4)
    settings = SearchSettings(2, 200, 0.9, "uniform", "uniform")
    belief_, actions = _problem(scene)
    a = search_scores(root_node(belief_, actions, CAMERA, MODEL), settings,
                      np.random.default_rng(1))
    b = search_scores(root_node(belief_, actions, CAMERA, MODEL), settings,
                      np.random.default_rng(2))
    assert not np.array_equal(a, b)


def test_parameters_come_from_the_spec_or_the_config():
    policy = make_policy("mctsss:k=3,m=50,gamma=0.5", DEFAULT, CAMERA)
    s = policy.settings()
    assert (s.depth, s.rollouts, s.gamma) == (3, 50, 0.5)
    default = make_policy("mctsss", DEFAULT, CAMERA).settings()
    assert (default.depth, default.rollouts) == (2, 500)
    assert default.root_sampling == DEFAULT.policy.mcts_root_sampling
