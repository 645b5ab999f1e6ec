"""Policies on shelves where the right first action is obvious, and the oracle's optimality."""

from __future__ import annotations

from dataclasses import replace

import pytest

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief, scene_from_state
from staxbt.actions.prediction import View, predicted_columns
from staxbt.config import DEFAULT
from staxbt.perception.belief import perceive
from staxbt.policies import PolicyError, make_policy, parse_spec, policy_names
from staxbt.policies.darss import support_reduction
from staxbt.policies.oracle import Planner, lower_bound
from staxbt.render.camera import Camera
from staxbt.render.renderer import target_visibility
from staxbt.render.sensor import Sensor
from staxbt.world.action import Action
from staxbt.world.first_order import apply_action

from helpers import box, generated, make_state, observe, target_at

CAMERA = Camera.from_config(DEFAULT.camera)
V = DEFAULT.episode.visibility_threshold


def _rank(name, state):
    return make_policy(name, DEFAULT, CAMERA).rank(perceive(observe(state), DEFAULT))


def _stack_in_front():
    base = box("base", (0.14, 0.10, 0.12), (0.0, 0.05, 0.0))
    top = box("top", (0.10, 0.08, 0.14), (0.0, 0.05, 0.12))
    lone = box("lone", (0.06, 0.06, 0.08), (0.28, 0.15, 0.0))
    return make_state([base, top, lone], target=target_at(0.0, -0.12), support={"top": "base"})


def test_registry_names_and_parameters():
    assert {"darss", "baseline", "oracle", "dar", "dar-destacked", "darss-no-stack",
            "darss-no-destack"} <= set(policy_names())
    assert str(parse_spec("oracle:depth=3")) == "oracle:depth=3"
    assert make_policy("oracle:depth=3", DEFAULT, CAMERA).param("depth") == 3
    with pytest.raises(PolicyError, match="unknown policy 'darts'"):
        parse_spec("darts")
    with pytest.raises(PolicyError, match="bad parameter 'k=2'"):
        parse_spec("darss:k=2")
    with pytest.raises(PolicyError, match="depth must be int"):
        parse_spec("oracle:depth=two")


def test_darss_destacks_the_stack_hiding_the_target():
    state = _stack_in_front()
    assert target_visibility(state, CAMERA) == 0.0
    first = _rank("darss", state)[0]
    assert (first.kind, first.object_id) == ("destack", "top")


def test_darss_pushes_the_lone_box_hiding_the_target():
    state = make_state([box("wall", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))],
                       target=target_at(0.0, -0.1))
    ranked = _rank("darss", state)
    assert ranked[0].kind == "push"
    after = apply_action(state, ranked[0], DEFAULT.actions).state
    assert target_visibility(after, CAMERA) >= V


def test_darss_scores_by_support_reduction():
    state = _stack_in_front()
    belief = perceive(observe(state), DEFAULT)
    actions = generate_actions(scene_from_belief(belief), DEFAULT, CAMERA)
    scores = support_reduction(belief, actions)
    by_key = {a.key: s for a, s in zip(actions, scores, strict=True)}
    ranked = [by_key[a.key] for a in _rank("darss", state)]
    assert sorted(ranked, reverse=True) == ranked  # best first, whatever the tie order
    assert len(ranked) == len(actions)
    assert max(scores) > 0 and min(scores) <= 0  # negative scores are allowed


def test_the_ablations_rank_only_their_action_kinds():
    state = _stack_in_front()
    assert all(a.kind != "stack" for a in _rank("darss-no-stack", state))
    assert all(a.kind != "destack" for a in _rank("darss-no-destack", state))
    assert all(a.kind in ("push", "rearrange") for a in _rank("dar", state))


def test_dar_destacked_preprocesses_every_stack_away():
    policy = make_policy("dar-destacked", DEFAULT, CAMERA)
    for scene in generated(10, 6, 41):
        state = policy.preprocess(scene.state)
        assert state.violations() == []
        left = state.stacks()
        if left:  # only when no floor space remains for their tops
            tops = [s[-1] for s in left]
            actions = generate_actions(scene_from_state(state), DEFAULT, CAMERA)
            assert not any(a.kind == "destack" and a.object_id in tops for a in actions)


def test_the_baseline_prefers_the_larger_object():
    big = box("big", (0.16, 0.06, 0.2), (-0.2, 0.1, 0.0))
    small = box("small", (0.06, 0.06, 0.08), (0.2, 0.1, 0.0))
    hider = box("hider", (0.14, 0.06, 0.16), (0.0, 0.1, 0.0))
    state = make_state([big, small, hider], target=target_at(0.0, -0.1))
    assert _rank("baseline", state)[0].object_id == "big"


def _exhaustive_shortest(state, limit):
    """Breadth-first over every action sequence, no pruning: the true optimum."""
    frontier = [state]
    for depth in range(limit + 1):
        if any(target_visibility(s, CAMERA) >= V for s in frontier):
            return depth
        nxt = []
        for s in frontier:
            for a in generate_actions(scene_from_state(s), DEFAULT, CAMERA):
                r = apply_action(s, a, DEFAULT.actions)
                if r.status != "refused":
                    nxt.append(r.state)
        frontier = nxt
    return None


def test_the_oracle_is_optimal_against_exhaustive_search():
    checked = 0
    for scene in generated(4, 12, 5):
        state = scene.state
        best = _exhaustive_shortest(state, 2)
        if best is None:
            continue
        plan = Planner(DEFAULT, CAMERA).plan(state)
        assert plan is not None and len(plan) == best
        for action in plan:
            state = apply_action(state, action, DEFAULT.actions).state
        assert target_visibility(state, CAMERA) >= V
        checked += 1
    assert checked >= 6


def test_the_lower_bound_never_exceeds_the_optimum():
    for scene in generated(8, 10, 3):
        plan = Planner(DEFAULT, CAMERA).plan(scene.state)
        assert plan is not None
        assert 1 <= lower_bound(scene.state, CAMERA, V).moves <= len(plan)


def test_the_oracle_reads_the_true_state_and_follows_its_plan():
    state = _stack_in_front()
    oracle = make_policy("oracle", DEFAULT, CAMERA)
    with pytest.raises(RuntimeError, match="true state"):
        oracle.reset()
        oracle.rank(perceive(observe(state), DEFAULT))
    holder = {"state": state}
    oracle.reset(truth=lambda: holder["state"])
    for _ in range(5):
        if target_visibility(holder["state"], CAMERA) >= V:
            break
        (action,) = oracle.rank(perceive(observe(holder["state"]), DEFAULT))
        holder["state"] = apply_action(holder["state"], action, DEFAULT.actions).state
    assert target_visibility(holder["state"], CAMERA) >= V


def test_on_a_redrawn_frame_a_move_of_nothing_frees_no_support():
    # RGB-D segmentation under carmine: an object's seen mask is wider than its certain part,
    # from which a move's columns are predicted. Measured against the mask, a move by nothing
    # would score the difference; sigma_t reads the certain part's predicted columns instead.
    config = DEFAULT.with_overrides(sensor={"model": "carmine"},
                                    perception={"segmentation": "rgbd"})
    credited = 0.0
    for seed in (3, 4, 5):
        state = generated(10, 1, seed)[0].state
        belief = perceive(Sensor(config.sensor, seed).apply(observe(state)), config)
        assert belief.redrawn
        scene = scene_from_belief(belief)
        view = View(belief.observation.depth, belief.observation.segmentation)
        stays = [Action("push", o.id, dx=0.0,
                        columns=predicted_columns(view, o.label, o.inner, CAMERA))
                 for o in scene.objects]
        assert not support_reduction(belief, stays, scene).any(), seed
        masks = tuple(replace(o, columns=b.columns)
                      for o, b in zip(scene.objects, belief.objects, strict=True))
        credited += support_reduction(belief, stays, replace(scene, objects=masks)).sum()
    assert credited > 0  # what the seen masks would have given moves of nothing
