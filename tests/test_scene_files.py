"""Scene files: round trip, and every kind of bad file gives one message naming the problem."""

from __future__ import annotations

import copy
import json

import pytest

from staxbt.world.scene import Scene, SceneError, load_scene, load_scenes, save_scenes

from helpers import box, cyl, make_state, target_at


def _good() -> dict:
    base = box("base", (0.14, 0.12, 0.10), (0.1, 0.05, 0.0))
    top = cyl("can", 0.04, 0.08, (0.1, 0.05, 0.10))
    state = make_state([base, top], target=target_at(0.1, -0.15), support={"can": "base"})
    from staxbt.world.scene import scene_to_json
    return scene_to_json(Scene(state, seed=3))


def _write(tmp_path, data, name="s.jsonl"):
    path = tmp_path / name
    path.write_text((data if isinstance(data, str) else json.dumps(data)) + "\n")
    return path


def test_round_trip_json_and_jsonl(tmp_path):
    scene = load_scenes(_write(tmp_path, _good()))[0]
    assert scene.seed == 3 and scene.n_objects == 2
    assert scene.state.support == {"base": "floor", "can": "base", "target": "floor"}
    assert scene.state.get("can").radius == pytest.approx(0.04)
    for name in ("again.jsonl", "one.json"):
        save_scenes(tmp_path / name, [scene])
        assert load_scene(tmp_path / name).state == scene.state


def _broken(mutate):
    data = copy.deepcopy(_good())
    mutate(data)
    return data


@pytest.mark.parametrize(("mutate", "fragments"), [
    (lambda d: d.update(format="staxbt.scene/9"), ["unknown format", "staxbt.scene/9"]),
    (lambda d: d.pop("target"), ["missing field 'target'"]),
    (lambda d: d.pop("shelf"), ["missing field 'shelf'"]),
    (lambda d: d["objects"][0].pop("position"), ["objects[0] 'base'", "missing field 'position'"]),
    (lambda d: d["objects"][1].pop("radius"), ["'can'", "needs field 'radius'"]),
    (lambda d: d["objects"][0].update(shape="sphere"), ["'base'", "'shape' must be one of"]),
    (lambda d: d["objects"][0].update(size=[0.1, -0.1, 0.1]), ["'base'", "must be positive"]),
    (lambda d: d["objects"][0].update(color=[0, 0, 300]), ["'base'", "color"]),
    (lambda d: d["objects"][1].update(position=[0.1, 0.05, 0.15]), ["'can'", "support", "floats"]),
    (lambda d: d["objects"][0].update(position=[0.36, 0.05, 0.0]),
     ["'base'", "inside shelf"]),
    (lambda d: d["objects"][1].update(support="floor", position=[0.1, 0.05, 0.0]),
     ["overlap", "interpenetrates"]),
    (lambda d: d["objects"][1].update(radius=0.065), ["'can'", "footprint"]),
    (lambda d: d["objects"][1].update(support="nothing"), ["'can'", "unknown object 'nothing'"]),
    (lambda d: d["objects"][1].update(id="base"), ["'base'", "used twice"]),
    (lambda d: d["objects"][1].update(height=0.35), ["'can'", "ceiling margin"]),
])
def test_bad_scene_names_object_and_rule(tmp_path, mutate, fragments):
    path = _write(tmp_path, _broken(mutate))
    with pytest.raises(SceneError) as err:
        load_scenes(path)
    message = str(err.value)
    assert message.startswith(f"{path}:1:")
    for fragment in fragments:
        assert fragment in message
    assert "\n" not in message


def test_malformed_json_names_file_line_and_column(tmp_path):
    good = json.dumps(_good())
    path = _write(tmp_path, good + "\n" + good[:-5])
    with pytest.raises(SceneError, match=r":2: malformed JSON at line 1 column"):
        load_scenes(path)


def test_a_bad_scene_anywhere_loads_nothing(tmp_path):
    good = json.dumps(_good())
    bad = json.dumps(_broken(lambda d: d["objects"][0].update(position=[0.5, 0, 0])))
    path = _write(tmp_path, "\n".join([good, good, bad]))
    with pytest.raises(SceneError, match=r":3:"):
        load_scenes(path)


def test_index_out_of_range_and_missing_file(tmp_path):
    path = _write(tmp_path, _good())
    with pytest.raises(SceneError, match="out of range"):
        load_scene(path, 4)
    with pytest.raises(SceneError, match="cannot read"):
        load_scenes(tmp_path / "absent.jsonl")
    empty = tmp_path / "empty.jsonl"
    empty.write_text("\n")
    with pytest.raises(SceneError, match="holds no scene"):
        load_scenes(empty)
