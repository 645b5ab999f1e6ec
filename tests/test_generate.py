"""The scene generator: valid, stacked, fully hidden targets, deterministic from a seed."""

from __future__ import annotations

import subprocess
import sys

import pytest

from staxbt.config import DEFAULT
from staxbt.render.camera import Camera
from staxbt.render.renderer import target_visibility
from staxbt.world.generate import GenerationError, generate_scene, generate_scenes, scene_seed
from staxbt.world.objects import FLOOR
from staxbt.world.scene import dumps

CAMERA = Camera.from_config(DEFAULT.camera)


def visibility(state):
    return target_visibility(state, CAMERA)


@pytest.mark.parametrize("n", [6, 8, 10, 12, 14, 16, 20])
def test_generated_scenes_are_valid_and_fully_occluded(n):
    scenes = generate_scenes(n, 12, seed=11, config=DEFAULT, visibility=visibility)
    for scene in scenes:
        state = scene.state
        assert len(state.objects) == n
        assert state.violations() == []
        assert visibility(state) == 0.0
        assert state.support[state.target.id] == FLOOR
        assert state.target.size == (0.06, 0.06, 0.06)


def test_a_sizeable_share_is_stacked_two_and_three_high():
    scenes = generate_scenes(12, 40, seed=5, config=DEFAULT, visibility=visibility)
    objects = [(s.state, o) for s in scenes for o in s.state.objects]
    stacked = sum(1 for st, o in objects if st.support[o.id] != FLOOR) / len(objects)
    third = sum(1 for st, o in objects if st.level(o.id) == 3) / len(objects)
    assert 0.2 < stacked < 0.5
    assert third > 0.02
    assert all(max(st.level(o.id) for o in st.objects) <= 3 for st, _ in objects)
    shapes = {o.shape for _, o in objects}
    assert shapes == {"cuboid", "cylinder"}


def test_same_seed_same_bytes_different_seed_different_scene():
    a = [dumps(s) for s in generate_scenes(10, 5, 42, DEFAULT, visibility)]
    b = [dumps(s) for s in generate_scenes(10, 5, 42, DEFAULT, visibility)]
    c = [dumps(s) for s in generate_scenes(10, 5, 43, DEFAULT, visibility)]
    assert a == b
    assert len(set(a)) == 5
    assert not set(a) & set(c)
    # A scene is reproduced from its own seed alone.
    one = generate_scene(10, scene_seed(10, 42, 3), DEFAULT, visibility)
    assert dumps(one) == a[3]


def test_bytes_are_identical_in_a_fresh_interpreter(tmp_path):
    out = tmp_path / "a.jsonl"
    code = ("import sys; from staxbt.scene import main; "
            f"sys.exit(main(['generate','--objects','9','--count','3','--seed','7','--out',"
            f"'{out}']))")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
    here = "".join(dumps(s) + "\n" for s in generate_scenes(9, 3, 7, DEFAULT, visibility))
    assert out.read_text() == here


def test_impossible_request_raises_instead_of_giving_up_silently():
    crowded = DEFAULT.with_overrides(objects={"cuboid_width": [0.15, 0.16],
                                              "cuboid_depth": [0.15, 0.16],
                                              "cylinder_radius": [0.069, 0.07],
                                              "stacked_share": 0.0})
    with pytest.raises(GenerationError, match="could not place 40 objects"):
        generate_scene(40, 1, crowded, visibility, max_attempts=3)
