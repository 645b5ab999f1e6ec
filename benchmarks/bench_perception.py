"""Perception and action generation: speed at 320x240 with 16 objects, estimation error.

    python benchmarks/bench_perception.py                  # exact frames
    python benchmarks/bench_perception.py --sensor carmine # the Fetch head camera's frames

Goals (one core): occupancy for all three aspect ratios <= 20 ms, action generation <= 20 ms.
The error of the object estimates is measured against the true scenes.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core

one_core()

import numpy as np  # noqa: E402

from staxbt.actions.generate import generate_actions  # noqa: E402
from staxbt.actions.planning import scene_from_belief  # noqa: E402
from staxbt.config import DEFAULT  # noqa: E402
from staxbt.perception.belief import perceive  # noqa: E402
from staxbt.perception.depth import needs_restoring, restore  # noqa: E402
from staxbt.perception.objects import estimate_objects  # noqa: E402
from staxbt.perception.occupancy import occupancy_model  # noqa: E402
from staxbt.perception.visibility import target_mask, target_segments  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.observation import observe_state  # noqa: E402
from staxbt.render.renderer import visibility_for  # noqa: E402
from staxbt.render.sensor import Sensor  # noqa: E402
from staxbt.world.generate import generate_scenes  # noqa: E402

CAMERA = Camera.from_config(DEFAULT.camera)
SENSOR = sys.argv[sys.argv.index("--sensor") + 1] if "--sensor" in sys.argv else "ideal"
CONFIG = DEFAULT.with_overrides(sensor={"model": SENSOR})


def _frame(scene):
    """The scene's frame as the chosen camera model delivers it."""
    return Sensor(CONFIG.sensor, scene.seed).apply(observe_state(scene.state, CAMERA))


def _median_ms(fn, repeat: int = 5) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


def speed(n: int = 16, count: int = 30) -> None:
    scenes = generate_scenes(n, count, 100, DEFAULT, visibility_for(DEFAULT))
    occ, est, gen, per, n_actions = [], [], [], [], []
    model = occupancy_model(CONFIG, CAMERA)
    for scene in scenes:
        raw = _frame(scene)
        # Estimation as perceive() runs it: on the restored frame, with restoration's findings.
        restored = restore(raw, CONFIG) if needs_restoring(raw, CONFIG) else None
        obs = restored.observation if restored else raw
        found = (target_segments(obs, target_mask(obs, CONFIG.target)),
                 *((restored.shapes, restored.measured) if restored else (None, None)))
        objects = estimate_objects(obs, CONFIG, *found)
        inner = [o.inner for o in objects]
        est.append(_median_ms(lambda obs=obs, found=found: estimate_objects(obs, CONFIG, *found)))
        occ.append(_median_ms(lambda obs=obs, inner=inner: model.compute(obs.depth, inner)))
        belief = perceive(raw, CONFIG)
        planning = scene_from_belief(belief)
        gen.append(_median_ms(lambda p=planning: generate_actions(p, CONFIG, CAMERA)))
        per.append(_median_ms(lambda raw=raw: perceive(raw, CONFIG)))
        n_actions.append(len(generate_actions(planning, CONFIG, CAMERA)))
    print(f"320x240, {n} objects, {count} scenes, sensor {SENSOR}, one core "
          "(median per scene, then mean):")
    print(f"  occupancy, 3 aspect ratios : {np.mean(occ):6.2f} ms  ({1000 / np.mean(occ):5.0f}/s)")
    print(f"  action generation          : {np.mean(gen):6.2f} ms  ({1000 / np.mean(gen):5.0f}/s)"
          f"  ({np.mean(n_actions):.0f} actions)")
    print(f"  object estimation          : {np.mean(est):6.2f} ms")
    print(f"  whole belief update        : {np.mean(per):6.2f} ms  (restoring the depth "
          "first when the frame is noisy)")


def errors(count: int = 40) -> None:
    rows = []
    for n in (6, 10, 16):
        scenes = generate_scenes(n, count, 200, DEFAULT, visibility_for(DEFAULT))
        for scene in scenes:
            state = scene.state
            belief = perceive(_frame(scene), CONFIG)
            obs = observe_state(state, CAMERA)  # the labels' names
            for e in belief.objects:
                truth = state.get(e.id)
                p = truth.prism
                support = e.support if not isinstance(e.support, int) else obs.labels[e.support]
                rows.append({
                    "shape_ok": e.shape == truth.shape, "unknown": e.shape == "unknown",
                    "x_err": abs(e.inner.x0 - p.x0) + abs(e.inner.x1 - p.x1)
                    if all(e.x_known) and e.shape != "unknown" else None,
                    "front_err": abs(e.front - p.y1) if e.shape != "unknown" else None,
                    "top_err": abs(e.top - p.z1) if e.top_known else None,
                    "depth_err": abs((e.inner.y1 - e.inner.y0) - (p.y1 - p.y0))
                    if e.depth_known and e.shape == "cuboid" else None,
                    "support_ok": support == state.support[e.id], "seen": e.support_seen,
                    "sound": all((e.outer.x0 <= p.x0 + 1e-6, e.outer.x1 >= p.x1 - 1e-6,
                                  e.outer.y0 <= p.y0 + 1e-6, e.outer.y1 >= p.y1 - 1e-6,
                                  e.outer.z1 >= p.z1 - 1e-6)),
                })
    print(f"object estimates vs truth ({len(rows)} visible objects, N = 6/10/16):")

    def stat(key: str, label: str) -> None:
        v = np.array([r[key] for r in rows if r[key] is not None]) * 1000
        print(f"  {label:32s} mean {v.mean():5.2f} mm, 95th pct {np.percentile(v, 95):5.2f} mm,"
              f" max {v.max():5.2f} mm  (n={len(v)})")

    print(f"  shape right / unknown          : {np.mean([r['shape_ok'] for r in rows]):.3f} / "
          f"{np.mean([r['unknown'] for r in rows]):.3f}")
    stat("x_err", "x-extent (both edges seen)")
    stat("front_err", "front depth")
    stat("top_err", "top height (top seen)")
    stat("depth_err", "depth extent (back seen)")
    seen = [r for r in rows if r["seen"]]
    print(f"  support right (contact seen)   : {np.mean([r['support_ok'] for r in seen]):.3f}"
          f" of {len(seen)};  all: {np.mean([r['support_ok'] for r in rows]):.3f}")
    print(f"  outer bound holds the object   : {np.mean([r['sound'] for r in rows]):.4f}")


def visibility(count: int = 40) -> None:
    """The estimated visibility (colour mask, estimated denominator under a sensor model)
    against the simulator's exact one, on shelves cleared one stack top after another."""
    import dataclasses

    from staxbt.render.renderer import target_visibility

    pairs = []
    for scene in generate_scenes(10, count, 300, DEFAULT, visibility_for(DEFAULT)):
        shown = scene.state
        sensor = Sensor(CONFIG.sensor, scene.seed)
        while shown.objects:
            top = next(o for o in shown.objects if shown.is_top(o.id))
            shown = dataclasses.replace(
                shown, objects=tuple(x for x in shown.objects if x.id != top.id),
                support={k: v for k, v in shown.support.items() if k != top.id})
            truth = target_visibility(shown, CAMERA)
            if truth > 0:
                frame = sensor.apply(observe_state(shown, CAMERA))
                pairs.append((perceive(frame, CONFIG).visibility, truth))
    est, true = np.array(pairs).T
    v = CONFIG.episode.visibility_threshold
    print(f"visibility vs the simulator's ({len(pairs)} frames with some of the target in "
          f"view, {count} shelves of 10 objects cleared top by top):")
    print(f"  mean |error| {np.mean(np.abs(est - true)):.3f}, 95th pct "
          f"{np.percentile(np.abs(est - true), 95):.3f};  verdict at V = {v:g} agrees "
          f"{np.mean((est >= v) == (true >= v)):.3f}, false success "
          f"{np.mean((est >= v) & (true < v)):.3f}, missed {np.mean((est < v) & (true >= v)):.3f}")


if __name__ == "__main__":
    speed()
    errors()
    visibility()
