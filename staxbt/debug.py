"""``python -m staxbt.debug FILE.mcap``: look into a recorded trial, tick by tick.

    python -m staxbt.debug trial.mcap                 # what happened: steps, verdict, reason
    python -m staxbt.debug trial.mcap --tick 12       # the tree at tick 12, with statuses
    python -m staxbt.debug trial.mcap --step          # walk the ticks: n, p, <number>, q
    python -m staxbt.debug trial.mcap --export out/   # a PNG per step and an HTML page
    python -m staxbt.debug trial.mcap --replay        # run it again; are the ticks the same?
    python -m staxbt.debug trial.mcap --recover fixed.mcap  # a complete, indexed copy
    python -m staxbt.debug trial.mcap --btlog trial.btlog   # for Groot2's log replay

Statuses: ✔ success, ✘ failure, ⟳ running, ∅ halted (reset), · not ticked.
"""

from __future__ import annotations

import argparse
import html
import os
import shutil
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from staxbt.actions.overlay import belief_overlay
from staxbt.bt.btlog import BtlogError, from_recording, write_btlog
from staxbt.bt.nodes import staxbt_registry
from staxbt.bt.recorder import (
    Recording,
    RecordingError,
    action_from_json,
    decode_image,
    read_recording,
    write_recording,
)
from staxbt.bt.trial import StepReport, run_tree_trial
from staxbt.cli import CliError, register_bad_input, run_cli
from staxbt.config import Config
from staxbt.perception.belief import perceive
from staxbt.render.camera import Camera
from staxbt.render.images import save_png
from staxbt.render.observation import Observation
from staxbt.robots import make_robot
from staxbt.world.scene import parse_scene

register_bad_input(RecordingError, BtlogError)
SYMBOLS = {"SUCCESS": "✔", "FAILURE": "✘", "RUNNING": "⟳", "INVALID": "∅"}


def summary(rec: Recording) -> str:
    start, end = rec.start, rec.end
    lines = [f"trial: robot {start['robot']}, policy override {start.get('policy') or 'none'}, "
             f"tree {start['tree_file']}, horizon {start['horizon']}, seed {start['seed']}"]
    for s in rec.topic("/step"):
        lines.append(f"  step {s['step']:2d}: {s['action']:58s} -> {s['outcome']:10s} "
                     f"visibility {s['visibility']:.2f}")
    troubles = [o for o in rec.topic("/robot/outcome") if o["status"] not in ("done", "stopped")]
    if troubles:
        lines.append(f"robot outcomes other than done ({len(troubles)}):")
        lines += [f"  {o['status']}: {o['reason']}" for o in troubles]
    if end is None:
        last = rec.ticks[-1]["tick"] if rec.ticks else 0
        lines.append(f"verdict: none — the recording stops after tick {last} (the trial was "
                     "cut short); every tick before that is here")
    else:
        why = f" ({end['failure']})" if end.get("failure") else ""
        lines.append(f"verdict: {end['verdict'].upper()}{why} after {end['steps']} step(s), "
                     f"{end['ticks']} ticks, {end['wall_s']:.1f} s")
    return "\n".join(lines)


def tick_view(rec: Recording, k: int, width: int = 0) -> str:
    """The tree at tick ``k``: each node's status and its own feedback; lines cut at
    ``width`` characters (0: not cut)."""
    ticks = {t["tick"]: t for t in rec.ticks}
    if k not in ticks:
        raise CliError(f"no tick {k}: the recording holds ticks 1..{max(ticks, default=0)}")
    tick = ticks[k]
    status = {n["id"]: n for n in tick["nodes"]}
    outline = rec.start["tree"]
    children = _children(outline)
    lines = [f"tick {k} (root {tick['root']}, t = {tick['t']:.3f} s)"]
    for node in outline:
        seen = status.get(node["id"])
        mark = SYMBOLS.get(seen["status"], "?") if seen else "·"
        own = own_feedback(seen["feedback"], [status[c]["feedback"] for c in
                                              children[node["id"]] if c in status]) \
            if seen and seen["feedback"] else ""
        feedback = f"  — {own}" if own else ""
        line = f" (line {node['line']})" if node["line"] else ""
        lines.append(f"{'  ' * node['depth']}{mark} {node['name']} [{node['type']}]{line}"
                     f"{feedback}")
    lines.append("blackboard changes:" if tick["blackboard"] else "blackboard: no change")
    lines += [f"  {key} = {value}" for key, value in tick["blackboard"].items()]
    return "\n".join(clip(line, width) for line in lines)


def _children(outline: list[dict]) -> dict[str, list[str]]:
    """Each node's children's ids, from the depth-first outline with depths."""
    children: dict[str, list[str]] = {node["id"]: [] for node in outline}
    parents: list[str] = []
    for node in outline:
        del parents[node["depth"]:]
        if parents:
            children[parents[-1]].append(node["id"])
        parents.append(node["id"])
    return children


def own_feedback(feedback: str, of_children: Sequence[str]) -> str:
    """A node's feedback without its children's, which it quotes ("'child' failed: <the
    child's feedback>") so that the root alone tells the whole reason; each child's line
    shows its own."""
    for quoted in of_children:
        if quoted:
            feedback = feedback.replace(f": {quoted}", "", 1)
    return feedback


def clip(line: str, width: int) -> str:
    """``line`` cut to ``width`` characters with an ellipsis (0: as it is)."""
    return line if width <= 0 or len(line) <= width else line[:width - 1] + "…"


def terminal_width() -> int:
    """The terminal's columns ($COLUMNS first); 0 (never cut) when the output goes to a pipe
    or a file, which keeps every word for grep."""
    if "COLUMNS" not in os.environ and not sys.stdout.isatty():
        return 0
    return shutil.get_terminal_size((120, 24)).columns


def interactive(rec: Recording, stdin=sys.stdin, width: int = 0) -> int:
    ticks = [t["tick"] for t in rec.ticks]
    if not ticks:
        raise CliError("the recording holds no tick")
    i = 0
    print(tick_view(rec, ticks[i], width))
    for line in stdin:
        command = line.strip()
        if command in ("q", "quit"):
            break
        if command in ("n", ""):
            i = min(i + 1, len(ticks) - 1)
        elif command == "p":
            i = max(i - 1, 0)
        elif command.isdigit() and int(command) in ticks:
            i = ticks.index(int(command))
        else:
            print("commands: n (next tick), p (previous), <tick number>, q (quit)")
            continue
        print(tick_view(rec, ticks[i], width))
    return 0


def _config(rec: Recording) -> Config:
    return Config.from_dict(rec.start["config"], source="recording")


def _perception_config(rec: Recording) -> Config:
    """The trial's config for perceiving its recorded frames again. Those frames are the ones
    perception used: with RGB-D segmentation their segmentation is already its own, its
    labels the tracked ids, so it is taken as the simulator's would be, not segmented again
    (segmenting a frame already drawn into the level view does not give the trial's objects)."""
    config = _config(rec)
    if config.perception.segmentation == "rgbd":
        config = replace(config, perception=replace(config.perception,
                                                    segmentation="simulator"))
    return config


def observations(rec: Recording) -> list[Observation]:
    """The recorded observations, rebuilt."""
    out = []
    info = rec.topic("/camera/info")
    for k, meta in enumerate(info):
        camera = Camera(meta["width"], meta["height"], meta["fx"], meta["fy"], meta["cx"],
                        meta["cy"], tuple(meta["position"]))
        out.append(Observation(decode_image(rec.topic("/camera/rgb")[k]),
                               decode_image(rec.topic("/camera/depth")[k]).astype("float32"),
                               decode_image(rec.topic("/camera/segmentation")[k]).astype(int),
                               camera, {int(a): b for a, b in meta["labels"].items()},
                               meta["target_label"], meta["target_pixels_alone"]))
    return out


def export(rec: Recording, out: Path) -> int:
    """A PNG per step (the belief the step was chosen from, with its action) and index.html."""
    out.mkdir(parents=True, exist_ok=True)
    config = _perception_config(rec)
    obs = observations(rec)
    steps = rec.topic("/step")
    belief, pages = None, []
    for k, step in enumerate(steps):
        if k >= len(obs):
            break
        belief = perceive(obs[k], config, belief)
        ranked, count = _ranking_before(rec, step)
        name = f"step_{step['step']:02d}.png"
        save_png(belief_overlay(belief, ranked, action_from_json(step.get("action_detail")),
                                count=count, ranked_by=rec.start.get("policy") or "",
                                title=step_title(step, len(steps), belief.visibility)),
                 out / name)
        pages.append((name, step))
    if len(obs) > len(steps):  # the final look
        belief = perceive(obs[len(steps)], config, belief)
        verdict = f"; verdict {rec.end['verdict'].upper()}" if rec.end else ""
        save_png(belief_overlay(belief, title=f"after step {len(steps)}: visibility "
                                f"{belief.visibility:.2f}{verdict}"), out / "final.png")
        pages.append(("final.png", None))
    (out / "index.html").write_text(_html(rec, pages))
    print(f"wrote {len(pages)} picture(s) and index.html to {out}")
    return 0


def _ranking_before(rec: Recording, step: dict) -> tuple[list, int]:
    """The head of the last ranking made before ``step`` (as recorded), and its length."""
    made = [m for m in rec.topic("/policy/ranked") if m["t"] <= step["t"]]
    if not made:
        return [], 0
    return [action_from_json(a) for a in made[-1]["actions"]], made[-1]["count"]


def step_title(step: dict, steps: int, before: float) -> str:
    """What a step picture says: the action, its outcome, the visibility before and after."""
    why = f" ({step['outcome_reason']})" if step.get("outcome_reason") else ""
    return (f"step {step['step']} of {steps}: {step['action']} -> {step['outcome']}{why}; "
            f"visibility {before:.2f} -> {step['visibility']:.2f}")


def _html(rec: Recording, pages: list) -> str:
    items = []
    for i, (name, step) in enumerate(pages):
        title = (f"step {step['step']}: {html.escape(step['action'])} → {step['outcome']}, "
                 f"visibility {step['visibility']:.2f}" if step else "final observation")
        items.append(f'<div class="page" id="p{i}"><h2>{title}</h2><img src="{name}"></div>')
    summary_text = html.escape(summary(rec))
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>staxbt trial</title>
<style>.page{{display:none}} .page.on{{display:block}} body{{font-family:sans-serif}}</style>
</head><body><pre>{summary_text}</pre>
<button onclick="go(-1)">&larr; previous</button> <button onclick="go(1)">next &rarr;</button>
{''.join(items)}
<script>let i=0;const p=document.querySelectorAll('.page');function show(){{p.forEach((e,k)=>
e.classList.toggle('on',k==i));}}function go(d){{i=Math.max(0,Math.min(p.length-1,i+d));
show();}}document.onkeydown=e=>{{if(e.key=='ArrowLeft')go(-1);if(e.key=='ArrowRight')go(1);}};
show();</script></body></html>
"""


def replay(rec: Recording) -> int:
    """Run the recorded trial again and compare the ticks; 0 when they are the same.

    An incomplete recording (its trial was killed) is compared as far as it goes.
    """
    start = rec.start
    if not rec.complete:
        print(f"replay: the recording is incomplete (the trial did not end: it holds "
              f"{len(rec.ticks)} ticks); comparing those")
    recorded = rec.topic("/step")
    # Starting a physics robot alone can take seconds: say what is coming first.
    print(f"replay: running the trial again on {start['robot']} ({len(recorded)} step(s), "
          f"{len(rec.ticks)} ticks recorded) ...", flush=True)
    config = _config(rec)
    scene = parse_scene(start["scene"], "recording", config.shelf)
    robot = make_robot(start["robot"], config, scene)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree.xml"
        tree.write_text(start["tree_xml"])
        again_path = Path(tmp) / "again.mcap"
        run_tree_trial(robot, config, scene, tree, horizon=start["horizon"],
                       seed=start["seed"], policy=start.get("policy"), record=again_path,
                       on_step=lambda report: print(_progress(report, recorded), flush=True))
        again = read_recording(again_path)
    first = _first_difference(rec, again, whole=rec.complete)
    if first is None:
        if rec.complete:
            print(f"replay: the same {len(rec.ticks)} ticks came out (deterministic)")
        else:
            print(f"replay: the {len(rec.ticks)} recorded ticks came out the same; the replay "
                  f"went on to {len(again.ticks)}")
        return 0
    print(f"replay: tick {first} differs:\n  recorded: {_statuses(rec, first)}\n"
          f"  replayed: {_statuses(again, first)}")
    return 1


def _progress(report: StepReport, recorded: list[dict]) -> str:
    """One replayed step, and whether it is the recorded one."""
    k = report.step
    same = k <= len(recorded) and recorded[k - 1]["action"] == report.action
    note = "as recorded" if same else ("recorded: " + recorded[k - 1]["action"]
                                       if k <= len(recorded) else "past the recording")
    return (f"  step {k} of {len(recorded)}: {report.action} -> {report.outcome}, visibility "
            f"{report.visibility:.2f} ({note})")


def _tick_key(tick: dict) -> list:
    return [(n["name"], n["type"], n["line"], n["status"]) for n in tick["nodes"]]


def _statuses(rec: Recording, k: int) -> str:
    tick = next((t for t in rec.ticks if t["tick"] == k), None)
    if tick is None:
        return "(no such tick)"
    return ", ".join(f"{n['name']}={n['status']}" for n in tick["nodes"])


def _first_difference(a: Recording, b: Recording, whole: bool = True) -> int | None:
    """The first tick where ``b`` differs from ``a``; with ``whole`` False, ``a`` is a prefix
    (a killed trial's) and ``b`` may go on past its end."""
    for ta, tb in zip(a.ticks, b.ticks, strict=False):
        if _tick_key(ta) != _tick_key(tb):
            return ta["tick"]
    if len(a.ticks) > len(b.ticks) or (whole and len(a.ticks) != len(b.ticks)):
        return min(len(a.ticks), len(b.ticks)) + 1
    return None


def recover(rec: Recording, source: Path, out: Path) -> int:
    """Write a complete, indexed copy of a recording (one a crash cut short, typically)."""
    if out.resolve() == source.resolve():
        raise CliError(f"--recover: {out} is the recording itself; write the copy elsewhere")
    copied = write_recording(rec, out)
    state = "complete" if rec.complete else "incomplete: its trial did not end"
    print(f"recovered {copied} messages ({len(rec.ticks)} ticks) of {source} ({state}) "
          f"into {out}")
    return 0


def btlog(rec: Recording, out: Path) -> int:
    """Write the trial as BT.CPP's FileLogger2 does (``.btlog``), for Groot2 to replay."""
    xml, first_usec, changes = from_recording(rec.start, rec.ticks, staxbt_registry(None))
    count = write_btlog(out, xml, first_usec, changes)
    print(f"wrote {count} transitions of {len(rec.ticks)} ticks to {out} (Groot2: Log "
          "Replay, open the file)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m staxbt.debug", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("file", type=Path, help="a recording written by --record")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--tick", type=int, help="print the tree at this tick")
    group.add_argument("--step", action="store_true", help="step through the ticks")
    group.add_argument("--export", type=Path, metavar="DIR", help="PNG per step + HTML page")
    group.add_argument("--replay", action="store_true", help="re-run and compare the ticks")
    group.add_argument("--recover", type=Path, metavar="OUT",
                       help="write a complete, indexed copy of a (crash-truncated) recording")
    group.add_argument("--btlog", type=Path, metavar="OUT.btlog",
                       help="write the trial in BT.CPP's FileLogger2 format, for Groot2")
    parser.add_argument("--width", type=int, metavar="COLUMNS",
                        help="--tick, --step: cut lines at this many characters (default: the "
                        "terminal's width, none into a pipe; 0: never)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        if args.width is not None and args.width < 0:
            raise CliError(f"--width must be 0 (never cut) or more, got {args.width}")
        width = terminal_width() if args.width is None else args.width
        rec = read_recording(args.file)
        if args.tick is not None:
            print(tick_view(rec, args.tick, width))
            return 0
        if args.step:
            return interactive(rec, width=width)
        if args.export:
            return export(rec, args.export)
        if args.replay:
            return replay(rec)
        if args.recover:
            return recover(rec, args.file, args.recover)
        if args.btlog:
            return btlog(rec, args.btlog)
        print(summary(rec))
        return 0

    return run_cli(body)


if __name__ == "__main__":
    sys.exit(main())
