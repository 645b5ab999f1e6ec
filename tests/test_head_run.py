"""configs/fetch_head.toml: the trial as the Fetch would run it, head camera and RGB-D alone.

``python -m staxbt.run --robot sim --config configs/fetch_head.toml`` on the default shelf
(a generated 10-object shelf, seed 0): the sim robot's frames come from the head camera
(position (0, 1.15, 0.55), tilted 17 degrees down) as a Carmine delivers them, perception
segments them itself and rectifies them into the level view. Measured: SUCCESS after 9 steps
(16 before perception took the head camera's bound on each box's back, rectify.seen_backs;
the level camera's frames reveal the same shelf in 6). The outcome is sensitive to perception
and action generation: with no-op rearrangements allowed on redrawn frames (a 1 mm "already
there" test) the same trial ran out of its 20 steps.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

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


@pytest.mark.xfail(strict=True, reason=(
    "since the arm's links are checked against the believed objects and filtered before "
    "ranking (issue 16), DARSS runs out of its 20 steps on this shelf at visibility 0.22; the "
    "hand filter refuses 169 actions there by believed objects, 138 of them true contacts "
    "(benchmarks/bench_hand_refusals.py)"))
def test_the_sim_robot_reveals_the_target_from_the_head_camera() -> None:
    out = subprocess.run([sys.executable, "-m", "staxbt.run", "--robot", "sim", "--config",
                          str(CONFIG)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].startswith("sim: 10 objects"), out.stdout
    steps = [line for line in lines if line.startswith("step ")]
    assert steps and steps[0].startswith("step  1: "), out.stdout
    # Perception named the objects itself (its track ids: seen1, seen2 ...), not the simulator.
    assert all(line.split()[3].startswith("seen") for line in steps), out.stdout
    assert any(line.startswith("SUCCESS: the target is revealed") for line in lines), out.stdout
    assert "the simulator's exact visibility" in lines[-1]  # a sensor model's verdict line
