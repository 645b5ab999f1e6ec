"""RGB-D instance segmentation (``[perception] segmentation = "rgbd"``): accuracy and speed, at
the level pose and the Fetch's head pose, and what rectifying the head camera's frames loses.

    python benchmarks/bench_segmentation.py                       # carmine, level and head
    python benchmarks/bench_segmentation.py --pose head --sensor ideal
    python benchmarks/bench_segmentation.py --count 10            # fewer shelves, quicker

Segmentation runs in the camera's own frame, so its truth is the simulator's segmentation of
that camera's exact frame (for the head pose: ``observe_state(state, head_camera)``). Over
generated shelves of 6, 10 and 16 objects (``--count`` each, seeded):

* recall and precision at IoU 0.5 over objects (target included) of >= 50 visible pixels,
  pooled over the shelves (precision: matched segments over segments of >= 50 px);
* stacks split: pairs (upper, lower) of ``scene.state.support``, both >= 50 px visible, each
  matched by its own segment;
* segmentation time (median over the shelves, one core);
* the whole belief update of a 16-object frame with RGB-D segmentation (``perceive``, one
  core), restoration and (head) rectification included: per frame of ``PERCEIVE_FRAMES``
  shelves, the median of 7 runs; the median over the frames and the slowest frame.

And per pose: the share of the level view's object pixels (level render's truth) left without
depth by rectifying an exact head frame; the mean |error| of the perceived target visibility
against the exact level-view one on shelves of 10 objects (twice ``--count``) cleared stack top
by stack top, over the frames where the target is partly visible (0 < true visibility < 1);
and how often such a shelf's first frame, its target wholly hidden, is perceived to show some.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core

one_core()

import numpy as np  # noqa: E402

from staxbt.config import CAMERA_POSES, DEFAULT, SENSOR_MODELS, Config  # noqa: E402
from staxbt.perception.belief import perceive  # noqa: E402
from staxbt.perception.rectify import rectify  # noqa: E402
from staxbt.perception.segmentation import match_instances, segment  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.observation import observe_state, without_segmentation  # noqa: E402
from staxbt.render.renderer import target_visibility, visibility_for  # noqa: E402
from staxbt.render.sensor import Sensor  # noqa: E402
from staxbt.world.generate import generate_scenes  # noqa: E402
from staxbt.world.objects import FLOOR  # noqa: E402

SIZES = (6, 10, 16)
SMALLEST = 50  # px: objects and segments smaller than this are not scored
LEVEL = Camera.from_config(DEFAULT.camera)


def _config(sensor: str, pose: str) -> Config:
    return DEFAULT.with_overrides(sensor={"model": sensor, **CAMERA_POSES[pose]},
                                  perception={"segmentation": "rgbd"})


def _scenes(n: int, count: int, seed: int):
    return generate_scenes(n, count, seed, DEFAULT, visibility_for(DEFAULT))


@dataclasses.dataclass
class Scores:
    scenes: int = 0
    objects: int = 0
    segments: int = 0
    matched: int = 0
    stacks: int = 0
    split: int = 0
    times: list[float] = dataclasses.field(default_factory=list)


def accuracy(config: Config, n: int, count: int) -> Scores:
    camera = Camera.sensing(config.camera, config.sensor)
    out = Scores()
    for scene in _scenes(n, count, 500 + n):
        exact = observe_state(scene.state, camera)
        frame = Sensor(config.sensor, scene.seed).apply(exact)
        start = time.perf_counter()
        found = segment(frame.rgb, frame.depth, frame.camera, config)
        out.times.append(time.perf_counter() - start)
        truth = exact.segmentation
        match = match_instances(found, truth, smallest=SMALLEST, iou=0.5)
        t_size = np.bincount(truth.ravel(), minlength=len(exact.labels) + 2)
        f_size = np.bincount(found.ravel())
        out.scenes += 1
        out.objects += int((t_size[1:] >= SMALLEST).sum())
        out.segments += int((f_size[1:] >= SMALLEST).sum())
        out.matched += sum(1 for f in match.values() if f_size[f] >= SMALLEST)
        label = {oid: lab for lab, oid in exact.labels.items()}
        for upper, lower in scene.state.support.items():
            if lower == FLOOR:
                continue
            a, b = label[upper], label[lower]
            if t_size[a] < SMALLEST or t_size[b] < SMALLEST:
                continue
            out.stacks += 1
            out.split += int(a in match and b in match and match[a] != match[b])
    return out


PERCEIVE_FRAMES = 6


def perceive_ms(config: Config, repeat: int = 7) -> tuple[float, float]:
    """Whole belief update of a 16-object frame, RGB-D segmentation: the median over
    ``PERCEIVE_FRAMES`` frames of each frame's median time, and the slowest frame's (ms)."""
    camera = Camera.sensing(config.camera, config.sensor)
    per_frame = []
    for scene in _scenes(16, PERCEIVE_FRAMES, 600):
        frame = without_segmentation(Sensor(config.sensor, scene.seed).apply(
            observe_state(scene.state, camera)))
        perceive(frame, config)  # warm the caches (occupancy tables)
        times = []
        for _ in range(repeat):
            start = time.perf_counter()
            perceive(frame, config)
            times.append(time.perf_counter() - start)
        per_frame.append(1000 * statistics.median(times))
    return statistics.median(per_frame), max(per_frame)


def rectification_loss(config: Config, count: int) -> float:
    """Share of the level view's object pixels with no depth after rectifying exact frames of
    the sensing camera (16 objects)."""
    camera = Camera.sensing(config.camera, config.sensor)
    missing = total = 0
    for scene in _scenes(16, count, 700):
        head = observe_state(scene.state, camera)
        level = observe_state(scene.state, LEVEL)
        drawn = rectify(head, head.segmentation, LEVEL)
        objects = level.segmentation > 0
        missing += int((np.isnan(drawn.depth) & objects).sum())
        total += int(objects.sum())
    return missing / total


def visibility_errors(config: Config, count: int) -> tuple[float, int, float, int]:
    """Mean |perceived - exact level visibility| over the partly visible frames of shelves of
    10 objects cleared stack top by stack top, their count; and the share of the shelves'
    first frames (the target wholly hidden) perceived to show some target, their count."""
    camera = Camera.sensing(config.camera, config.sensor)
    errors, hidden_seen, hidden = [], 0, 0
    for scene in _scenes(10, count, 300):
        shown = scene.state
        sensor = Sensor(config.sensor, scene.seed)
        while True:
            truth = target_visibility(shown, LEVEL)
            if truth >= 1.0:
                break
            if truth > 0.0 or shown is scene.state:
                frame = without_segmentation(sensor.apply(observe_state(shown, camera)))
                seen = perceive(frame, config).visibility
                if truth > 0.0:
                    errors.append(abs(seen - truth))
                else:
                    hidden += 1
                    hidden_seen += int(seen > 0.0)
            if not shown.objects:
                break
            top = next(o for o in shown.objects if shown.is_top(o.id))
            shown = dataclasses.replace(
                shown, objects=tuple(x for x in shown.objects if x.id != top.id),
                support={k: v for k, v in shown.support.items() if k != top.id})
    return float(np.mean(errors)), len(errors), hidden_seen / max(hidden, 1), hidden


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sensor", choices=SENSOR_MODELS, default="carmine")
    parser.add_argument("--pose", choices=("level", "head", "both"), default="both")
    parser.add_argument("--count", type=int, default=30, help="shelves per object count")
    args = parser.parse_args(argv)
    poses = ("level", "head") if args.pose == "both" else (args.pose,)
    print(f"RGB-D segmentation, sensor {args.sensor}, {args.count} shelves per object count, "
          "one core; truth: the simulator's segmentation of the sensing camera's exact frame\n")
    print("| pose | N | objects >= 50 px | recall | precision | stacks split | "
          "segmentation ms (median) |")
    print("|---|---|---|---|---|---|---|")
    extras = []
    for pose in poses:
        config = _config(args.sensor, pose)
        for n in SIZES:
            s = accuracy(config, n, args.count)
            print(f"| {pose} | {n} | {s.objects} | {s.matched / s.objects:.3f} | "
                  f"{s.matched / s.segments:.3f} | {s.split}/{s.stacks} = "
                  f"{s.split / max(s.stacks, 1):.3f} | {1000 * statistics.median(s.times):.1f} |",
                  flush=True)
        loss = rectification_loss(config, args.count) if pose != "level" else None
        extras.append((pose, perceive_ms(config), loss,
                       *visibility_errors(config, 2 * args.count)))
    print(f"\n| pose | perceive, 16 objects, rgbd (ms: median over {PERCEIVE_FRAMES} frames, "
          "slowest) | level object px without depth "
          "after rectifying | visibility mean abs error (partly visible frames) | hidden "
          "target perceived as seen |")
    print("|---|---|---|---|---|")
    for pose, (ms, slowest), loss, err, frames, seen, hidden in extras:
        lost = "-" if loss is None else f"{loss:.3f}"
        print(f"| {pose} | {ms:.1f}, {slowest:.1f} | {lost} | {err:.3f} ({frames} frames) | "
              f"{seen:.3f} ({hidden} frames) |")


if __name__ == "__main__":
    main()
