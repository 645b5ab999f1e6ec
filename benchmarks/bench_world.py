"""Scene generation and rendering speed on one core (issue 2's goals).

    python benchmarks/bench_world.py

Goals: >= 20 scenes/s at N = 16 and >= 100 renders/s at 320x240 with 16 objects. When trimesh
with embree is installed it also times the mesh ray caster the project chose not to use.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import one_core, per_second

one_core()

import numpy as np  # noqa: E402

from staxbt.config import DEFAULT  # noqa: E402
from staxbt.render.camera import Camera  # noqa: E402
from staxbt.render.renderer import render_state, target_visibility  # noqa: E402
from staxbt.world.generate import generate_scene, scene_seed  # noqa: E402

CAMERA = Camera.from_config(DEFAULT.camera)


def visibility(state):
    return target_visibility(state, CAMERA)


def scenes_per_second(n: int, count: int = 100) -> float:
    start = time.perf_counter()
    for i in range(count):
        generate_scene(n, scene_seed(n, 0, i), DEFAULT, visibility)
    return count / (time.perf_counter() - start)


def trimesh_renders_per_second(state) -> str:
    try:
        import trimesh
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except ImportError:
        return "trimesh/embree not installed: skipped"
    meshes = []
    for obj in state.all_objects():
        x, y, z = obj.position
        w, d, h = obj.size
        if obj.shape == "cylinder":
            m = trimesh.creation.cylinder(radius=w / 2, height=h, sections=64)
        else:
            m = trimesh.creation.box(extents=(w, d, h))
        m.apply_translation((x, y, z + h / 2))
        meshes.append(m)
    mesh = trimesh.util.concatenate(meshes)
    caster = RayMeshIntersector(mesh)
    sx, sz = CAMERA.ray_slopes()
    dirs = np.stack(np.broadcast_arrays(sx[None, :], -1.0, sz[:, None]), -1).reshape(-1, 3)
    origins = np.broadcast_to(np.array(CAMERA.position), dirs.shape)
    rate = per_second(lambda: caster.intersects_first(origins, dirs), repeat=10, rounds=3)
    return f"{rate:.0f} renders/s (objects only, cylinders as 64-gons: not exact)"


def main() -> None:
    print("one core; 320x240; default config")
    for n in (6, 16):
        print(f"scene generation, N = {n:2d}: {scenes_per_second(n):7.1f} scenes/s")
    state = generate_scene(16, scene_seed(16, 0, 0), DEFAULT, visibility).state
    full = per_second(lambda: render_state(state, CAMERA), repeat=50)
    depth_only = per_second(lambda: render_state(state, CAMERA, with_rgb=False), repeat=50)
    vis = per_second(lambda: visibility(state), repeat=200)
    print(f"render depth+segmentation+RGB, 16 objects: {full:7.1f} renders/s")
    print(f"render depth+segmentation,     16 objects: {depth_only:7.1f} renders/s")
    print(f"target visibility,             16 objects: {vis:7.1f} /s")
    print(f"trimesh + embree for comparison: {trimesh_renders_per_second(state)}")


if __name__ == "__main__":
    main()
