"""The belief overlay (like the paper's Figure 3A): check the belief by eye.

The RGB and depth images are overlaid with the target's 2-D occupancy distribution in pink;
under each, the 1-D distribution P_t (light) and its history P'_t (dark pink) as bars; the
generated actions are arrows from each object to where the action would put it (push yellow,
rearrange cyan, destack orange, stack magenta; the chosen action white and thicker).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from PIL import Image, ImageDraw

from staxbt.actions.generate import generate_actions
from staxbt.actions.planning import scene_from_belief
from staxbt.config import Config
from staxbt.perception.belief import Belief, perceive
from staxbt.render.camera import Camera
from staxbt.render.images import depth_to_rgb, side_by_side
from staxbt.render.observation import observe_state
from staxbt.world.action import Action
from staxbt.world.scene import Scene

PINK = np.array([255, 60, 170], float)
KIND_COLOURS = {"push": (255, 220, 0), "rearrange": (0, 220, 255), "destack": (255, 140, 0),
                "stack": (230, 0, 230)}
_BAR_HEIGHT = 48


def _tint(image: np.ndarray, p2d: np.ndarray) -> np.ndarray:
    peak = float(p2d.max())
    alpha = (0.75 * p2d / peak)[..., None] if peak > 0 else np.zeros((*p2d.shape, 1))
    return (image * (1 - alpha) + PINK * alpha).astype(np.uint8)


def _bars(current: np.ndarray, history: np.ndarray, width: int) -> np.ndarray:
    panel = np.full((_BAR_HEIGHT, width, 3), 255, np.uint8)
    peak = max(float(current.max()), float(history.max()), 1e-12)
    for values, colour in ((current, (255, 190, 225)), (history, (220, 20, 140))):
        heights = np.round(values / peak * (_BAR_HEIGHT - 2)).astype(int)
        for u, hgt in enumerate(heights):
            if hgt > 0:
                panel[_BAR_HEIGHT - hgt:, u] = colour
    return panel


def _arrow_ends(belief: Belief, action: Action) -> tuple[tuple[float, float], tuple[float, float]]:
    obs = belief.observation
    obj = belief.object(action.object_id)
    mask = obs.segmentation == obj.label
    rows, cols = np.nonzero(mask)
    start = (float(cols.mean()) + 0.5, float(rows.mean()) + 0.5)
    p = obj.estimate
    cx, cy = p.centre
    z = (p.z0 + p.z1) / 2
    u, v, _ = obs.camera.project(np.array([cx + action.dx, cy + action.dy, z + action.dz]))
    return start, (float(u), float(v))


def _draw_arrows(image: np.ndarray, belief: Belief, actions: Sequence[Action],
                 chosen: Action | None, scale: int) -> np.ndarray:
    picture = Image.fromarray(np.kron(image, np.ones((scale, scale, 1), np.uint8)))
    draw = ImageDraw.Draw(picture)
    for action in [*actions, *([chosen] if chosen else [])]:
        if not belief.has(action.object_id):
            continue
        (u0, v0), (u1, v1) = _arrow_ends(belief, action)
        colour = (255, 255, 255) if action is chosen else KIND_COLOURS[action.kind]
        width = 3 if action is chosen else 1
        a, b = (u0 * scale, v0 * scale), (u1 * scale, v1 * scale)
        draw.line([a, b], fill=colour, width=width)
        angle = np.arctan2(b[1] - a[1], b[0] - a[0])
        for side in (2.6, -2.6):
            tip = (b[0] + 7 * np.cos(angle + side), b[1] + 7 * np.sin(angle + side))
            draw.line([b, tip], fill=colour, width=width)
    return np.asarray(picture)


def belief_overlay(belief: Belief, actions: Sequence[Action] = (), chosen: Action | None = None,
                   scale: int = 2) -> np.ndarray:
    """RGB | depth, each tinted with the 2-D occupancy, 1-D bars below, action arrows."""
    obs = belief.observation
    occ = belief.occupancy[belief.target_ratio]
    cam = obs.camera
    near, far = cam.position[1] - 0.25, cam.position[1] + 0.25
    panels = []
    for base in (obs.rgb.astype(float), depth_to_rgb(obs.depth, near, far).astype(float)):
        tinted = _draw_arrows(_tint(base, occ.p2d), belief, actions, chosen, scale)
        bars = _bars(occ.p1d, belief.p_target, cam.width)
        bars = np.kron(bars, np.ones((scale, scale, 1), np.uint8))
        panels.append(np.concatenate([tinted, bars], axis=0))
    return side_by_side(panels, gap=6)


def belief_overlay_for_scene(scene: Scene, config: Config, scale: int = 2) -> np.ndarray:
    """The overlay of a scene's first observation with every generated action."""
    camera = Camera.from_config(config.camera)
    belief = perceive(observe_state(scene.state, camera), config)
    actions = generate_actions(scene_from_belief(belief), config, camera)
    return belief_overlay(belief, actions, scale=scale)
