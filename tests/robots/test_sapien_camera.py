"""SAPIEN's camera (renderer "sapien") against the project's ray caster: the same frame format,
the same labels, depth within 0.1 mm, the same visibility; frames follow the physics.

The agreement tests need a Vulkan device (.ci/install-vulkan installs Mesa's lavapipe on CI)
and skip with SAPIEN's reason where there is none.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import staxbt.robots.sim.robot as sim
from staxbt.config import DEFAULT
from staxbt.render.camera import Camera
from staxbt.render.observation import Observation, observe_state
from staxbt.render.raycast import shelf_interior
from staxbt.robots.reach import stations
from staxbt.robots.sim import SimError, SimRobot
from staxbt.robots.sim.camera import (
    _CAMERA_QUATERNION,
    SapienCamera,
    sapien_quaternion,
    vulkan_problem,
)
from staxbt.robots.sim.world import ShelfWorld
from staxbt.world.action import Action
from staxbt.world.scene import Scene

from helpers import box, cyl, make_state, stacked_shelf, target_at

CONFIG = DEFAULT  # shelf floor 0.55 m above the ground (SimConfig.shelf_elevation)
# |SAPIEN - project| depth on the same object, away from edges (measured with lavapipe: 95th
# percentile under 0.02 mm, at most 0.03 mm; cylinders have 256 sides)
DEPTH_P95 = 1e-4  # m
DEPTH_MAX = 1e-3  # m
SEGMENTATION_AGREEMENT = 0.99  # share of equal labels away from edges

# Cuboids, a stack, a cylinder (tessellated by SAPIEN); the target visible at the left.
VISIBLE = stacked_shelf()
# The target right behind a taller, wider box.
HIDDEN = make_state([box("wall", (0.12, 0.08, 0.12), (0.0, 0.0, 0.0)),
                     cyl("c", 0.05, 0.15, (0.2, 0.1, 0.0))],
                    target=target_at(0.0, -0.15))
PUSH = Action("push", "c", dx=0.08)
# The Fetch's head camera: 0.55 m above the shelf floor, pitched 17 degrees down.
HEAD = Camera.sensing(CONFIG.camera, dataclasses.replace(CONFIG.sensor, position=(0.0, 1.15, 0.55),
                                                         tilt=17.0))


def _needs_vulkan() -> None:
    problem = vulkan_problem()
    if problem is not None:
        pytest.skip(problem)


@pytest.fixture(scope="module")
def visible() -> SimRobot:
    _needs_vulkan()
    return SimRobot(CONFIG, Scene(VISIBLE), renderer="sapien")


@pytest.fixture(scope="module")
def hidden() -> SimRobot:
    _needs_vulkan()
    return SimRobot(CONFIG, Scene(HIDDEN), renderer="sapien")


def _frames(robot: SimRobot) -> tuple[Observation, Observation]:
    """SAPIEN's frame and the project's of the same (unmoved) state."""
    return robot.observe(), observe_state(robot.true_state(), robot.camera)


def _away_from_edges(labels: np.ndarray) -> np.ndarray:
    """Pixels whose 8 neighbours all carry the same label (the image border excluded)."""
    inner = np.zeros(labels.shape, bool)
    core = labels[1:-1, 1:-1]
    same = np.ones(core.shape, bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            same &= labels[1 + dr:labels.shape[0] - 1 + dr, 1 + dc:labels.shape[1] - 1 + dc] == core
    inner[1:-1, 1:-1] = same
    return inner


def depth_errors(ours: Observation, theirs: Observation) -> np.ndarray:
    """|depth difference| (m) on pixels away from edges where both see the same object."""
    both = (ours.segmentation == theirs.segmentation) & (theirs.segmentation > 0)
    return np.abs(ours.depth - theirs.depth)[both & _away_from_edges(theirs.segmentation)]


@pytest.mark.parametrize("name", ["visible", "hidden"])
def test_the_frame_has_the_project_renderers_format(name: str, request) -> None:
    ours, theirs = _frames(request.getfixturevalue(name))
    for field in ("rgb", "depth", "segmentation"):
        a, b = getattr(ours, field), getattr(theirs, field)
        assert (a.shape, a.dtype) == (b.shape, b.dtype), field
    assert ours.camera == theirs.camera
    assert ours.labels == theirs.labels
    assert ours.target_label == theirs.target_label
    assert ours.target_pixels_alone == theirs.target_pixels_alone
    assert np.isfinite(ours.depth).all() and (ours.depth > 0).all()
    assert set(np.unique(ours.segmentation)) <= {0, *theirs.labels}


@pytest.mark.parametrize("name", ["visible", "hidden"])
def test_depth_and_segmentation_agree_with_the_project_renderer(name: str, request) -> None:
    ours, theirs = _frames(request.getfixturevalue(name))
    inner = _away_from_edges(theirs.segmentation)
    agreement = float((ours.segmentation == theirs.segmentation)[inner].mean())
    assert agreement >= SEGMENTATION_AGREEMENT
    errors = depth_errors(ours, theirs)
    assert errors.size > 1000
    assert np.percentile(errors, 95) < DEPTH_P95
    assert errors.max() < DEPTH_MAX
    # The shelf's interior (through the opening) too; around it SAPIEN sees the front frame,
    # [shelf] frame_depth nearer than the project's front panel.
    shelf = CONFIG.shelf
    _, _, opening = shelf_interior(ours.camera, shelf.width, shelf.depth, shelf.height)
    walls = (ours.segmentation == 0) & (theirs.segmentation == 0) & opening & inner
    assert np.abs(ours.depth - theirs.depth)[walls].max() < DEPTH_MAX


def test_the_target_is_seen_and_hidden_as_by_the_project_renderer(visible, hidden) -> None:
    for robot, seen in ((visible, True), (hidden, False)):
        ours, theirs = _frames(robot)
        pixels = int((ours.segmentation == ours.target_label).sum())
        expected = int((theirs.segmentation == theirs.target_label).sum())
        assert (pixels > 0) == (expected > 0) == seen
        assert abs(pixels - expected) <= max(2, 0.05 * expected)


def test_the_frame_shows_an_object_where_the_physics_moved_it() -> None:
    _needs_vulkan()
    visible = SimRobot(CONFIG, Scene(VISIBLE), renderer="sapien")  # its own: it moves things
    before = visible.observe()
    label = {oid: lab for lab, oid in before.labels.items()}[PUSH.object_id]
    assert visible.execute(PUSH).status == "done"
    after, project = visible.observe(), observe_state(visible.true_state(), visible.camera)
    columns = [np.nonzero(o.segmentation == label)[1].mean() for o in (before, after, project)]
    # Image right is shelf -x: pushed by +8 cm at about 1.05 m, it moves about 21 columns left.
    expected = PUSH.dx * visible.camera.fx / (visible.camera.position[1] - 0.05)
    assert columns[0] - columns[1] == pytest.approx(expected, rel=0.1)
    assert columns[1] == pytest.approx(columns[2], abs=0.5)
    assert np.percentile(depth_errors(after, project), 95) < DEPTH_P95


def test_the_level_camera_keeps_its_quaternion_to_the_bit() -> None:
    assert sapien_quaternion(Camera.from_config(CONFIG.camera)) == _CAMERA_QUATERNION


def test_a_tilted_camera_agrees_with_the_project_renderer() -> None:
    """SAPIEN's camera at the head pose against the ray caster on the unstepped world (the
    bodies where the state puts them), away from edges."""
    _needs_vulkan()
    world = ShelfWorld(CONFIG, VISIBLE, stations(CONFIG), render=True)
    objects = {o.id: o for o in VISIBLE.all_objects()}
    ours = SapienCamera(world, CONFIG, HEAD, objects).observe(VISIBLE)
    theirs = observe_state(VISIBLE, HEAD)
    inner = _away_from_edges(theirs.segmentation)
    assert float((ours.segmentation == theirs.segmentation)[inner].mean()) >= SEGMENTATION_AGREEMENT
    errors = depth_errors(ours, theirs)
    assert errors.size > 1000
    assert np.percentile(errors, 95) < DEPTH_P95
    assert errors.max() < DEPTH_MAX
    shelf = CONFIG.shelf
    _, _, opening = shelf_interior(HEAD, shelf.width, shelf.depth, shelf.height)
    walls = (ours.segmentation == 0) & (theirs.segmentation == 0) & opening & inner
    assert walls.sum() > 1000
    assert np.abs(ours.depth - theirs.depth)[walls].max() < DEPTH_MAX


def test_no_vulkan_is_a_sim_error_naming_the_reason(monkeypatch) -> None:
    monkeypatch.setattr(sim, "vulkan_problem", lambda: "no device (test)")
    with pytest.raises(SimError, match=r"needs a Vulkan device: no device \(test\)"):
        SimRobot(CONFIG, Scene(HIDDEN), renderer="sapien")
    assert SimRobot(CONFIG, Scene(HIDDEN), renderer="project").renderer == "project"


def test_vulkan_problem_is_one_line_or_none() -> None:
    problem = vulkan_problem()
    assert problem is None or (problem and "\n" not in problem)
    assert vulkan_problem() is problem  # cached
