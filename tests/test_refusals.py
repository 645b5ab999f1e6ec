"""Every case of the refusal corpus: exit status 2, one line naming what is wrong, no
traceback; and hypothesis fuzzing of each loader with malformed input."""

from __future__ import annotations

import contextlib

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from refusal_corpus import cases

from staxbt.bench import main as bench_main
from staxbt.bt.loader import TreeLoadError
from staxbt.bt.trial import load_trial_tree
from staxbt.config import Config, ConfigError
from staxbt.policies.base import PolicyError, parse_spec
from staxbt.run import main as run_main
from staxbt.scene import main as scene_main
from staxbt.trees import main as trees_main
from staxbt.world.scene import SceneError, load_scenes, parse_scene

COMMANDS = {"run": run_main, "scene": scene_main, "bench": bench_main, "trees": trees_main}
CASES = cases()


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_refused_with_one_line(case, tmp_path, capsys):
    _name, command, args, files = case
    for filename, data in files.items():
        (tmp_path / filename).write_bytes(data)
    argv = [a.replace("{dir}", str(tmp_path)) for a in args]
    assert COMMANDS[command](argv) == 2
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert lines and "Traceback" not in captured.err
    problem = lines[0]
    assert problem.startswith(("error: ", str(tmp_path))), problem
    # trees check adds a count of problems; every other command says it in one line
    assert len(lines) == 1 or (command == "trees" and len(lines) == 2), lines
    assert captured.out == "" or command in ("trees", "bench"), captured.out


FUZZ = settings(max_examples=150, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])


@FUZZ
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_scene_loader_refuses_garbage_cleanly(tmp_path, data):
    path = tmp_path / "f.jsonl"
    path.write_bytes(data)
    with contextlib.suppress(SceneError):  # anything else escaping is the failure
        assert all(s.n_objects >= 1 for s in load_scenes(path))


_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=4)
                     | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=20)


@FUZZ
@given(_JSON, st.sampled_from(["format", "shelf", "objects", "target", "seed"]))
def test_scene_parser_refuses_wrong_shapes(value, key):
    import json

    from refusal_corpus import _scene_line

    data = json.loads(_scene_line())
    data[key] = value
    with contextlib.suppress(SceneError):
        assert parse_scene(json.dumps(data)).n_objects >= 1


@FUZZ
@given(st.binary(max_size=200)
       | st.from_regex(r"\[[a-z]{1,9}\]\n[a-z_]{1,20} = [-+0-9.e\"a-z]{0,12}\n",
                       fullmatch=True).map(str.encode))
def test_config_loader_refuses_garbage_cleanly(tmp_path, data):
    path = tmp_path / "c.toml"
    path.write_bytes(data)
    with contextlib.suppress(ConfigError):
        assert isinstance(Config.load(path), Config)


@FUZZ
@given(st.text(alphabet="<>/=\" abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ{}",
               max_size=200))
def test_tree_loader_refuses_garbage_cleanly(tmp_path, body):
    path = tmp_path / "t.xml"
    path.write_text('<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M">'
                    + body + "</BehaviorTree></root>")
    with contextlib.suppress(TreeLoadError):
        assert load_trial_tree(path, None).root is not None


@FUZZ
@given(st.text(max_size=60) | st.from_regex(r"(mctsss|oracle|darss):[a-z]{1,5}=[-0-9.a-z]{0,12}",
                                            fullmatch=True))
def test_policy_specs_refused_cleanly(text):
    with contextlib.suppress(PolicyError):
        spec = parse_spec(text)
        assert parse_spec(str(spec)) == spec  # what is accepted means what it says
