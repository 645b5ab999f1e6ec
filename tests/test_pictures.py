"""What a person reads and looks at: the debug views, the belief and step pictures, the scene
render, the result plots (behaviour, not pixels)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.legend import Legend

from staxbt import debug
from staxbt.actions.overlay import belief_figure, labelled
from staxbt.bench import results_figure
from staxbt.bt.recorder import read_recording
from staxbt.bt.trial import run_tree_trial
from staxbt.config import DEFAULT, Config
from staxbt.debug import main as debug_main
from staxbt.debug import own_feedback
from staxbt.perception.belief import perceive
from staxbt.policies.base import make_policy
from staxbt.render.camera import Camera
from staxbt.render.observation import observe_state
from staxbt.robots.foss import FossRobot
from staxbt.scene import main as scene_main
from staxbt.scene import scene_figure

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


@pytest.fixture(scope="module")
def ranked_belief():
    scene = generated(8, 1, 5)[0]
    camera = Camera.from_config(DEFAULT.camera)
    belief = perceive(observe_state(scene.state, camera), DEFAULT)
    return belief, make_policy("darss", DEFAULT, camera).rank(belief)


def _legends(figure) -> dict[str, list[str]]:
    return {legend.get_title().get_text(): [t.get_text() for t in legend.get_texts()]
            for legend in figure.findobj(Legend)}


def test_the_belief_picture_numbers_exactly_the_top_actions(ranked_belief):
    belief, ranked = ranked_belief
    assert len(ranked) > 10
    figure = belief_figure(belief, ranked, top=5, ranked_by="darss")
    rgb = figure.axes[0]
    labels = [t.get_text() for t in rgb.texts]  # the arrows are text-less annotations
    assert sorted(t for t in labels if t) == ["1", "2", "3", "4", "5"]
    assert labels.count("") == 5  # five arrows, not one per generated action
    legends = _legends(figure)
    entries = legends[f"top 5 of {len(ranked)} actions, ranked by darss"]
    assert [e.split("  ")[0] for e in entries] == ["1", "2", "3", "4", "5"]
    assert ranked[0].object_id in entries[0]
    assert {"push", "destack", "P_t (this observation)", "P'_t (history)"} <= \
        set(legends["colours"])


def test_the_two_bar_charts_are_told_apart(ranked_belief):
    belief, ranked = ranked_belief
    figure = belief_figure(belief, ranked)
    bars = [ax for ax in figure.axes if ax.get_xlabel() == "image column u (px)"]
    assert len(bars) == 2
    assert bars[0].get_title().startswith("P_t") and bars[1].get_title().startswith("P'_t")
    colours = [ax.patches[0].get_facecolor() for ax in bars]
    assert colours[0] != colours[1] and all(ax.get_ylabel() for ax in bars)


def test_an_executed_action_outside_the_top_is_drawn_as_executed(ranked_belief):
    _, ranked = ranked_belief
    assert [label for label, _ in labelled(ranked, 3, executed=ranked[7])] == \
        ["1", "2", "3", "executed"]
    assert [label for label, _ in labelled(ranked, 3, executed=ranked[1])] == ["1", "2", "3"]


def test_step_pictures_say_action_outcome_and_visibility(recording, tmp_path, monkeypatch,
                                                         capsys):
    drawn = []

    def spy(belief, actions=(), executed=None, **options):
        drawn.append((list(actions), executed, options))
        return np.zeros((4, 4, 3), np.uint8)

    monkeypatch.setattr(debug, "belief_overlay", spy)
    assert debug_main([str(recording), "--export", str(tmp_path / "x")]) == 0
    steps = read_recording(recording).topic("/step")
    assert len(drawn) == len(steps) + 1  # and the final look
    for step, (ranked, executed, options) in zip(steps, drawn, strict=False):
        title = options["title"]
        assert title.startswith(f"step {step['step']} of {len(steps)}: {step['action']} -> "
                                f"{step['outcome']}")
        assert title.endswith(f"-> {step['visibility']:.2f}")
        assert executed.describe() == step["action"]
        assert ranked and options["count"] >= len(ranked)
    assert drawn[-1][2]["title"].startswith(f"after step {len(steps)}: visibility")


def test_scene_belief_labels_the_policys_top_actions(tmp_path, capsys):
    out = tmp_path / "s.jsonl"
    assert scene_main(["generate", "--objects", "8", "--seed", "1", "--out", str(out)]) == 0
    png = tmp_path / "b.png"
    assert scene_main(["belief", str(out), "--out", str(png), "--top", "3", "--scale", "1"]) == 0
    assert "ranked by darss; the top 3 labelled" in capsys.readouterr().out
    assert scene_main(["belief", str(out), "--out", str(png), "--top", "99"]) == 2
    assert scene_main(["belief", str(out), "--out", str(png), "--policy", "nope"]) == 2
    err = capsys.readouterr().err
    assert "--top must lie in 0..20" in err and "--policy" in err


def test_the_scene_render_has_titles_and_every_seen_objects_id():
    scene = generated(8, 1, 5)[0]
    figure = scene_figure(scene, DEFAULT, "s.jsonl, scene 0")
    assert [ax.get_title() for ax in figure.axes] == ["RGB", "depth (near = bright)",
                                                      "segmentation, object ids"]
    assert figure.texts[0].get_text() == f"s.jsonl, scene 0, seed {scene.seed}"
    seen = observe_state(scene.state, Camera.from_config(DEFAULT.camera))
    ids = {seen.labels[label] for label in np.unique(seen.segmentation) if label in seen.labels}
    assert len(ids) >= 6
    for ax in (figure.axes[0], figure.axes[2]):
        assert {t.get_text() for t in ax.texts} == ids  # the target is hidden: no "target"


def _cells(policies: list[str], objects: list[int]) -> dict:
    return {(p, n): {"sr": 90.0, "median": 3.5, "q1": 2.0, "q3": 5.0,
                     "decision_s": 0.02 + 0.001 * n} for p in policies for n in objects}


def _labels(figure, axis: str = "x") -> list[list[str]]:
    FigureCanvasAgg(figure).draw()
    return [[t.get_text() for t in getattr(ax, f"get_{axis}ticklabels")() if t.get_text()]
            for ax in figure.axes]


@pytest.mark.parametrize("objects", [[6], [6, 10, 16, 20], [6, 8, 10, 12, 14, 16]])
def test_result_plots_tick_the_object_counts_only(objects):
    figure = results_figure(_cells(["darss", "baseline"], objects), ["darss", "baseline"],
                            objects)
    assert _labels(figure) == [[str(n) for n in objects]] * 3
    steps = _labels(figure, "y")[1]
    assert steps and all(label.lstrip("−-").isdigit() for label in steps)


def test_the_decision_time_axis_reads_in_plain_numbers():
    figure = results_figure(_cells(["darss"], [6, 16]), ["darss"], [6, 16])
    FigureCanvasAgg(figure).draw()
    ax = figure.axes[2]
    shown = [t.get_text() for t in [*ax.get_yticklabels(), *ax.get_yticklabels(minor=True)]
             if t.get_text()]
    assert shown and all(label.replace(".", "").isdigit() for label in shown)


def test_many_policies_put_the_legend_beside_the_plots():
    policies = [f"darss#size={1 + i / 10}" for i in range(8)]
    figure = results_figure(_cells(policies, [6, 10]), policies, [6, 10])
    assert figure.legends and not figure.axes[0].get_legend()


def test_export_of_a_head_camera_rgbd_trial_draws_the_trials_objects(tmp_path, monkeypatch,
                                                                     capsys):
    # The frames recorded are the ones perception used (segmented, drawn into the level view):
    # the export takes their segmentation as it is instead of segmenting them again.
    config = Config.load(Path(__file__).parent.parent / "configs" / "fetch_head.toml")
    scene = generated(8, 1, 5)[0]
    path = tmp_path / "head.mcap"
    run_tree_trial(FossRobot(config, scene), config, scene, horizon=3, seed=scene.seed,
                   record=path)
    drawn = []
    monkeypatch.setattr(debug, "belief_overlay",
                        lambda belief, *a, **k: drawn.append(belief) or np.zeros((4, 4, 3),
                                                                                 np.uint8))
    assert debug_main([str(path), "--export", str(tmp_path / "x")]) == 0
    recorded = read_recording(path).topic("/belief")
    assert len(drawn) == len(recorded)
    for belief, message in zip(drawn, recorded, strict=True):
        assert sorted(o.id for o in belief.objects) == sorted(o["id"] for o in message["objects"])
