"""``python -m staxbt.scene``: generate, check and look at scene files.

    python -m staxbt.scene generate --objects 10 --count 100 --seed 0 --out scenes.jsonl
    python -m staxbt.scene check scenes.jsonl
    python -m staxbt.scene render scenes.jsonl --index 3 --out scene3.png
    python -m staxbt.scene belief scenes.jsonl --index 3 --out belief3.png
    python -m staxbt.scene belief --rgb rgb.png --depth depth.png --intrinsics camera.yaml \
        --camera-pose pose.json --out belief.png

The second form of ``belief`` perceives one frame saved from your own RGB-D camera (see
staxbt/render/frame_files.py for the files).

Exit status: 0 on success, 2 on bad input (the message names the file and the problem).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from staxbt.cli import (
    CliError,
    add_config_argument,
    check_objects,
    load_config,
    register_bad_input,
    run_cli,
)
from staxbt.config import LIMITS, Config
from staxbt.perception.depth import restore
from staxbt.render.camera import Camera
from staxbt.render.frame_files import FrameError, load_frame
from staxbt.render.images import (
    depth_to_rgb,
    figure_rgb,
    label_objects,
    save_png,
    segmentation_to_rgb,
    titled_panels,
)
from staxbt.render.observation import Observation, observe_state
from staxbt.render.renderer import target_visibility, visibility_for
from staxbt.render.sensor import Sensor, depth_metres
from staxbt.world.generate import floor_cover, generate_scenes
from staxbt.world.objects import FLOOR
from staxbt.world.scene import Scene, load_scene, load_scenes, save_scenes

if TYPE_CHECKING:
    from staxbt.perception.belief import Belief
    from staxbt.policies.base import PolicyBase
    from staxbt.world.action import Action

register_bad_input(FrameError)

_FRAME_OPTIONS = ("rgb", "depth", "intrinsics", "camera_pose")
NOISY_SENSORS = ("carmine", "l515")


def _generate(args: argparse.Namespace, config: Config) -> int:
    check_objects(args.objects)
    if not 1 <= args.count <= LIMITS.scenes:
        raise CliError(f"--count must lie in 1..{LIMITS.scenes}, got {args.count}")
    scenes = generate_scenes(args.objects, args.count, args.seed, config,
                             visibility_for(config))
    save_scenes(args.out, scenes)
    cover = [floor_cover(s.state) for s in scenes]
    print(f"wrote {len(scenes)} scene(s) with {args.objects} objects to {args.out}; the "
          f"occluders cover {100 * sum(cover) / len(cover):.1f} % of the floor on average "
          f"({100 * min(cover):.1f} to {100 * max(cover):.1f} %)")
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
    figure = scene_figure(scene, config, f"{args.file.name}, "
                          f"{_describe(args.index, scene, config)}", args.scale)
    save_png(figure_rgb(figure), args.out)
    print(_describe(args.index, scene, config))
    print(f"wrote {' | '.join(ax.get_title() for ax in figure.axes)} to {args.out}")
    return 0


def scene_figure(scene: Scene, config: Config, title: str, scale: int = 2):
    """The scene as the camera sees it: RGB (through the configured sensor, and what perception
    restores of it) and segmentation, titled, each object's id at the object (a matplotlib
    ``Figure``; its axes are the panels, left to right)."""
    exact = observe_state(scene.state, Camera.from_config(config.camera))
    if config.sensor.model == "ideal":
        panels = [exact.rgb, depth_to_rgb(exact.depth)]
        titles = ["RGB", "depth (near = bright)"]
    else:
        panels = _sensor_panels(exact, scene, config)
        titles = [f"the {config.sensor.model} camera's RGB", "its depth (no return in red)",
                  "the depth restored"]
    titles.append("segmentation, object ids")
    figure = titled_panels([*panels, segmentation_to_rgb(exact.segmentation)], titles,
                           f"{title}, seed {scene.seed}", scale)
    names = {**exact.labels, exact.target_label: "target"}
    for ax in (figure.axes[0], figure.axes[-1]):
        label_objects(ax, exact.segmentation, names, fontsize=6 if scale < 2 else 8)
    return figure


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
    from staxbt.perception.belief import perceive

    frame = _frame_form(args)
    _picture_out(args)
    policy = _ranking_policy(args, config)  # its error before any work
    if frame:
        return _belief_of_frame(args, config)
    index = args.index or 0
    scene = load_scene(args.file, index, config.shelf)
    belief = perceive(observe_state(scene.state, Camera.from_config(config.camera)), config)
    ranked = policy.rank(belief)
    title = f"{args.file.name}, scene {index}: {scene.n_objects} objects, seed {scene.seed}"
    save_png(_overlay(args, belief, ranked, policy.name, title), args.out)
    print(_describe(index, scene, config))
    print(f"{len(ranked)} action(s) ranked by {policy.name}; the top {min(args.top, len(ranked))} "
          f"labelled")
    print(f"wrote the belief overlay to {args.out}")
    return 0


def _ranking_policy(args: argparse.Namespace, config: Config) -> PolicyBase:
    """The policy whose ranking the belief picture labels (refused before any work)."""
    from staxbt.policies.base import PolicyError, make_policy

    if not 0 <= args.top <= 20:
        raise CliError(f"--top must lie in 0..20, got {args.top}")
    try:
        return make_policy(args.policy, config, Camera.from_config(config.camera))
    except PolicyError as exc:
        raise CliError(f"--policy: {exc}") from None


def _overlay(args: argparse.Namespace, belief: Belief, ranked: list[Action], ranked_by: str,
             title: str) -> np.ndarray:
    from staxbt.actions.overlay import belief_overlay

    return belief_overlay(belief, ranked, scale=args.scale, top=args.top, ranked_by=ranked_by,
                          title=title)


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def _frame_form(args: argparse.Namespace) -> bool:
    """Whether ``belief`` was given the image files (True) or a scene file (False); exactly
    one of the two forms, else a CliError saying what is missing or extra."""
    given = [n for n in _FRAME_OPTIONS if getattr(args, n) is not None]
    forms = ("give a scene file (belief scenes.jsonl --index 3 --out x.png) or a saved frame "
             "(belief --rgb RGB.png --depth DEPTH.png --intrinsics FILE --camera-pose FILE "
             "--out x.png)")
    if args.file is not None:
        extra = [_option(n) for n in given]
        extra += [o for o, v in (("--depth-scale", args.depth_scale), ("--sensor", args.sensor))
                  if v is not None]
        if extra:
            raise CliError(f"belief: a scene file ({args.file}) and {', '.join(extra)} were "
                           f"given; {forms}, not both")
        return False
    if not given:
        raise CliError(f"belief: nothing to perceive; {forms}")
    missing = [_option(n) for n in _FRAME_OPTIONS if n not in given]
    if missing:
        raise CliError(f"belief: missing {', '.join(missing)} (a saved frame needs --rgb, "
                       "--depth, --intrinsics and --camera-pose)")
    if args.index is not None:
        raise CliError("belief: --index picks a scene of a scene file; a saved frame has none")
    return True


def _belief_of_frame(args: argparse.Namespace, config: Config) -> int:
    """Perceive one frame saved from a real camera and draw its belief overlay."""
    from staxbt.perception.belief import perceive
    from staxbt.perception.depth import NoUsableDepthError

    sensor = args.sensor or (config.sensor.model if config.sensor.model in NOISY_SENSORS
                             else "carmine")
    if sensor not in NOISY_SENSORS:
        raise CliError(f"--sensor must be one of {', '.join(NOISY_SENSORS)} (the noise model "
                       f"perception assumes of a real camera's depth), got {sensor!r}")
    scale = 0.001 if args.depth_scale is None else args.depth_scale
    frame = load_frame(args.rgb, args.depth, args.intrinsics, args.camera_pose, scale,
                       config.shelf)
    valid = float(np.isfinite(frame.depth).mean())
    need = config.perception.min_valid_depth
    if valid < need:  # perception would say so of the level view; say it of the file
        raise CliError(f"depth {args.depth}: no usable depth: {valid:.0%} of the pixels "
                       f"returned depth (at least {need:.0%} needed)")
    config = config.with_overrides(perception={"segmentation": "rgbd"},
                                   sensor={"model": sensor})
    try:
        belief = perceive(frame, config)
    except NoUsableDepthError as exc:
        raise CliError(f"depth {args.depth}: {exc}") from None
    policy = _ranking_policy(args, config)  # on the frame's perception, as it would run
    actions = policy.rank(belief)
    picture = _overlay(args, belief, actions, policy.name, f"frame {args.rgb.name} + "
                       f"{args.depth.name}, noise model {sensor}")
    cam = frame.camera
    print(f"frame {cam.width}x{cam.height} from {args.rgb} and {args.depth}: {valid:.0%} of the "
          f"pixels returned depth; camera at ({', '.join(f'{v:.3f}' for v in cam.position)}) "
          f"m, {'level' if cam.level else 'drawn into the level view'}; noise model {sensor}")
    seen = "seen" if belief.target_seen else "not seen"
    print(f"{len(belief.objects)} object(s) seen, target {seen}, target visibility estimate "
          f"{belief.visibility:.3f}; {len(actions)} action(s) ranked by {policy.name}")
    save_png(picture, args.out)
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
    render = sub.add_parser("render", help="write a PNG of RGB, depth and segmentation")
    render.add_argument("file", type=Path)
    render.add_argument("--index", type=int, default=0, help="scene index in the file")
    belief = sub.add_parser("belief", help="write a PNG of occupancy and generated actions, of "
                            "a scene or of a frame saved from your own RGB-D camera")
    belief.add_argument("file", type=Path, nargs="?", help="scene file (or give the frame's "
                        "files below)")
    belief.add_argument("--index", type=int, default=None, help="scene index in the file "
                        "(default 0)")
    belief.add_argument("--rgb", type=Path, help="8-bit colour image (PNG or JPEG)")
    belief.add_argument("--depth", type=Path, help="depth registered to the RGB image: 16-bit "
                        "PNG (units x --depth-scale) or 32-bit float metres (TIFF or .npy)")
    belief.add_argument("--intrinsics", type=Path, help="JSON/TOML/YAML: width, height, fx, "
                        "fy, cx, cy (or ROS CameraInfo K, or camera_calibration YAML)")
    belief.add_argument("--camera-pose", type=Path, help="JSON/TOML/YAML: position [x, y, z] "
                        "and quaternion [x, y, z, w], rotation (3x3) or tilt (degrees) of the "
                        "optical frame in the shelf frame")
    belief.add_argument("--depth-scale", type=float, default=None, help="metres per unit of a "
                        "16-bit depth image (default 0.001: millimetres)")
    belief.add_argument("--sensor", default=None, help="depth noise model: carmine or l515 "
                        "(default: the config's, else carmine)")
    belief.add_argument("--policy", default="darss", help="the policy whose ranking is drawn "
                        "(default darss)")
    belief.add_argument("--top", type=int, default=5, help="how many of the ranked actions to "
                        "draw, numbered (default 5)")
    for cmd, func in ((render, _render), (belief, _belief)):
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
