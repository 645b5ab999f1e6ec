"""``python -m staxbt.debug FILE.mcap``: look into a recorded trial, tick by tick.

    python -m staxbt.debug trial.mcap                 # what happened: steps, verdict, reason
    python -m staxbt.debug trial.mcap --tick 12       # the tree at tick 12, with statuses
    python -m staxbt.debug trial.mcap --step          # walk the ticks: n, p, <number>, q
    python -m staxbt.debug trial.mcap --export out/   # a PNG per step and an HTML page
    python -m staxbt.debug trial.mcap --replay        # run it again; are the ticks the same?
    python -m staxbt.debug trial.mcap --recover fixed.mcap  # a complete, indexed copy

Statuses: ✔ success, ✘ failure, ⟳ running, ∅ halted (reset), · not ticked.
"""

from __future__ import annotations

import argparse
import html
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from staxbt.actions.overlay import belief_overlay
from staxbt.bt.recorder import (
    Recording,
    RecordingError,
    action_from_json,
    decode_image,
    read_recording,
    write_recording,
)
from staxbt.bt.trial import run_tree_trial
from staxbt.cli import CliError, register_bad_input, run_cli
from staxbt.config import Config
from staxbt.perception.belief import perceive
from staxbt.render.camera import Camera
from staxbt.render.images import save_png
from staxbt.render.observation import Observation
from staxbt.robots import make_robot
from staxbt.world.scene import parse_scene

register_bad_input(RecordingError)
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


def tick_view(rec: Recording, k: int) -> str:
    ticks = {t["tick"]: t for t in rec.ticks}
    if k not in ticks:
        raise CliError(f"no tick {k}: the recording holds ticks 1..{max(ticks, default=0)}")
    tick = ticks[k]
    status = {n["id"]: n for n in tick["nodes"]}
    lines = [f"tick {k} (root {tick['root']}, t = {tick['t']:.3f} s)"]
    for node in rec.start["tree"]:
        seen = status.get(node["id"])
        mark = SYMBOLS.get(seen["status"], "?") if seen else "·"
        feedback = f"  — {seen['feedback']}" if seen and seen["feedback"] else ""
        line = f" (line {node['line']})" if node["line"] else ""
        lines.append(f"{'  ' * node['depth']}{mark} {node['name']} [{node['type']}]{line}"
                     f"{feedback}")
    lines.append("blackboard changes:" if tick["blackboard"] else "blackboard: no change")
    lines += [f"  {key} = {value}" for key, value in tick["blackboard"].items()]
    return "\n".join(lines)


def interactive(rec: Recording, stdin=sys.stdin) -> int:
    ticks = [t["tick"] for t in rec.ticks]
    if not ticks:
        raise CliError("the recording holds no tick")
    i = 0
    print(tick_view(rec, ticks[i]))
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
        print(tick_view(rec, ticks[i]))
    return 0


def _config(rec: Recording) -> Config:
    return Config.from_dict(rec.start["config"], source="recording")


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
    config = _config(rec)
    obs = observations(rec)
    steps = rec.topic("/step")
    belief, pages = None, []
    for k, step in enumerate(steps):
        if k >= len(obs):
            break
        belief = perceive(obs[k], config, belief)
        chosen = action_from_json(step.get("action_detail"))
        name = f"step_{step['step']:02d}.png"
        save_png(belief_overlay(belief, [], chosen=chosen if chosen and belief.has(
            chosen.object_id) else None), out / name)
        pages.append((name, step))
    if len(obs) > len(steps):  # the final look
        belief = perceive(obs[len(steps)], config, belief)
        save_png(belief_overlay(belief), out / "final.png")
        pages.append(("final.png", None))
    (out / "index.html").write_text(_html(rec, pages))
    print(f"wrote {len(pages)} picture(s) and index.html to {out}")
    return 0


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
    config = _config(rec)
    scene = parse_scene(start["scene"], "recording", config.shelf)
    robot = make_robot(start["robot"], config, scene)
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "tree.xml"
        tree.write_text(start["tree_xml"])
        again_path = Path(tmp) / "again.mcap"
        run_tree_trial(robot, config, scene, tree, horizon=start["horizon"],
                       seed=start["seed"], policy=start.get("policy"), record=again_path)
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    def body() -> int:
        rec = read_recording(args.file)
        if args.tick is not None:
            print(tick_view(rec, args.tick))
            return 0
        if args.step:
            return interactive(rec)
        if args.export:
            return export(rec, args.export)
        if args.replay:
            return replay(rec)
        if args.recover:
            return recover(rec, args.file, args.recover)
        print(summary(rec))
        return 0

    return run_cli(body)


if __name__ == "__main__":
    sys.exit(main())
