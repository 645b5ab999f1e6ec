"""configs/fetch_head.toml: the trial as the Fetch would run it, head camera and RGB-D alone.

``python -m staxbt.run --robot sim --config configs/fetch_head.toml`` on the default shelf
(a generated 10-object shelf, seed 0): the sim robot's frames come from the head camera
(position (0, 1.15, 0.55), tilted 17 degrees down) as a Carmine delivers them, perception
segments them itself and rectifies them into the level view. Measured on this commit's code:
with the default tree (DARSS) SUCCESS after 6 steps, as the level camera with the simulator's
labels reveals the same shelf; with REVEAL's tree (trees/stax_ray_reveal.xml) SUCCESS after 9.
Before rectification took the target's points between a front face's samples for gaps of that
face (they showed the target where the level view cannot see it), DARSS reached the horizon
of 20 at visibility 0.22 and REVEAL took 14 steps. The outcome is sensitive to perception and
action generation (README, 'the head camera').
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from staxbt.config import CAMERA_POSES, DEFAULT, Config
from staxbt.render.camera import Camera

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "fetch_head.toml"


def test_the_config_is_the_head_camera_with_rgbd_segmentation() -> None:
    config = Config.load(CONFIG)
    assert config == DEFAULT.with_overrides(sensor={"model": "carmine", **CAMERA_POSES["head"]},
                                            perception={"segmentation": "rgbd"})
    camera = Camera.sensing(config.camera, config.sensor)
    assert camera.position == (0.0, 1.15, 0.55) and not camera.level


def _run(*extra: str) -> list[str]:
    out = subprocess.run([sys.executable, "-m", "staxbt.run", "--robot", "sim", "--config",
                          str(CONFIG), *extra], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout.splitlines()


def _revealed_by_perception_alone(lines: list[str]) -> None:
    assert lines[0].startswith("sim: 10 objects"), lines
    steps = [line for line in lines if line.startswith("step ")]
    assert steps and steps[0].startswith("step  1: "), lines
    # Perception named the objects itself (its track ids: seen1, seen2 ...), not the simulator.
    assert all(line.split()[3].startswith("seen") for line in steps), lines
    assert any(line.startswith("SUCCESS: the target is revealed") for line in lines), lines
    assert "the simulator's exact visibility" in lines[-1]  # a sensor model's verdict line


def test_reveal_on_the_sim_robot_reveals_the_target_from_the_head_camera() -> None:
    # Measured: SUCCESS after 9 steps, the simulator's exact visibility 1.00.
    _revealed_by_perception_alone(_run("--tree", str(ROOT / "trees" / "stax_ray_reveal.xml")))


def test_the_sim_robot_reveals_the_target_from_the_head_camera() -> None:
    # Measured: SUCCESS after 6 steps, the simulator's exact visibility 1.00.
    _revealed_by_perception_alone(_run())
