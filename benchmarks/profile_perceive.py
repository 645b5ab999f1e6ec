"""Line-by-line time of perception's functions on one 16-object frame (needs line_profiler).

    pip install line_profiler
    python benchmarks/profile_perceive.py level staxbt.perception.occupancy.OccupancyModel:tables
    python benchmarks/profile_perceive.py head staxbt.perception.depth._top_height

POSE is ``level`` or ``head``; each further argument names a function (``module.function``, a
method as ``module.Class:method``). It runs ``perceive`` ten times on the frame the whole-belief
timing of ``bench_segmentation.py`` uses (``carmine``, RGB-D segmentation) and prints
line_profiler's table for each function, in milliseconds. One core.
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core

one_core()

import bench_segmentation as bench  # noqa: E402 (after pinning the core)

from staxbt.perception.belief import perceive  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.observation import observe_state, without_segmentation  # noqa: E402
from staxbt.render.sensor import Sensor  # noqa: E402


def _function(spec: str):
    module, _, path = spec.rpartition(".")
    target = importlib.import_module(module)
    for part in path.split(":"):
        target = getattr(target, part)
    return target


def main(argv: list[str]) -> int:
    if len(argv) < 2 or argv[0] not in ("level", "head"):
        print(__doc__, file=sys.stderr)
        return 2
    try:
        from line_profiler import LineProfiler
    except ImportError:
        print("error: pip install line_profiler", file=sys.stderr)
        return 2
    config = bench._config("carmine", argv[0])
    camera = Camera.sensing(config.camera, config.sensor)
    scene = bench._scenes(16, 1, 600)[0]
    frame = without_segmentation(Sensor(config.sensor, scene.seed).apply(
        observe_state(scene.state, camera)))
    profiler = LineProfiler()
    for spec in argv[1:]:
        profiler.add_function(_function(spec))
    perceive(frame, config)  # warm the caches the first call fills
    profiler.runcall(lambda: [perceive(frame, config) for _ in range(10)])
    profiler.print_stats(output_unit=1e-3)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
