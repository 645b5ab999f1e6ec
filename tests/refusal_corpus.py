"""The corpus of malformed inputs staxbt must refuse with one clear line and exit status 2.

Each case is (name, command, arguments, files): the files are written into a temporary
folder first ({dir} in the arguments is that folder). The byte strings and generators here are
the cases of the hardening issue, reproduced as a new user met them.
"""

from __future__ import annotations

import json

from staxbt.config import DEFAULT
from staxbt.render.renderer import visibility_for
from staxbt.world.generate import generate_scenes
from staxbt.world.scene import dumps

_TREE_HEAD = '<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M">'
_TREE_TAIL = "</BehaviorTree></root>"


def _scene_line(n: int = 6) -> str:
    return dumps(generate_scenes(n, 1, 3, DEFAULT, visibility_for(DEFAULT))[0])


def _edited(edit) -> str:
    data = json.loads(_scene_line())
    edit(data)
    return json.dumps(data)


def _tree(body: str) -> str:
    return _TREE_HEAD + body + _TREE_TAIL


def _config(text: str) -> dict[str, bytes]:
    return {"c.toml": text.encode()}


def cases() -> list[tuple[str, str, list[str], dict[str, bytes]]]:
    good = _scene_line().encode() + b"\n"
    scene_files = {
        "binary": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR",
        "bad-line": good + b"\xff\xfe not utf-8\n",
        "deep": b"[" * 100_000 + b"]" * 100_000,
        "long-seed": _scene_line().replace('"seed":', '"seed":' + "9" * 5000 + ',"x":', 1)
        .encode(),
        "duplicate-target": _scene_line()[:-1].encode() + b',"target":{}}',
        "no-objects": _edited(lambda d: d.update(objects=[])).encode(),
        "tiny": _edited(lambda d: d["objects"][0].update(
            size=[1e-300] * 3) if "size" in d["objects"][0]
            else d["objects"][0].update(radius=1e-300)).encode(),
    }
    out: list[tuple[str, str, list[str], dict[str, bytes]]] = []
    for name, data in scene_files.items():
        f = {"s.jsonl": data}
        out += [(f"scene check {name}", "scene", ["check", "{dir}/s.jsonl"], f),
                (f"run --scene {name}", "run", ["--robot", "foss", "--scene", "{dir}/s.jsonl"],
                 f),
                (f"scene belief {name}", "scene",
                 ["belief", "{dir}/s.jsonl", "--out", "{dir}/b.png"], f),
                (f"bench --scenes {name}", "bench",
                 ["--policies", "darss", "--scenes", "{dir}/s.jsonl", "--out", "{dir}/o"], f)]
    configs = {
        "not-utf8": {"c.toml": b"[episode]\nvisibility_threshold = 0.8 \xff\n"},
        "pose-step": _config("[occupancy]\npose_step_x = 1e-7\n"),
        "bins": _config("[actions]\nbins = 100000000\n"),
        "min-gap-nan": _config("[objects]\nmin_gap = nan\n"),
        "density": _config("[objects]\ndensity = -400.0\n"),
        "settle": _config("[sim]\nsettle_time = -1.0\n"),
        "approach": _config("[motion]\napproach_distance = -0.1\n"),
        "timestep": _config("[sim]\ntimestep = 10.0\n"),
        "station": _config("[sim]\nbase_stations = [5.0]\n"),
        "torso": _config("[sim]\nbase_torsos = [-0.1]\n"),
        "hue": _config("[objects]\nforbidden_hue = [70.0, 500.0]\n"),
        "gamma": _config("[policy]\nmcts_gamma = 5.0\n"),
        "pixels": _config("[camera]\nwidth = 100000\nheight = 100000\n"),
        "focal": _config("[camera]\nfx = 1e-9\n"),
        "target": _config("[target]\nwidth = 0.0001\n"),
    }
    for name, f in configs.items():
        out.append((f"config {name}", "run", ["--robot", "foss", "--config", "{dir}/c.toml"], f))
    for spec in ("mctsss:k=-1", "mctsss:m=-1", "mctsss:m=1000000000", "mctsss:gamma=5",
                 "mctsss:k=0", "mctsss:k=abc", "nosuchpolicy"):
        out.append((f"--policy {spec}", "run", ["--robot", "foss", "--policy", spec], {}))
    trees = {
        "nested": _tree("<Inverter>" * 5000 + "<AlwaysSuccess/>" + "</Inverter>" * 5000),
        "policy": _tree('<SelectAction policy="nosuchpolicy" belief="{b}" ranked="{r}"/>'),
        "policy-param": _tree('<SelectAction policy="mctsss:k=abc" belief="{b}" ranked="{r}"/>'),
        "threshold": _tree('<TargetVisible belief="{b}" threshold="7"/>'),
        "huge": _tree('<Sequence>' + '<CountStep steps="{steps}"/>' * 350_000 + "</Sequence>"),
    }
    for name, xml in trees.items():
        out.append((f"trees check {name}", "trees", ["check", "{dir}/t.xml"],
                    {"t.xml": xml.encode()}))
    out += [
        ("scene render --out x.txt", "scene", ["render", "{dir}/s.jsonl", "--out", "{dir}/x.txt"],
         {"s.jsonl": good}),
        ("bench --trials 0", "bench", ["--policies", "darss", "--objects", "6", "--trials", "0",
                                       "--out", "{dir}/o"], {}),
        ("bench --objects 6 with 4-object scenes", "bench",
         ["--policies", "darss", "--objects", "6", "--scenes", "{dir}/s.jsonl", "--out",
          "{dir}/o"], {"s.jsonl": dumps(generate_scenes(4, 1, 3, DEFAULT,
                                                        visibility_for(DEFAULT))[0]).encode()}),
        ("run --tree missing", "run", ["--robot", "foss", "--tree", "{dir}/none.xml"], {}),
        ("run --max-steps 100000000", "run", ["--robot", "foss", "--max-steps", "100000000"],
         {}),
        ("scene generate --count 100000000", "scene",
         ["generate", "--objects", "6", "--count", "100000000", "--out", "{dir}/x.jsonl"], {}),
        ("bench --objects 100000", "bench",
         ["--policies", "darss", "--objects", "100000", "--out", "{dir}/o"], {}),
    ]
    return out
