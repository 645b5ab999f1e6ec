"""``python -m staxbt.scene``: generate, check and look at scene files.

    python -m staxbt.scene generate --objects 10 --count 100 --seed 0 --out scenes.jsonl
    python -m staxbt.scene check scenes.jsonl
    python -m staxbt.scene render scenes.jsonl --index 3 --out scene3.png
    python -m staxbt.scene belief scenes.jsonl --index 3 --out belief3.png

Exit status: 0 on success, 2 on bad input (the message names the file and the problem).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from staxbt.cli import CliError, add_config_argument, check_objects, load_config, run_cli
from staxbt.config import LIMITS, Config
from staxbt.perception.depth import restore
from staxbt.render.camera import Camera
from staxbt.render.images import depth_to_rgb, save_png, segmentation_to_rgb, side_by_side
from staxbt.render.observation import Observation, observe_state
from staxbt.render.renderer import target_visibility, visibility_for
from staxbt.render.sensor import Sensor, depth_metres
from staxbt.world.generate import generate_scenes
from staxbt.world.objects import FLOOR
from staxbt.world.scene import Scene, load_scene, load_scenes, save_scenes


def _generate(args: argparse.Namespace, config: Config) -> int:
    check_objects(args.objects)
    if not 1 <= args.count <= LIMITS.scenes:
        raise CliError(f"--count must lie in 1..{LIMITS.scenes}, got {args.count}")
    scenes = generate_scenes(args.objects, args.count, args.seed, config,
                             visibility_for(config))
    save_scenes(args.out, scenes)
    print(f"wrote {len(scenes)} scene(s) with {args.objects} objects to {args.out}")
    return 0


def _describe(index: int, scene: Scene, config: Config) -> str:
    state = scene.state
    stacked = sum(1 for o in state.objects if state.support[o.id] != FLOOR)
    v = target_visibility(state, Camera.from_config(config.camera))
    return (f"scene {index}: {scene.n_objects} objects, {stacked} stacked, "
            f"{len(state.stacks())} stack(s), target visibility {v:.3f}")


def _check(args: argparse.Namespace, config: Config) -> int:
    scenes = load_scenes(args.file, config.shelf)
    for i, scene in enumerate(scenes):
        print(_describe(i, scene, config))
    print(f"{args.file}: {len(scenes)} valid scene(s)")
    return 0


def _picture_out(args: argparse.Namespace) -> None:
    """A picture goes to a .png file, drawn at a sane scale: refused before any work."""
    if args.out.suffix.lower() != ".png":
        raise CliError(f"--out {args.out}: pictures are written as PNG; name a .png file")
    if not 1 <= args.scale <= 8:
        raise CliError(f"--scale must lie in 1..8, got {args.scale}")


def _render(args: argparse.Namespace, config: Config) -> int:
    _picture_out(args)
    scene = load_scene(args.file, args.index, config.shelf)
    exact = observe_state(scene.state, Camera.from_config(config.camera))
    if config.sensor.model == "ideal":
        panels = [exact.rgb, depth_to_rgb(exact.depth)]
        what = "RGB | depth | segmentation"
    else:
        panels = _sensor_panels(exact, scene, config)
        what = (f"the {config.sensor.model} camera's RGB | its depth (no return in red) | "
                "the depth restored | segmentation")
    picture = side_by_side([*panels, segmentation_to_rgb(exact.segmentation)])
    save_png(picture, args.out, scale=args.scale)
    print(_describe(args.index, scene, config))
    print(f"wrote {what} to {args.out}")
    return 0


def _sensor_panels(exact: Observation, scene: Scene, config: Config) -> list[np.ndarray]:
    """What the configured camera delivers of the scene, and what perception restores."""
    frame = Sensor(config.sensor, scene.seed or 0).apply(exact)
    delivered = depth_metres(frame.depth)
    restored = restore(frame, config).observation.depth
    near, far = float(exact.depth.min()), float(exact.depth.max())
    raw = depth_to_rgb(np.nan_to_num(delivered, nan=far), near, far)
    raw[~np.isfinite(delivered)] = (220, 40, 40)
    return [frame.rgb, raw, depth_to_rgb(restored, near, far)]


def _belief(args: argparse.Namespace, config: Config) -> int:
    from staxbt.actions.overlay import belief_overlay_for_scene

    _picture_out(args)
    scene = load_scene(args.file, args.index, config.shelf)
    save_png(belief_overlay_for_scene(scene, config, scale=args.scale), args.out)
    print(_describe(args.index, scene, config))
    print(f"wrote the belief overlay to {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m staxbt.scene", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_argument(parser)
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="random valid scenes with a fully hidden target")
    gen.add_argument("--objects", type=int, required=True, help="occluding objects per scene")
    gen.add_argument("--count", type=int, default=1, help="number of scenes")
    gen.add_argument("--seed", type=int, default=0, help="seed of the scene set")
    gen.add_argument("--out", type=Path, required=True, help="output .jsonl (or .json)")
    gen.set_defaults(func=_generate)
    check = sub.add_parser("check", help="validate a scene file, print target visibility")
    check.add_argument("file", type=Path)
    check.set_defaults(func=_check)
    for name, func, what in (("render", _render, "RGB, depth and segmentation"),
                             ("belief", _belief, "occupancy and generated actions")):
        cmd = sub.add_parser(name, help=f"write a PNG of {what}")
        cmd.add_argument("file", type=Path)
        cmd.add_argument("--index", type=int, default=0, help="scene index in the file")
        cmd.add_argument("--out", type=Path, required=True, help="output PNG")
        cmd.add_argument("--scale", type=int, default=2, help="pixel scale of the picture")
        cmd.set_defaults(func=func)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return run_cli(lambda: args.func(args, load_config(args.config)))


if __name__ == "__main__":
    sys.exit(main())
