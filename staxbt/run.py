"""``python -m staxbt.run``: one mechanical-search trial, run by a behaviour tree.

    python -m staxbt.run                                  # sim: a generated 10-object shelf
    python -m staxbt.run --robot foss --objects 16 --seed 3 --policy mctsss:k=2,m=500
    python -m staxbt.run --robot foss --reach             # foss refusing what the arm can't do
    python -m staxbt.run --scene scenes.jsonl --index 4 --record trial.mcap
    python -m staxbt.run --tree trees/stax_ray_mctsss.xml
    python -m staxbt.run --robot fetch --bridge ws://fetch1:9090 --can socketcan:can0

Prints one line per executed step (action, outcome, visibility, time) and a verdict. Exit
status: 0 when the target was revealed, 1 when the trial failed, 2 on bad input.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from staxbt.bt.loader import TreeLoadError
from staxbt.bt.trial import (
    DEFAULT_TREE,
    StepReport,
    TrialResult,
    load_trial_tree,
    run_tree_trial,
)
from staxbt.cli import (
    CliError,
    add_config_argument,
    check_objects,
    load_config,
    register_bad_input,
    run_cli,
)
from staxbt.config import LIMITS, RENDERERS, Config
from staxbt.perception.laxray import LearnedModelError
from staxbt.policies.base import PolicyError, parse_spec
from staxbt.render.renderer import visibility_for
from staxbt.robots import ROBOTS, RobotUnavailableError, make_robot
from staxbt.world.generate import generate_scene, scene_seed
from staxbt.world.scene import Scene, load_scene

register_bad_input(TreeLoadError, PolicyError, RobotUnavailableError, LearnedModelError)
DEFAULT_ROBOT = "sim"
EXIT_FAILED = 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m staxbt.run", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_config_argument(parser)
    parser.add_argument("--robot", choices=ROBOTS, default=DEFAULT_ROBOT,
                        help=f"which robot (default {DEFAULT_ROBOT})")
    parser.add_argument("--renderer", choices=RENDERERS,
                        help="sim: what draws the camera frames (default [sim] renderer: the "
                        "project's ray caster; 'sapien' needs a Vulkan device)")
    parser.add_argument("--bridge", help="fetch: rosbridge's websocket, ws://HOST:PORT "
                        "(default [fetch] bridge)")
    parser.add_argument("--can", help="fetch: the valve's CAN bus, INTERFACE:CHANNEL "
                        "(default [fetch] can: socketcan:can0)")
    parser.add_argument("--calibration", type=Path, help="fetch: the shelf's pose, from "
                        "python -m staxbt.fetch calibrate (default [fetch] calibration)")
    parser.add_argument("--reach", action="store_true",
                        help="foss: refuse the actions the Fetch arm cannot reach, as sim does")
    parser.add_argument("--tree", type=Path, default=DEFAULT_TREE,
                        help="behaviour tree XML (BehaviorTree.CPP v4)")
    parser.add_argument("--policy", help="override every SelectAction's policy, e.g. darss")
    parser.add_argument("--objects", type=int, default=10, help="objects of a generated shelf")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated shelf")
    parser.add_argument("--scene", type=Path, help="read the shelf from a scene file instead")
    parser.add_argument("--index", type=int, default=0, help="scene index in --scene")
    parser.add_argument("--max-steps", type=int, help="the horizon (default 2N; 20 on fetch)")
    parser.add_argument("--record", type=Path, help="write the trial to this MCAP file")
    parser.add_argument("--quiet", action="store_true", help="print only the verdict")
    return parser


def _scene(args: argparse.Namespace, config: Config) -> Scene:
    if args.scene is not None:
        return load_scene(args.scene, args.index, config.shelf)
    n = check_objects(args.objects)
    return generate_scene(n, scene_seed(n, args.seed, 0), config, visibility_for(config))


def _robot_options(args: argparse.Namespace, config: Config) -> Config:
    """The config with the robot options of the command line (recorded with the trial)."""
    if args.renderer is not None:
        if args.robot != "sim":
            raise CliError(f"--renderer is an option of --robot sim, not {args.robot}")
        config = config.with_overrides(sim={"renderer": args.renderer})
    fetch = {key: str(value) for key, value in (("bridge", args.bridge), ("can", args.can),
                                                 ("calibration", args.calibration))
             if value is not None}
    if fetch and args.robot != "fetch":
        raise CliError(f"--{next(iter(fetch))} is an option of --robot fetch, not {args.robot}")
    if args.robot == "fetch":
        config = _fetch_config(config.with_overrides(fetch=fetch))
    if args.reach:
        if args.robot != "foss":
            raise CliError(f"--reach is an option of --robot foss (sim always has an arm), "
                           f"not {args.robot}")
        config = config.with_overrides(motion={"foss_reach": True})
    return config


def _fetch_config(config: Config) -> Config:
    """A real camera gives no segmentation: the Fetch segments RGB-D, and perception's
    tolerances are those of its head camera (a Carmine) unless [sensor] names another."""
    overrides: dict[str, dict] = {}
    if config.perception.segmentation != "rgbd":
        overrides["perception"] = {"segmentation": "rgbd"}
    if config.sensor.model == "ideal":
        overrides["sensor"] = {"model": "carmine"}
    return config.with_overrides(**overrides) if overrides else config


def _print_step(report: StepReport) -> None:
    print(f"step {report.step:2d}: {report.action:58s} -> {report.outcome:10s} "
          f"visibility {report.visibility:.2f}  ({1000 * report.decision_s:.0f} ms decision, "
          f"{report.wall_s:.2f} s)", flush=True)


def _main(args: argparse.Namespace) -> int:
    config = _robot_options(args, load_config(args.config))
    if args.policy:
        parse_spec(args.policy)  # a bad name fails here, before anything runs
    if args.max_steps is not None and not 1 <= args.max_steps <= LIMITS.horizon:
        raise CliError(f"--max-steps must lie in 1..{LIMITS.horizon}, got {args.max_steps}")
    scene = _scene(args, config)
    load_trial_tree(args.tree, None)  # a bad tree is refused before anything is printed or run
    robot = make_robot(args.robot, config, scene)
    try:
        horizon = args.max_steps or (config.episode.hardware_horizon if args.robot == "fetch"
                                     else config.horizon(scene.n_objects))
        if not args.quiet:
            facing = (f"the shelf calibrated in {config.fetch.calibration}, over "
                      f"{config.fetch.bridge} and {config.fetch.can}" if args.robot == "fetch"
                      else f"{scene.n_objects} objects (scene seed {scene.seed})")
            print(f"{args.robot}: {facing}, tree {args.tree}, horizon {horizon}", flush=True)
        result = run_tree_trial(robot, config, scene, args.tree, horizon=horizon,
                                seed=scene.seed or 0, policy=args.policy, record=args.record,
                                on_step=None if args.quiet else _print_step,
                                meta={"scene_index": args.index, "objects": args.objects,
                                      "scene_file": str(args.scene) if args.scene else None})
    finally:
        close = getattr(robot, "close", None)
        if close is not None:
            close()
    verdict = "SUCCESS: the target is revealed" if result.success else \
        f"FAILURE: {result.failure}"
    print(f"{verdict} after {result.steps} step(s), {result.ticks} ticks, {result.wall_s:.1f} s"
          + (f"; recorded to {args.record}" if args.record else ""))
    print(_ending(result, config))
    return 0 if result.success else EXIT_FAILED


def _ending(result: TrialResult, config: Config) -> str:
    """The visibility the verdict rests on, the simulator's where it knows better, and what
    the tree itself said."""
    v = config.episode.visibility_threshold
    seen = "never perceived" if result.visibility is None else f"{result.visibility:.2f}"
    parts = [f"visibility {seen} (V = {v:g})"]
    if result.true_visibility is not None and config.sensor.model != "ideal":
        # The verdict is the robot's, from its camera's frames; the simulator knows better.
        parts.append(f"the simulator's exact visibility {result.true_visibility:.2f}")
    parts.append(f"the tree's root: {result.tree_status}")
    return "  " + "; ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with _terminate_as_interrupt():
        return run_cli(lambda: _main(args))


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM ends the trial as Ctrl-C does: the recording is closed, nothing is lost."""
    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread (a test runner's worker): leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
