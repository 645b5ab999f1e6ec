"""Object estimates from one observation: exact where seen, sound bounds where not."""

from __future__ import annotations

import pytest

from staxbt.config import DEFAULT
from staxbt.perception.objects import estimate_objects
from staxbt.world.objects import FLOOR

from helpers import box, cyl, generated, make_state, observe, target_at

PIXEL = 1.3 / 277  # metres per pixel at the back of the shelf


def _estimate(state):
    obs = observe(state)
    return {o.id: o for o in estimate_objects(obs, DEFAULT)}, obs


def test_a_lone_box_is_measured_exactly():
    b = box("b", (0.12, 0.08, 0.15), (0.1, 0.0, 0.0))
    est, _ = _estimate(make_state([b], target=target_at(-0.3, -0.2)))
    e = est["b"]
    assert e.shape == "cuboid"
    assert e.front == pytest.approx(0.04, abs=1e-5)  # front face seen in full
    assert e.top == pytest.approx(0.15, abs=1e-4)  # top face seen from above
    assert e.inner.x0 >= 0.04 - 1e-6 and e.inner.x1 <= 0.16 + 1e-6
    assert e.inner.x0 == pytest.approx(0.04, abs=PIXEL) and e.inner.x1 == pytest.approx(0.16,
                                                                                         abs=PIXEL)
    assert e.depth_known and e.outer.y0 <= -0.04 <= e.inner.y0
    assert e.support == FLOOR and e.support_seen


def test_a_cylinder_is_fitted_exactly():
    c = cyl("c", 0.05, 0.12, (-0.1, 0.05, 0.0))
    est, _ = _estimate(make_state([c], target=target_at(0.3, -0.2)))
    e = est["c"]
    assert e.shape == "cylinder"
    assert e.inner.centre == pytest.approx((-0.1, 0.05), abs=1e-4)
    assert e.inner.radius < 0.05 < e.outer.radius
    assert e.outer.radius == pytest.approx(0.05, abs=2e-3)


def test_a_stack_is_recognised_with_its_support():
    base = box("base", (0.14, 0.12, 0.10), (0.0, 0.05, 0.0))
    top = cyl("top", 0.04, 0.08, (0.0, 0.05, 0.10))
    est, obs = _estimate(make_state([base, top], support={"top": "base"},
                                    target=target_at(0.3, -0.2)))
    labels = {v: k for k, v in obs.labels.items()}
    assert est["top"].support == labels["base"] and est["top"].support_seen
    assert est["top"].bottom == pytest.approx(0.10, abs=1e-4)
    assert est["base"].support == FLOOR


def test_an_object_behind_another_is_bounded_not_guessed():
    front = box("front", (0.2, 0.05, 0.2), (0.0, 0.15, 0.0))
    back = box("back", (0.1, 0.08, 0.26), (0.05, -0.1, 0.0))  # taller: its top shows
    est, _ = _estimate(make_state([front, back], target=target_at(-0.3, -0.2)))
    e = est["back"]
    assert not e.support_seen  # its bottom is hidden behind the front box
    p = back.prism
    assert e.outer.y0 <= p.y0 and e.outer.y1 >= p.y1 and e.outer.z0 <= p.z0 + 1e-9
    assert e.inner.y1 <= p.y1 + 1e-6 and e.inner.z0 >= p.z0


@pytest.mark.parametrize("n", [6, 10, 14, 20])
def test_inner_inside_truth_inside_outer_on_generated_scenes(n):
    """The property action generation relies on, over many generated shelves."""
    tol = 1e-6
    for scene in generated(n, 15, 31):
        state = scene.state
        est, obs = _estimate(state)
        for oid, e in est.items():
            p = state.get(oid).prism
            i, o = e.inner, e.outer
            assert i.x0 >= p.x0 - tol and i.x1 <= p.x1 + tol and i.y0 >= p.y0 - tol
            assert i.y1 <= p.y1 + tol and i.z1 <= p.z1 + tol and i.z0 >= p.z0 - tol
            assert o.x0 <= p.x0 + tol and o.x1 >= p.x1 - tol and o.y0 <= p.y0 + tol
            assert o.y1 >= p.y1 - tol and o.z1 >= p.z1 - tol and o.z0 <= p.z0 + tol
            assert e.shape in ("unknown", state.get(oid).shape)
            if e.support_seen:
                truth = state.support[oid]
                guess = e.support if not isinstance(e.support, int) else obs.labels[e.support]
                assert guess == truth


def test_a_stack_is_found_when_its_bases_restored_top_reads_high():
    """The base's restored top stands a few rows above its measured pixels (holes above its
    face drawn at its front's depth, edge readings floating over it): what rests on it is
    tested against the measured top as well. A hand-built pair of fits, as the frame of
    bench shelf 74 (16 objects, head pose, ``carmine``, RGB-D) gave them: the base's top read
    0.1605 m, its measured top 0.1537 m, and the box on it starts at 0.147 m (true: 0.147)."""
    import numpy as np

    from staxbt.perception.objects import _Fit, _support_of
    from staxbt.render.camera import Camera
    from staxbt.world.geometry import box as prism

    carmine = DEFAULT.with_overrides(sensor={"model": "carmine"})
    pixel = 0.0035

    def fit(inner, outer, top, z_low, contact):
        return _Fit("cuboid", inner, outer, inner.y1, top, True, True, (True, True), z_low,
                    False, False, pixel, np.array(contact), frozenset())

    base = fit(prism(0.08, 0.19, 0.15, 0.20, 0.0, 0.1537), prism(0.07, 0.21, 0.04, 0.20, 0.0,
                                                                  0.165), 0.1605, 0.0,
               [(0.1, 0.2), (0.15, 0.2)])
    upper = fit(prism(0.09, 0.18, 0.15, 0.20, 0.147, 0.268),
                prism(0.08, 0.20, 0.09, 0.20, 0.147, 0.272), 0.268, 0.147,
                [(0.10, 0.198), (0.14, 0.198), (0.17, 0.198)])
    support = _support_of(2, {1: base, 2: upper}, Camera.from_config(DEFAULT.camera), carmine)
    assert (support.on, support.seen) == (1, True)
    # Read off the restored top alone, the contact lies a row and a half too low: it rests on
    # nothing the frame shows.
    high = fit(prism(0.08, 0.19, 0.15, 0.20, 0.0, 0.1605), base.outer, 0.1605, 0.0,
               [(0.1, 0.2), (0.15, 0.2)])
    assert _support_of(2, {1: high, 2: upper}, Camera.from_config(DEFAULT.camera),
                       carmine).on is None


@pytest.mark.parametrize(("nearer", "known"), [(0.002, True), (0.005, False)])
def test_a_restored_front_face_is_known_though_its_edge_pixels_read_nearer(nearer, known):
    """On a restored frame two points of one face may differ by twice the surface's slack:
    the head camera's rectified frames put one row of a box's front pixels 2 mm nearer than
    the face (seen on the default shelf from the Fetch's observation pose). The front was then
    taken for unseen and the outer prism reached a whole box depth out in front of it, where
    it left the box no floor to be put down on and no room to be pushed. An edge further off
    than the slack allows still leaves the front unknown."""
    import dataclasses

    import numpy as np

    b = box("b", (0.12, 0.08, 0.15), (0.1, 0.0, 0.0))
    obs = observe(make_state([b], target=target_at(-0.3, -0.2)))
    (label,) = [k for k, v in obs.labels.items() if v == "b"]
    mine = obs.segmentation == label
    face = mine & (np.abs(obs.depth - obs.depth[mine].min()) < 1e-4)  # the front face
    edge = np.flatnonzero(face.any(axis=1))[0]
    depth = obs.depth.copy()
    depth[edge, face[edge]] -= nearer
    carmine = DEFAULT.with_overrides(sensor={"model": "carmine"})
    (e,) = [o for o in estimate_objects(dataclasses.replace(obs, depth=depth), carmine)
            if o.label == label]
    if known:
        # the nearest point, grown by the slack
        assert e.outer.y1 == pytest.approx(0.04 + nearer + carmine.perception.restored_slack,
                                           abs=1e-4)
    else:
        assert e.outer.y1 > 0.04 + 0.05  # a box depth or more out in front


def _tall_stack():
    """A stack of three whose middle and top boxes share one footprint: the rays over the
    middle box's front meet the top box's front, and say nothing of how high it reaches."""
    return make_state([box("base", (0.14, 0.05, 0.08), (-0.08, 0.07, 0.0)),
                       box("middle", (0.065, 0.05, 0.16), (-0.053, 0.07, 0.08)),
                       box("top", (0.065, 0.05, 0.065), (-0.053, 0.07, 0.24))],
                      target=target_at(-0.08, -0.1),
                      support={"middle": "base", "top": "middle"})


def test_an_outer_prism_ends_under_what_certainly_lies_over_it():
    est, _ = _estimate(_tall_stack())
    # A top is flat: the middle box cannot rise into the box resting on it.
    assert est["middle"].outer.z1 <= est["top"].inner.z0 + 1e-9
    assert est["middle"].outer.z1 >= 0.24 - 1e-4  # and still contains the truth
    assert est["base"].outer.z1 <= est["middle"].inner.z0 + 1e-9


def test_the_top_of_a_tall_stack_can_be_lifted_off():
    from staxbt.actions.generate import generate_actions
    from staxbt.actions.planning import scene_from_belief
    from staxbt.perception.belief import perceive
    from staxbt.render.camera import Camera

    belief = perceive(observe(_tall_stack()), DEFAULT)
    actions = generate_actions(scene_from_belief(belief), DEFAULT,
                               Camera.from_config(DEFAULT.camera))
    # When the middle box seemed as tall as the stack, the tool's arm, run in over it, could
    # not reach the top box's face.
    assert any(a.object_id == "top" and a.kind == "destack" for a in actions)
