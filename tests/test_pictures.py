"""What a person reads and looks at: the debug views, the belief and step pictures, the scene
render, the result plots (behaviour, not pixels)."""

from __future__ import annotations

import pytest

from staxbt.bt.recorder import read_recording
from staxbt.bt.trial import run_tree_trial
from staxbt.config import DEFAULT
from staxbt.debug import main as debug_main
from staxbt.debug import own_feedback
from staxbt.robots.foss import FossRobot

from helpers import generated


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    scene = generated(8, 1, 5)[0]
    path = tmp_path_factory.mktemp("rec") / "t.mcap"
    run_tree_trial(FossRobot(DEFAULT, scene), DEFAULT, scene, horizon=16, seed=scene.seed,
                   record=path)
    return path


def _busiest_tick(path) -> int:
    """The tick with the most nodes ticked (a whole step: rank, act, look)."""
    return max(read_recording(path).ticks, key=lambda t: len(t["nodes"]))["tick"]


def test_tick_shows_each_feedback_once(recording, capsys, monkeypatch):
    monkeypatch.delenv("COLUMNS", raising=False)  # into a pipe: nothing cut
    tick = _busiest_tick(recording)
    assert debug_main([str(recording), "--tick", str(tick)]) == 0
    lines = capsys.readouterr().out.splitlines()
    rec = read_recording(recording)
    leaves = [n["feedback"] for n in next(t for t in rec.ticks if t["tick"] == tick)["nodes"]
              if n["type"] in ("SelectAction", "PlanMotion", "CountStep")]
    assert leaves
    for feedback in leaves:  # a leaf's reason, quoted by every ancestor before, now once
        assert sum(f": {feedback}" in line or line.endswith(f"— {feedback}")
                   for line in lines) == 1, feedback
    assert max(map(len, lines)) < 200
    root = lines[1]
    assert root.endswith("— 'search' is running"), root


def test_tick_lines_are_cut_at_the_width(recording, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "60")
    assert debug_main([str(recording), "--tick", str(_busiest_tick(recording))]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(map(len, lines)) == 60 and any(line.endswith("…") for line in lines)
    assert debug_main([str(recording), "--tick", "1", "--width", "0"]) == 0
    assert not any(line.endswith("…") for line in capsys.readouterr().out.splitlines())
    assert debug_main([str(recording), "--tick", "1", "--width", "-3"]) == 2
    assert "--width must be 0" in capsys.readouterr().err


def test_own_feedback_drops_what_a_child_said():
    child = "visibility 0.31 < 0.80"
    assert own_feedback(f"'seen' returned FAILURE: {child}; inverted to SUCCESS", [child]) == \
        "'seen' returned FAILURE; inverted to SUCCESS"
    assert own_feedback("all 2 children succeeded", ["done", ""]) == "all 2 children succeeded"


def test_replay_reports_progress_step_by_step(recording, capsys):
    assert debug_main([str(recording), "--replay"]) == 0
    out = capsys.readouterr().out.splitlines()
    steps = read_recording(recording).topic("/step")
    assert out[0].startswith("replay: running the trial again on foss")
    progress = [line for line in out if line.startswith("  step ")]
    assert len(progress) == len(steps)
    assert all(line.endswith("(as recorded)") for line in progress)
    assert progress[0].startswith(f"  step 1 of {len(steps)}: {steps[0]['action']}")
    assert out[-1].startswith("replay: the same")
